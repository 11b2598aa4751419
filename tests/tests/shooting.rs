//! Multiple shooting (`solver rti(shooting = multiple);`) against the witness: each step
//! linearised at states of its own, the start moves' simulation moved off by random
//! defects, and the generated condensed QP (the defects as offsets of the prediction) against
//! Clarabel's uncondensed one (the defects in its dynamics rows), linearised at the same
//! states and moves. Then what the kept states are: the QP's own prediction, shifted with
//! the moves, set and forgotten by the controller's methods.

use std::cell::RefCell;

use mpc_generated::economic_unicycle::*;
use mpc_generated::parking_unicycle::*;
use mpc_runtime::mpc::{Argument, Controller, Model, Shooting, SolveError};
use mpc_runtime::reference::mpc::{discrete_step, solve as witness};
use proptest::prelude::*;
use proptest::test_runner::TestRunner;

use crate::config;
use crate::controllers::{Active, Case, agree, four_move_unicycle_cases, position_only, solve};
use crate::stages::{parking_cases, parking_unicycle_agrees};

/// `cases` with states of their own: the simulation of each case's start moves from its
/// state, state `i` of every stage moved by up to `spread[i]` (uniform), so every stage has
/// a defect. (These instances take no values per stage: the scalars are stage `k`'s
/// parameters.)
fn with_nodes<M: Model>(
    cases: impl Strategy<Value = Case>,
    spread: Vec<f64>,
) -> impl Strategy<Value = Case> {
    let d = M::DESCRIPTION;
    let (np, ns) = (d.prediction, d.states.len());
    let noise = prop::collection::vec(prop::collection::vec(-1.0..1.0f64, ns), np);
    (cases, noise).prop_map(move |(mut case, noise)| {
        let mut x = case.state.clone();
        case.start_states = (0..np)
            .map(|k| {
                x = discrete_step::<M>(&x, &case.start_moves[d.move_of(k)], &case.params);
                let moved = x.iter().zip(&noise[k]).zip(&spread);
                moved.map(|((v, n), s)| v + n * s).collect()
            })
            .collect();
        case
    })
}

/// The unicycle's defects: up to 0.1 m in position and 0.1 rad in heading per stage.
fn unicycle_spread() -> Vec<f64> {
    vec![0.1, 0.1, 0.1]
}

#[test]
fn the_spec_says_which_shooting() {
    let shooting = |d: mpc_runtime::mpc::Description| d.mode.shooting();
    assert_eq!(
        shooting(<ParkingUnicycle as Model>::DESCRIPTION),
        Shooting::Single
    );
    for d in [
        <ParkingUnicycleMultiple as Model>::DESCRIPTION,
        <ParkingUnicycleMultipleLooped as Model>::DESCRIPTION,
        <EconomicUnicycleMultiple as Model>::DESCRIPTION,
        <EconomicUnicycleMultipleLooped as Model>::DESCRIPTION,
    ] {
        assert_eq!(shooting(d), Shooting::Multiple, "{}", d.name);
    }
    const {
        assert!(
            ParkingUnicycleMultiple::<f64>::UNROLLED
                && !ParkingUnicycleMultipleLooped::<f64>::UNROLLED
                && EconomicUnicycleMultiple::<f64>::UNROLLED
                && !EconomicUnicycleMultipleLooped::<f64>::UNROLLED
        )
    };
}

/// A nonlinear output bounded hard at the terminal stage and soft on a range of stages,
/// linearised at states with defects: `Err(Infeasible)` exactly where Clarabel finds the
/// uncondensed QP infeasible, else its answer (unrolled and looped).
#[test]
fn parking_unicycle_with_defects_agrees_with_the_witness() {
    let cases = || with_nodes::<ParkingUnicycleMultiple>(parking_cases(), unicycle_spread());
    parking_unicycle_agrees(&mut *Box::new(ParkingUnicycleMultiple::new()), cases(), 200);
    let looped = &mut *Box::new(ParkingUnicycleMultipleLooped::new());
    parking_unicycle_agrees(looped, cases(), 100);
}

/// Penalties (one per move, one per stage, one of the state and input together) and
/// explicit blocks, linearised at states with defects (unrolled and looped).
#[test]
fn economic_unicycle_with_defects_agrees_with_the_witness() {
    let cases = || {
        let cases = four_move_unicycle_cases().prop_map(position_only);
        with_nodes::<EconomicUnicycleMultiple>(cases, unicycle_spread())
    };
    for t in [
        agree(
            100,
            cases(),
            &mut *Box::new(EconomicUnicycleMultiple::new()),
        ),
        agree(
            100,
            cases(),
            &mut *Box::new(EconomicUnicycleMultipleLooped::new()),
        ),
    ] {
        t.assert_shares(&[Active::Input]);
    }
}

/// The states are used: at the start moves' own simulation (no defects) multiple shooting
/// answers what single shooting does, to rounding; with the defects, its answer moves away
/// from single shooting's in nearly every case.
#[test]
fn the_defects_change_the_answer_and_only_they_do() {
    let single = RefCell::new(Box::new(ParkingUnicycle::new()));
    let multiple = RefCell::new(Box::new(ParkingUnicycleMultiple::new()));
    let moved = RefCell::new((0usize, 0usize));
    let mut runner = TestRunner::new(config::cases(100));
    let strategy = (
        with_nodes::<ParkingUnicycleMultiple>(parking_cases(), vec![0.0; 3]),
        with_nodes::<ParkingUnicycleMultiple>(parking_cases(), unicycle_spread()),
    );
    // Single shooting keeps no states: its cases are without them.
    let singly = |case: &Case| Case {
        start_states: Vec::new(),
        ..case.clone()
    };
    let result = runner.run(&strategy, |(exact, off)| {
        if let (Ok(a), Ok(b)) = (
            solve(&mut **single.borrow_mut(), &singly(&exact)),
            solve(&mut **multiple.borrow_mut(), &exact),
        ) {
            let gap = a
                .iter()
                .zip(&b)
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
            prop_assert!(gap <= 1e-9, "no defects, gap {gap:e}");
        }
        if let (Ok(a), Ok(b)) = (
            solve(&mut **single.borrow_mut(), &singly(&off)),
            solve(&mut **multiple.borrow_mut(), &off),
        ) {
            let gap = a
                .iter()
                .zip(&b)
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
            let mut m = moved.borrow_mut();
            m.0 += 1;
            m.1 += usize::from(gap > 1e-3);
        }
        Ok(())
    });
    result.unwrap();
    let (solved, apart) = moved.into_inner();
    eprintln!("defects moved the answer by more than 1e-3 in {apart} of {solved} solved cases");
    assert!(
        solved >= 50 && apart * 10 >= solved * 9,
        "{apart} of {solved}"
    );
}

/// What the controller keeps: nothing before its first solve; after one, the QP's
/// prediction of the answer (the witness's uncondensed states) shifted by a stage, the last
/// the model's step from the one before under the held move; nothing after `reset` or
/// `set_moves`. A bad slice or state is an error that sets nothing.
#[test]
fn the_kept_states_are_the_answers_prediction_shifted() {
    let mut c = Box::new(ParkingUnicycleMultiple::new());
    assert!(c.start_states().is_none());
    let case = Case {
        start_states: Vec::new(),
        state: vec![1.2, -0.4, 0.3],
        track: vec![vec![0.0, 0.0]; 15],
        input_reference: vec![0.0, 0.0],
        previous_input: vec![0.0, 0.0],
        params: vec![],
        start_moves: vec![vec![0.0, 0.0]; 3],
        arrays: vec![],
    };
    let w = witness::<ParkingUnicycleMultiple>(&case.data());
    let z = solve(&mut *c, &case).unwrap();
    let kept = c.start_states().expect("states kept after a solve");
    let gap = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
    };
    assert!(gap(&z, &w.z) <= 1e-6, "moves {z:?} against {:?}", w.z);
    for k in 1..15 {
        let g = gap(&kept[k - 1].to_array(), &w.states[k]);
        assert!(
            g <= 1e-6,
            "kept x_{k} {:?}, witness {:?}",
            kept[k - 1],
            w.states[k]
        );
    }
    let last = discrete_step::<ParkingUnicycleMultiple>(&w.states[14], &z[4..6], &[]);
    assert!(
        gap(&kept[14].to_array(), &last) <= 1e-6,
        "{:?} against {last:?}",
        kept[14]
    );
    // Errors set nothing.
    assert_eq!(c.set_states_flat(&[0.0; 3]), Err(SolveError::Dimensions));
    let mut bad = kept;
    bad[3].y = f64::NAN;
    assert_eq!(
        c.set_start_states(&bad),
        Err(SolveError::NonFinite(Argument::State))
    );
    assert_eq!(c.start_states(), Some(kept));
    c.set_moves(&c.start_moves());
    assert!(c.start_states().is_none(), "set_moves forgets the states");
    c.set_start_states(&kept).unwrap();
    assert_eq!(c.start_states(), Some(kept));
    c.reset();
    assert!(c.start_states().is_none(), "reset forgets the states");
    // Single shooting keeps none.
    let mut single = Box::new(ParkingUnicycle::new());
    assert_eq!(
        single.set_states_flat(&[0.0; 45]),
        Err(SolveError::Dimensions)
    );
}
