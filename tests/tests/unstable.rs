//! The unstable-plants issue's cart-pole, declared as a new user did, in closed loop: 200
//! steps (10 s) from `(0, 0, 0.3, 0)` with the controller's own model as the plant. "Settles"
//! means every state within 1e-3 of zero over the last 2 s. What each declaration does is
//! measured and printed (README's table); what holds of every run is asserted: the status
//! never claims more than happened (a real-time iteration is `OneIteration`, a `Converged`
//! step is optimal for the witness), and SQP at 30 stages and 5 moves settles.

use std::collections::BTreeMap;

use mpc_generated::inverted_pendulum::*;
use mpc_runtime::mpc::{Controller, Model, Status};
use mpc_runtime::reference::mpc::{discrete_step, feedback_gain, kkt_residual, solve as witness};

use crate::controllers::{Case, solve_warm};

/// A run's length and its last part, which must stay within [`SETTLED`] (s).
const RUN: f64 = 10.0;
const LAST: f64 = 2.0;
const SETTLED: f64 = 1e-3;
/// The cart-pole's sample time (s).
const CART_POLE_DT: f64 = 0.05;

/// What a closed loop did.
#[derive(Debug)]
struct LoopReport {
    name: &'static str,
    /// Steps of the run.
    steps: usize,
    /// The largest `|x_i|` over the last [`LAST`] steps.
    last_max: f64,
    /// The time (s) from which every state stays within [`SETTLED`] to the end, if any.
    settling_time: Option<f64>,
    final_state: Vec<f64>,
    /// The states after each step.
    trajectory: Vec<Vec<f64>>,
    /// How the steps ended (`Err` counted by its kind).
    statuses: BTreeMap<String, usize>,
    /// SQP iterations per step.
    iterations: Vec<usize>,
    /// The witness's KKT residual at the worst step that said `Converged`.
    worst_converged_kkt: f64,
    /// With the linearisation points given, the largest gap to the witness's QP answer
    /// (relative to `max(1, |z|)`) over the steps that answered.
    worst_witness_gap: f64,
}

impl LoopReport {
    fn settled(&self) -> bool {
        self.last_max <= SETTLED
    }

    fn count(&self, status: &str) -> usize {
        self.statuses.get(status).copied().unwrap_or(0)
    }
}

/// A controller's linearisation point for its next solve: its start moves and the states it
/// keeps (multiple shooting).
type Kept<C> = dyn Fn(&C) -> (Vec<Vec<f64>>, Vec<Vec<f64>>);

/// [`RUN`] seconds of `c` from the start, each step's first move applied to the
/// controller's own model; a failed step applies no force.
fn closed_loop<C: Model + Controller<f64>>(c: &mut C) -> LoopReport {
    closed_loop_checked(c, None)
}

/// The start: the pole 0.3 rad off upright, at rest.
const START: [f64; 4] = [0.0, 0.0, 0.3, 0.0];

/// [`closed_loop`], each answer compared with the witness's QP at the linearisation point
/// `kept` gives.
fn closed_loop_checked<C: Model + Controller<f64>>(
    c: &mut C,
    kept: Option<&Kept<C>>,
) -> LoopReport {
    closed_loop_from(c, &START, CART_POLE_DT, kept)
}

/// [`closed_loop_checked`] from `start`, for a model of sample time `dt`.
fn closed_loop_from<C: Model + Controller<f64>>(
    c: &mut C,
    start: &[f64],
    dt: f64,
    kept: Option<&Kept<C>>,
) -> LoopReport {
    let d = C::DESCRIPTION;
    let (steps, last) = ((RUN / dt).round() as usize, (LAST / dt).round() as usize);
    let mut x = start.to_vec();
    let mut previous = vec![0.0];
    let mut report = LoopReport {
        name: d.name,
        steps,
        last_max: 0.0,
        settling_time: None,
        final_state: Vec::new(),
        trajectory: Vec::new(),
        statuses: BTreeMap::new(),
        iterations: Vec::new(),
        worst_converged_kkt: 0.0,
        worst_witness_gap: 0.0,
    };
    for k in 0..steps {
        let (start_moves, start_states) = match kept {
            Some(kept) => kept(c),
            None => (vec![vec![0.0]; d.control], Vec::new()),
        };
        let case = Case {
            start_states,
            state: x.clone(),
            track: vec![vec![0.0; d.reference.len()]; d.prediction],
            input_reference: vec![0.0],
            previous_input: previous.clone(),
            params: vec![],
            start_moves,
            arrays: vec![],
        };
        let u = match solve_warm(c, &case) {
            Ok((z, outcome)) => {
                *report
                    .statuses
                    .entry(format!("{:?}", outcome.status))
                    .or_default() += 1;
                report.iterations.push(outcome.iterations);
                if kept.is_some() {
                    let w = witness::<C>(&case.data());
                    let gap = mpc_tests::relative_gap(&z, &w.z);
                    report.worst_witness_gap = report.worst_witness_gap.max(gap);
                }
                if outcome.status == Status::Converged {
                    let moves: Vec<Vec<f64>> = (0..d.control).map(|j| vec![z[j]]).collect();
                    let kkt = kkt_residual::<C>(&case.data(), &moves);
                    report.worst_converged_kkt = report.worst_converged_kkt.max(kkt);
                }
                let mut u = [0.0];
                c.input_flat(&mut u).expect("one input");
                u[0]
            }
            Err(e) => {
                *report.statuses.entry(format!("Err({e:?})")).or_default() += 1;
                0.0
            }
        };
        x = discrete_step::<C>(&x, &[u], &[]);
        previous = vec![u];
        report.trajectory.push(x.clone());
        let within = x.iter().all(|v| v.abs() <= SETTLED);
        report.settling_time = match (within, report.settling_time) {
            (true, None) => Some((k + 1) as f64 * dt),
            (true, kept) => kept,
            (false, _) => None,
        };
        if k >= steps - last {
            report.last_max = x.iter().fold(report.last_max, |m, v| m.max(v.abs()));
        }
    }
    report.final_state = x;
    let mut its = report.iterations.clone();
    its.sort_unstable();
    eprintln!(
        "{}: settles {} (last 2 s within {:.1e}, within {SETTLED:.0e} from {}), final state {:.3?}, statuses {:?}, iterations median {} max {}, worst witness KKT where Converged {:.1e}, worst gap to the witness's QP {:.1e}",
        report.name,
        if report.settled() { "yes" } else { "no" },
        report.last_max,
        report
            .settling_time
            .map_or("never".to_string(), |t| format!("{t:.2} s")),
        report.final_state,
        report.statuses,
        its.get(its.len() / 2).copied().unwrap_or(0),
        its.last().copied().unwrap_or(0),
        report.worst_converged_kkt,
        report.worst_witness_gap
    );
    report
}

/// A real-time iteration says so at every step, whatever the loop does.
fn assert_one_iteration(r: &LoopReport) {
    assert_eq!(
        r.count("OneIteration"),
        r.steps,
        "{}: {:?}",
        r.name,
        r.statuses
    );
}

/// A `Converged` step is optimal for the witness (its KKT residual, primal feasibility
/// included, at most 1e-6).
fn assert_converged_is_optimal(r: &LoopReport) {
    assert!(
        r.worst_converged_kkt <= 1e-6,
        "{}: a Converged step has witness KKT residual {:e}",
        r.name,
        r.worst_converged_kkt
    );
}

/// The real-time iteration, at 30 stages with 5 moves (from the shifted moves or the
/// previous ones) and with 30, and at 50 and 100 stages with 5: whether the loop settles or
/// not (printed), its status says at each step that it made one iteration.
#[test]
fn real_time_iterations_say_so() {
    for r in [
        closed_loop(&mut *Box::new(InvertedPendulum::new())),
        closed_loop(&mut *Box::new(InvertedPendulumPrevious::new())),
        closed_loop(&mut *Box::new(InvertedPendulumUnblocked::new())),
        closed_loop(&mut *Box::new(InvertedPendulum50::new())),
        closed_loop(&mut *Box::new(InvertedPendulum100::new())),
    ] {
        assert_one_iteration(&r);
    }
}

/// SQP at 30 stages and 5 moves settles, each `Converged` step optimal for the witness.
#[test]
fn sqp_at_30_stages_settles() {
    let r = closed_loop(&mut *Box::new(InvertedPendulumSqp::new()));
    assert_converged_is_optimal(&r);
    assert!(r.settled(), "{r:?}");
}

/// SQP with 5 moves over 50 (at `tol = 1e-10`) and 100 stages, and over 50 in growing blocks
/// `[1, 2, 4, 8, 35]`: each `Converged` step is optimal for the witness, whatever the loop
/// does (printed: the converged problem itself lets the cart drift, the last move held for
/// 46, 96 and 35 stages).
#[test]
fn sqp_at_long_blocked_horizons_says_what_it_solved() {
    for r in [
        closed_loop(&mut *Box::new(InvertedPendulumSqp50::new())),
        closed_loop(&mut *Box::new(InvertedPendulumSqp100::new())),
        closed_loop(&mut *Box::new(InvertedPendulumSqpGrowing50::new())),
    ] {
        assert_converged_is_optimal(&r);
    }
}

/// SQP with multiple shooting (full steps in the moves and the kept states) at 30 stages
/// and 5 moves settles, as single shooting does; at 100 stages (printed: what the loop does)
/// and at 30, each `Converged` step is optimal for the witness, and no step claims more:
/// every answer's states are its moves' simulation unless it converged.
#[test]
fn multiple_shooting_sqp_settles_at_30_stages() {
    let r30 = closed_loop(&mut *Box::new(InvertedPendulumSqpMultiple::new()));
    let r100 = closed_loop(&mut *Box::new(InvertedPendulumSqpMultiple100::new()));
    for r in [&r30, &r100] {
        assert_converged_is_optimal(r);
    }
    assert!(r30.settled(), "{r30:?}");
}

/// The start moves and kept states of a cart-pole of multiple shooting, as the witness
/// takes them.
macro_rules! kept {
    ($c:ty) => {
        &|c: &$c| {
            let moves = c.start_moves().iter().map(|m| vec![m.f]).collect();
            let states = c.start_states().map_or(Vec::new(), |s| {
                s.iter().map(|x| x.to_array().to_vec()).collect()
            });
            (moves, states)
        }
    };
}

/// Multiple shooting, the real-time iteration at 30, 50 and 100 stages with 5 moves (and at
/// 50 in growing blocks `[1, 2, 4, 8, 35]`): every
/// answer is the witness's QP at the same states and moves, and says it made one iteration
/// (what the loops do is printed: at 30 stages it comes close to settling; at 50 and 100 the
/// QP's prediction of the held last move, kept as the next states, runs away and the solves
/// fail).
#[test]
fn multiple_shooting_real_time_iterations_say_so() {
    for r in [
        closed_loop_checked(
            &mut *Box::new(InvertedPendulumMultiple::new()),
            Some(kept!(InvertedPendulumMultiple)),
        ),
        closed_loop_checked(
            &mut *Box::new(InvertedPendulumMultiple50::new()),
            Some(kept!(InvertedPendulumMultiple50)),
        ),
        closed_loop_checked(
            &mut *Box::new(InvertedPendulumMultiple100::new()),
            Some(kept!(InvertedPendulumMultiple100)),
        ),
        closed_loop_checked(
            &mut *Box::new(InvertedPendulumMultipleGrowing50::new()),
            Some(kept!(InvertedPendulumMultipleGrowing50)),
        ),
    ] {
        let errors: usize = (r.statuses.iter())
            .filter(|(s, _)| s.starts_with("Err"))
            .map(|(_, n)| n)
            .sum();
        assert_eq!(
            r.count("OneIteration") + errors,
            r.steps,
            "{}: {:?}",
            r.name,
            r.statuses
        );
        assert!(
            r.worst_witness_gap <= 1e-6,
            "{}: gap {:e}",
            r.name,
            r.worst_witness_gap
        );
    }
}

/// The start moves of a cart-pole of single shooting, as the witness takes them.
macro_rules! start_moves {
    ($c:ty) => {
        &|c: &$c| {
            (
                c.start_moves().iter().map(|m| vec![m.f]).collect(),
                Vec::new(),
            )
        }
    };
}

/// The gain the macro computed for `feedback lqr` is the witness's own (from its Riccati
/// recursion on dual-number Jacobians), and a step applies it: `input` (and
/// `Controller::input_flat`) is `K x + v` within the bounds.
#[test]
fn the_feedback_is_the_lqr_gain_and_is_applied() {
    let k = feedback_gain::<InvertedPendulumFeedback>(&[]).expect("a feedback");
    let gain = InvertedPendulumFeedback::FEEDBACK_GAIN;
    for j in 0..4 {
        let rel = (gain[0][j] - k[(0, j)]).abs() / k[(0, j)].abs().max(1.0);
        assert!(
            rel <= 1e-9,
            "K[{j}]: macro {} witness {}",
            gain[0][j],
            k[(0, j)]
        );
    }
    let mut c = InvertedPendulumFeedback::new();
    for theta in [0.01, 0.05, 0.3] {
        let x = [0.1, -0.2, theta, 0.1];
        let state = InvertedPendulumFeedbackState::from_array(x);
        let step = c
            .solve(&state, &Default::default(), &Default::default())
            .expect("a step");
        let v = step.moves[0].f;
        let u = v + (0..4).map(|j| gain[0][j] * x[j]).sum::<f64>();
        assert_eq!(step.input.f, u.clamp(-10.0, 10.0), "theta {theta}");
        assert!(step.input.f.abs() <= 10.0);
        let mut flat = [f64::NAN];
        c.input_flat(&mut flat).expect("one input");
        assert_eq!(
            flat[0], step.input.f,
            "what code for any controller applies"
        );
    }
}

/// A pre-stabilising feedback `u = K x + v` (`feedback lqr`, the moves its corrections) with
/// 5 moves, the real-time iteration: at 30 and 50 stages the cart-pole settles; every
/// answer is the witness's QP (the same feedback, its own gain, the input bounds rows in the
/// states and moves) at the same moves, and says it made one iteration. At 100 stages (what
/// it does is printed and asserted below).
#[test]
fn pre_stabilised_real_time_iterations_settle() {
    let runs = [
        closed_loop_checked(
            &mut *Box::new(InvertedPendulumFeedback::new()),
            Some(start_moves!(InvertedPendulumFeedback)),
        ),
        closed_loop_checked(
            &mut *Box::new(InvertedPendulumFeedback50::new()),
            Some(start_moves!(InvertedPendulumFeedback50)),
        ),
        closed_loop_checked(
            &mut *Box::new(InvertedPendulumFeedback100::new()),
            Some(start_moves!(InvertedPendulumFeedback100)),
        ),
    ];
    for r in &runs {
        assert_one_iteration(r);
        assert!(
            r.worst_witness_gap <= 1e-6,
            "{}: gap {:e}",
            r.name,
            r.worst_witness_gap
        );
    }
    for r in &runs[..2] {
        assert!(r.settled(), "{r:?}");
    }
}

/// SQP with the feedback at 100 stages and 5 moves: each `Converged` step optimal for the
/// witness (printed: what the loop does).
#[test]
fn pre_stabilised_sqp_at_100_stages() {
    let r = closed_loop(&mut *Box::new(InvertedPendulumFeedbackSqp100::new()));
    assert_converged_is_optimal(&r);
}

/// A swing-up from hanging at rest, `(0, 0, pi, 0)`, under `sqp(max_iter = 100, tol = 1e-6)`
/// over 30 stages (1.5 s) of 30 moves. Success: the pole is up (within 0.05 rad of upright,
/// turning at most 0.5 rad/s) by 5 s and stays up to the end of the 10 s, and the loop is back
/// at rest, every state within 1e-2 over the last 2 s; each `Converged` step optimal for the
/// witness (printed: how far the cart swings out, when every state comes within 1e-3).
#[test]
fn sqp_swings_the_pole_up() {
    let start = [0.0, 0.0, std::f64::consts::PI, 0.0];
    let swing_up = &mut *Box::new(InvertedPendulumSwingUp::new());
    let r = closed_loop_from(swing_up, &start, CART_POLE_DT, None);
    assert_converged_is_optimal(&r);
    let up = |x: &Vec<f64>| x[2].abs() <= 0.05 && x[3].abs() <= 0.5;
    let up_from = r
        .trajectory
        .iter()
        .rposition(|x| !up(x))
        .map_or(0, |k| k + 1);
    let up_at = up_from as f64 * CART_POLE_DT;
    eprintln!("swing-up: up from {up_at:.2} s to the end");
    assert!(up_at <= 5.0, "up from {up_at} s");
    let widest = r.trajectory.iter().fold(0.0f64, |m, x| m.max(x[0].abs()));
    eprintln!("swing-up: the cart goes {widest:.2} m out");
    assert!(r.last_max <= 1e-2, "not back at rest: {}", r.last_max);
}

/// do-mpc's double inverted pendulum on a cart, both rods 0.05 rad off upright (where
/// the feedback alone asks 2.1 N of the 6), 5 moves over 50 stages of 0.04 s: its fastest mode is `lambda dt >= 0.1` (the
/// discretised model's largest eigenvalue at upright, its Jacobian by central differences). Under
/// the pre-stabilising feedback the real-time iteration settles, every answer the witness's
/// QP; without it (printed) it does not.
#[test]
fn the_double_pendulum_is_held_under_the_feedback() {
    use mpc_generated::double_pendulum::*;
    // The step's Jacobian at upright, by central differences of the model's step.
    let h = 1e-6;
    let column = |j: usize| {
        let (mut up, mut down) = ([0.0; 6], [0.0; 6]);
        (up[j], down[j]) = (h, -h);
        let (fu, fd) = (
            discrete_step::<DoublePendulum>(&up, &[0.0], &[]),
            discrete_step::<DoublePendulum>(&down, &[0.0], &[]),
        );
        (0..6)
            .map(|i| (fu[i] - fd[i]) / (2.0 * h))
            .collect::<Vec<f64>>()
    };
    let columns: Vec<Vec<f64>> = (0..6).map(column).collect();
    let a = nalgebra::DMatrix::from_fn(6, 6, |i, j| columns[j][i]);
    let largest = a
        .complex_eigenvalues()
        .iter()
        .fold(0.0f64, |m, e| m.max(e.norm()));
    let lambda_dt = largest.ln();
    eprintln!(
        "double pendulum: lambda dt = {lambda_dt:.3} (lambda = {:.2} 1/s)",
        lambda_dt / 0.04
    );
    assert!(lambda_dt >= 0.1, "lambda dt {lambda_dt}");
    let start = [0.0, 0.05, 0.05, 0.0, 0.0, 0.0];
    let plain = closed_loop_from(&mut *Box::new(DoublePendulum::new()), &start, 0.04, None);
    assert_one_iteration(&plain);
    let held = closed_loop_from(
        &mut *Box::new(DoublePendulumFeedback::new()),
        &start,
        0.04,
        Some(&|c: &DoublePendulumFeedback| {
            (
                c.start_moves().iter().map(|m| vec![m.f]).collect(),
                Vec::new(),
            )
        }),
    );
    assert_one_iteration(&held);
    assert!(
        held.worst_witness_gap <= 1e-6,
        "gap {:e}",
        held.worst_witness_gap
    );
    assert!(held.settled(), "{held:?}");
}
