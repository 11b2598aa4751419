//! Costs on the inputs and on states and inputs together (penalties of `(x_{k+1}, u_k)`):
//! each instance against the witness, which builds the same terms from the run-time
//! description, and the pairing and counting conventions against a hand-written objective.

use std::cell::{Cell, RefCell};

use mpc_generated::economic_unicycle::*;
use mpc_generated::heating::*;
use mpc_runtime::mpc::Model;
use proptest::prelude::*;
use proptest::test_runner::TestRunner;

use crate::config;
use crate::controllers::{
    Active, Case, agree, four_move_unicycle_cases, in_box, position_only, solve, unicycle,
};
use crate::nonlinear::sqp_agree;

/// A room between cool and warm, its wall colder, a reference near 21, a price from free to
/// dear, the heater anywhere in its range before.
fn heating_cases() -> impl Strategy<Value = Case> {
    (
        in_box(vec![15.0, 8.0], vec![23.0, 20.0]),
        20.0..22.0f64,
        0.0..3.0f64,
        0.0..4.0f64,
    )
        .prop_map(|(state, target, price, uprev)| Case {
            start_states: Vec::new(),
            state,
            track: vec![vec![target]; 24],
            input_reference: vec![0.0],
            previous_input: vec![uprev],
            params: vec![price],
            start_moves: vec![vec![uprev]; 6],
            arrays: vec![],
        })
}

#[test]
fn heating_agrees_with_the_witness() {
    let t = agree(200, heating_cases(), &mut *Box::new(Heating::new()));
    t.assert_shares(&[Active::Input, Active::Soft]);
    // Looped: the penalties' gradients through the adjoint of the linearisation.
    let t = agree(200, heating_cases(), &mut *Box::new(HeatingLooped::new()));
    t.assert_shares(&[Active::Input, Active::Soft]);
}

/// The energy price is a term the answer feels: paying the case's price rather than nothing
/// never buys more energy (the optimality of each answer in its own problem says so, the
/// energy being `sum_j len_j heat_j`), and it changes some move by more than 1e-3 in most
/// cases.
#[test]
fn the_energy_price_moves_the_heating() {
    let blocks = <Heating as Model>::DESCRIPTION.blocks;
    let energy = |z: &[f64]| -> f64 { blocks.iter().zip(z).map(|(l, u)| *l as f64 * u).sum() };
    let (cases, apart) = (Cell::new(0), Cell::new(0));
    let c = RefCell::new(Box::new(Heating::new()));
    let mut runner = TestRunner::new(config::cases(100));
    runner
        .run(&heating_cases(), |case| {
            let mut free = case.clone();
            free.params = vec![0.0];
            let mut c = c.borrow_mut();
            let (priced, free) = (
                solve(&mut **c, &case).unwrap(),
                solve(&mut **c, &free).unwrap(),
            );
            prop_assert!(
                energy(&priced) <= energy(&free) + 1e-9,
                "buys more when paying: {} against {}",
                energy(&priced),
                energy(&free)
            );
            let moved = priced
                .iter()
                .zip(&free)
                .take(blocks.len())
                .any(|(a, b)| (a - b).abs() > 1e-3);
            cases.set(cases.get() + 1);
            apart.set(apart.get() + usize::from(moved));
            Ok(())
        })
        .unwrap();
    eprintln!(
        "heating: the price moved the moves in {} of {} cases",
        apart.get(),
        cases.get()
    );
    assert!(
        apart.get() * 2 >= cases.get(),
        "the price moved the moves in {} of {} cases",
        apart.get(),
        cases.get()
    );
}

/// The objective of the returned moves, written out: each stage's penalties at the state its
/// move makes (`(x_{k+1}, u_{m(k)})`), the turn-rate preference once per move, the quartic
/// speed cost at every stage.
#[test]
fn penalties_pair_each_input_with_the_state_it_makes() {
    let mut c = Box::new(EconomicUnicycle::new());
    let reference = EconomicUnicycleReference::constant([1.5, 0.4]);
    let state = EconomicUnicycleState {
        x: 0.0,
        y: 0.0,
        theta: 0.3,
    };
    let step = c.solve(&state, &reference, &Default::default()).unwrap();
    let moves: Vec<[f64; 2]> = step.moves.iter().map(|m| m.to_array()).collect();
    let blocks = [1, 2, 4, 8];
    let mut x = state.to_array();
    let mut cost = 0.0;
    let mut k = 0;
    for (j, len) in blocks.into_iter().enumerate() {
        let [v, w] = moves[j];
        cost += 0.01 * (v * v + w * w) + 0.3 * (w - 0.2).powi(2);
        for _ in 0..len {
            x = unicycle(&x, &moves[j]);
            assert!(
                (step.states[k].to_array().iter().zip(&x)).all(|(a, b)| (a - b).abs() <= 1e-12),
                "stage {}",
                k + 1
            );
            cost += 5.0 * ((x[0] - 1.5).powi(2) + (x[1] - 0.4).powi(2));
            cost += 0.4 * v * v * (1.0 + 0.5 * x[2].sin().powi(2)) + 0.05 * v.powi(4);
            k += 1;
        }
    }
    assert!(
        (cost - step.objective).abs() <= 1e-12 * cost,
        "by hand {cost}, generated {}",
        step.objective
    );
}

/// [`four_move_unicycle_cases`] tracking the position alone.
fn economic_unicycle_cases() -> impl Strategy<Value = Case> {
    four_move_unicycle_cases().prop_map(position_only)
}

#[test]
fn economic_unicycles_agree_with_the_witness() {
    assert!(
        <EconomicUnicycle as Model>::DESCRIPTION
            .penalties
            .iter()
            .map(|p| p.once_per_move)
            .eq([false, true, false]),
        "only the turn-rate preference counts once per move"
    );
    for t in [
        agree(
            100,
            economic_unicycle_cases(),
            &mut *Box::new(EconomicUnicycle::new()),
        ),
        agree(
            100,
            economic_unicycle_cases(),
            &mut *Box::new(EconomicUnicycleLooped::new()),
        ),
    ] {
        t.assert_shares(&[Active::Input]);
    }
    // Active: a move at a bound.
    let active = |_: &Case, z: &[f64]| {
        z.chunks(2).any(|m| {
            m[0].abs() <= 1e-7 || (m[0] - 1.0).abs() <= 1e-7 || (m[1].abs() - 1.5).abs() <= 1e-7
        })
    };
    let t = sqp_agree(
        100,
        economic_unicycle_cases(),
        &mut *Box::new(EconomicUnicycleSqp::new()),
        &active,
    );
    t.assert_active_share("input bounds bind");
    // A few solves end at the cap: with a speed at its lower bound the exact Hessian's
    // speed-heading block is indefinite, and the driver falls back to Gauss-Newton there.
    t.assert_mostly_converged();
}
