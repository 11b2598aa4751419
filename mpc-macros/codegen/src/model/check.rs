//! The validation rules, one named function each (as serde_derive's `check.rs`): what a
//! specification must satisfy beyond its grammar, each mistake an error at its token saying
//! how to fix it. The section readers call the rules on what they read; [`model`] runs the
//! rules that relate sections once the model is built.

use proc_macro2::Span;
use syn::Ident;

use super::{Errors, Expr, Model, Quantity, Soft, Stages, Symbol};
use crate::parse;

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

/// A call names a known function with its number of arguments (also for run-time
/// formulas, which report the message as it is).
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

/// A section other than `let` and `constraints` appears once; `seen` collects the
/// keywords so far. Whether the section is taken.
pub(super) fn section_once(keyword: &Ident, seen: &mut Vec<Ident>, errors: &mut Errors) -> bool {
    let repeatable = keyword == "let" || keyword == "constraints";
    if repeatable {
        return true;
    }
    if seen.contains(keyword) {
        errors.push(
            keyword.span(),
            format!("`{keyword}` appears twice: merge it into the first one"),
        );
        return false;
    }
    seen.push(keyword.clone());
    true
}

/// The sections a controller cannot do without are there; `present` says which of them
/// (states, inputs, dynamics, horizon, cost, solver) are.
pub(super) fn required_sections(present: [bool; 6], name: Span, errors: &mut Errors) {
    const REQUIRED: [(&str, &str); 6] = [
        ("states", "states { x, v }"),
        ("inputs", "inputs { f }"),
        ("dynamics", "dynamics continuous { x = v, v = f }"),
        ("horizon", "horizon { prediction = 20, control = 2 }"),
        ("cost", "cost { track [x] weight 1.0; }"),
        ("solver", "solver qp;"),
    ];
    for (present, (what, example)) in present.into_iter().zip(REQUIRED) {
        if !present {
            errors.push(
                name,
                format!("missing section `{what}`: add e.g. `{example}`"),
            );
        }
    }
}

/// Every state, input, parameter, `let` and output has its own name.
pub(super) fn names_unique<'a>(names: impl Iterator<Item = &'a Ident>, errors: &mut Errors) {
    let mut declared: Vec<&Ident> = Vec::new();
    for name in names {
        if declared.contains(&name) {
            errors.push(name.span(), format!("`{name}` is declared twice: give each state, input, parameter, `let` and output its own name"));
        } else {
            declared.push(name);
        }
    }
}

/// Every name in an equation stands for a state, input, parameter or earlier `let`, every
/// call is a known function, and a field is read only from a penalty's array entry
/// (`entry`: the entry's name and its array's fields).
pub(super) fn expression_resolves(
    model: &Model,
    e: &Expr,
    entry: Option<(&Ident, &[Ident])>,
    errors: &mut Errors,
) {
    let recurse = |e: &Expr, errors: &mut Errors| expression_resolves(model, e, entry, errors);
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
        Expr::Name(n) => match model.resolve(n) {
            Some(Symbol::Output(_)) => errors.push(n.span(), format!("`{n}` is an output: outputs can be tracked and bounded, not used in equations")),
            Some(_) => {}
            None if model.is_array(n) => errors.push(n.span(), format!("`{n}` is a run-time array: arrays enter penalties, not equations (a value per stage is `runtime {{ {n} per stage }}`)")),
            None => errors.push(n.span(), format!("unknown name `{n}`: declare it as a state, input, parameter, run-time parameter or `let` (before its use)")),
        },
        Expr::Neg(a, _) | Expr::Pow(a, _, _) => recurse(a, errors),
        Expr::Binary(_, a, b, _) => {
            recurse(a, errors);
            recurse(b, errors);
        }
        Expr::Call(f, args) => {
            if let Err(message) = check_call(f, args.len()) {
                errors.push(f.span(), message);
            }
            for a in args {
                recurse(a, errors);
            }
        }
    }
}

/// An output is a function of the states (and of the input that makes them, taken with
/// each): one of the inputs alone would repeat its row at every stage of a block.
pub(super) fn output_of_states(model: &Model, name: &Ident, e: &Expr, errors: &mut Errors) {
    if let (Some(input), None) = (model.input_in(e), model.state_in(e)) {
        errors.push(input.span(), format!("output `{name}` is a function of the inputs alone: an output is a function of the states (and of the input that makes them); bound an input directly (`lo <= {input} <= hi`)"));
    }
}

/// An output of the inputs is bounded, not tracked: a cost on states and inputs together
/// is a `penalty`.
pub(super) fn tracked_without_inputs(
    model: &Model,
    name: &Ident,
    q: Quantity,
    errors: &mut Errors,
) {
    let Quantity::Output(k) = q else { return };
    if let Some(input) = model.input_in(&model.outputs[k].1) {
        errors.push(name.span(), format!("output `{name}` uses the input `{input}`: an output of the inputs can be bounded, not tracked; a cost on states and inputs together is a `penalty`"));
    }
}

/// Whether a penalty is taken once per move: of the inputs alone, without `per stage`
/// (which only such a penalty takes).
pub(super) fn penalty_once_per_move(
    model: &Model,
    p: &crate::parse::Penalty,
    errors: &mut Errors,
) -> bool {
    let inputs_alone = model.state_in(&p.expr).is_none() && model.input_in(&p.expr).is_some();
    match &p.scope {
        None => inputs_alone,
        Some((first, _)) if first != "per" => {
            errors.push(
                first.span(),
                "a penalty's scope is `per stage`, for a penalty of the inputs alone",
            );
            inputs_alone
        }
        Some((first, _)) if !inputs_alone => {
            errors.push(first.span(), "a penalty of the states is taken at every stage already: `per stage` is for a penalty of the inputs alone, which is otherwise taken once per move");
            false
        }
        Some(_) => false,
    }
}

/// The dynamics give exactly one equation per state: `rhs` holds what was found per state.
pub(super) fn one_equation_per_state(model: &Model, rhs: &[Option<Expr>], errors: &mut Errors) {
    for (s, r) in model.states.iter().zip(rhs) {
        if r.is_none() {
            errors.push(
                s.span(),
                format!("state `{s}` has no equation in `dynamics`: add `{s} = ...`"),
            );
        }
    }
}

/// The control horizon is no longer than the prediction horizon.
pub(super) fn control_within_prediction((np, nc): (usize, usize), span: Span, errors: &mut Errors) {
    if nc > np {
        errors.push(
            span,
            format!("the control horizon ({nc}) is longer than the prediction horizon ({np})"),
        );
    }
}

/// Weights are as many as what they weigh, finite and non-negative: `values` with the span
/// of each.
pub(super) fn weights(
    values: &[(f64, Span)],
    span: Span,
    expected: usize,
    (one, many): (&str, &str),
    errors: &mut Errors,
) {
    if values.len() != expected {
        let count = |n: usize, (one, many): (&str, &str)| {
            format!("{n} {}", if n == 1 { one } else { many })
        };
        let message = format!(
            "{} for {}: give one weight each",
            count(values.len(), ("weight", "weights")),
            count(expected, (one, many))
        );
        errors.push(span, message);
    }
    for (v, s) in values {
        if !(*v >= 0.0 && v.is_finite()) {
            errors.push(*s, "weights must be finite and non-negative");
        }
    }
}

/// Explicit blocks cover the prediction horizon exactly.
pub(super) fn blocks_cover_prediction(
    blocks: &[usize],
    np: usize,
    span: Span,
    errors: &mut Errors,
) {
    let total: usize = blocks.iter().sum();
    if blocks.is_empty() || total != np {
        errors.push(
            span,
            format!(
                "the blocks' lengths sum to {total}, the prediction horizon is {np}: each move \
                 is held for its block's stages, and the blocks cover the horizon"
            ),
        );
    }
}

/// A full weight matrix is `n x n` over its `n` targets, finite, symmetric and positive
/// semidefinite (its smallest eigenvalue at least `-1e-12` of its largest entry, rounding
/// of a semidefinite matrix typed in decimals). The matrix, or zeros after an error.
pub(super) fn weight_matrix(
    rows: &[Vec<(f64, Span)>],
    span: Span,
    n: usize,
    errors: &mut Errors,
) -> Vec<Vec<f64>> {
    let zeros = vec![vec![0.0; n]; n];
    let shape = format!("a weight matrix over {n} tracked quantities is {n} rows of {n}");
    if rows.len() != n {
        let message = format!("{shape}: this one has {} rows", rows.len());
        errors.push(span, message);
        return zeros;
    }
    if let Some((i, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != n) {
        let at = r.first().map_or(span, |x| x.1);
        let message = format!("{shape}: row {} has {} entries", i + 1, r.len());
        errors.push(at, message);
        return zeros;
    }
    let mut bad = false;
    for (v, s) in rows.iter().flatten() {
        if !v.is_finite() {
            errors.push(*s, "weights must be finite");
            bad = true;
        }
    }
    if bad {
        return zeros;
    }
    let w: Vec<Vec<f64>> = rows
        .iter()
        .map(|r| r.iter().map(|x| x.0).collect())
        .collect();
    let largest = w.iter().flatten().fold(0.0f64, |m, x| m.max(x.abs()));
    for i in 0..n {
        for j in 0..i {
            if (w[i][j] - w[j][i]).abs() > 1e-12 * largest {
                errors.push(
                    rows[i][j].1,
                    format!(
                        "a weight matrix is symmetric: row {} column {} is {}, row {} column {} \
                         is {}",
                        i + 1,
                        j + 1,
                        w[i][j],
                        j + 1,
                        i + 1,
                        w[j][i]
                    ),
                );
                return zeros;
            }
        }
    }
    let matrix = crate::linalg::Matrix::from_fn(n, n, |i, j| w[i][j]);
    if let Some(lowest) = crate::linalg::negative_eigenvalue(&matrix) {
        errors.push(
            span,
            format!(
                "a weight matrix is positive semidefinite: this one has the eigenvalue \
                 {lowest:.3e}, so the cost would reward some deviations"
            ),
        );
        return zeros;
    }
    w
}

/// A bound's constant limits are in order.
pub(super) fn limits_ordered(
    lower: Option<f64>,
    upper: Option<f64>,
    span: Span,
    errors: &mut Errors,
) {
    if let (Some(lo), Some(hi)) = (lower, upper)
        && lo > hi
    {
        errors.push(span, format!("lower bound {lo} is above upper bound {hi}"));
    }
}

/// A bound on states and outputs says `soft(w)` (a slack per stage, so the QP stays
/// feasible) or `hard` (a row of the QP, which can make it infeasible); a bound on inputs and
/// increments is hard.
pub(super) fn softness(
    quantity: Quantity,
    soft: bool,
    hard: bool,
    span: Span,
    errors: &mut Errors,
) {
    let predicted = matches!(quantity, Quantity::State(_) | Quantity::Output(_));
    if predicted && !soft && !hard {
        errors.push(span, "a bound on a state or output is `soft(w)` (a slack per stage with the l1 weight w, so the QP stays feasible) or `hard` (held in the prediction, `Err(Infeasible)` when it cannot be): add one");
    }
    if !predicted && soft {
        errors.push(span, "input bounds are hard: remove `soft(...)`");
    }
}

/// The predicted states a bound holds at: every one unless `stages a..b` or `terminal` says
/// otherwise. A range is a Rust range of `x_k` within `0..=Np`; `x_0` is the measurement, so
/// a hard bound may not include it and a soft one drops it (its term is a constant). Input
/// and increment bounds hold at every move.
pub(super) fn stages(
    scope: Option<&parse::StageScope>,
    quantity: Quantity,
    hard: bool,
    np: usize,
    errors: &mut Errors,
) -> Stages {
    let all = Stages::all(np);
    let Some(scope) = scope else {
        return all;
    };
    if !matches!(quantity, Quantity::State(_) | Quantity::Output(_)) {
        errors.push(
            scope.span(),
            "input and increment bounds hold at every move: remove the stages",
        );
        return all;
    }
    let parse::StageScope::Range {
        keyword,
        first,
        end,
    } = scope
    else {
        return Stages {
            first: np,
            last: np,
        };
    };
    let number = |lit: &syn::LitInt, errors: &mut Errors| match lit.base10_parse::<u32>() {
        Ok(v) => Some(i64::from(v)),
        Err(_) => {
            errors.push(lit.span(), "a stage is a whole number, `0..=Np`");
            None
        }
    };
    let a = number(first, errors);
    let b = match end {
        None => Some(np as i64),
        Some((lit, inclusive)) => number(lit, errors).map(|b| b - i64::from(!*inclusive)),
    };
    let (Some(a), Some(b)) = (a, b) else {
        return all;
    };
    let span = keyword.span();
    if b > np as i64 || a > b {
        let covers = if a > b {
            "no state".to_string()
        } else {
            format!("x_{a} to x_{b}")
        };
        errors.push(
            span,
            format!(
                "the range covers {covers}: the predicted states are x_1 to x_{np} (the \
                 horizon), x_0 the measurement"
            ),
        );
        return all;
    }
    if a == 0 && hard {
        errors.push(
            span,
            "x_0 is the measurement, not a decision, so a hard bound cannot hold there: \
             start the range at 1",
        );
        return all;
    }
    if b == 0 {
        errors.push(
            span,
            "the range holds at x_0 alone, the measurement, which no input changes: start \
             it at 1",
        );
        return all;
    }
    Stages {
        first: a.max(1) as usize,
        last: b as usize,
    }
}

/// A soft bound's weights: a positive l1 weight, an l2 weight at least 0 (by default
/// [`SOFT_L2_PER_L1`](mpc_runtime::mpc::SOFT_L2_PER_L1) times it), and whether one slack
/// serves all stages (then with a positive l2 weight: the exact penalty's split holds one
/// row per slack).
pub(super) fn soft_weights(
    l1: &parse::Number,
    options: &parse::SoftOptions,
    errors: &mut Errors,
) -> Option<Soft> {
    if !(l1.value > 0.0 && l1.value.is_finite()) {
        errors.push(l1.span, "a soft bound's weight must be positive");
        return None;
    }
    let l2 = match &options.l2 {
        None => l1.value * mpc_runtime::mpc::SOFT_L2_PER_L1,
        Some(v) if v.value >= 0.0 && v.value.is_finite() => v.value,
        Some(v) => {
            errors.push(
                v.span,
                "a soft bound's l2 weight is 0 (the exact penalty) or positive",
            );
            return None;
        }
    };
    if let Some(word) = &options.per_horizon
        && l2 == 0.0
    {
        errors.push(
            word.span(),
            "`per_horizon` takes a positive l2 weight: the exact penalty of one slack over \
             many stages is not supported; give `l2 = ..` a small positive value or drop \
             `per_horizon`",
        );
        return None;
    }
    Some(Soft {
        l1: l1.value,
        l2,
        per_horizon: options.per_horizon.is_some(),
    })
}
