//! What `mpc!` emits so far: typed records, dimensions, and the model functions generic over
//! `Scalar`, checked against the hand-written ASR model.

use mpc_runtime::{Dual, Scalar};
use proptest::prelude::*;

use crate::config;
use crate::model::{asr_rhs, asr_rk4};

mpc_macros::mpc! {
    /// Tracker of the amphibious spherical robot.
    pub controller AsrTracker {
        states { x, y, theta, u, r }
        inputs { f1, f2, f3, f4 }
        params { m_u = 0.4212, m_r = 0.0021, d11 = 4.818, d22 = 0.1225,
                 xu = 4.8276, nr = 3.2702e-4, b = 0.10 }
        runtime { u_max }
        let fu = f1 + f2 + f3 + f4;
        let fr = b * (f3 + f4 - f1 - f2);
        dynamics continuous {
            x = u * cos(theta),
            y = u * sin(theta),
            theta = r,
            u = (fu - (d11 + xu * abs(u)) * u) / m_u,
            r = (fr - (d22 + nr * abs(r)) * r) / m_r,
        }
        discretize rk4(dt = 0.05, substeps = 5);
        horizon { prediction = 20, control = 2 }
        cost {
            track [x, y, theta] weight diag(100, 100, 10);
            input weight diag(0.01, 0.01, 0.01, 0.01);
        }
        constraints {
            -3.0 <= f1, f2, f3, f4 <= 3.0;
            -u_max <= u <= u_max soft(1e3);
        }
        solver rti;
    }
}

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
    let p = AsrTrackerParams { u_max: 1.0 };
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
