//! The long-horizon issue's instances on their sequences: the ASR tracker without its soft
//! state limits, blocked (`control = 2`, the paper's) and unblocked (`control = 20`, 80
//! moves), each replaying the recorded periods of A and B and the line run from its own warm
//! starts, every step against the witness.

use mpc_generated::asr_tracker_rti::{AsrTrackerBlocked, AsrTrackerUnblocked};
use mpc_runtime::mpc::{Controller, Model};
use mpc_runtime::reference::mpc::{StepData, solve as witness};
use mpc_runtime::reference::qp::ReferenceStatus;
use mpc_tests::asr::{line_run, tracker_periods};
use mpc_tests::replay::{solve_step, warm_started};

/// Every step of `steps` solved by `c` agrees with the witness to 1e-6 relative to
/// `max(1, |z|)`; returns the worst gap and the steps whose first move the input box holds.
fn agree_on<C: Model + Controller<f64>>(c: &mut C, steps: &[StepData]) -> (f64, usize) {
    let d = C::DESCRIPTION;
    let mut z = vec![0.0; d.inputs.len() * d.control + d.slacks()];
    let (mut worst, mut saturated) = (0.0f64, 0);
    for (k, step) in steps.iter().enumerate() {
        solve_step(c, step, &mut z).unwrap_or_else(|e| panic!("{}: step {k}: {e}", d.name));
        let w = witness::<C>(step);
        assert_eq!(w.status, ReferenceStatus::Solved, "{}: step {k}", d.name);
        let gap = mpc_tests::relative_gap(&z, &w.z);
        assert!(gap <= 1e-6, "{}: step {k}: gap {gap:e}", d.name);
        worst = worst.max(gap);
        saturated += usize::from(z[..4].iter().any(|f| f.abs() >= 3.0 - 1e-9));
    }
    (worst, saturated)
}

#[test]
fn trackers_without_soft_limits_agree_with_the_witness_on_their_sequences() {
    let periods = tracker_periods();
    assert_eq!(periods.len(), 600);
    let line = line_run(&mut *Box::new(AsrTrackerUnblocked::new()), 300).expect("the loop runs");
    let mut blocked = Box::new(AsrTrackerBlocked::new());
    let mut unblocked = Box::new(AsrTrackerUnblocked::new());
    for (name, steps) in [("periods of A and B", &periods), ("line run", &line)] {
        let own = warm_started(&mut *blocked, steps).expect("the blocked tracker solves");
        let (gap, saturated) = agree_on(&mut *blocked, &own);
        eprintln!(
            "AsrTrackerBlocked, {name}: worst gap {gap:.1e}, first move saturated in {saturated}"
        );
        let own = warm_started(&mut *unblocked, steps).expect("the unblocked tracker solves");
        let (gap, saturated) = agree_on(&mut *unblocked, &own);
        eprintln!(
            "AsrTrackerUnblocked, {name}: worst gap {gap:.1e}, first move saturated in {saturated}"
        );
        if name == "line run" {
            assert!(
                saturated >= 30,
                "the thrusters saturate on the line run: {saturated}"
            );
        }
    }
}

/// Every step of `steps` (from `a`'s own start moves) solved by `a` and by `b` at the same
/// linearisation point, within 1e-6 of each other; returns the worst gap.
fn paths_agree<A, B>(a: &mut A, b: &mut B, steps: &[StepData]) -> f64
where
    A: Model + Controller<f64>,
    B: Model + Controller<f64>,
{
    let d = A::DESCRIPTION;
    let mut za = vec![0.0; d.inputs.len() * d.control + d.slacks()];
    let mut zb = za.clone();
    let own = warm_started(a, steps).expect("the tracker solves");
    let mut worst = 0.0f64;
    for (k, step) in own.iter().enumerate() {
        solve_step(a, step, &mut za).expect("the stage-wise tracker solves");
        solve_step(b, step, &mut zb).expect("the dense tracker solves");
        let gap = mpc_tests::relative_gap(&za, &zb);
        assert!(gap <= 1e-6, "{}: step {k}: gap {gap:e}", d.name);
        worst = worst.max(gap);
    }
    worst
}

/// The unblocked tracker's stage-wise condensing (its default at 80 moves) against its
/// dense condensing at the same linearisation point, on every step of both sequences. (The
/// stage-wise path with bounds on states is checked against the witness on every step, in
/// `stagewise_trackers_with_state_bounds_agree_with_the_witness`.)
#[test]
fn the_stagewise_tracker_agrees_with_the_dense_one_step_by_step() {
    use mpc_generated::asr_tracker_rti::AsrTrackerUnblockedDense;
    let line = line_run(&mut *Box::new(AsrTrackerUnblocked::new()), 300).expect("the loop runs");
    for (name, steps) in [
        ("periods of A and B", tracker_periods()),
        ("line run", line),
    ] {
        let gap = paths_agree(
            &mut *Box::new(AsrTrackerUnblocked::new()),
            &mut *Box::new(AsrTrackerUnblockedDense::new()),
            &steps,
        );
        eprintln!("stage-wise against dense, {name}: worst gap {gap:.1e}");
    }
}

/// The steps of `steps` whose answer by `c` differs (by more than 1e-6 relative) from the
/// tracker's without state limits at the same start: where the limits bind.
fn binding<C: Model + Controller<f64>>(c: &mut C, steps: &[StepData]) -> usize {
    let d = C::DESCRIPTION;
    let mut free = Box::new(AsrTrackerUnblocked::new());
    let mut z = vec![0.0; d.inputs.len() * d.control + d.slacks()];
    let mut zf = vec![0.0; 80];
    steps
        .iter()
        .filter(|step| {
            solve_step(c, step, &mut z).expect("the tracker solves");
            solve_step(&mut *free, step, &mut zf).expect("the free tracker solves");
            mpc_tests::relative_gap(&z[..80], &zf) > 1e-6
        })
        .count()
}

/// The stage-wise path with bounds on states: the unblocked tracker with its soft state
/// limits (`AsrTrackerSoft20`), with the limits weighed lightly enough to give and each of
/// the speed's sides one slack over the horizon (`AsrTrackerPerHorizon20`), and with the
/// limits hard (`AsrTrackerHard20`), against the witness on every step of both sequences,
/// from their own warm starts; on the line run the limits bind, and the light ones give.
#[test]
fn stagewise_trackers_with_state_bounds_agree_with_the_witness() {
    use mpc_generated::asr_tracker_rti::{
        AsrTrackerHard20, AsrTrackerPerHorizon20, AsrTrackerSoft20,
    };
    let line = line_run(&mut *Box::new(AsrTrackerUnblocked::new()), 300).expect("the loop runs");
    for (name, steps) in [
        ("periods of A and B", tracker_periods()),
        ("line run", line),
    ] {
        let mut soft = Box::new(AsrTrackerSoft20::new());
        let own = warm_started(&mut *soft, &steps).expect("the soft tracker solves");
        let (gap, _) = agree_on(&mut *soft, &own);
        let bind = binding(&mut *soft, &own);
        eprintln!("AsrTrackerSoft20, {name}: worst gap {gap:.1e}, limits binding in {bind}");
        let mut hard = Box::new(AsrTrackerHard20::new());
        let own = warm_started(&mut *hard, &steps).expect("the hard tracker solves");
        let (gap, _) = agree_on(&mut *hard, &own);
        let bind_hard = binding(&mut *hard, &own);
        eprintln!("AsrTrackerHard20, {name}: worst gap {gap:.1e}, limits binding in {bind_hard}");
        let mut shared = Box::new(AsrTrackerPerHorizon20::new());
        let own = warm_started(&mut *shared, &steps).expect("the per-horizon tracker solves");
        let (gap, _) = agree_on(&mut *shared, &own);
        let bind_shared = binding(&mut *shared, &own);
        let d = <AsrTrackerPerHorizon20 as Model>::DESCRIPTION;
        let mut z = vec![0.0; d.inputs.len() * d.control + d.slacks()];
        let giving = own
            .iter()
            .filter(|step| {
                solve_step(&mut *shared, step, &mut z).expect("the per-horizon tracker solves");
                z[80..].iter().any(|s| *s > 1e-9)
            })
            .count();
        eprintln!(
            "AsrTrackerPerHorizon20, {name}: worst gap {gap:.1e}, limits binding in \
             {bind_shared}, a slack above zero in {giving}"
        );
        if name == "line run" {
            assert!(
                bind >= 30 && bind_hard >= 30,
                "the limits bind: {bind}, {bind_hard}"
            );
            assert!(giving >= 30, "the light limits give in only {giving} steps");
        }
    }
}

/// Random OCP QPs, 40 stages of 4 states and 2 inputs in a box (80 moves): the condensed QP
/// from the stages, solved by the dense solver from the Riccati factor, from its own
/// factorisation and warm along the sequence, agrees with Clarabel on the same QP.
#[test]
fn stagewise_ocp_qps_agree_with_the_dense_solver_and_clarabel() {
    use mpc_runtime::qp::{DenseQpSolver, QpFactor, QpProblem, QpStatus, Start};
    use mpc_runtime::reference::qp::{DenseQpData, solve as clarabel};
    use mpc_runtime::stagewise::LqStages;
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};
    const NS: usize = 40;
    const N: usize = 2 * NS;
    let mut rng = StdRng::seed_from_u64(18);
    let mut stages = Box::new(LqStages::<f64, 4, 2, NS>::default());
    let mut qp = Box::new(QpProblem::<f64, N, 0>::unconstrained());
    let mut factor = Box::new(QpFactor::<f64, N>::zeros());
    let mut from_riccati = Box::new(DenseQpSolver::<f64, N, 0>::default());
    let mut from_own = Box::new(DenseQpSolver::<f64, N, 0>::default());
    let (mut worst, mut active) = (0.0f64, 0);
    for case in 0..30 {
        // A lightly damped oscillator pair, discretised roughly, drifting from case to case,
        // some of it unstable; the first two states tracked, the inputs weighed lightly.
        let drift = 0.02 * f64::from(case);
        for k in 0..NS {
            let w = 0.3 + 0.1 * rng.random::<f64>() + drift;
            stages.a[k] = [
                [1.0, 0.1, 0.0, 0.0],
                [-w, 1.0 - 0.01, 0.05, 0.0],
                [0.0, 0.0, 1.0, 0.1],
                [0.05, 0.0, -w, 1.0 + 0.01],
            ];
            stages.b[k] = [[0.0, 0.0], [0.1, 0.0], [0.0, 0.0], [0.02, 0.1]];
            stages.q[k] = [[0.0; 4]; 4];
            stages.q[k][0][0] = 20.0;
            stages.q[k][2][2] = 10.0 + 5.0 * rng.random::<f64>();
            stages.s[k] = [[0.0; 2]; 4];
            stages.s[k][1][0] = 0.05 * rng.random::<f64>();
            stages.r[k] = [[0.02, 0.0], [0.0, 0.02]];
            stages.qv[k] = core::array::from_fn(|_| 4.0 * rng.random::<f64>() - 2.0);
            stages.rv[k] = [0.0, 0.0];
        }
        stages.condense(&mut qp.h, &mut qp.g);
        qp.lb = [-1.0; N];
        qp.ub = [1.0; N];
        stages
            .factor(&qp.h, &mut factor)
            .expect("a convex horizon factorises");
        let a = *from_riccati.solve_factored(&qp, &factor, Start::Previous);
        let b = *from_own.solve(&qp, Start::Cold);
        let w = clarabel(&DenseQpData::from(&*qp));
        assert_eq!(a.status, QpStatus::Solved, "case {case}");
        assert_eq!(b.status, QpStatus::Solved, "case {case}");
        assert_eq!(w.status, ReferenceStatus::Solved, "case {case}");
        let dense_gap = mpc_tests::relative_gap(&a.z, &b.z);
        assert!(
            dense_gap <= 1e-9,
            "case {case}: {dense_gap:e} from the dense"
        );
        let gap = mpc_tests::relative_gap(&a.z, &w.z);
        assert!(gap <= 1e-6, "case {case}: {gap:e} from Clarabel");
        worst = worst.max(gap);
        active += usize::from(a.y_bounds.iter().filter(|y| **y != 0.0).count() >= 2);
    }
    eprintln!(
        "stage-wise OCP QPs: worst gap to Clarabel {worst:.1e}, {active} of 30 with bounds active"
    );
    assert!(
        active >= 15,
        "only {active} of 30 with two or more bounds active"
    );
}
