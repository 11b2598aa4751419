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
