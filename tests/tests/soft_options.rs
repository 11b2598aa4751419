//! Soft-bound options. The pure exact penalty (`soft(w, l2 = 0)`): `w s` per slack with no
//! quadratic term, solved exactly (the driver's split of the soft rows after a regularised
//! QP), so each answer is Clarabel's on the pure-l1 QP to 1e-6; and it is not the default
//! `l2 = 0.01 w` answer wherever a bound gives. One slack per side for the whole horizon
//! (`soft(w, per_horizon)`): the witness's too, and the slack is the worst violation.

use std::cell::RefCell;

use mpc_generated::mass_spring::*;
use mpc_generated::soft_circle::*;
use mpc_runtime::mpc::{Model, Quantity, Soft};
use proptest::prelude::*;
use proptest::test_runner::TestRunner;

use crate::config;
use crate::controllers::{Active, agree, mass_spring_cases, relative_gap, solve};
use crate::nonlinear::{soft_circle_active, soft_circle_cases, sqp_agree};

#[test]
fn the_spec_says_each_soft_bounds_weights() {
    let soft = |d: mpc_runtime::mpc::Description| -> Vec<(Quantity, Soft)> {
        d.bounds
            .iter()
            .filter_map(|b| b.soft.map(|s| (b.quantity, s)))
            .collect()
    };
    let s = |l1, l2| Soft {
        l1,
        l2,
        per_horizon: false,
    };
    assert_eq!(
        soft(MassSpring::<f64>::DESCRIPTION),
        [
            (Quantity::State(1), s(100.0, 1.0)),
            (Quantity::Output(0), s(50.0, 0.5))
        ]
    );
    assert_eq!(
        soft(MassSpringExact::<f64>::DESCRIPTION),
        [
            (Quantity::State(1), s(5.0, 0.0)),
            (Quantity::Output(0), s(50.0, 5.0))
        ]
    );
    assert_eq!(
        soft(MassSpringRegularised::<f64>::DESCRIPTION),
        [
            (Quantity::State(1), s(5.0, 0.05)),
            (Quantity::Output(0), s(50.0, 5.0))
        ]
    );
    assert_eq!(
        soft(SoftCircleExact::<f64>::DESCRIPTION),
        [(Quantity::Output(0), s(20.0, 0.0))]
    );
    let once = Soft {
        per_horizon: true,
        ..s(5.0, 0.05)
    };
    assert_eq!(
        soft(MassSpringPerHorizon::<f64>::DESCRIPTION),
        [
            (Quantity::State(1), once),
            (Quantity::Output(0), s(50.0, 5.0))
        ]
    );
    // Two sides with one slack each, the spring's side one per stage.
    assert_eq!(MassSpringPerHorizon::<f64>::DESCRIPTION.slacks(), 2 + 15);
    assert_eq!(MassSpring::<f64>::DESCRIPTION.slacks(), 2 * 15 + 15);
}

#[test]
fn mass_spring_exact_agrees_with_the_witness() {
    let mut c = Box::new(MassSpringExact::new());
    let t = agree(200, mass_spring_cases(), &mut *c);
    t.assert_shares(&[Active::Soft, Active::Input]);
}

/// The pure penalty's answer is not the regularised one (`MassSpringRegularised`, the same
/// problem with the default l2 weight): where the speed limit gives, the moves differ by
/// more than the agreement tolerance, in at least a tenth of the cases.
#[test]
fn the_pure_penalty_is_not_a_small_l2_weight() {
    let (exact, regular) = (
        RefCell::new(Box::new(MassSpringExact::new())),
        RefCell::new(Box::new(MassSpringRegularised::new())),
    );
    let (cases, differ) = (RefCell::new(0), RefCell::new(0.0f64));
    let counted = RefCell::new(0);
    let mut runner = TestRunner::new(config::cases(200));
    runner
        .run(&mass_spring_cases(), |case| {
            let a = solve(&mut **exact.borrow_mut(), &case).expect("a soft problem solves");
            let b = solve(&mut **regular.borrow_mut(), &case).expect("a soft problem solves");
            let gap = relative_gap(&a[..3], &b[..3]);
            *cases.borrow_mut() += 1;
            *counted.borrow_mut() += usize::from(gap > 1e-6);
            let mut d = differ.borrow_mut();
            *d = d.max(gap);
            Ok(())
        })
        .unwrap();
    let (cases, counted) = (cases.into_inner(), counted.into_inner());
    eprintln!(
        "MassSpringExact against MassSpringRegularised: moves differ by more than 1e-6 in {counted} of {cases} cases, at most {:.1e}",
        differ.into_inner()
    );
    assert!(counted * 10 >= cases, "{counted} of {cases} differ");
}

#[test]
fn soft_circle_exact_is_optimal_for_the_witness() {
    let mut c = Box::new(SoftCircleExact::new());
    let t = sqp_agree(200, soft_circle_cases(), &mut *c, &soft_circle_active);
    t.assert_active_share("the disc matters");
    t.assert_mostly_converged();
}

#[test]
fn mass_spring_per_horizon_agrees_with_the_witness() {
    let mut c = Box::new(MassSpringPerHorizon::new());
    let t = agree(200, mass_spring_cases(), &mut *c);
    t.assert_shares(&[Active::Soft, Active::Input]);
}

/// Each side's one slack is its worst violation over the horizon: the speed the answer's
/// moves make, simulated, beyond the limit at its worst stage, either way.
#[test]
fn one_slack_is_the_worst_violation() {
    let c = RefCell::new(Box::new(MassSpringPerHorizon::new()));
    let (used, cases) = (RefCell::new(0), RefCell::new(0));
    let mut runner = TestRunner::new(config::cases(200));
    runner
        .run(&mass_spring_cases(), |case| {
            let z = solve(&mut **c.borrow_mut(), &case).expect("a soft problem solves");
            let (v_max, mut x) = (case.params[1], [case.state[0], case.state[1]]);
            let (mut below, mut above) = (0.0f64, 0.0f64);
            for k in 0..15 {
                let u = [z[k.min(2)]];
                x = MassSpringPerHorizon::step(&x, &u, &case.params[..].try_into().unwrap());
                below = below.max(-v_max - x[1]);
                above = above.max(x[1] - v_max);
            }
            let tol = 1e-9 * (1.0 + v_max);
            prop_assert!(
                (z[3] - below).abs() <= tol,
                "lower slack {} against {below}",
                z[3]
            );
            prop_assert!(
                (z[4] - above).abs() <= tol,
                "upper slack {} against {above}",
                z[4]
            );
            *cases.borrow_mut() += 1;
            *used.borrow_mut() += usize::from(z[3] > 0.0 || z[4] > 0.0);
            Ok(())
        })
        .unwrap();
    let (used, cases) = (used.into_inner(), cases.into_inner());
    eprintln!("MassSpringPerHorizon: the speed slack in use in {used} of {cases} cases");
    assert!(
        used * 10 >= cases,
        "the speed slack in use in {used} of {cases}"
    );
}

#[test]
fn soft_circle_per_horizon_is_optimal_for_the_witness() {
    let mut c = Box::new(SoftCirclePerHorizon::new());
    let t = sqp_agree(200, soft_circle_cases(), &mut *c, &soft_circle_active);
    t.assert_active_share("the disc matters");
    t.assert_mostly_converged();
}
