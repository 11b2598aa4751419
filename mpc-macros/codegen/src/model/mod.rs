//! The validated problem: every name resolved, every dimension checked, compile-time
//! parameters folded. Each mistake becomes a `syn::Error` at its token, saying what is wrong
//! and how to fix it; all mistakes of a specification are reported together.

mod lower;

pub use lower::Lowered;
pub(crate) use lower::lower_expr;

use proc_macro2::Span;
use syn::{Attribute, Ident, Visibility};

use crate::parse::{self, CostTerm, Equation, Expr, Operand, Section, Setting, Spec, Weights};

pub use mpc_runtime::mpc::{Bound, Limit, Mode, Quantity, WarmStart};

/// Functions expressions may call, with their number of arguments.
pub const FUNCTIONS: [(&str, usize); 11] = [
    ("sqrt", 1),
    ("exp", 1),
    ("ln", 1),
    ("sin", 1),
    ("cos", 1),
    ("tan", 1),
    ("tanh", 1),
    ("abs", 1),
    ("atan2", 2),
    ("min", 2),
    ("max", 2),
];

/// A call of `f` with `arguments` arguments: a known function with its number of arguments,
/// or the message saying what is wrong.
pub(crate) fn check_call(f: &Ident, arguments: usize) -> Result<(), String> {
    match FUNCTIONS.iter().find(|(name, _)| f == name) {
        None => {
            let list: Vec<&str> = FUNCTIONS.iter().map(|(n, _)| *n).collect();
            Err(format!(
                "unsupported function `{f}`: use one of {}",
                list.join(", ")
            ))
        }
        Some((_, arity)) if *arity != arguments => Err(format!(
            "`{f}` takes {arity} argument{}, not {arguments}",
            if *arity == 1 { "" } else { "s" }
        )),
        Some(_) => Ok(()),
    }
}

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
    /// Scalar run-time parameter `k`.
    Runtime(usize),
    /// `let` number `k` (an intermediate expression).
    Let(usize),
    /// Output `k`.
    Output(usize),
}

/// How the dynamics become a discrete map.
#[derive(Clone, Copy, Debug, PartialEq)]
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
}

/// A weighted least-squares term.
#[derive(Clone, Debug, PartialEq)]
pub struct Tracking {
    /// The tracked quantities (states or outputs).
    pub targets: Vec<Quantity>,
    /// One weight per target.
    pub weights: Vec<f64>,
}

/// The cost.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Cost {
    /// Stage tracking of `x_1 .. x_Np` against reference rows `1 .. Np`.
    pub track: Option<Tracking>,
    /// Extra weight on `x_Np`.
    pub terminal: Option<Tracking>,
    /// Weight per input, once per control move.
    pub input: Option<Vec<f64>>,
    /// Weight per input on increments.
    pub input_rate: Option<Vec<f64>>,
}

/// A run-time parameter.
#[derive(Clone, Debug, PartialEq)]
pub enum Runtime {
    /// One value.
    Scalar(Ident),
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

/// A stage penalty: `expr` at `x_1 .. x_Np`, summed over the entries of a run-time array
/// when it is declared `for o in array:`.
#[derive(Clone, Debug)]
pub struct Penalty {
    /// The array (its index among the run-time arrays) and the entry's name.
    pub over: Option<(usize, Ident)>,
    /// The penalty's value.
    pub expr: Expr,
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
    /// Control moves `Nc` (the last held to `Np`).
    pub control: usize,
    /// The cost.
    pub cost: Cost,
    /// The bounds.
    pub bounds: Vec<Bound>,
    /// Stage penalties, in declaration order.
    pub penalties: Vec<Penalty>,
    /// The solver mode.
    pub mode: Mode,
    /// Where the mode was written.
    pub mode_span: Span,
    /// `unroll always` (`Some(true)`), `unroll never` (`Some(false)`), or by size (`None`).
    pub unroll: Option<bool>,
    /// `sqp(hessian = exact)`: the SQP's QP takes the exact Hessian of the objective in the
    /// moves (the dynamics' and outputs' curvature too), its eigenvalues floored, instead of
    /// the Gauss-Newton one.
    pub exact_hessian: bool,
    /// `warm_start = shift | previous` (modes `ltv`, `rti`, `sqp`): where a solve's nominal
    /// moves come from in the previous ones.
    pub warm_start: WarmStart,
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
        let mut unroll: Option<Ident> = None;
        let mut seen: Vec<Ident> = Vec::new();
        for section in spec.sections {
            let keyword = section_keyword(&section).clone();
            let repeatable = keyword == "let" || keyword == "constraints";
            if !repeatable {
                if seen.contains(&keyword) {
                    errors.push(
                        keyword.span(),
                        format!("`{keyword}` appears twice: merge it into the first one"),
                    );
                    continue;
                }
                seen.push(keyword.clone());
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
            }
        }
        let name_span = spec.name.span();
        for (present, what, example) in [
            (states.is_some(), "states", "states { x, v }"),
            (inputs.is_some(), "inputs", "inputs { f }"),
            (
                dynamics.is_some(),
                "dynamics",
                "dynamics continuous { x = v, v = f }",
            ),
            (
                horizon.is_some(),
                "horizon",
                "horizon { prediction = 20, control = 2 }",
            ),
            (cost.is_some(), "cost", "cost { track [x] weight 1.0; }"),
            (solver.is_some(), "solver", "solver qp;"),
        ] {
            if !present {
                errors.push(
                    name_span,
                    format!("missing section `{what}`: add e.g. `{example}`"),
                );
            }
        }
        let (_, states) = states.unwrap_or_else(|| (spec.keyword.clone(), Vec::new()));
        let (_, inputs) = inputs.unwrap_or_else(|| (spec.keyword.clone(), Vec::new()));

        // Names: unique across every kind.
        let mut declared: Vec<&Ident> = Vec::new();
        let runtime_names: Vec<&Ident> = runtime.iter().map(|r| &r.name).collect();
        let all = states
            .iter()
            .chain(&inputs)
            .chain(params.iter().map(|p| &p.name))
            .chain(runtime_names)
            .chain(lets.iter().map(|l| &l.name))
            .chain(outputs.iter().map(|o| &o.name));
        for name in all {
            if declared.contains(&name) {
                errors.push(name.span(), format!("`{name}` is declared twice: give each state, input, parameter, `let` and output its own name"));
            } else {
                declared.push(name);
            }
        }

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
            cost: Cost::default(),
            bounds: Vec::new(),
            penalties: Vec::new(),
            mode: Mode::Qp,
            mode_span: name_span,
            unroll: None,
            exact_hessian: false,
            warm_start: WarmStart::Shift,
            params: params
                .iter()
                .map(|p| (p.name.clone(), p.value.value))
                .collect(),
        };
        for r in runtime {
            model.runtime.push(match r.array {
                None => Runtime::Scalar(r.name),
                Some((capacity, fields)) => match capacity.base10_parse::<usize>() {
                    Ok(n) if n > 0 => Runtime::Array {
                        name: r.name,
                        capacity: n,
                        fields,
                    },
                    _ => {
                        errors.push(
                            capacity.span(),
                            "an array's capacity must be a positive integer",
                        );
                        Runtime::Array {
                            name: r.name,
                            capacity: 1,
                            fields,
                        }
                    }
                },
            });
        }

        // Expressions, checked in declaration order so a `let` sees only the ones before it.
        for eq in lets {
            model.check_expr(&eq.expr, &mut errors);
            model.lets.push((eq.name, eq.expr));
        }
        for eq in outputs {
            model.check_expr(&eq.expr, &mut errors);
            if let Some(input) = model.input_in(&eq.expr) {
                errors.push(input.span(), format!("output `{}` uses the input `{input}`: outputs are functions of the states and run-time parameters", eq.name));
            }
            model.outputs.push((eq.name, eq.expr));
        }
        if let Some((keyword, kind, equations)) = dynamics {
            model.set_dynamics(keyword, kind, equations, discretize, &mut errors);
        }
        if let Some((_, options)) = horizon {
            model.set_horizon(options, &mut errors);
        }
        if let Some((_, terms, penalties)) = cost {
            model.set_cost(terms, &mut errors);
            for p in penalties {
                model.add_penalty(p, &mut errors);
            }
        }
        for c in constraints {
            model.add_constraint(c, &mut errors);
        }
        if let Some((_, mode, options)) = solver {
            model.set_mode(mode, options, &mut errors);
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
        if let Some(k) = self.scalars().position(|n| n == name) {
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
    fn input_in<'a>(&'a self, e: &'a Expr) -> Option<&'a Ident> {
        match e {
            Expr::Number(..) => None,
            Expr::Name(n) => match self.resolve(n) {
                Some(Symbol::Input(_)) => Some(n),
                Some(Symbol::Let(k)) => self.input_in(&self.lets[k].1).map(|_| n),
                _ => None,
            },
            Expr::Neg(a, _) | Expr::Pow(a, _, _) => self.input_in(a),
            Expr::Binary(_, a, b, _) => self.input_in(a).or_else(|| self.input_in(b)),
            Expr::Call(_, args) => args.iter().find_map(|a| self.input_in(a)),
            Expr::Field(..) => None,
        }
    }

    fn is_array(&self, name: &Ident) -> bool {
        self.arrays().any(|(n, _, _)| n == name)
    }

    fn check_expr(&self, e: &Expr, errors: &mut Errors) {
        self.check_in(e, None, errors)
    }

    /// Checks `e`; `entry` is the `o` of `penalty for o in array:` and the array's fields.
    fn check_in(&self, e: &Expr, entry: Option<(&Ident, &[Ident])>, errors: &mut Errors) {
        let check_expr = |e: &Expr, errors: &mut Errors| self.check_in(e, entry, errors);
        match e {
            Expr::Number(..) => {}
            Expr::Field(o, field) => match entry {
                Some((name, fields)) if name == o => {
                    if !fields.contains(field) {
                        let list: Vec<String> = fields.iter().map(|f| format!("`{f}`")).collect();
                        errors.push(field.span(), format!("`{o}` has no field `{field}`: its fields are {}", list.join(", ")));
                    }
                }
                _ => errors.push(o.span(), format!("`{o}.{field}`: a field is read only from the entry of `penalty for {o} in array:`")),
            },
            Expr::Name(n) => match self.resolve(n) {
                Some(Symbol::Output(_)) => errors.push(n.span(), format!("`{n}` is an output: outputs can be tracked and bounded, not used in equations")),
                Some(_) => {}
                None if self.is_array(n) => errors.push(n.span(), format!("`{n}` is a run-time array: arrays enter penalties, not equations")),
                None => errors.push(n.span(), format!("unknown name `{n}`: declare it as a state, input, parameter, run-time parameter or `let` (before its use)")),
            },
            Expr::Neg(a, _) | Expr::Pow(a, _, _) => check_expr(a, errors),
            Expr::Binary(_, a, b, _) => {
                check_expr(a, errors);
                check_expr(b, errors);
            }
            Expr::Call(f, args) => {
                if let Err(message) = check_call(f, args.len()) {
                    errors.push(f.span(), message);
                }
                for a in args {
                    check_expr(a, errors);
                }
            }
        }
    }

    fn set_dynamics(
        &mut self,
        keyword: Ident,
        kind: Ident,
        equations: Vec<Equation>,
        discretize: Option<(Ident, Ident, Vec<Setting>)>,
        errors: &mut Errors,
    ) {
        let mut rhs: Vec<Option<Expr>> = vec![None; self.states.len()];
        for eq in equations {
            self.check_expr(&eq.expr, errors);
            match self.states.iter().position(|s| *s == eq.name) {
                None => errors.push(
                    eq.name.span(),
                    format!(
                        "`{}` is not a state: dynamics give one equation per state",
                        eq.name
                    ),
                ),
                Some(k) if rhs[k].is_some() => errors.push(
                    eq.name.span(),
                    format!("state `{}` has two equations", eq.name),
                ),
                Some(k) => rhs[k] = Some(eq.expr),
            }
        }
        for (k, r) in rhs.iter().enumerate() {
            if r.is_none() {
                let s = &self.states[k];
                errors.push(
                    s.span(),
                    format!("state `{s}` has no equation in `dynamics`: add `{s} = ...`"),
                );
            }
        }
        self.dynamics = rhs
            .into_iter()
            .map(|r| r.unwrap_or(Expr::Number(0.0, Span::call_site())))
            .collect();
        match kind.to_string().as_str() {
            "discrete" => {
                if let Some((k, _, _)) = discretize {
                    errors.push(k.span(), "discrete dynamics need no `discretize`: remove it, or write `dynamics continuous`");
                }
                self.discretization = Discretization::Discrete;
            }
            "continuous" => {
                let Some((_, method, options)) = discretize else {
                    errors.push(keyword.span(), "continuous dynamics need a discretisation: add e.g. `discretize rk4(dt = 0.05, substeps = 5);`");
                    return;
                };
                let mut dt = None;
                let mut dt_written = false;
                let mut substeps = 1;
                for o in options {
                    match o.name.to_string().as_str() {
                        "dt" if o.value.value > 0.0 && o.value.value.is_finite() => {
                            dt = Some(o.value.value)
                        }
                        "dt" => {
                            dt_written = true;
                            errors.push(o.value.span, "the step `dt` must be positive");
                        }
                        "substeps" if o.value.value >= 1.0 && o.value.value.fract() == 0.0 => {
                            substeps = o.value.value as usize
                        }
                        "substeps" => {
                            errors.push(o.value.span, "`substeps` must be a positive integer")
                        }
                        other => errors.push(
                            o.name.span(),
                            format!(
                                "unknown option `{other}`: `discretize` takes `dt` and `substeps`"
                            ),
                        ),
                    }
                }
                let Some(dt) = dt else {
                    if !dt_written {
                        errors.push(method.span(), "missing the step: add `dt = ...`");
                    }
                    return;
                };
                self.discretization = match method.to_string().as_str() {
                    "euler" => Discretization::Euler { dt, substeps },
                    "rk4" => Discretization::Rk4 { dt, substeps },
                    other => {
                        errors.push(
                            method.span(),
                            format!("unknown method `{other}`: use `euler` or `rk4`"),
                        );
                        Discretization::Discrete
                    }
                };
            }
            other => errors.push(
                kind.span(),
                format!("unknown dynamics `{other}`: use `continuous` or `discrete`"),
            ),
        }
    }

    fn set_horizon(&mut self, options: Vec<Setting>, errors: &mut Errors) {
        let mut prediction = None;
        let mut control = None;
        let mut invalid = false;
        for o in &options {
            let count = horizon_count(o.value.value);
            match (o.name.to_string().as_str(), count) {
                ("prediction", Some(n)) => prediction = Some((n, o.value.span)),
                ("control", Some(n)) => control = Some((n, o.value.span)),
                ("prediction" | "control", None) => {
                    invalid = true;
                    errors.push(
                        o.value.span,
                        format!("`{}` must be a positive integer", o.name),
                    );
                }
                (other, _) => errors.push(
                    o.name.span(),
                    format!("unknown option `{other}`: `horizon` takes `prediction` and `control`"),
                ),
            }
        }
        let Some((np, _)) = prediction else {
            if !invalid {
                let span = options.first().map_or(self.name.span(), |o| o.name.span());
                errors.push(span, "missing `prediction = ...` in `horizon`");
            }
            return;
        };
        let (nc, nc_span) = control.unwrap_or((np, self.name.span()));
        if nc > np {
            errors.push(
                nc_span,
                format!("the control horizon ({nc}) is longer than the prediction horizon ({np})"),
            );
        }
        self.prediction = np;
        self.control = nc.min(np);
    }

    /// A state or output named `name`, for tracking and bounds.
    fn tracked(&self, name: &Ident) -> Option<Quantity> {
        match self.resolve(name)? {
            Symbol::State(k) => Some(Quantity::State(k)),
            Symbol::Output(k) => Some(Quantity::Output(k)),
            _ => None,
        }
    }

    fn weights(
        &self,
        w: &Weights,
        expected: usize,
        what: (&str, &str),
        errors: &mut Errors,
    ) -> Vec<f64> {
        let (values, span) = match w {
            Weights::Uniform(n) => (vec![n.value; expected], n.span),
            Weights::Diagonal(v, span) => (v.iter().map(|n| n.value).collect(), *span),
        };
        if values.len() != expected {
            let count = |n: usize, (one, many): (&str, &str)| {
                format!("{n} {}", if n == 1 { one } else { many })
            };
            let message = format!(
                "{} for {}: give one weight each",
                count(values.len(), ("weight", "weights")),
                count(expected, what)
            );
            errors.push(span, message);
        }
        for (k, v) in values.iter().enumerate() {
            if !(*v >= 0.0 && v.is_finite()) {
                let s = match w {
                    Weights::Diagonal(list, _) => list.get(k).map_or(span, |n| n.span),
                    Weights::Uniform(n) => n.span,
                };
                errors.push(s, "weights must be finite and non-negative");
            }
        }
        values
    }

    fn set_cost(&mut self, terms: Vec<CostTerm>, errors: &mut Errors) {
        for t in terms {
            let kind = t.kind.to_string();
            match kind.as_str() {
                "track" | "terminal" => {
                    let Some(targets) = &t.targets else {
                        errors.push(t.kind.span(), format!("say what `{kind}` applies to: `{kind} [x, y] weight ...`"));
                        continue;
                    };
                    let mut q = Vec::new();
                    for n in targets {
                        match self.tracked(n) {
                            Some(x) => q.push(x),
                            None => errors.push(n.span(), format!("`{n}` is not a state or an output: only those can be tracked")),
                        }
                    }
                    let weights = self.weights(&t.weights, targets.len(), ("tracked quantity", "tracked quantities"), errors);
                    let tracking = Some(Tracking { targets: q, weights });
                    if kind == "track" {
                        self.cost.track = tracking;
                    } else {
                        self.cost.terminal = tracking;
                    }
                }
                "input" | "input_rate" => {
                    if let Some(targets) = &t.targets {
                        let span = targets.first().map_or(t.kind.span(), |n| n.span());
                        errors.push(span, format!("`{kind}` applies to every input in order: drop the list"));
                    }
                    let w = self.weights(&t.weights, self.inputs.len(), ("input", "inputs"), errors);
                    if kind == "input" {
                        self.cost.input = Some(w);
                    } else {
                        self.cost.input_rate = Some(w);
                    }
                }
                other => errors.push(
                    t.kind.span(),
                    format!("unknown cost term `{other}`: use `track`, `terminal`, `input` or `input_rate`"),
                ),
            }
        }
    }

    fn add_penalty(&mut self, p: parse::Penalty, errors: &mut Errors) {
        let over = match &p.over {
            None => None,
            Some((entry, array)) => match self.arrays().position(|(n, _, _)| n == array) {
                Some(k) => Some((k, entry.clone(), self.array_fields(k).to_vec())),
                None => {
                    errors.push(array.span(), format!("`{array}` is not a run-time array: declare it in `runtime {{ {array}[N] {{ x, y }} }}`"));
                    None
                }
            },
        };
        match (&over, &p.over) {
            (Some((_, entry, fields)), _) => self.check_in(&p.expr, Some((entry, fields)), errors),
            (None, None) => self.check_in(&p.expr, None, errors),
            // The array is unknown (reported): its entry's fields cannot be checked.
            (None, Some(_)) => {}
        }
        if let Some(input) = self.input_in(&p.expr) {
            errors.push(input.span(), format!("a penalty is a function of the states: `{input}` is an input (weight inputs with `input weight`)"));
        }
        self.penalties.push(Penalty {
            over: over.map(|(k, entry, _)| (k, entry)),
            expr: p.expr,
            span: p.keyword.span(),
        });
    }

    /// The scalar run-time parameters, in declaration order (`Symbol::Runtime` numbering).
    pub fn scalars(&self) -> impl Iterator<Item = &Ident> {
        self.runtime.iter().filter_map(|r| match r {
            Runtime::Scalar(n) => Some(n),
            Runtime::Array { .. } => None,
        })
    }

    /// The run-time arrays, in declaration order: name, capacity and field names.
    pub fn arrays(&self) -> impl Iterator<Item = (&Ident, usize, &[Ident])> {
        self.runtime.iter().filter_map(|r| match r {
            Runtime::Array {
                name,
                capacity,
                fields,
            } => Some((name, *capacity, fields.as_slice())),
            Runtime::Scalar(_) => None,
        })
    }

    /// The fields of run-time array `k` (among the arrays).
    pub fn array_fields(&self, k: usize) -> &[Ident] {
        self.arrays().nth(k).map_or(&[], |(_, _, f)| f)
    }

    fn limit(&self, op: &Operand, errors: &mut Errors) -> Option<Limit> {
        match op {
            Operand::Number(n) => Some(Limit::Constant(n.value)),
            Operand::Name { name, negated } => match self.resolve(name) {
                Some(Symbol::Constant(v)) => Some(Limit::Constant(if *negated { -v } else { v })),
                Some(Symbol::Runtime(index)) => Some(Limit::Runtime {
                    index,
                    negated: *negated,
                }),
                _ => {
                    errors.push(name.span(), format!("`{name}` cannot be a bound: use a number, a parameter or a run-time parameter"));
                    None
                }
            },
            Operand::Call(f, _) => {
                errors.push(
                    f.span(),
                    "a bound must be a number, a parameter or a run-time parameter",
                );
                None
            }
        }
    }

    fn bounded(&self, op: &Operand, errors: &mut Errors) -> Vec<Quantity> {
        match op {
            Operand::Name {
                name,
                negated: false,
            } => {
                match self.resolve(name) {
                    Some(Symbol::Input(k)) => vec![Quantity::Input(k)],
                    Some(Symbol::State(k)) => vec![Quantity::State(k)],
                    Some(Symbol::Output(k)) => vec![Quantity::Output(k)],
                    _ => {
                        errors.push(name.span(), format!("`{name}` cannot be bounded: bounds apply to inputs, states and outputs"));
                        Vec::new()
                    }
                }
            }
            Operand::Call(f, names) if f == "rate" => names
                .iter()
                .filter_map(|n| match self.resolve(n) {
                    Some(Symbol::Input(k)) => Some(Quantity::InputRate(k)),
                    _ => {
                        errors.push(n.span(), format!("`rate({n})`: rates apply to inputs"));
                        None
                    }
                })
                .collect(),
            Operand::Call(f, _) => {
                errors.push(f.span(), format!("unknown `{f}(...)` in a constraint: use `rate(inputs)` for input increments"));
                Vec::new()
            }
            Operand::Name {
                name,
                negated: true,
            } => {
                errors.push(name.span(), "write the bounded quantity without a minus");
                Vec::new()
            }
            Operand::Number(n) => {
                errors.push(
                    n.span,
                    "expected the bounded quantities here, e.g. `-1.0 <= u <= 1.0`",
                );
                Vec::new()
            }
        }
    }

    fn add_constraint(&mut self, c: parse::Constraint, errors: &mut Errors) {
        let single = |group: &[Operand], errors: &mut Errors| -> Option<Operand> {
            if group.len() != 1 {
                errors.push(c.span, "a bound is one number or parameter; list the bounded quantities between the `<=`");
            }
            group.first().cloned()
        };
        // Which group holds the quantities: the one that is not a lone number or parameter.
        let is_limit = |group: &[Operand]| {
            group.len() == 1
                && match &group[0] {
                    Operand::Number(_) => true,
                    Operand::Name { name, .. } => matches!(
                        self.resolve(name),
                        Some(Symbol::Constant(_) | Symbol::Runtime(_))
                    ),
                    Operand::Call(..) => false,
                }
        };
        let (lower, quantities, upper) = match c.chain.as_slice() {
            [lo, q, hi] => (single(lo, errors), q.clone(), single(hi, errors)),
            [a, b] if is_limit(a) => (single(a, errors), b.clone(), None),
            [a, b] => (None, a.clone(), single(b, errors)),
            _ => {
                errors.push(c.span, "write a bound as `lo <= quantities <= hi`, `quantities <= hi` or `lo <= quantities`");
                return;
            }
        };
        let lower = lower.and_then(|l| self.limit(&l, errors));
        let upper = upper.and_then(|u| self.limit(&u, errors));
        if let (Some(Limit::Constant(lo)), Some(Limit::Constant(hi))) = (lower, upper)
            && lo > hi
        {
            errors.push(
                c.span,
                format!("lower bound {lo} is above upper bound {hi}"),
            );
        }
        let soft = match &c.soft {
            Some((_, w)) if w.value > 0.0 && w.value.is_finite() => Some(w.value),
            Some((_, w)) => {
                errors.push(w.span, "a soft bound's weight must be positive");
                None
            }
            None => None,
        };
        for op in &quantities {
            for quantity in self.bounded(op, errors) {
                let hard_state =
                    matches!(quantity, Quantity::State(_) | Quantity::Output(_)) && soft.is_none();
                if hard_state {
                    errors.push(c.span, "bounds on states and outputs must be soft, so the QP stays feasible: add `soft(weight)`");
                }
                let soft_input = matches!(quantity, Quantity::Input(_) | Quantity::InputRate(_))
                    && soft.is_some();
                if soft_input {
                    errors.push(c.span, "input bounds are hard: remove `soft(...)`");
                }
                self.bounds.push(Bound {
                    quantity,
                    lower: lower.unwrap_or(Limit::None),
                    upper: upper.unwrap_or(Limit::None),
                    soft,
                });
            }
        }
    }

    fn set_mode(&mut self, mode: Ident, options: Vec<Setting>, errors: &mut Errors) {
        let name = mode.to_string();
        self.mode_span = mode.span();
        self.mode = match name.as_str() {
            "qp" => {
                if let Some(o) = options.first() {
                    let message = if o.name == "warm_start" {
                        "`qp` takes no options: a linear model's QP does not depend on where its solve starts"
                    } else {
                        "`qp` takes no options"
                    };
                    errors.push(o.name.span(), message);
                }
                Mode::Qp
            }
            "ltv" | "rti" => {
                for o in &options {
                    if o.name == "warm_start" {
                        self.set_warm_start(o, errors);
                    } else {
                        errors.push(
                            o.name.span(),
                            format!("unknown option `{}`: `{name}` takes `warm_start`", o.name),
                        );
                    }
                }
                if name == "ltv" { Mode::Ltv } else { Mode::Rti }
            }
            "sqp" => {
                let (mut max_iter, mut tol) = (20, 1e-6);
                for o in &options {
                    let v = o.value.value;
                    let word = o.word.as_ref().map(|w| w.to_string());
                    match o.name.to_string().as_str() {
                        "warm_start" => self.set_warm_start(o, errors),
                        "hessian" => match word.as_deref() {
                            Some("exact") => self.exact_hessian = true,
                            Some("gauss_newton") => self.exact_hessian = false,
                            _ => errors.push(
                                o.value.span,
                                "`hessian` is `exact` or `gauss_newton`",
                            ),
                        },
                        _ if word.is_some() => {
                            errors.push(o.value.span, format!("expected a number for `{}`", o.name))
                        }
                        "max_iter" if v >= 1.0 && v.fract() == 0.0 => max_iter = v as usize,
                        "tol" if v > 0.0 && v.is_finite() => tol = v,
                        "max_iter" => {
                            errors.push(o.value.span, "`max_iter` must be a positive integer")
                        }
                        "tol" => errors.push(o.value.span, "`tol` must be positive"),
                        other => errors.push(
                            o.name.span(),
                            format!(
                                "unknown option `{other}`: `sqp` takes `max_iter`, `tol`, `hessian` and `warm_start`"
                            ),
                        ),
                    }
                }
                Mode::Sqp { max_iter, tol }
            }
            other => {
                errors.push(mode.span(), format!("unknown solver `{other}`: use `qp`, `ltv`, `rti` or `sqp(max_iter = .., tol = .., hessian = ..)`"));
                Mode::Qp
            }
        };
    }

    fn set_warm_start(&mut self, o: &Setting, errors: &mut Errors) {
        match o.word.as_ref().map(|w| w.to_string()).as_deref() {
            Some("shift") => self.warm_start = WarmStart::Shift,
            Some("previous") => self.warm_start = WarmStart::Previous,
            _ => errors.push(o.value.span, "`warm_start` is `shift` or `previous`"),
        }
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
        | Section::Unroll(k, _) => k,
        Section::Dynamics { keyword, .. }
        | Section::Discretize { keyword, .. }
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
    }
}
