//! The validated problem: every name resolved, every dimension checked, compile-time
//! parameters folded. Each mistake becomes a `syn::Error` at its token, saying what is wrong
//! and how to fix it; all mistakes of a specification are reported together.

mod check;
mod linear;
mod lower;
mod mode;
mod sections;

pub use check::FUNCTIONS;
pub(crate) use check::check_call;
pub use lower::Lowered;
pub(crate) use lower::lower_expr;

use proc_macro2::Span;
use syn::{Attribute, Ident, Visibility};

use crate::linalg::Matrix;
use crate::parse::{self, CostTerm, Equation, Expr, Section, Setting, Spec};

pub use mpc_runtime::mpc::{
    Bound, Hessian, Limit, Mode, Quantity, Shooting, Soft, Stages, WarmStart,
};

/// A horizon's length as written: a whole number from 1 to 10,000.
pub(crate) fn horizon_count(v: f64) -> Option<usize> {
    (v >= 1.0 && v.fract() == 0.0 && v <= 10_000.0).then_some(v as usize)
}

/// What a name in an expression stands for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Symbol {
    /// State `k`.
    State(usize),
    /// Input `k`.
    Input(usize),
    /// A compile-time parameter, folded to its value.
    Constant(f64),
    /// Run-time parameter `k` of the model's functions: the scalars, then the values per
    /// stage ([`Model::parameters`]).
    Runtime(usize),
    /// `let` number `k` (an intermediate expression).
    Let(usize),
    /// Output `k`.
    Output(usize),
}

/// How the dynamics become a discrete map.
#[derive(Clone, Debug, PartialEq)]
pub enum Discretization {
    /// The equations give `x+` directly.
    Discrete,
    /// Explicit Euler.
    Euler {
        /// Sample time.
        dt: f64,
        /// Steps of `dt / substeps` per sample.
        substeps: usize,
    },
    /// Classical fourth-order Runge–Kutta.
    Rk4 {
        /// Sample time.
        dt: f64,
        /// Steps of `dt / substeps` per sample.
        substeps: usize,
    },
    /// The exact zero-order hold of a linear model with constant coefficients.
    Zoh {
        /// Sample time.
        dt: f64,
        /// `[A_d, B_d, c_d]`, `ns x (ns + nu + 1)`: `x+ = A_d x + B_d u + c_d`.
        map: Matrix,
    },
}

/// A weighted least-squares term: `e' W e` with `e` the targets' residuals.
#[derive(Clone, Debug, PartialEq)]
pub struct Tracking {
    /// The tracked quantities (states or outputs).
    pub targets: Vec<Quantity>,
    /// The weight matrix over the targets, row by row (diagonal for `diag` and a number),
    /// symmetric positive semidefinite.
    pub weights: Vec<Vec<f64>>,
}

/// Where the LQR terminal cost is linearised (`terminal lqr(..)`).
#[derive(Clone, Debug)]
pub struct OperatingPoint {
    /// The states (0 where not given).
    pub state: Vec<f64>,
    /// The inputs (0 where not given).
    pub input: Vec<f64>,
    /// Whether a point was written (a nonlinear model needs one).
    pub declared: bool,
    /// Where `lqr` was written.
    pub span: Span,
}

/// `feedback lqr(..)`: each stage applies `u = K (x - x*) + v`, `v` its move.
#[derive(Clone, Debug)]
pub struct FeedbackLaw {
    /// Where the LQR problem is linearised (`x*`, `u*`).
    pub point: OperatingPoint,
    /// `K`, `inputs x states`: computed once the rest of the model is valid (empty before).
    pub gain: Vec<Vec<f64>>,
}

/// The cost.
#[derive(Clone, Debug, Default)]
pub struct Cost {
    /// Stage tracking of `x_1 .. x_Np` against reference rows `1 .. Np`.
    pub track: Option<Tracking>,
    /// Extra weight on `x_Np` (for `terminal lqr`, the computed `P - C'QC` over the states).
    pub terminal: Option<Tracking>,
    /// `terminal lqr`: the operating point of its linearisation.
    pub terminal_lqr: Option<OperatingPoint>,
    /// Where `cost` was written: the reference window's columns are defined there.
    pub span: Option<Span>,
    /// Weight per input, once per control move.
    pub input: Option<Vec<f64>>,
    /// `per stage`: each move's input term times its block's length.
    pub input_per_stage: bool,
    /// Weight per input on increments.
    pub input_rate: Option<Vec<f64>>,
    /// `between moves`: no increment term against the previous input.
    pub rate_between_moves: bool,
}

/// A run-time parameter.
#[derive(Clone, Debug, PartialEq)]
pub enum Runtime {
    /// One value.
    Scalar(Ident),
    /// One value per stage `k = 0..Np-1` (`per stage`): stage `k`'s dynamics, and what is
    /// taken at the state it makes, read the `k`-th.
    Staged(Ident),
    /// A fixed-capacity array of records with an active count.
    Array {
        /// Its name.
        name: Ident,
        /// Capacity.
        capacity: usize,
        /// Field names of a record.
        fields: Vec<Ident>,
    },
}

/// A stage penalty: `expr` at `(x_{k+1}, u_k)`, summed over the entries of a run-time
/// array when it is declared `for o in array:`.
#[derive(Clone, Debug)]
pub struct Penalty {
    /// The array (its index among the run-time arrays) and the entry's name.
    pub over: Option<(usize, Ident)>,
    /// The penalty's value.
    pub expr: Expr,
    /// Of the inputs alone and not `per stage`: taken at each block's first stage only.
    pub once_per_move: bool,
    /// Where it was declared.
    pub span: Span,
}

/// The validated problem.
#[derive(Clone, Debug)]
pub struct Model {
    /// Attributes for the controller struct.
    pub attrs: Vec<Attribute>,
    /// Visibility of the generated items.
    pub vis: Visibility,
    /// Controller name.
    pub name: Ident,
    /// State names.
    pub states: Vec<Ident>,
    /// Input names.
    pub inputs: Vec<Ident>,
    /// Run-time parameters, scalars first in `Symbol::Runtime` numbering.
    pub runtime: Vec<Runtime>,
    /// `let` intermediates, in order; each may use the ones before it.
    pub lets: Vec<(Ident, Expr)>,
    /// Declared outputs (expressions of states, inputs and parameters).
    pub outputs: Vec<(Ident, Expr)>,
    /// One right-hand side per state, in state order.
    pub dynamics: Vec<Expr>,
    /// Discretisation.
    pub discretization: Discretization,
    /// Prediction horizon `Np`.
    pub prediction: usize,
    /// Control moves `Nc`.
    pub control: usize,
    /// The stages each move is held, in order, summing to `Np` (by default `Nc - 1` moves of
    /// one stage and the last held to `Np`).
    pub blocks: Vec<usize>,
    /// The cost.
    pub cost: Cost,
    /// The bounds.
    pub bounds: Vec<Bound>,
    /// Stage penalties, in declaration order.
    pub penalties: Vec<Penalty>,
    /// `feedback lqr`: the pre-stabilising feedback of every stage.
    pub feedback: Option<FeedbackLaw>,
    /// The solver mode and its settings.
    pub mode: Mode,
    /// Where the mode was written.
    pub mode_span: Span,
    /// `unroll always` (`Some(true)`), `unroll never` (`Some(false)`), or by size (`None`).
    pub unroll: Option<bool>,
    /// `condensing stagewise` (`Some(true)`), `condensing dense` (`Some(false)`), or by size
    /// where the stage-wise path applies (`None`); the span of the choice.
    pub condensing: Option<(bool, proc_macro2::Span)>,
    /// Compile-time parameters, for name resolution.
    params: Vec<(Ident, f64)>,
}

/// Collects errors so that all of a specification's mistakes are reported at once.
#[derive(Default)]
struct Errors(Option<syn::Error>);

impl Errors {
    fn push(&mut self, span: Span, message: impl std::fmt::Display) {
        let e = syn::Error::new(span, message);
        match &mut self.0 {
            Some(all) => all.combine(e),
            None => self.0 = Some(e),
        }
    }
    fn finish<T>(self, value: T) -> syn::Result<T> {
        match self.0 {
            Some(e) => Err(e),
            None => Ok(value),
        }
    }
}

impl Model {
    /// Validates a parsed specification.
    pub fn new(spec: Spec) -> syn::Result<Model> {
        let mut errors = Errors::default();
        let mut states: Option<(Ident, Vec<Ident>)> = None;
        let mut inputs: Option<(Ident, Vec<Ident>)> = None;
        let mut params = Vec::new();
        let mut runtime = Vec::new();
        let mut lets = Vec::new();
        let mut outputs = Vec::new();
        let mut dynamics: Option<(Ident, Ident, Vec<Equation>)> = None;
        let mut discretize: Option<(Ident, Ident, Vec<Setting>)> = None;
        let mut horizon: Option<(Ident, Vec<Setting>)> = None;
        let mut cost: Option<(Ident, Vec<CostTerm>, Vec<parse::Penalty>)> = None;
        let mut constraints = Vec::new();
        let mut solver: Option<(Ident, Ident, Vec<Setting>)> = None;
        let mut feedback: Option<(Ident, Ident, Vec<Setting>)> = None;
        let mut unroll: Option<Ident> = None;
        let mut condensing: Option<Ident> = None;
        let mut seen: Vec<Ident> = Vec::new();
        for section in spec.sections {
            if !check::section_once(section_keyword(&section), &mut seen, &mut errors) {
                continue;
            }
            match section {
                Section::States(k, names) => states = Some((k, names)),
                Section::Inputs(k, names) => inputs = Some((k, names)),
                Section::Params(_, p) => params = p,
                Section::Runtime(_, r) => runtime = r,
                Section::Outputs(_, o) => outputs = o,
                Section::Let(_, eq) => lets.push(eq),
                Section::Dynamics {
                    keyword,
                    kind,
                    equations,
                } => dynamics = Some((keyword, kind, equations)),
                Section::Discretize {
                    keyword,
                    method,
                    options,
                } => discretize = Some((keyword, method, options)),
                Section::Horizon(k, o) => horizon = Some((k, o)),
                Section::Cost(k, t, p) => cost = Some((k, t, p)),
                Section::Constraints(_, c) => constraints.extend(c),
                Section::Solver {
                    keyword,
                    mode,
                    options,
                } => solver = Some((keyword, mode, options)),
                Section::Unroll(_, choice) => unroll = Some(choice),
                Section::Condensing(_, choice) => condensing = Some(choice),
                Section::Feedback {
                    keyword,
                    law,
                    point,
                } => feedback = Some((keyword, law, point)),
            }
        }
        let name_span = spec.name.span();
        let present = [
            states.is_some(),
            inputs.is_some(),
            dynamics.is_some(),
            horizon.is_some(),
            cost.is_some(),
            solver.is_some(),
        ];
        check::required_sections(present, name_span, &mut errors);
        let (_, states) = states.unwrap_or_else(|| (spec.keyword.clone(), Vec::new()));
        let (_, inputs) = inputs.unwrap_or_else(|| (spec.keyword.clone(), Vec::new()));

        let runtime_names: Vec<&Ident> = runtime.iter().map(|r| &r.name).collect();
        let names = states
            .iter()
            .chain(&inputs)
            .chain(params.iter().map(|p| &p.name))
            .chain(runtime_names)
            .chain(lets.iter().map(|l| &l.name))
            .chain(outputs.iter().map(|o| &o.name));
        check::names_unique(names, &mut errors);

        let mut model = Model {
            attrs: spec.attrs,
            vis: spec.vis,
            name: spec.name,
            states,
            inputs,
            runtime: Vec::new(),
            lets: Vec::new(),
            outputs: Vec::new(),
            dynamics: Vec::new(),
            discretization: Discretization::Discrete,
            prediction: 1,
            control: 1,
            blocks: vec![1],
            cost: Cost::default(),
            bounds: Vec::new(),
            penalties: Vec::new(),
            feedback: None,
            mode: Mode::Qp,
            mode_span: name_span,
            unroll: None,
            condensing: None,
            params: params
                .iter()
                .map(|p| (p.name.clone(), p.value.value))
                .collect(),
        };
        for r in runtime {
            let r = model.read_runtime(r, &mut errors);
            model.runtime.push(r);
        }

        // Expressions, checked in declaration order so a `let` sees only the ones before it.
        for eq in lets {
            check::expression_resolves(&model, &eq.expr, None, &mut errors);
            model.lets.push((eq.name, eq.expr));
        }
        for eq in outputs {
            check::expression_resolves(&model, &eq.expr, None, &mut errors);
            check::output_of_states(&model, &eq.name, &eq.expr, &mut errors);
            model.outputs.push((eq.name, eq.expr));
        }
        if let Some((keyword, kind, equations)) = dynamics {
            model.set_dynamics(keyword, kind, equations, discretize, &mut errors);
        }
        if let Some((_, options)) = horizon {
            model.set_horizon(options, &mut errors);
        }
        if let Some((keyword, terms, penalties)) = cost {
            model.cost.span = Some(keyword.span());
            model.set_cost(terms, &mut errors);
            for p in penalties {
                model.add_penalty(p, &mut errors);
            }
        }
        // The Riccati equation needs the whole model, and a model without mistakes so far.
        if model.cost.terminal_lqr.is_some() && errors.0.is_none() {
            model.set_lqr_terminal(&mut errors);
        }
        for c in constraints {
            model.add_constraint(c, &mut errors);
        }
        if let Some((keyword, law, point)) = feedback {
            model.read_feedback(&keyword, &law, &point, &mut errors);
        }
        // The gain, like the terminal weight, needs the whole model without mistakes (and
        // is taken of the model without the feedback).
        if model.feedback.is_some() && errors.0.is_none() {
            model.set_feedback_gain(&mut errors);
        }
        if let Some((_, mode, options)) = solver {
            model.mode_span = mode.span();
            model.mode = mode::mode(&mode, &options, &mut errors);
        }
        if let Some(choice) = unroll {
            match choice.to_string().as_str() {
                "always" => model.unroll = Some(true),
                "never" => model.unroll = Some(false),
                other => errors.push(
                    choice.span(),
                    format!("unknown `unroll {other}`: use `unroll always;` or `unroll never;`"),
                ),
            }
        }
        if let Some(choice) = condensing {
            match choice.to_string().as_str() {
                "stagewise" => model.condensing = Some((true, choice.span())),
                "dense" => model.condensing = Some((false, choice.span())),
                other => errors.push(
                    choice.span(),
                    format!(
                        "unknown `condensing {other}`: use `condensing stagewise;` or \
                         `condensing dense;`"
                    ),
                ),
            }
        }
        errors.finish(model)
    }

    /// What `name` refers to, if anything.
    pub fn resolve(&self, name: &Ident) -> Option<Symbol> {
        let find = |list: &[Ident]| list.iter().position(|n| n == name);
        if let Some(k) = find(&self.states) {
            return Some(Symbol::State(k));
        }
        if let Some(k) = find(&self.inputs) {
            return Some(Symbol::Input(k));
        }
        if let Some((_, v)) = self.params.iter().find(|(n, _)| n == name) {
            return Some(Symbol::Constant(*v));
        }
        if let Some(k) = self.parameters().position(|n| n == name) {
            return Some(Symbol::Runtime(k));
        }
        if let Some(k) = self.lets.iter().position(|(n, _)| n == name) {
            return Some(Symbol::Let(k));
        }
        self.outputs
            .iter()
            .position(|(n, _)| n == name)
            .map(Symbol::Output)
    }

    /// The first input `e` uses, directly or through a `let`.
    pub(super) fn input_in<'a>(&'a self, e: &'a Expr) -> Option<&'a Ident> {
        self.first_use(e, &|s| matches!(s, Symbol::Input(_)))
    }

    /// The first state `e` uses, directly or through a `let`.
    pub(super) fn state_in<'a>(&'a self, e: &'a Expr) -> Option<&'a Ident> {
        self.first_use(e, &|s| matches!(s, Symbol::State(_)))
    }

    /// The first name `e` uses, directly or through a `let`, that resolves to a symbol
    /// `wanted` accepts (through a `let`, the `let`'s name).
    fn first_use<'a>(&'a self, e: &'a Expr, wanted: &dyn Fn(Symbol) -> bool) -> Option<&'a Ident> {
        match e {
            Expr::Number(..) => None,
            Expr::Name(n) => match self.resolve(n) {
                Some(Symbol::Let(k)) => self.first_use(&self.lets[k].1, wanted).map(|_| n),
                Some(s) if wanted(s) => Some(n),
                _ => None,
            },
            Expr::Neg(a, _) | Expr::Pow(a, _, _) => self.first_use(a, wanted),
            Expr::Binary(_, a, b, _) => self
                .first_use(a, wanted)
                .or_else(|| self.first_use(b, wanted)),
            Expr::Call(_, args) => args.iter().find_map(|a| self.first_use(a, wanted)),
            Expr::Field(..) => None,
        }
    }

    pub(super) fn is_array(&self, name: &Ident) -> bool {
        self.arrays().any(|(n, _, _)| n == name)
    }

    /// A state or output named `name`, for tracking and bounds.
    fn tracked(&self, name: &Ident) -> Option<Quantity> {
        match self.resolve(name)? {
            Symbol::State(k) => Some(Quantity::State(k)),
            Symbol::Output(k) => Some(Quantity::Output(k)),
            _ => None,
        }
    }

    /// The scalar run-time parameters, in declaration order (the first of the
    /// `Symbol::Runtime` numbering).
    pub fn scalars(&self) -> impl Iterator<Item = &Ident> {
        self.runtime.iter().filter_map(|r| match r {
            Runtime::Scalar(n) => Some(n),
            _ => None,
        })
    }

    /// The run-time values given per stage, in declaration order.
    pub fn staged(&self) -> impl Iterator<Item = &Ident> {
        self.runtime.iter().filter_map(|r| match r {
            Runtime::Staged(n) => Some(n),
            _ => None,
        })
    }

    /// The parameters of the model's functions (`Symbol::Runtime` numbering): the scalars,
    /// then the values per stage, which stage `k` takes at `k`.
    pub fn parameters(&self) -> impl Iterator<Item = &Ident> {
        self.scalars().chain(self.staged())
    }

    /// The run-time arrays, in declaration order: name, capacity and field names.
    pub fn arrays(&self) -> impl Iterator<Item = (&Ident, usize, &[Ident])> {
        self.runtime.iter().filter_map(|r| match r {
            Runtime::Array {
                name,
                capacity,
                fields,
            } => Some((name, *capacity, fields.as_slice())),
            _ => None,
        })
    }

    /// The fields of run-time array `k` (among the arrays).
    pub fn array_fields(&self, k: usize) -> &[Ident] {
        self.arrays().nth(k).map_or(&[], |(_, _, f)| f)
    }
}

fn section_keyword(s: &Section) -> &Ident {
    match s {
        Section::States(k, _)
        | Section::Inputs(k, _)
        | Section::Params(k, _)
        | Section::Runtime(k, _)
        | Section::Outputs(k, _)
        | Section::Let(k, _)
        | Section::Horizon(k, _)
        | Section::Cost(k, _, _)
        | Section::Constraints(k, _)
        | Section::Unroll(k, _)
        | Section::Condensing(k, _) => k,
        Section::Dynamics { keyword, .. }
        | Section::Discretize { keyword, .. }
        | Section::Feedback { keyword, .. }
        | Section::Solver { keyword, .. } => keyword,
    }
}

/// The name of a quantity as the user wrote it (`rate(f)` for an increment).
pub fn quantity_name(model: &Model, q: &Quantity) -> String {
    match *q {
        Quantity::State(k) => model.states[k].to_string(),
        Quantity::Output(k) => model.outputs[k].0.to_string(),
        Quantity::Input(k) => model.inputs[k].to_string(),
        Quantity::InputRate(k) => format!("rate({})", model.inputs[k]),
        Quantity::MoveRate(k) => format!("rate({}) between moves", model.inputs[k]),
    }
}
