//! Bounds that hold at some predicted states only (`stages a..b`, `terminal`): their rows and
//! slacks exist at those stages alone, in the generated QP and the witness's, so each step is
//! the witness's answer or `Err(Infeasible)` with it, and the ranges bind where they hold and
//! leave the other stages free.

use mpc_generated::docking_cart::*;
use mpc_generated::parking_unicycle::*;
use mpc_runtime::mpc::{Model, Quantity, Stages};
use mpc_runtime::reference::mpc::discrete_step;
use proptest::prelude::*;

use crate::controllers::Case;
use crate::hard::{
    Feature, Verdicts, assert_infeasible_share, cart_cases, fenced_unicycle_cases, verdicts_agree,
};

/// The states `x_1 ..= x_Np` that `moves` (one per move, flat) make from the case's state.
fn predicted<M: Model>(case: &Case, z: &[f64]) -> Vec<Vec<f64>> {
    let d = M::DESCRIPTION;
    let nu = d.inputs.len();
    let mut x = case.state.clone();
    (0..d.prediction)
        .map(|k| {
            let j = d.move_of(k);
            x = discrete_step::<M>(&x, &z[j * nu..(j + 1) * nu], &[]);
            x.clone()
        })
        .collect()
}

/// Whether a feature binds at a step's answer, owned.
type Binds = Box<dyn Fn(&Case, &[f64]) -> bool>;

/// Each share at least a `1 / n`-th of the feasible cases.
fn assert_binds(t: &Verdicts, features: &[Feature], n: usize) {
    let feasible = t.cases - t.infeasible;
    for ((what, _), count) in features.iter().zip(&t.binding) {
        assert!(count * n >= feasible, "{what} in {count} of {feasible}");
    }
}

#[test]
fn the_spec_says_the_stages_each_bound_holds_at() {
    let stages = |d: mpc_runtime::mpc::Description| -> Vec<(Quantity, Stages)> {
        d.bounds
            .iter()
            .filter(|b| matches!(b.quantity, Quantity::State(_) | Quantity::Output(_)))
            .map(|b| (b.quantity, b.stages))
            .collect()
    };
    let s = |first, last| Stages { first, last };
    // `terminal` is x_20; `stages 0..=10` drops the measurement x_0; `stages 5..` runs to x_20.
    assert_eq!(
        stages(DockingCart::<f64>::DESCRIPTION),
        [
            (Quantity::State(0), s(20, 20)),
            (Quantity::State(1), s(20, 20)),
            (Quantity::State(1), s(1, 10)),
            (Quantity::State(0), s(5, 20)),
        ]
    );
    // `stages 4..12` is x_4 to x_11.
    assert_eq!(
        stages(ParkingUnicycle::<f64>::DESCRIPTION),
        [
            (Quantity::Output(0), s(15, 15)),
            (Quantity::State(2), s(15, 15)),
            (Quantity::Output(0), s(4, 11)),
        ]
    );
    // One slack per soft side and stage it holds at: the speed limit's two sides at x_1..x_10.
    assert_eq!(DockingCart::<f64>::DESCRIPTION.slacks(), 20);
    assert_eq!(ParkingUnicycle::<f64>::DESCRIPTION.slacks(), 2 + 8);
}

/// The cart from 1 m before the dock to 1.5 m past it (and the wall at 0.8 m), at up to 1 m/s,
/// tracking targets up to 2 m away (beyond the wall at times).
fn docking_cart_cases() -> impl Strategy<Value = Case> {
    cart_cases(([-1.0, -1.0], [1.5, 1.0]), 2.0, 7)
}

fn docking_features() -> [(&'static str, Binds); 4] {
    let x = predicted::<DockingCart>;
    let near = |v: f64, limit: f64| (v - limit).abs() <= 1e-7;
    [
        (
            "the terminal box binds",
            Box::new(move |c: &Case, z: &[f64]| {
                let last = &x(c, z)[19];
                last.iter().any(|v| near(v.abs(), 0.05))
            }),
        ),
        (
            "the wall binds",
            Box::new(move |c: &Case, z: &[f64]| x(c, z)[4..].iter().any(|s| near(s[0], 0.8))),
        ),
        (
            "the cart is past the wall before x_5",
            Box::new(move |c: &Case, z: &[f64]| x(c, z)[..4].iter().any(|s| s[0] > 0.8 + 1e-3)),
        ),
        (
            "the cart is faster than 0.6 m/s after x_10",
            Box::new(move |c: &Case, z: &[f64]| {
                x(c, z)[10..19].iter().any(|s| s[1].abs() > 0.6 + 1e-3)
            }),
        ),
    ]
}

fn docking_cart_agrees(
    controller: &mut (impl Model + mpc_runtime::mpc::Controller<f64>),
    cases: u32,
) {
    let owned = docking_features();
    let features: Vec<Feature> = owned.iter().map(|(w, f)| (*w, &**f as _)).collect();
    let t = verdicts_agree(cases, docking_cart_cases(), controller, &features);
    assert_infeasible_share(&t);
    assert_binds(&t, &features, 20);
    let feasible = t.cases - t.infeasible;
    assert!(
        t.soft_active * 20 >= feasible,
        "speed limit in {} of {feasible}",
        t.soft_active
    );
}

#[test]
fn docking_cart_agrees_with_the_witness() {
    docking_cart_agrees(&mut *Box::new(DockingCart::new()), 200);
}

#[test]
fn docking_cart_looped_agrees_with_the_witness() {
    const { assert!(DockingCart::<f64>::UNROLLED && !DockingCartLooped::<f64>::UNROLLED) };
    docking_cart_agrees(&mut *Box::new(DockingCartLooped::new()), 100);
}

fn parking_features() -> [(&'static str, Binds); 2] {
    let x = predicted::<ParkingUnicycle>;
    [
        (
            "the heading passes 0.5 rad at x_15",
            Box::new(move |c: &Case, z: &[f64]| x(c, z)[14][2].abs() > 0.5 + 1e-6),
        ),
        (
            "the distance passes sqrt(1.5) m between x_4 and x_11",
            Box::new(move |c: &Case, z: &[f64]| {
                x(c, z)[3..11]
                    .iter()
                    .any(|s| s[0] * s[0] + s[1] * s[1] > 1.5 + 1e-3)
            }),
        ),
    ]
}

/// The parking unicycle's cases: from up to 3 m out (from far out the QP, linearised along
/// the start moves, cannot reach the disc's linearisation within the horizon).
pub(crate) fn parking_cases() -> impl Strategy<Value = Case> {
    fenced_unicycle_cases(3.0)
}

/// `cases` of `strategy` through `controller` and the witness ([`verdicts_agree`]): both
/// verdicts, the terminal disc active in a quarter of the feasible ones, each of the soft
/// bounds exceeded in a twentieth.
pub(crate) fn parking_unicycle_agrees(
    controller: &mut (impl Model + mpc_runtime::mpc::Controller<f64>),
    strategy: impl Strategy<Value = Case>,
    cases: u32,
) {
    let owned = parking_features();
    let features: Vec<Feature> = owned.iter().map(|(w, f)| (*w, &**f as _)).collect();
    let t = verdicts_agree(cases, strategy, controller, &features);
    assert_infeasible_share(&t);
    assert_binds(&t, &features, 20);
    let feasible = t.cases - t.infeasible;
    assert!(
        t.hard_active * 4 >= feasible,
        "terminal disc in {} of {feasible}",
        t.hard_active
    );
}

#[test]
fn parking_unicycle_agrees_with_the_witness() {
    parking_unicycle_agrees(&mut *Box::new(ParkingUnicycle::new()), parking_cases(), 200);
}

#[test]
fn parking_unicycle_looped_agrees_with_the_witness() {
    const { assert!(ParkingUnicycle::<f64>::UNROLLED && !ParkingUnicycleLooped::<f64>::UNROLLED) };
    let c = &mut *Box::new(ParkingUnicycleLooped::new());
    parking_unicycle_agrees(c, parking_cases(), 100);
}
