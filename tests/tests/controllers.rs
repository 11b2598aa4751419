//! The generated controllers of `generated/` against the witness: each instance's parsed
//! equations against a hand-written model, then its `solve` against the uncondensed Clarabel
//! solve of the same step on random (state, reference, parameter, previous input and
//! previous moves) cases, with the share of cases where bounds are active reported.

use std::cell::RefCell;

use mpc_generated::double_integrator::*;
use mpc_generated::mass_spring::*;
use mpc_generated::rate_limited::*;
use mpc_generated::unicycle::*;
use mpc_runtime::mpc::{Arguments, Controller, Model, Outcome, SolveError};
use mpc_runtime::reference::mpc::{StepData, solve as witness};
use mpc_runtime::reference::qp::ReferenceStatus;
use proptest::prelude::*;
use proptest::test_runner::TestRunner;

use crate::config;

/// One random step.
#[derive(Clone, Debug)]
pub(crate) struct Case {
    pub(crate) state: Vec<f64>,
    pub(crate) track: Vec<Vec<f64>>,
    pub(crate) input_reference: Vec<f64>,
    pub(crate) previous_input: Vec<f64>,
    pub(crate) params: Vec<f64>,
    pub(crate) start_moves: Vec<Vec<f64>>,
    /// The states a controller of multiple shooting linearises at (empty: simulated).
    pub(crate) start_states: Vec<Vec<f64>>,
    pub(crate) arrays: Vec<Vec<Vec<f64>>>,
}

impl Case {
    pub(crate) fn data(&self) -> StepData {
        StepData {
            start_states: self.start_states.clone(),
            state: self.state.clone(),
            track: self.track.clone(),
            input_reference: self.input_reference.clone(),
            previous_input: self.previous_input.clone(),
            params: self.params.clone(),
            start_moves: self.start_moves.clone(),
            arrays: self.arrays.clone(),
        }
    }
}

/// A uniform vector in the box `[lo_i, hi_i]`.
pub(crate) fn in_box(lo: Vec<f64>, hi: Vec<f64>) -> impl Strategy<Value = Vec<f64>> {
    lo.into_iter()
        .zip(hi)
        .map(|(l, h)| l..=h)
        .collect::<Vec<_>>()
}

/// `rows` reference rows: a random target, plus a little per-stage noise.
pub(crate) fn reference_rows(
    rows: usize,
    lo: Vec<f64>,
    hi: Vec<f64>,
) -> impl Strategy<Value = Vec<Vec<f64>>> {
    let n = lo.len();
    (
        in_box(lo, hi),
        prop::collection::vec(prop::collection::vec(-0.05..0.05f64, n), rows),
    )
        .prop_map(|(target, noise)| {
            noise
                .iter()
                .map(|d| target.iter().zip(d).map(|(t, e)| t + e).collect())
                .collect()
        })
}

/// What a comparison found.
#[derive(Default, Debug)]
pub(crate) struct Tally {
    pub(crate) cases: usize,
    pub(crate) input_active: usize,
    pub(crate) none_active: usize,
    pub(crate) rate_active: usize,
    pub(crate) soft_active: usize,
    pub(crate) worst: f64,
}

/// A kind of bound the witness finds active.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Active {
    Input,
    Rate,
    Soft,
}

impl Tally {
    /// Each kind of bound in `kinds` is active in at least a quarter of the cases, and at
    /// least a twentieth have none active: the comparison covered both sides of each.
    pub(crate) fn assert_shares(&self, kinds: &[Active]) {
        for kind in kinds {
            let active = match kind {
                Active::Input => self.input_active,
                Active::Rate => self.rate_active,
                Active::Soft => self.soft_active,
            };
            assert!(
                active * 4 >= self.cases,
                "{kind:?} bounds active in {active} of {} cases",
                self.cases
            );
        }
        assert!(
            self.none_active * 20 >= self.cases,
            "no bound active in only {} of {} cases",
            self.none_active,
            self.cases
        );
    }
}

/// Runs `cases` random steps through `solve` (the generated controller, which answers the
/// decision vector: moves then slacks) and the witness; asserts agreement to 1e-6 relative
/// to `max(1, |z|)` and returns the tally.
pub(crate) fn agree<M: Model + Controller<f64>>(
    cases: u32,
    strategy: impl Strategy<Value = Case>,
    controller: &mut M,
) -> Tally {
    let tally = RefCell::new(Tally::default());
    let controller = RefCell::new(controller);
    let mut runner = TestRunner::new(config::cases(cases));
    let result = runner.run(&strategy, |case| {
        let w = witness::<M>(&case.data());
        prop_assert_eq!(&w.status, &ReferenceStatus::Solved);
        let z = solve(*controller.borrow_mut(), &case)
            .map_err(|e| TestCaseError::fail(format!("{e}")))?;
        let gap = mpc_tests::relative_gap(&z, &w.z);
        prop_assert!(
            gap <= 1e-6,
            "gap {gap:e}\n generated {z:?}\n witness   {:?}",
            w.z
        );
        let mut t = tally.borrow_mut();
        t.cases += 1;
        t.input_active += usize::from(w.active.input > 0);
        t.rate_active += usize::from(w.active.rate > 0);
        t.soft_active += usize::from(w.active.soft > 0);
        t.none_active += usize::from(w.active.input + w.active.rate + w.active.soft == 0);
        t.worst = t.worst.max(gap);
        Ok(())
    });
    if let Err(e) = result {
        panic!("{}: {e}", M::DESCRIPTION.name);
    }
    let t = tally.into_inner();
    eprintln!(
        "{}: {} cases, input bounds active in {}, increment bounds in {}, soft bounds in {}, none in {}; worst gap {:.1e}",
        M::DESCRIPTION.name,
        t.cases,
        t.input_active,
        t.rate_active,
        t.soft_active,
        t.none_active,
        t.worst
    );
    t
}

/// The generated controller's decision vector (moves, then slacks) for `case`, its nominal
/// moves set to the case's previous moves (and its states to the case's, if it has any).
pub(crate) fn solve<C: Model + Controller<f64>>(
    c: &mut C,
    case: &Case,
) -> Result<Vec<f64>, SolveError> {
    solve_outcome(c, case).map(|(z, _)| z)
}

/// [`solve`], with what the solve reported.
pub(crate) fn solve_outcome<C: Model + Controller<f64>>(
    c: &mut C,
    case: &Case,
) -> Result<(Vec<f64>, Outcome<f64>), SolveError> {
    let moves: Vec<f64> = case.start_moves.iter().flatten().copied().collect();
    c.set_moves_flat(&moves)?;
    if !case.start_states.is_empty() {
        let states: Vec<f64> = case.start_states.iter().flatten().copied().collect();
        c.set_states_flat(&states)?;
    }
    solve_warm(c, case)
}

/// [`solve_outcome`] from the moves the controller holds (its own warm start, as in a
/// closed loop): the case's start moves are not used.
pub(crate) fn solve_warm<C: Model + Controller<f64>>(
    c: &mut C,
    case: &Case,
) -> Result<(Vec<f64>, Outcome<f64>), SolveError> {
    let track: Vec<f64> = case.track.iter().flatten().copied().collect();
    let flat: Vec<Vec<f64>> = case
        .arrays
        .iter()
        .map(|a| a.iter().flatten().copied().collect())
        .collect();
    let arrays: Vec<&[f64]> = flat.iter().map(|a| a.as_slice()).collect();
    let args = Arguments {
        state: &case.state,
        track: &track,
        input_reference: &case.input_reference,
        previous_input: &case.previous_input,
        params: &case.params,
        arrays: &arrays,
    };
    let n = C::DESCRIPTION.inputs.len() * C::DESCRIPTION.control + C::DESCRIPTION.slacks();
    let mut z = vec![0.0; n];
    let outcome = c.solve_flat(&args, &mut z)?;
    Ok((z, outcome))
}

// --- Hand-written models -------------------------------------------------------------

fn double_integrator(x: &[f64; 2], a: f64) -> [f64; 2] {
    let dt = 0.1;
    [x[0] + dt * x[1] + 0.5 * dt * dt * a, x[1] + dt * a]
}

fn mass_spring(x: &[f64; 2], f: f64) -> [f64; 2] {
    let (m, k, c, h) = (1.0, 2.0, 0.4, 0.025);
    let mut x = *x;
    for _ in 0..2 {
        let d = [x[1], (f - k * x[0] - c * x[1]) / m];
        x = [x[0] + h * d[0], x[1] + h * d[1]];
    }
    x
}

fn unicycle_rhs(x: &[f64; 3], u: &[f64; 2]) -> [f64; 3] {
    [u[0] * x[2].cos(), u[0] * x[2].sin(), u[1]]
}

pub(crate) fn unicycle(x: &[f64; 3], u: &[f64; 2]) -> [f64; 3] {
    mpc_tests::rk4(|x| unicycle_rhs(x, u), x, 0.1, 2)
}

fn rate_limited(x: &[f64; 2], q: &[f64; 2]) -> [f64; 2] {
    let dt = 0.1;
    [
        x[0] + dt * (-0.5 * x[0] + 0.2 * x[1] + q[0]),
        x[1] + dt * (0.3 * x[0] - 0.4 * x[1] + q[1]),
    ]
}

fn close(a: &[f64], b: &[f64]) -> bool {
    a.iter()
        .zip(b)
        .all(|(x, y)| (x - y).abs() <= 1e-12 * y.abs().max(1.0))
}

proptest! {
    #![proptest_config(config::cases(300))]

    /// Each instance's parsed equations equal its hand-written model on random points.
    #[test]
    fn parsed_models_match_the_hand_written_ones(
        x in prop::array::uniform3(-3.0..3.0f64),
        u in prop::array::uniform2(-2.0..2.0f64),
    ) {
        let x2 = [x[0], x[1]];
        prop_assert!(close(&DoubleIntegrator::step(&x2, &[u[0]], &[]), &double_integrator(&x2, u[0])));
        prop_assert!(close(&MassSpring::step(&x2, &[u[0]], &[1.0, 1.0]), &mass_spring(&x2, u[0])));
        prop_assert!(close(&MassSpring::outputs(&x2, &[u[0]], &[1.0, 1.0]), &[2.0 * x[0]]));
        prop_assert!(close(&Unicycle::step(&x, &u, &[]), &unicycle(&x, &u)));
        let (px, py) = (x[0] + 0.2 * x[2].cos(), x[1] + 0.2 * x[2].sin());
        prop_assert!(close(&Unicycle::outputs(&x, &u, &[]), &[px, py]));
        prop_assert!(close(&RateLimited::step(&x2, &u, &[0.1]), &rate_limited(&x2, &u)));
    }
}

#[test]
fn double_integrator_agrees_with_the_witness() {
    let mut c = Box::new(DoubleIntegrator::new());
    let strategy = (
        in_box(vec![-1.0, -0.5], vec![1.0, 0.5]),
        reference_rows(20, vec![-1.0, -0.2], vec![1.0, 0.2]),
        -0.3..0.3f64,
        prop::collection::vec(-1.0..1.0f64, 4),
    )
        .prop_map(|(state, track, uref, moves)| Case {
            start_states: Vec::new(),
            state,
            track,
            input_reference: vec![uref],
            previous_input: vec![0.0],
            params: vec![],
            start_moves: moves.into_iter().map(|m| vec![m]).collect(),
            arrays: vec![],
        });
    let t = agree(200, strategy, &mut *c);
    t.assert_shares(&[Active::Input]);
}

/// The mass anywhere near rest, targets within 1 m, force and speed limits drawn.
pub(crate) fn mass_spring_cases() -> impl Strategy<Value = Case> {
    (
        in_box(vec![-1.0, -1.0], vec![1.0, 1.0]),
        reference_rows(15, vec![-1.0], vec![1.0]),
        in_box(vec![0.5, 0.2], vec![3.0, 1.5]),
        -1.0..1.0f64,
        prop::collection::vec(-1.0..1.0f64, 3),
    )
        .prop_map(|(state, track, params, uprev, moves)| Case {
            start_states: Vec::new(),
            state,
            track,
            input_reference: vec![0.0],
            previous_input: vec![uprev * params[0]],
            start_moves: moves.into_iter().map(|m| vec![m * params[0]]).collect(),
            params,
            arrays: vec![],
        })
}

#[test]
fn mass_spring_agrees_with_the_witness() {
    let mut c = Box::new(MassSpring::new());
    let t = agree(200, mass_spring_cases(), &mut *c);
    t.assert_shares(&[Active::Soft, Active::Input]);
}

/// A unicycle near the origin and a reference moving along a line at a random speed.
pub(crate) fn unicycle_cases() -> impl Strategy<Value = Case> {
    (
        in_box(vec![-0.3, -0.3, -0.5], vec![0.3, 0.3, 0.5]),
        (0.05..0.9f64, -0.6..0.6f64, -0.3..0.3f64),
        in_box(vec![0.0, -0.5], vec![0.5, 0.5]),
        prop::collection::vec(in_box(vec![0.0, -1.5], vec![1.0, 1.5]), 3),
    )
        .prop_map(
            |(state, (speed, heading, offset), uprev, start_moves)| Case {
                start_states: Vec::new(),
                state,
                track: (1..=15)
                    .map(|k| {
                        let s = speed * 0.1 * k as f64;
                        vec![s * heading.cos(), offset + s * heading.sin(), heading]
                    })
                    .collect(),
                input_reference: vec![0.0, 0.0],
                previous_input: uprev,
                params: vec![],
                start_moves,
                arrays: vec![],
            },
        )
}

/// `case` tracking the position alone: its reference rows cut to `(x, y)`.
pub(crate) fn position_only(mut case: Case) -> Case {
    for row in &mut case.track {
        row.truncate(2);
    }
    case
}

/// [`unicycle_cases`] with four start moves, for `control = [1, 2, 4, 8]`.
pub(crate) fn four_move_unicycle_cases() -> impl Strategy<Value = Case> {
    unicycle_cases().prop_map(|mut case| {
        case.start_moves.push(case.start_moves[2].clone());
        case
    })
}

#[test]
fn unicycle_agrees_with_the_witness() {
    let mut c = Box::new(Unicycle::new());
    let t = agree(200, unicycle_cases(), &mut *c);
    t.assert_shares(&[Active::Input]);
}

/// Explicit blocks (`control = [1, 2, 4, 8]`), unrolled and looped, with input weights per
/// stage and increments between moves only (weights and bounds): each stage applies its
/// block's move, in the generated condensing and in the witness's blocking rows.
#[test]
fn blocked_unicycles_agree_with_the_witness() {
    assert_eq!(
        <UnicycleBlocked as Model>::DESCRIPTION.blocks,
        &[1, 2, 4, 8]
    );
    // The predicted states are the hand-written model under each move held for its block.
    let mut c = Box::new(UnicycleBlocked::new());
    let reference = UnicycleBlockedReference::constant([2.0, 0.2, 0.1]);
    let state = UnicycleBlockedState {
        x: 0.0,
        y: 0.0,
        theta: 0.1,
    };
    let step = c.solve(&state, &reference, &Default::default()).unwrap();
    // From standing (the previous input 0), the first move leaves the previous input by
    // more than the increment bound allows between moves, and the later moves do not.
    let v: Vec<f64> = step.moves.iter().map(|m| m.v).collect();
    assert!(v[0] > 0.6, "first move {v:?}");
    assert!(
        v.windows(2).all(|p| (p[1] - p[0]).abs() <= 0.6 + 1e-9),
        "{v:?}"
    );
    let mut x = state.to_array();
    for (k, m) in [0, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3, 3, 3, 3, 3]
        .into_iter()
        .enumerate()
    {
        x = unicycle(&x, &step.moves[m].to_array());
        assert!(close(&step.states[k].to_array(), &x), "stage {}", k + 1);
    }
    for t in [
        agree(
            100,
            four_move_unicycle_cases(),
            &mut *Box::new(UnicycleBlocked::new()),
        ),
        agree(
            100,
            four_move_unicycle_cases(),
            &mut *Box::new(UnicycleBlockedLooped::new()),
        ),
    ] {
        t.assert_shares(&[Active::Input, Active::Rate]);
    }
}

#[test]
fn rate_limited_agrees_with_the_witness() {
    let mut c = Box::new(RateLimited::new());
    let strategy = (
        in_box(vec![1.0, 1.0], vec![2.0, 2.0]),
        reference_rows(12, vec![1.0, 1.0], vec![2.0, 2.0]),
        0.05..2.0f64,
        in_box(vec![0.0, 0.0], vec![2.0, 2.0]),
        prop::collection::vec(in_box(vec![0.0, 0.0], vec![2.0, 2.0]), 4),
    )
        .prop_map(|(state, track, dq, uprev, start_moves)| Case {
            start_states: Vec::new(),
            state,
            track,
            input_reference: vec![0.0, 0.0],
            previous_input: uprev,
            params: vec![dq],
            start_moves,
            arrays: vec![],
        });
    let t = agree(200, strategy, &mut *c);
    assert!(
        t.rate_active * 2 >= t.cases,
        "increment bounds active in too few cases"
    );
    t.assert_shares(&[]);
}

/// The largest gap between two vectors, relative to `max(1, |y_i|)`.
pub(crate) fn relative_gap(x: &[f64], y: &[f64]) -> f64 {
    x.iter()
        .zip(y)
        .fold(0.0f64, |m, (p, q)| m.max((p - q).abs() / q.abs().max(1.0)))
}

proptest! {
    #![proptest_config(config::cases(200))]

    /// The unrolled and the looped condensing build the same QP and the same answer.
    #[test]
    fn looped_and_unrolled_agree(case in unicycle_cases()) {
        let (mut a, mut b) = (Unicycle::new(), UnicycleLooped::new());
        prop_assert!(Unicycle::UNROLLED && !UnicycleLooped::UNROLLED);
        let (za, zb) = (solve(&mut a, &case).unwrap(), solve(&mut b, &case).unwrap());
        prop_assert!(same_qp(a.qp(), b.qp()));
        prop_assert!(relative_gap(&za, &zb) <= 1e-12, "{za:?} vs {zb:?}");
    }
}

/// Whether two QPs agree to 1e-12 (`H`, `g`, rows and their sides).
pub(crate) fn same_qp<const N: usize, const M: usize>(
    a: &mpc_runtime::qp::QpProblem<f64, N, M>,
    b: &mpc_runtime::qp::QpProblem<f64, N, M>,
) -> bool {
    let finite = |v: &[f64]| {
        v.iter()
            .map(|x| if x.is_finite() { *x } else { 0.0 })
            .collect::<Vec<_>>()
    };
    relative_gap(a.h.as_flattened(), b.h.as_flattened()) <= 1e-12
        && relative_gap(&a.g, &b.g) <= 1e-12
        && relative_gap(a.a.as_flattened(), b.a.as_flattened()) <= 1e-12
        && relative_gap(&finite(&a.lba), &finite(&b.lba)) <= 1e-12
        && relative_gap(&finite(&a.uba), &finite(&b.uba)) <= 1e-12
        && a.lb == b.lb
        && a.ub == b.ub
}
