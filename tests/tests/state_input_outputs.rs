//! Outputs of a state and an input together (`outputs { power = f * v }`): bounded, soft or
//! hard, with the input that makes the state (`f_{m(k)} v_{k+1}`), their rows' coefficients
//! in the moves `C S + D E`. Checked against the witness, which differentiates the outputs
//! in both.

use mpc_generated::powered_cart::*;
use mpc_runtime::mpc::Model;
use mpc_runtime::reference::mpc::discrete_step;
use proptest::prelude::*;

use crate::controllers::{Case, in_box, reference_rows};
use crate::hard::verdicts_agree;
use crate::nonlinear::sqp_agree;

/// The drive power's limit and the force's.
const POWER: f64 = 1.5;
const FORCE: f64 = 4.0;

/// The largest drive power `|f_{m(k)} v_{k+1}|` of moves `z` from the case's state, and the
/// largest force.
fn peak_power<M: Model>(case: &Case, z: &[f64]) -> (f64, f64) {
    let d = M::DESCRIPTION;
    let mut x = case.state.clone();
    let (mut power, mut force) = (0.0f64, 0.0f64);
    for k in 0..d.prediction {
        let f = z[d.move_of(k)];
        x = discrete_step::<M>(&x, &[f], &[]);
        power = power.max((f * x[1]).abs());
        force = force.max(f.abs());
    }
    (power, force)
}

/// The cart within `reach` m and m/s of the origin, tracking a target up to `1.5 reach` m
/// away (a short move needs less than the power limit); the previous force anywhere in the
/// limits, the start moves in `[-s, s]`, `s` up to `start`.
fn powered_cart_cases(reach: f64, start: f64) -> impl Strategy<Value = Case> {
    (
        in_box(vec![-reach, -reach], vec![reach, reach]),
        reference_rows(20, vec![-1.5 * reach], vec![1.5 * reach]),
        -FORCE..FORCE,
        (0.0..=start, prop::collection::vec(-1.0..1.0f64, 5)),
    )
        .prop_map(|(state, track, uprev, (s, unit))| Case {
            start_states: Vec::new(),
            state,
            track,
            input_reference: vec![0.0],
            previous_input: vec![uprev],
            params: vec![],
            start_moves: unit.iter().map(|m| vec![s * m]).collect(),
            arrays: vec![],
        })
}

/// `rti`: the power limit linearised along the start moves' trajectory, rows `v df + f dv`.
/// `Err(Infeasible)` exactly where the witness certifies that QP infeasible.
#[test]
fn powered_cart_verdicts_agree_with_the_witness() {
    let binds = |case: &Case, z: &[f64]| {
        let mut x = case.state.clone();
        let mut lin = 0.0f64;
        // The linearised power at the answer, about the start moves' trajectory.
        let mut xbar = case.state.clone();
        let d = <PoweredCart as Model>::DESCRIPTION;
        for k in 0..d.prediction {
            let (f, fbar) = (z[d.move_of(k)], case.start_moves[d.move_of(k)][0]);
            x = discrete_step::<PoweredCart>(&x, &[f], &[]);
            xbar = discrete_step::<PoweredCart>(&xbar, &[fbar], &[]);
            lin = lin.max((fbar * xbar[1] + xbar[1] * (f - fbar) + fbar * (x[1] - xbar[1])).abs());
        }
        lin >= POWER - 1e-6
    };
    let force = |case: &Case, z: &[f64]| peak_power::<PoweredCart>(case, z).1 >= FORCE - 1e-6;
    let t = verdicts_agree(
        200,
        powered_cart_cases(1.0, FORCE),
        &mut *Box::new(PoweredCart::new()),
        &[
            ("the power limit binds", &binds),
            ("the force limit binds", &force),
        ],
    );
    // At `f = 0` the power is zero, so the nonlinear problem is always feasible: only a
    // linearisation far from the answer is not, and rarely.
    let feasible = t.cases - t.infeasible;
    let binds = t.binding[0];
    assert!(
        binds * 4 >= feasible && binds * 20 <= feasible * 19,
        "the power limit binds in {binds} of {feasible}"
    );
}

/// `sqp`, the power limit hard: a nonlinear constraint of the state and the input, held to
/// `tol` at the answer and optimal for the witness.
#[test]
fn powered_cart_sqp_is_optimal_for_the_witness() {
    let binds = |case: &Case, z: &[f64]| peak_power::<PoweredCartSqp>(case, z).0 >= POWER - 1e-6;
    let t = sqp_agree(
        100,
        powered_cart_cases(1.0, 0.3),
        &mut *Box::new(PoweredCartSqp::new()),
        &binds,
    );
    t.assert_active_share("the power limit binds");
    t.assert_mostly_converged();
}

/// `sqp`, the power limit soft: its term's derivative in the move (`D' dy` in the adjoint).
/// Where the bound is exceeded, Gauss-Newton leaves out the bilinear output's curvature
/// times the slack's weight and converges slowly (the witness's own SQP too), so some solves
/// stop at the cap, their status saying so; the share is reported, not asserted.
#[test]
fn powered_cart_soft_is_optimal_for_the_witness() {
    let beyond = |case: &Case, z: &[f64]| peak_power::<PoweredCartSoft>(case, z).0 > POWER + 1e-6;
    let t = sqp_agree(
        100,
        powered_cart_cases(2.0, 0.3),
        &mut *Box::new(PoweredCartSoft::new()),
        &beyond,
    );
    t.assert_active_share("the power limit exceeded");
}
