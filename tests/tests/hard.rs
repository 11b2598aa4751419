//! Hard bounds on states and outputs (`lo <= q <= hi hard`): rows of the QP, so a step is
//! `Err(Infeasible)` exactly when the witness (Clarabel on the uncondensed QP) certifies the
//! step's QP infeasible, and otherwise the witness's answer.

use std::cell::RefCell;

use mpc_generated::fenced_cart::*;
use mpc_generated::fenced_unicycle::*;
use mpc_runtime::mpc::{Controller, Model, SolveError};
use mpc_runtime::reference::mpc::{discrete_step, solve as witness};
use mpc_runtime::reference::qp::ReferenceStatus;
use proptest::prelude::*;
use proptest::test_runner::TestRunner;

use crate::config;
use crate::controllers::{Case, in_box, reference_rows, solve};
use crate::nonlinear::sqp_agree;

/// What a comparison of verdicts found.
#[derive(Default, Debug)]
pub(crate) struct Verdicts {
    pub(crate) cases: usize,
    pub(crate) infeasible: usize,
    pub(crate) hard_active: usize,
    pub(crate) soft_active: usize,
    pub(crate) none_active: usize,
    /// Per feature asked about, the feasible cases where it binds.
    pub(crate) binding: Vec<usize>,
    pub(crate) worst: f64,
}

/// A named test of whether a feature binds at a step's answer (the case, the decision
/// vector).
pub(crate) type Feature<'a> = (&'a str, &'a dyn Fn(&Case, &[f64]) -> bool);

/// `cases` random steps through the generated `solve` and the witness: `Err(Infeasible)`
/// exactly where the witness finds the QP infeasible, else its answer to 1e-6 relative to
/// `max(1, |z|)`; where each of `features` binds, counted.
pub(crate) fn verdicts_agree<M: Model + Controller<f64>>(
    cases: u32,
    strategy: impl Strategy<Value = Case>,
    controller: &mut M,
    features: &[Feature],
) -> Verdicts {
    let tally = RefCell::new(Verdicts {
        binding: vec![0; features.len()],
        ..Verdicts::default()
    });
    let controller = RefCell::new(controller);
    let mut runner = TestRunner::new(config::cases(cases));
    let result = runner.run(&strategy, |case| {
        let w = witness::<M>(&case.data());
        let mine = solve(*controller.borrow_mut(), &case);
        let mut t = tally.borrow_mut();
        t.cases += 1;
        match (&w.status, mine) {
            (ReferenceStatus::Infeasible, Err(SolveError::Infeasible)) => t.infeasible += 1,
            (ReferenceStatus::Solved, Ok(z)) => {
                let gap = mpc_tests::relative_gap(&z, &w.z);
                prop_assert!(gap <= 1e-6, "gap {gap:e}");
                t.worst = t.worst.max(gap);
                t.hard_active += usize::from(w.active.hard > 0);
                t.soft_active += usize::from(w.active.soft > 0);
                let any = w.active.input + w.active.rate + w.active.hard + w.active.soft;
                t.none_active += usize::from(any == 0);
                for (n, (_, binds)) in features.iter().enumerate() {
                    t.binding[n] += usize::from(binds(&case, &z));
                }
            }
            (status, mine) => {
                return Err(TestCaseError::fail(format!(
                    "witness {status:?}, generated {mine:?}"
                )));
            }
        }
        Ok(())
    });
    if let Err(e) = result {
        panic!("{}: {e}", M::DESCRIPTION.name);
    }
    let t = tally.into_inner();
    let binding: Vec<String> = features
        .iter()
        .zip(&t.binding)
        .map(|((what, _), n)| format!("{what} in {n}"))
        .collect();
    eprintln!(
        "{}: {} cases, {} infeasible for both; of the others, hard bounds active in {}, soft in {}, no bound in {}{}{}; worst gap {:.1e}",
        M::DESCRIPTION.name,
        t.cases,
        t.infeasible,
        t.hard_active,
        t.soft_active,
        t.none_active,
        if binding.is_empty() { "" } else { "; " },
        binding.join(", "),
        t.worst
    );
    t
}

/// Both verdicts in at least a tenth of the cases; among the feasible ones, hard bounds
/// active in a quarter and none in a twentieth.
fn assert_both_verdicts(t: &Verdicts) {
    assert_infeasible_share(t);
    let feasible = t.cases - t.infeasible;
    assert!(
        t.hard_active * 4 >= feasible,
        "hard bounds active in {} of {feasible}",
        t.hard_active
    );
    assert!(
        t.none_active * 20 >= feasible,
        "no bound active in {} of {feasible}",
        t.none_active
    );
}

/// Both verdicts in at least a tenth of the cases.
pub(crate) fn assert_infeasible_share(t: &Verdicts) {
    let feasible = t.cases - t.infeasible;
    assert!(
        t.infeasible * 10 >= t.cases && feasible * 10 >= t.cases,
        "{} infeasible of {}",
        t.infeasible,
        t.cases
    );
}

/// A cart on a track of 20 stages and `moves` moves, its state in the box `(lo, hi)`,
/// tracking a target within `reach`, its previous force anywhere in the limits.
pub(crate) fn cart_cases(
    (lo, hi): ([f64; 2], [f64; 2]),
    reach: f64,
    moves: usize,
) -> impl Strategy<Value = Case> {
    (
        in_box(lo.to_vec(), hi.to_vec()),
        reference_rows(20, vec![-reach], vec![reach]),
        -2.0..2.0f64,
    )
        .prop_map(move |(state, track, uprev)| Case {
            start_states: Vec::new(),
            state,
            track,
            input_reference: vec![0.0],
            previous_input: vec![uprev],
            params: vec![],
            start_moves: vec![vec![uprev]; moves],
            arrays: vec![],
        })
}

/// The cart anywhere near the walls, at speeds up to beyond what the force can turn within
/// a stage, aiming at targets beyond the walls at times.
fn fenced_cart_cases() -> impl Strategy<Value = Case> {
    cart_cases(([-1.0, -1.1], [1.0, 1.1]), 1.3, 5)
}

#[test]
fn fenced_cart_verdicts_agree_with_the_witness() {
    let t = verdicts_agree(
        200,
        fenced_cart_cases(),
        &mut *Box::new(FencedCart::new()),
        &[],
    );
    assert_both_verdicts(&t);
}

/// A failed solve leaves the controller as it was: the next solve equals a fresh
/// controller's, bit for bit.
#[test]
fn an_infeasible_solve_changes_nothing() {
    let reference = FencedCartReference::constant([0.5]);
    let params = FencedCartParams::default();
    let good = FencedCartState { p: 0.2, v: 0.1 };
    let fresh = FencedCart::new().solve(&good, &reference, &params).unwrap();
    let mut c = FencedCart::new();
    let too_fast = FencedCartState { p: 0.9, v: 1.1 };
    assert_eq!(
        c.solve(&too_fast, &reference, &params).map(|s| s.input),
        Err(SolveError::Infeasible)
    );
    assert_eq!(c.solve(&good, &reference, &params).unwrap(), fresh);
}

/// The unicycle within `reach` of the fence's centre, heading anywhere, tracking a point that
/// moves from it roughly along its heading at up to 1 m/s, often out through the fence.
pub(crate) fn fenced_unicycle_cases(reach: f64) -> impl Strategy<Value = Case> {
    (
        (0.0..reach, -3.2..3.2f64, -3.2..3.2f64),
        (0.0..1.0f64, -0.5..0.5f64),
        in_box(vec![0.0, -0.5], vec![0.5, 0.5]),
        prop::collection::vec(in_box(vec![0.0, -1.5], vec![1.0, 1.5]), 3),
    )
        .prop_map(|((r, phi, theta), (speed, turn), uprev, start_moves)| {
            let (x, y) = (r * phi.cos(), r * phi.sin());
            let heading = theta + turn;
            Case {
                start_states: Vec::new(),
                state: vec![x, y, theta],
                track: (1..=15)
                    .map(|k| {
                        let s = speed * 0.1 * k as f64;
                        vec![x + s * heading.cos(), y + s * heading.sin()]
                    })
                    .collect(),
                input_reference: vec![0.0, 0.0],
                previous_input: uprev,
                params: vec![],
                start_moves,
                arrays: vec![],
            }
        })
}

#[test]
fn fenced_unicycle_verdicts_agree_with_the_witness() {
    // Up to 0.15 m beyond the fence: some steps cannot get back within it.
    let t = verdicts_agree(
        200,
        fenced_unicycle_cases(1.15),
        &mut *Box::new(FencedUnicycle::new()),
        &[],
    );
    assert_both_verdicts(&t);
}

/// `sqp` with the fence hard, started inside it: optimal for the witness, whose own SQP
/// weighs the violation in its merit the same way (as the other `sqp` instances: witness KKT
/// residual, primal feasibility included, at most 1e-8 where converged).
#[test]
fn fenced_unicycle_sqp_is_optimal_for_the_witness() {
    fenced_unicycle_sqp_agrees(&mut *Box::new(FencedUnicycleSqp::new()));
}

/// The same with multiple shooting (full steps, no merit): the fence's rows are linearised
/// at the kept states, and the stopping test holds their violation and the defects to `tol`.
#[test]
fn fenced_unicycle_multiple_shooting_sqp_is_optimal_for_the_witness() {
    fenced_unicycle_sqp_agrees(&mut *Box::new(FencedUnicycleSqpMultiple::new()));
}

fn fenced_unicycle_sqp_agrees<M: Model + Controller<f64>>(c: &mut M) {
    let on_fence = |case: &Case, z: &[f64]| {
        let mut x = case.state.clone();
        (0..15).any(|k| {
            let m = (k as usize).min(2);
            x = discrete_step::<FencedUnicycleSqp>(&x, &z[2 * m..2 * m + 2], &[]);
            x[0] * x[0] + x[1] * x[1] >= 1.0 - 1e-6
        })
    };
    let t = sqp_agree(100, fenced_unicycle_cases(0.9), c, &on_fence);
    t.assert_active_share("the fence binds");
    t.assert_mostly_converged();
}
