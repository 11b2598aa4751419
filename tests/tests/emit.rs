//! What `mpc!` emits for the ASR tracker sketch: typed records, dimensions, the model
//! functions generic over `Scalar` (against the hand-written ASR model), and its `solve`
//! (against the witness, and in both condensing forms).

use mpc_runtime::{Dual, Scalar};
use proptest::prelude::*;

use crate::config;
use crate::model::{asr_rhs, asr_rk4};

use mpc_generated::asr_tracker::*;

#[test]
fn records_and_dimensions() {
    assert_eq!(
        (AsrTracker::STATES, AsrTracker::INPUTS, AsrTracker::PARAMS),
        (5, 4, 1)
    );
    let s = AsrTrackerState {
        x: 1.0,
        y: 2.0,
        theta: 0.5,
        u: 0.15,
        r: 0.0,
    };
    let i = AsrTrackerInput::<f32> {
        f1: 1.0,
        ..Default::default()
    };
    let p = AsrTrackerParams {
        u_max: 1.0,
        ..Default::default()
    };
    assert_eq!((s.theta, i.f1, i.f4, p.u_max), (0.5, 1.0, 0.0, 1.0));
}

proptest! {
    #![proptest_config(config::cases(300))]

    /// The emitted functions equal the hand-written model in f64 (to 1e-12), run in f32
    /// (to 1e-4), and in dual numbers give the derivative of the step along a direction.
    #[test]
    fn emitted_model_matches_the_hand_written_one(
        x in prop::array::uniform5(-1.5..1.5f64),
        f in prop::array::uniform4(-3.0..3.0f64),
        k in 0usize..9,
    ) {
        let p = [0.8];
        let rhs = AsrTracker::dynamics(&x, &f, &p);
        let next = AsrTracker::step(&x, &f, &p);
        let (rhs_ref, next_ref) = (asr_rhs(&x, &f), asr_rk4(&x, &f, 0.05, 5));
        for i in 0..5 {
            prop_assert!((rhs[i] - rhs_ref[i]).abs() <= 1e-12 * rhs_ref[i].abs().max(1.0));
            prop_assert!((next[i] - next_ref[i]).abs() <= 1e-12 * next_ref[i].abs().max(1.0));
        }
        let next32 = AsrTracker::step(&x.map(|v| v as f32), &f.map(|v| v as f32), &[0.8f32]);
        for i in 0..5 {
            prop_assert!((f64::from(next32[i]) - next_ref[i]).abs() <= 1e-4 * next_ref[i].abs().max(1.0));
        }
        // Derivative along coordinate k of (x, u) against a central difference of the
        // hand-written model (loose: differences are inaccurate).
        let seed = |j: usize, v: f64| if j == k { Dual::variable(v) } else { Dual::constant(v) };
        let xd: [Dual<f64>; 5] = std::array::from_fn(|j| seed(j, x[j]));
        let ud: [Dual<f64>; 4] = std::array::from_fn(|j| seed(j + 5, f[j]));
        let nd = AsrTracker::step(&xd, &ud, &[Dual::constant(0.8)]);
        let h = 1e-6;
        let shifted = |d: f64| {
            let (mut xs, mut fs) = (x, f);
            if k < 5 { xs[k] += d } else { fs[k - 5] += d }
            asr_rk4(&xs, &fs, 0.05, 5)
        };
        let (plus, minus) = (shifted(h), shifted(-h));
        for i in 0..5 {
            let fd = (plus[i] - minus[i]) / (2.0 * h);
            prop_assert!((nd[i].eps - fd).abs() <= 1e-5 * fd.abs().max(1.0), "d x+[{i}] / d z[{k}]: {} vs {fd}", nd[i].eps);
            prop_assert_eq!(nd[i].value(), next[i]);
        }
    }
}

/// Random ASR tracker steps: a robot near the origin, a reference moving along a line.
fn asr_cases() -> impl Strategy<Value = crate::controllers::Case> {
    use crate::controllers::{Case, in_box};
    (
        in_box(
            vec![-0.2, -0.2, -0.3, 0.0, -0.5],
            vec![0.2, 0.2, 0.3, 0.6, 0.5],
        ),
        (0.1..0.8f64, -0.5..0.5f64),
        0.3..1.0f64,
        prop::collection::vec(in_box(vec![-1.0; 4], vec![1.0; 4]), 2),
    )
        .prop_map(|(state, (speed, heading), u_max, start_moves)| Case {
            start_states: Vec::new(),
            state,
            track: (1..=20)
                .map(|k| {
                    let s = speed * 0.05 * k as f64;
                    vec![s * heading.cos(), s * heading.sin(), heading]
                })
                .collect(),
            input_reference: vec![0.0; 4],
            previous_input: start_moves[0].clone(),
            params: vec![u_max],
            start_moves,
            arrays: vec![vec![]],
        })
}

/// The ASR tracker sketch (looped condensing, soft state bounds with a run-time limit,
/// increment bounds) solves steps as the witness does.
#[test]
fn asr_tracker_agrees_with_the_witness() {
    const { assert!(!AsrTracker::UNROLLED) };
    let t = crate::controllers::agree(40, asr_cases(), &mut *Box::new(AsrTracker::new()));
    assert!(t.soft_active > 0 && t.rate_active > 0);
}

proptest! {
    #![proptest_config(config::cases(100))]

    /// On the largest instance, the looped and the unrolled condensing build the same QP
    /// and give the same answer, to 1e-12.
    #[test]
    fn asr_tracker_looped_and_unrolled_agree(case in asr_cases()) {
        use crate::controllers::{relative_gap, same_qp, solve};
        let (mut a, mut b) = (Box::new(AsrTracker::new()), Box::new(AsrTrackerUnrolled::new()));
        let (za, zb) = (solve(&mut *a, &case).unwrap(), solve(&mut *b, &case).unwrap());
        prop_assert!(same_qp(a.qp(), b.qp()));
        prop_assert!(relative_gap(&za, &zb) <= 1e-12, "{za:?} vs {zb:?}");
    }
}
