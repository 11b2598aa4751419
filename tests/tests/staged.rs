//! Run-time values given per stage (`runtime { d per stage }`): a forecast disturbance and a
//! scheduled gain entering the dynamics, against the witness, which reads stage `k`'s row of
//! the flat parameters for stage `k`'s model, and against the model simulated by hand.

use mpc_generated::drifting_unicycle::*;
use mpc_generated::windy_cart::*;
use mpc_runtime::mpc::Model;
use proptest::prelude::*;

use crate::controllers::{Active, Case, agree, in_box, reference_rows};

/// The windy cart's continuous dynamics under the wind `wind`, written out.
fn windy_cart_rhs(x: &[f64; 2], f: f64, wind: f64) -> [f64; 2] {
    let (mass, drag) = (2.0, 0.5);
    [x[1], (f + wind - drag * x[1]) / mass]
}

/// The drifting unicycle's continuous dynamics in the current `(cx, cy)` with the gain.
fn drifting_rhs(x: &[f64; 3], u: &[f64; 2], (cx, cy, gain): (f64, f64, f64)) -> [f64; 3] {
    [u[0] * x[2].cos() + cx, u[0] * x[2].sin() + cy, gain * u[1]]
}

/// A forecast over `n` stages: a level, a trend and gusts, within `[-limit, limit]`.
fn forecast(n: usize, limit: f64) -> impl Strategy<Value = Vec<f64>> {
    (
        -limit..limit,
        -0.1 * limit..0.1 * limit,
        prop::collection::vec(-0.2 * limit..0.2 * limit, n),
    )
        .prop_map(move |(level, trend, gusts)| {
            (0..n)
                .map(|k| (level + trend * k as f64 + gusts[k]).clamp(-limit, limit))
                .collect()
        })
}

fn windy_cart_cases() -> impl Strategy<Value = Case> {
    (
        in_box(vec![-1.0, -0.6], vec![1.0, 0.6]),
        reference_rows(20, vec![-1.0], vec![1.0]),
        -2.0..2.0f64,
        forecast(20, 3.0),
        prop::collection::vec(-2.0..2.0f64, 5),
    )
        .prop_map(|(state, track, uprev, wind, moves)| Case {
            start_states: Vec::new(),
            state,
            track,
            input_reference: vec![0.0],
            previous_input: vec![uprev],
            params: wind,
            start_moves: moves.into_iter().map(|m| vec![m]).collect(),
            arrays: vec![],
        })
}

#[test]
fn windy_cart_agrees_with_the_witness() {
    assert_eq!(<WindyCart as Model>::DESCRIPTION.stage_params, &["wind"]);
    let t = agree(200, windy_cart_cases(), &mut *Box::new(WindyCart::new()));
    t.assert_shares(&[Active::Input, Active::Soft]);
    // Looped: the forecast through the linearisation the adjoint sweeps back.
    let t = agree(
        200,
        windy_cart_cases(),
        &mut *Box::new(WindyCartLooped::new()),
    );
    t.assert_shares(&[Active::Input, Active::Soft]);
}

/// A unicycle near the origin tracking a line at a random heading (beyond the soft heading
/// bound at times), its speed limit, the current and the gain drawn per stage.
fn drifting_unicycle_cases() -> impl Strategy<Value = Case> {
    (
        in_box(vec![-0.1, -0.1, -0.5], vec![0.1, 0.1, 0.5]),
        (0.05..0.6f64, -0.8..0.8f64),
        0.6..1.2f64,
        (forecast(15, 0.3), forecast(15, 0.3), forecast(15, 0.5)),
        in_box(vec![0.0, -0.5], vec![0.5, 0.5]),
        prop::collection::vec(in_box(vec![0.0, -1.5], vec![1.0, 1.5]), 3),
    )
        .prop_map(
            |(state, (speed, heading), vmax, (cx, cy, gain), uprev, start_moves)| {
                let mut params = vec![vmax];
                for k in 0..15 {
                    params.extend([cx[k], cy[k], 1.0 + gain[k]]);
                }
                Case {
                    start_states: Vec::new(),
                    state,
                    track: (1..=15)
                        .map(|k| {
                            let s = speed * 0.1 * k as f64;
                            vec![s * heading.cos(), s * heading.sin()]
                        })
                        .collect(),
                    input_reference: vec![0.0, 0.0],
                    previous_input: uprev,
                    params,
                    start_moves,
                    arrays: vec![],
                }
            },
        )
}

#[test]
fn drifting_unicycle_agrees_with_the_witness() {
    let t = agree(
        200,
        drifting_unicycle_cases(),
        &mut *Box::new(DriftingUnicycle::new()),
    );
    t.assert_shares(&[Active::Input, Active::Soft]);
}

/// The predicted states are the model simulated by hand with stage `k`'s values at stage
/// `k`, to 1e-12.
#[test]
fn each_stage_takes_its_own_values() {
    let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-12);
    let wind: [f64; 20] = core::array::from_fn(|k| 1.5 * (0.4 * k as f64).sin());
    let params = WindyCartParams { wind };
    let state = WindyCartState { p: 0.3, v: -0.2 };
    let reference = WindyCartReference::constant([0.0]);
    let step = WindyCart::new().solve(&state, &reference, &params).unwrap();
    let mut x = state.to_array();
    for k in 0..20 {
        let f = step.moves[k.min(4)].f;
        x = mpc_tests::rk4(|x| windy_cart_rhs(x, f, wind[k]), &x, 0.1, 1);
        assert!(
            close(&step.states[k].to_array(), &x),
            "cart, stage {}",
            k + 1
        );
    }
    let params = DriftingUnicycleParams {
        vmax: 1.0,
        cx: core::array::from_fn(|k| 0.2 * (0.5 * k as f64).cos()),
        cy: core::array::from_fn(|k| -0.1 + 0.02 * k as f64),
        gain: core::array::from_fn(|k| 0.6 + 0.05 * k as f64),
    };
    let state = DriftingUnicycleState {
        x: 0.0,
        y: 0.1,
        theta: 0.2,
    };
    let reference = DriftingUnicycleReference::constant([1.0, 0.5]);
    let step = DriftingUnicycle::new()
        .solve(&state, &reference, &params)
        .unwrap();
    let mut x = state.to_array();
    for k in 0..15 {
        let u = step.moves[k.min(2)].to_array();
        let stage = (params.cx[k], params.cy[k], params.gain[k]);
        x = mpc_tests::rk4(|x| drifting_rhs(x, &u, stage), &x, 0.1, 2);
        assert!(
            close(&step.states[k].to_array(), &x),
            "unicycle, stage {}",
            k + 1
        );
    }
}
