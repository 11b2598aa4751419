//! The terms of the language beyond diagonal weights (full weight matrices, the LQR terminal
//! cost, the exact zero-order hold), each against the witness, which computes its own
//! hold and its own Riccati solution, and against the textbook property each should have.

use std::cell::{Cell, RefCell};

use mpc_generated::cartpole::*;
use mpc_generated::cartpole_lqr::*;
use mpc_runtime::mpc::{Model, Quantity};
use mpc_runtime::reference::mpc::{discrete_step, solve as witness, terminal_weights};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use proptest::test_runner::TestRunner;

use crate::config;
use crate::controllers::{Active, Case, agree, in_box, reference_rows, solve};
use crate::nonlinear::sqp_agree;

const CARTPOLE: (f64, f64, f64, f64) = (1.0, 0.1, 0.5, 9.81);

/// The linearised cart-pole's continuous dynamics, written out.
fn cartpole_rhs(x: &[f64; 4], f: f64) -> [f64; 4] {
    let (mc, mp, l, g) = CARTPOLE;
    let xdd = (f - mp * g * x[2]) / mc;
    [x[1], xdd, x[3], (g * x[2] - xdd) / l]
}

fn max_gap(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

/// The hold is the flow of the continuous model over the sample: the generated step against
/// the witness's own matrix exponential and against RK4 with 2,000 sub-steps.
#[test]
fn zero_order_hold_is_the_flow_over_the_sample() {
    let mut runner = TestRunner::new(config::cases(200));
    let (worst_witness, worst_flow) = (Cell::new(0.0f64), Cell::new(0.0f64));
    runner
        .run(
            &(in_box(vec![-2.0; 4], vec![2.0; 4]), -10.0..10.0f64),
            |(x, f)| {
                let x: [f64; 4] = x.try_into().unwrap();
                let mine = CartpoleLqr::step(&x, &[f], &[]);
                let held = discrete_step::<CartpoleLqr>(&x, &[f], &[]);
                let flow = mpc_tests::rk4(|x| cartpole_rhs(x, f), &x, 0.05, 2000);
                let scale = x.iter().fold(1.0f64, |m, v| m.max(v.abs()));
                worst_witness.set(worst_witness.get().max(max_gap(&mine, &held) / scale));
                worst_flow.set(worst_flow.get().max(max_gap(&mine, &flow) / scale));
                prop_assert!(
                    max_gap(&mine, &held) <= 1e-12 * scale,
                    "{mine:?} against {held:?}"
                );
                prop_assert!(
                    max_gap(&mine, &flow) <= 1e-10 * scale,
                    "{mine:?} against {flow:?}"
                );
                Ok(())
            },
        )
        .unwrap();
    eprintln!(
        "zoh: worst gap {:.1e} to the witness's hold, {:.1e} to RK4",
        worst_witness.get(),
        worst_flow.get()
    );
}

/// `(A, B)` of the witness's discrete model, column by column from unit vectors.
fn discrete_jacobians() -> (DMatrix<f64>, DMatrix<f64>) {
    let origin = discrete_step::<CartpoleLqr>(&[0.0; 4], &[0.0], &[]);
    let column = |x: [f64; 4], f: f64| {
        let next = discrete_step::<CartpoleLqr>(&x, &[f], &[]);
        DVector::from_iterator(4, next.iter().zip(&origin).map(|(a, b)| a - b))
    };
    let a = DMatrix::from_columns(
        &(0..4)
            .map(|j| column(std::array::from_fn(|i| f64::from(u8::from(i == j))), 0.0))
            .collect::<Vec<_>>(),
    );
    (a, DMatrix::from_columns(&[column([0.0; 4], 1.0)]))
}

/// `C'QC` of `track [x, theta] weight [[1, 0.5], [0.5, 20]]`.
fn tracked_state_weight() -> DMatrix<f64> {
    let c = DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    let q = DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.5, 20.0]);
    c.transpose() * q * c
}

/// The stabilising Riccati solution by doubling (Anderson 1978's structure-preserving
/// iteration), a third way beside the macro's and the witness's recursions, and its gain.
fn lqr(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: f64,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = a.nrows();
    let (mut ak, mut gk, mut hk) = (a.clone(), b * b.transpose() / r, q.clone());
    for _ in 0..60 {
        let w = (DMatrix::identity(n, n) + &gk * &hk).try_inverse().unwrap();
        let a_next = &ak * &w * &ak;
        let g_next = &gk + &ak * &w * &gk * ak.transpose();
        let h_next = &hk + ak.transpose() * &hk * &w * &ak;
        (ak, gk, hk) = (a_next, g_next, h_next);
    }
    let p = hk;
    let s = r + (b.transpose() * &p * b)[(0, 0)];
    let k = b.transpose() * &p * a / s;
    (p, k)
}

#[test]
fn the_witness_lqr_weight_is_the_riccati_solution() {
    let (a, b) = discrete_jacobians();
    let q = tracked_state_weight();
    let (p, _) = lqr(&a, &b, &q, 0.01);
    let expected = &p - &q;
    let weights = terminal_weights::<CartpoleLqr>(&[]);
    assert_eq!(weights.len(), 16);
    for (left, right, w) in weights {
        let (Quantity::State(i), Quantity::State(j)) = (left, right) else {
            panic!("the LQR weight is over the states");
        };
        let gap = (w - expected[(i, j)]).abs();
        assert!(
            gap <= 1e-9 * expected.amax(),
            "({i}, {j}): {w} against {}",
            expected[(i, j)]
        );
    }
}

/// Cart-pole cases: the state near upright, a reference near the origin.
fn cartpole_cases(spread: f64) -> impl Strategy<Value = Case> {
    (
        in_box(vec![-spread; 4], vec![spread; 4]),
        reference_rows(
            20,
            vec![-0.2 * spread, 0.0, 0.0, 0.0],
            vec![0.2 * spread, 0.0, 0.0, 0.0],
        ),
        -5.0..5.0f64,
        prop::collection::vec(-10.0..10.0f64, 20),
    )
        .prop_map(|(state, track, uprev, moves)| Case {
            start_states: Vec::new(),
            state,
            track,
            input_reference: vec![0.0],
            previous_input: vec![uprev],
            params: vec![],
            start_moves: moves.into_iter().map(|m| vec![m]).collect(),
            arrays: vec![],
        })
}

#[test]
fn cartpole_lqr_agrees_with_the_witness() {
    assert_eq!(
        <CartpoleLqr as Model>::DESCRIPTION.reference,
        &[
            Quantity::State(0),
            Quantity::State(2),
            Quantity::State(1),
            Quantity::State(3)
        ],
        "the reference columns are the tracked quantities, then the terminal ones"
    );
    let t = agree(200, cartpole_cases(0.6), &mut *Box::new(CartpoleLqr::new()));
    t.assert_shares(&[Active::Input]);
}

/// Without an active bound, the first move is the infinite-horizon LQR feedback `-K x0`: the
/// terminal weight is the cost of the rest of time.
#[test]
fn lqr_terminal_cost_makes_the_horizon_infinite() {
    let (a, b) = discrete_jacobians();
    let (_, k) = lqr(&a, &b, &tracked_state_weight(), 0.01);
    let c = RefCell::new(Box::new(CartpoleLqr::new()));
    let mut runner = TestRunner::new(config::cases(200));
    let (unconstrained, worst) = (Cell::new(0usize), Cell::new(0.0f64));
    let zero_reference = cartpole_cases(0.15).prop_map(|mut case| {
        case.track = vec![vec![0.0; 4]; 20];
        case
    });
    runner
        .run(&zero_reference, |case| {
            let w = witness::<CartpoleLqr>(&case.data());
            if w.active.input > 0 {
                return Ok(());
            }
            let z = solve(&mut **c.borrow_mut(), &case)
                .map_err(|e| TestCaseError::fail(format!("{e}")))?;
            let feedback = -(&k * DVector::from_column_slice(&case.state))[0];
            let gap = (z[0] - feedback).abs() / feedback.abs().max(1.0);
            worst.set(worst.get().max(gap));
            unconstrained.set(unconstrained.get() + 1);
            prop_assert!(
                gap <= 1e-8,
                "first move {} against -K x0 = {feedback}",
                z[0]
            );
            Ok(())
        })
        .unwrap();
    let (unconstrained, worst) = (unconstrained.get(), worst.get());
    eprintln!("lqr: {unconstrained} of 200 cases unconstrained, worst gap to -K x0 {worst:.1e}");
    assert!(
        unconstrained * 2 >= 200,
        "too few cases without an active bound"
    );
}

/// The nonlinear cart-pole with `terminal lqr(theta = 0, f = 0)`: the generated SQP's answer
/// optimal for the witness, which linearises at the same point and solves its own Riccati
/// equation.
#[test]
fn cartpole_with_an_lqr_terminal_cost_is_optimal_for_the_witness() {
    let strategy = (
        in_box(vec![-0.5, -0.5, -0.4, -0.5], vec![0.5, 0.5, 0.4, 0.5]),
        reference_rows(30, vec![-0.2, 0.0, 0.0, 0.0], vec![0.2, 0.0, 0.0, 0.0]),
        prop::collection::vec(-10.0..10.0f64, 5),
    )
        .prop_map(|(state, track, moves)| Case {
            start_states: Vec::new(),
            state,
            track,
            input_reference: vec![0.0],
            previous_input: vec![moves[0]],
            params: vec![],
            start_moves: moves.into_iter().map(|m| vec![m]).collect(),
            arrays: vec![],
        });
    // Active: a move at the force limit.
    let active = |_: &Case, z: &[f64]| z.iter().any(|f| (f.abs() - 10.0).abs() <= 1e-7);
    let t = sqp_agree(100, strategy, &mut *Box::new(Cartpole::new()), &active);
    t.assert_active_share("the force limit binds");
    // Its terminal weight makes the gradients large, so an absolute 1e-8 is near rounding:
    // a solve that stalls there is at the witness's optimum all the same.
    assert!(
        t.worst_capped_kkt <= 1e-8,
        "a solve stopped short of the optimum: witness KKT residual {:e}",
        t.worst_capped_kkt
    );
    assert!(
        t.capped == t.stalled,
        "a solve stopped at the iteration cap"
    );
}
