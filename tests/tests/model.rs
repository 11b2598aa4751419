//! The model stage: a specification's equations, checked against a hand-written model on
//! random points, and its mistakes, each reported with a message of our own.

use mpc_codegen::model::{
    Bound, Discretization, Hessian, Limit, Mode, Model, Quantity, Shooting, Soft, Stages, WarmStart,
};
use mpc_codegen::parse::Spec;
use proptest::prelude::*;

use crate::config;

/// The shared tracker specification (`generated/specs/asr_tracker.rs`), as text with one
/// space between tokens.
fn tracker() -> String {
    let tokens = mpc_regenerate::spec_tokens("asr_tracker").expect("the tracker spec");
    spaced(&tokens.to_string())
}

/// One space between tokens and around every delimiter and separator, so that text patterns
/// match the tokens' printed form.
fn spaced(text: &str) -> String {
    let mut out = String::new();
    for c in text.chars() {
        if "{}()[],;".contains(c) {
            out.push(' ');
            out.push(c);
            out.push(' ');
        } else {
            out.push(c);
        }
    }
    out.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn model(text: &str) -> syn::Result<Model> {
    Model::new(syn::parse_str::<Spec>(text)?)
}

/// The hand-written ASR model (independent of the parser): `x' = f(x, u)`.
pub(crate) fn asr_rhs(x: &[f64; 5], f: &[f64; 4]) -> [f64; 5] {
    use mpc_tests::asr::{
        B as b, D11 as d11, D22 as d22, M_R as m_r, M_U as m_u, NR as nr, XU as xu,
    };
    let fu = f.iter().sum::<f64>();
    let fr = b * (f[2] + f[3] - f[0] - f[1]);
    [
        x[3] * x[2].cos(),
        x[3] * x[2].sin(),
        x[4],
        (fu - (d11 + xu * x[3].abs()) * x[3]) / m_u,
        (fr - (d22 + nr * x[4].abs()) * x[4]) / m_r,
    ]
}

pub(crate) fn asr_rk4(x: &[f64; 5], f: &[f64; 4], dt: f64, substeps: usize) -> [f64; 5] {
    mpc_tests::rk4(|x| asr_rhs(x, f), x, dt, substeps)
}

#[test]
fn tracker_model_is_resolved() {
    let m = model(&tracker()).expect("valid");
    assert_eq!((m.states.len(), m.inputs.len()), (5, 4));
    assert_eq!((m.prediction, m.control), (20, 2));
    assert_eq!(
        m.discretization,
        Discretization::Rk4 {
            dt: 0.05,
            substeps: 5
        }
    );
    assert_eq!(
        m.mode,
        Mode::Rti {
            warm_start: WarmStart::Shift,
            shooting: Shooting::Single
        }
    );
    let sqp = model(&tracker().replace("solver rti", "solver sqp(max_iter = 10, tol = 1e-6)"));
    assert_eq!(
        sqp.unwrap().mode,
        Mode::Sqp {
            max_iter: 10,
            tol: 1e-6,
            hessian: Hessian::GaussNewton,
            warm_start: WarmStart::Shift,
            shooting: Shooting::Single
        }
    );
    let multiple = model(&tracker().replace(
        "solver rti",
        "solver sqp(max_iter = 10, tol = 1e-6, shooting = multiple)",
    ));
    assert_eq!(multiple.unwrap().mode.shooting(), Shooting::Multiple);
    let track = m.cost.track.as_ref().unwrap();
    assert_eq!(
        track.targets,
        vec![Quantity::State(0), Quantity::State(1), Quantity::State(2)]
    );
    assert_eq!(
        track.weights,
        vec![
            vec![100.0, 0.0, 0.0],
            vec![0.0, 100.0, 0.0],
            vec![0.0, 0.0, 10.0]
        ],
        "a diagonal is the weight matrix's"
    );
    assert_eq!(m.cost.input.as_ref().unwrap().len(), 4);
    assert_eq!(m.cost.input_rate, Some(vec![0.1; 4]));
    assert_eq!(m.bounds.len(), 8);
    assert_eq!(m.bounds[7].quantity, Quantity::InputRate(1));
    assert_eq!(
        m.bounds[0],
        Bound {
            quantity: Quantity::Input(0),
            lower: Limit::Constant(-3.0),
            upper: Limit::Constant(3.0),
            soft: None,
            stages: Stages::all(m.prediction),
        }
    );
    assert_eq!(
        m.bounds[4],
        Bound {
            quantity: Quantity::State(3),
            lower: Limit::Runtime {
                index: 0,
                negated: true
            },
            upper: Limit::Runtime {
                index: 0,
                negated: false
            },
            soft: Some(Soft {
                l1: 1e3,
                l2: 10.0,
                per_horizon: false,
            }),
            stages: Stages::all(m.prediction),
        }
    );
}

proptest! {
    #![proptest_config(config::cases(300))]

    /// The parsed equations equal the hand-written model on random points: the continuous
    /// right-hand side, and the RK4 map with five sub-steps.
    #[test]
    fn tracker_equations_match_the_hand_written_model(
        x in prop::array::uniform5(-1.5..1.5f64),
        f in prop::array::uniform4(-3.0..3.0f64),
    ) {
        let lowered = model(&tracker()).unwrap().lower();
        let point: Vec<f64> = x.iter().chain(&f).copied().chain([0.8]).collect();
        let rhs = lowered.graph.eval(&point, &lowered.rhs);
        let next = lowered.graph.eval(&point, &lowered.next);
        let (rhs_ref, next_ref) = (asr_rhs(&x, &f), asr_rk4(&x, &f, 0.05, 5));
        for i in 0..5 {
            prop_assert!((rhs[i] - rhs_ref[i]).abs() <= 1e-12 * rhs_ref[i].abs().max(1.0), "x'[{i}]");
            prop_assert!((next[i] - next_ref[i]).abs() <= 1e-12 * next_ref[i].abs().max(1.0), "x+[{i}]");
        }
    }
}

/// Each mistake is reported with our message; several mistakes come together.
#[test]
fn mistakes_are_reported_with_our_messages() {
    let cases: [(&str, &str, &str); 16] = [
        ("unknown symbol", "theta = r,", "theta = rr,"),
        ("state without an equation", "theta = r,", ""),
        (
            "duplicate name",
            "runtime { u_max,",
            "runtime { u_max, theta,",
        ),
        (
            "weight of the wrong length",
            "diag(100, 100, 10)",
            "diag(100, 100)",
        ),
        (
            "zero prediction horizon",
            "prediction = 20",
            "prediction = 0",
        ),
        (
            "control longer than prediction",
            "control = 2",
            "control = 25",
        ),
        ("lower above upper", "- 3.0 <= f1", "4.0 <= f1"),
        (
            "non-numeric weight",
            "diag(100, 100, 10)",
            "diag(100, heavy, 10)",
        ),
        ("unsupported function", "u * cos(theta)", "u * cosh(theta)"),
        ("unsupported expression", "theta = r,", "theta = r % 2,"),
        (
            "missing section",
            "horizon { prediction = 20, control = 2 }",
            "",
        ),
        ("non-positive step", "dt = 0.05", "dt = 0"),
        ("wrong arity", "abs(u)", "abs(u, r)"),
        (
            "state bound without softness",
            "- 2 <= r <= 2 soft(1e3);",
            "- 2 <= r <= 2;",
        ),
        ("section twice", "solver rti", "solver qp; solver rti"),
        ("unknown solver", "solver rti", "solver fast"),
    ];
    let messages = [
        "unknown name `rr`",
        "state `theta` has no equation",
        "`theta` is declared twice",
        "2 weights for 3 tracked quantities",
        "`prediction` must be a positive integer",
        "control horizon (25) is longer than the prediction horizon (20)",
        "lower bound 4 is above upper bound 3",
        "weights must be numbers",
        "unsupported function `cosh`",
        "unsupported expression",
        "missing section `horizon`",
        "the step `dt` must be positive",
        "`abs` takes 1 argument, not 2",
        "a bound on a state or output is `soft(w)`",
        "`solver` appears twice",
        "unknown solver `fast`",
    ];
    // One space between tokens, so the patterns above match however stringify! broke lines.
    let base = tracker();
    for ((what, from, to), message) in cases.iter().zip(messages) {
        let (from, to) = (spaced(from), spaced(to));
        assert!(base.contains(&from), "{what}: the base spec lacks `{from}`");
        let text = base.replacen(&from, &to, 1);
        let err = model(&text).expect_err(what);
        let all: Vec<String> = err.into_iter().map(|e| e.to_string()).collect();
        assert!(
            all.iter().any(|m| m.contains(message)),
            "{what}: got {all:?}, expected `{message}`"
        );
    }
    let text = base
        .replacen(&spaced("theta = r,"), &spaced("theta = rr,"), 1)
        .replacen(&spaced("diag(100, 100, 10)"), &spaced("diag(1)"), 1);
    let count = model(&text).expect_err("two mistakes").into_iter().count();
    assert_eq!(count, 2, "both mistakes reported together");
}
