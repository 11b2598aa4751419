//! The section readers: each turns one section of the specification into its part of the
//! [`Model`], calling the [`check`] rules on what it reads.

use proc_macro2::Span;
use syn::Ident;

use super::{
    Discretization, Errors, Model, Penalty, Quantity, Runtime, Symbol, Tracking, check,
    horizon_count,
};
use crate::parse::{self, CostTerm, Equation, Expr, Operand, Setting, Weights};
use mpc_runtime::mpc::{Bound, Limit};

/// The blocks of `control = nc`: `nc - 1` moves of one stage, the last held to `np`.
pub(super) fn held_last(nc: usize, np: usize) -> Vec<usize> {
    let mut blocks = vec![1; nc.saturating_sub(1)];
    blocks.push(np + 1 - nc.min(np));
    blocks
}

impl Model {
    /// A run-time parameter: a scalar, a value per stage, or an array with a positive
    /// capacity.
    pub(super) fn read_runtime(&self, r: parse::RuntimeParam, errors: &mut Errors) -> Runtime {
        let staged = match &r.scope {
            Some((first, _)) if first == "per" && r.array.is_none() => true,
            Some((first, _)) if r.array.is_some() => {
                errors.push(first.span(), "an array of records is not given per stage: declare a value per stage on its own, `runtime { d per stage }`");
                false
            }
            Some((first, _)) => {
                errors.push(first.span(), "a run-time value's scope is `per stage` (one value per stage): `runtime { d per stage }`");
                false
            }
            None => false,
        };
        let Some((capacity, fields)) = r.array else {
            return if staged {
                Runtime::Staged(r.name)
            } else {
                Runtime::Scalar(r.name)
            };
        };
        let capacity = match capacity.base10_parse::<usize>() {
            Ok(n) if n > 0 => n,
            _ => {
                errors.push(
                    capacity.span(),
                    "an array's capacity must be a positive integer",
                );
                1
            }
        };
        Runtime::Array {
            name: r.name,
            capacity,
            fields,
        }
    }

    pub(super) fn set_dynamics(
        &mut self,
        keyword: Ident,
        kind: Ident,
        equations: Vec<Equation>,
        discretize: Option<(Ident, Ident, Vec<Setting>)>,
        errors: &mut Errors,
    ) {
        let mut rhs: Vec<Option<Expr>> = vec![None; self.states.len()];
        for eq in equations {
            check::expression_resolves(self, &eq.expr, None, errors);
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
        check::one_equation_per_state(self, &rhs, errors);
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
                        "substeps" if method == "zoh" => errors.push(
                            o.name.span(),
                            "`zoh` is exact over the sample: it takes no `substeps`",
                        ),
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
                    // The hold needs the equations to resolve before it lowers them.
                    "zoh" if errors.0.is_some() => Discretization::Discrete,
                    "zoh" => match self.zero_order_hold(dt) {
                        Ok(map) => Discretization::Zoh { dt, map },
                        Err(message) => {
                            errors.push(method.span(), message);
                            Discretization::Discrete
                        }
                    },
                    other => {
                        errors.push(
                            method.span(),
                            format!(
                                "unknown method `{other}`: use `euler`, `rk4` or, for a \
                                 linear model, `zoh`"
                            ),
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

    pub(super) fn set_horizon(&mut self, options: Vec<Setting>, errors: &mut Errors) {
        let mut prediction = None;
        let mut control = None;
        let mut lengths: Option<(Option<Vec<usize>>, Span)> = None;
        let mut invalid = false;
        for o in &options {
            if let Some(list) = &o.list {
                lengths = Some((self.block_lengths(list, errors), o.value.span));
                continue;
            }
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
        self.prediction = np;
        if let Some((blocks, span)) = lengths {
            // A length that is not a count is reported; its sum would say nothing more.
            let Some(blocks) = blocks else {
                return;
            };
            check::blocks_cover_prediction(&blocks, np, span, errors);
            self.control = blocks.len().max(1);
            self.blocks = blocks;
            return;
        }
        let (nc, nc_span) = control.unwrap_or((np, self.name.span()));
        check::control_within_prediction((np, nc), nc_span, errors);
        self.control = nc.min(np);
        self.blocks = held_last(self.control, np);
    }

    /// `control = [..]`: each length a positive integer (`None` after an error).
    fn block_lengths(&self, list: &[parse::Number], errors: &mut Errors) -> Option<Vec<usize>> {
        let lengths: Vec<Option<usize>> = list.iter().map(|n| horizon_count(n.value)).collect();
        for (n, len) in list.iter().zip(&lengths) {
            if len.is_none() {
                errors.push(
                    n.span,
                    "a block's length is a positive integer: the stages its move is held",
                );
            }
        }
        lengths.into_iter().collect()
    }

    /// A diagonal's weights (`input`, `input_rate`): one per input.
    fn weights(
        &self,
        w: &Weights,
        expected: usize,
        what: (&str, &str),
        errors: &mut Errors,
    ) -> Vec<f64> {
        let (spans, span): (Vec<(f64, Span)>, Span) = match w {
            Weights::Uniform(n) => (vec![(n.value, n.span); expected], n.span),
            Weights::Diagonal(list, span) => {
                (list.iter().map(|n| (n.value, n.span)).collect(), *span)
            }
            Weights::Matrix(_, span) => {
                errors.push(
                    *span,
                    "input weights are one per input: write `diag(w1, w2, ...)` or a number",
                );
                return vec![0.0; expected];
            }
            // Read by `read_lqr` before any weights are.
            Weights::Lqr(_) => return vec![0.0; expected],
        };
        check::weights(&spans, span, expected, what, errors);
        spans.iter().map(|(v, _)| *v).collect()
    }

    /// A tracking term's weight matrix over its `n` targets: the diagonal of `diag` and a
    /// number, or the full matrix, checked symmetric positive semidefinite.
    fn weight_matrix(&self, w: &Weights, n: usize, errors: &mut Errors) -> Vec<Vec<f64>> {
        let Weights::Matrix(rows, span) = w else {
            let d = self.weights(w, n, ("tracked quantity", "tracked quantities"), errors);
            // A diagonal of the wrong length is reported; its matrix is not used.
            let entry = |i: usize, j: usize| {
                if i == j {
                    d.get(i).copied().unwrap_or(0.0)
                } else {
                    0.0
                }
            };
            let diagonal = |i: usize| (0..n).map(|j| entry(i, j)).collect();
            return (0..n).map(diagonal).collect();
        };
        let rows: Vec<Vec<(f64, Span)>> = rows
            .iter()
            .map(|r| r.iter().map(|x| (x.value, x.span)).collect())
            .collect();
        check::weight_matrix(&rows, *span, n, errors)
    }

    pub(super) fn set_cost(&mut self, terms: Vec<CostTerm>, errors: &mut Errors) {
        let mut seen: Vec<String> = Vec::new();
        for t in terms {
            let kind = t.kind.to_string();
            if seen.contains(&kind) {
                errors.push(
                    t.kind.span(),
                    format!("a second `{kind}` term: merge it into the first"),
                );
                continue;
            }
            seen.push(kind.clone());
            self.read_scope(&t, errors);
            if let Weights::Lqr(point) = &t.weights {
                self.read_lqr(&t, point, errors);
                continue;
            }
            match kind.as_str() {
                "track" | "terminal" => {
                    let Some(targets) = &t.targets else {
                        errors.push(t.kind.span(), format!("say what `{kind}` applies to: `{kind} [x, y] weight ...`"));
                        continue;
                    };
                    let mut q = Vec::new();
                    for n in targets {
                        match self.tracked(n) {
                            Some(x) => {
                                check::tracked_without_inputs(self, n, x, errors);
                                q.push(x)
                            }
                            None => errors.push(n.span(), format!("`{n}` is not a state or an output: only those can be tracked")),
                        }
                    }
                    let weights = self.weight_matrix(&t.weights, targets.len(), errors);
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

    /// A term's `per stage` (input weights) or `between moves` (increment weights).
    fn read_scope(&mut self, t: &CostTerm, errors: &mut Errors) {
        let Some((first, _)) = &t.scope else {
            return;
        };
        match (t.kind.to_string().as_str(), first.to_string().as_str()) {
            ("input", "per") => self.cost.input_per_stage = true,
            ("input_rate", "between") => self.cost.rate_between_moves = true,
            (kind, _) => errors.push(
                first.span(),
                format!(
                    "`{kind}` has no scope: `per stage` scales `input` weights by their block's \
                     length, `between moves` drops `input_rate`'s first term"
                ),
            ),
        }
    }

    /// `terminal lqr(name = value, ...)`: the operating point, states and inputs by name.
    fn read_lqr(&mut self, t: &CostTerm, point: &[Setting], errors: &mut Errors) {
        if t.kind != "terminal" {
            errors.push(
                t.weight_keyword.span(),
                format!(
                    "`lqr` is a terminal cost: write `terminal lqr;`, and weights for `{}`",
                    t.kind
                ),
            );
            return;
        }
        if let Some(targets) = &t.targets {
            let span = targets.first().map_or(t.kind.span(), |n| n.span());
            errors.push(span, "`terminal lqr` weighs every state: drop the list");
        }
        let point = self.operating_point(point, t.weight_keyword.span(), errors);
        self.cost.terminal_lqr = Some(point);
    }

    /// An operating point, states and inputs by name (0 where not given), declared where
    /// `span` is.
    fn operating_point(
        &self,
        point: &[Setting],
        span: Span,
        errors: &mut Errors,
    ) -> super::OperatingPoint {
        let mut state = vec![0.0; self.states.len()];
        let mut input = vec![0.0; self.inputs.len()];
        let mut given: Vec<&Ident> = Vec::new();
        for s in point {
            if given.contains(&&s.name) {
                errors.push(s.name.span(), format!("`{}` is given twice", s.name));
            }
            given.push(&s.name);
            let v = s.value.value;
            if !v.is_finite() {
                errors.push(
                    s.value.span,
                    "the operating point's values are finite numbers",
                );
            }
            match self.resolve(&s.name) {
                Some(Symbol::State(k)) => state[k] = v,
                Some(Symbol::Input(k)) => input[k] = v,
                _ => errors.push(s.name.span(), format!("`{}` is not a state or an input: the operating point gives states and inputs (0 where not given)", s.name)),
            }
        }
        super::OperatingPoint {
            state,
            input,
            declared: !point.is_empty(),
            span,
        }
    }

    /// `feedback lqr(point);`: the law and its point (the gain comes once the model is
    /// complete), and what a move that corrects a feedback cannot be combined with.
    pub(super) fn read_feedback(
        &mut self,
        keyword: &Ident,
        law: &Ident,
        point: &[Setting],
        errors: &mut Errors,
    ) {
        if law != "lqr" {
            errors.push(
                law.span(),
                format!("unknown feedback `{law}`: write `feedback lqr;` or `feedback lqr(theta = 0, f = 0);`"),
            );
            return;
        }
        let point = self.operating_point(point, law.span(), errors);
        let conflict = |what: &str| {
            format!(
                "`feedback` makes each stage's input `K (x - x*) + v`, the moves `v` its \
                 corrections: {what}"
            )
        };
        if self.cost.input_rate.is_some() {
            errors.push(
                keyword.span(),
                conflict("`input_rate` weights (on increments of the applied input) are not supported with it; drop them or the feedback"),
            );
        }
        let rates = self
            .bounds
            .iter()
            .any(|b| matches!(b.quantity, Quantity::InputRate(_) | Quantity::MoveRate(_)));
        if rates {
            errors.push(
                keyword.span(),
                conflict(
                    "bounds on `rate(..)` are not supported with it; drop them or the feedback",
                ),
            );
        }
        for p in &self.penalties {
            if let Some(u) = self.input_in(&p.expr) {
                errors.push(
                    u.span(),
                    conflict("a penalty of the inputs is not supported with it (a penalty takes the input with the state it makes, the feedback the state before)"),
                );
            }
        }
        for (name, e) in &self.outputs {
            if self.input_in(e).is_some() {
                errors.push(
                    name.span(),
                    conflict("an output of the inputs is not supported with it (an output takes the input with the state it makes, the feedback the state before)"),
                );
            }
        }
        self.feedback = Some(super::FeedbackLaw {
            point,
            gain: Vec::new(),
        });
    }

    pub(super) fn add_penalty(&mut self, p: parse::Penalty, errors: &mut Errors) {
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
            (Some((_, entry, fields)), _) => {
                check::expression_resolves(self, &p.expr, Some((entry, fields)), errors)
            }
            (None, None) => check::expression_resolves(self, &p.expr, None, errors),
            // The array is unknown (reported): its entry's fields cannot be checked.
            (None, Some(_)) => {}
        }
        let once_per_move = check::penalty_once_per_move(self, &p, errors);
        self.penalties.push(Penalty {
            over: over.map(|(k, entry, _)| (k, entry)),
            expr: p.expr,
            once_per_move,
            span: p.keyword.span(),
        });
    }

    fn limit(&self, op: &Operand, errors: &mut Errors) -> Option<Limit> {
        match op {
            Operand::Number(n) => Some(Limit::Constant(n.value)),
            Operand::Name { name, negated } => match self.resolve(name) {
                Some(Symbol::Constant(v)) => Some(Limit::Constant(if *negated { -v } else { v })),
                Some(Symbol::Runtime(index)) if index < self.scalars().count() => {
                    Some(Limit::Runtime {
                        index,
                        negated: *negated,
                    })
                }
                Some(Symbol::Runtime(_)) => {
                    errors.push(name.span(), format!("`{name}` is given per stage: a bound's limit is one number, parameter or scalar run-time parameter for the whole horizon"));
                    None
                }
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

    pub(super) fn add_constraint(&mut self, c: parse::Constraint, errors: &mut Errors) {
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
        let constant = |l: Option<Limit>| match l {
            Some(Limit::Constant(v)) => Some(v),
            _ => None,
        };
        check::limits_ordered(constant(lower), constant(upper), c.span, errors);
        let soft = c
            .soft
            .as_ref()
            .and_then(|(_, w, options)| check::soft_weights(w, options, errors));
        let between_moves = c
            .scope
            .as_ref()
            .is_some_and(|(first, _)| first == "between");
        if let Some((first, _)) = &c.scope
            && !between_moves
        {
            errors.push(
                first.span(),
                "a bound's scope is `between moves`, for increments",
            );
        }
        for op in &quantities {
            for mut quantity in self.bounded(op, errors) {
                if between_moves {
                    match quantity {
                        Quantity::InputRate(i) => quantity = Quantity::MoveRate(i),
                        _ => {
                            let span = c.scope.as_ref().map_or(c.span, |(first, _)| first.span());
                            errors.push(span, "`between moves` applies to increments: `rate(f)`")
                        }
                    }
                }
                check::softness(
                    quantity,
                    soft.is_some() || c.soft.is_some(),
                    c.hard.is_some(),
                    c.span,
                    errors,
                );
                let stages = check::stages(
                    c.stages.as_ref(),
                    quantity,
                    c.hard.is_some(),
                    self.prediction,
                    errors,
                );
                self.bounds.push(Bound {
                    quantity,
                    lower: lower.unwrap_or(Limit::None),
                    upper: upper.unwrap_or(Limit::None),
                    soft,
                    stages,
                });
            }
        }
    }
}
