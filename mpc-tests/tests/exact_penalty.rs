//! Soft bounds as the pure exact penalty (`soft(w, l2 = 0)`): `w s` per slack with no
//! quadratic term, solved exactly (the driver's split of the soft rows after a regularised
//! QP), so each answer is Clarabel's on the pure-l1 QP to 1e-6; and it is not the default
//! `l2 = 0.01 w` answer wherever a bound gives.

use std::cell::RefCell;

use mpc_generated::mass_spring::*;
use mpc_generated::soft_circle::*;
use mpc_runtime::mpc::{Model, Quantity, Soft};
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
    let s = |l1, l2| Soft { l1, l2 };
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
