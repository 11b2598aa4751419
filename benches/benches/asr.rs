//! The ASR's two layers on closed-loop data: `RECORDED` consecutive periods of scenarios A
//! and B (the plant, both layers, the start-point rule), each layer's arguments and starting
//! moves recorded, then replayed in order through `black_box`, so that warm starts meet
//! the problems they met in the loop and never the same one twice in a row.
//!
//! - `tracker_step`: one `rti` call (simulate, linearise, condense, solve) against the
//!   witness's uncondensed Clarabel solve of the same step;
//! - `replanner_step`: one `sqp` solve to its tolerance against the witness's SQP (Clarabel
//!   sub-problems) and against OpEn's PANOC on the same single-shooting problem (the emitted
//!   objective and gradient, the box on the moves), warm-started from the same moves
//!   (`open`) and from them shifted by one stage (`open_shift`);
//! - `two_layer_step`: a whole period of both layers with the hand-over.
//!
//! Each generated group writes the mean operation count of its solves beside criterion's
//! estimates (`target/criterion/<group>/operations.json`) for `scripts/bench_table.py`.

use std::cell::{Cell, RefCell};
use std::hint::black_box;

use asr_models::controllers::*;
use asr_models::scenario::Scenario;
use asr_models::two_layer::TwoLayer;
use criterion::{Criterion, criterion_group, criterion_main};
use mpc_runtime::mpc::{Model, WarmStart};
use mpc_runtime::reference::mpc::{StepData, solve as witness, sqp};
use mpc_tests::asr::{Period, record, record_a_then_b, replanner_data, tracker_data};
use optimization_engine::Problem;
use optimization_engine::constraints::Rectangle;
use optimization_engine::core::ExitStatus;
use optimization_engine::panoc::{PANOCCache, PANOCOptimizer};

/// Periods recorded per scenario (A, then B).
const RECORDED: usize = 300;

/// PANOC's tolerances on its fixed-point residual, loosest first: the benchmark uses the
/// loosest with which every replayed solve it converges on lands within 1e-6 of the
/// generated answer.
const PANOC_TOLERANCES: [f64; 6] = [1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10];

/// PANOC's iteration cap.
const PANOC_MAX_ITER: usize = 2000;

fn periods() -> Vec<Period> {
    record_a_then_b(RECORDED)
}

/// Writes the mean operation count of a group's generated solves for the table script.
fn write_operations(group: &str, operations: f64) {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../target/criterion")
        .join(group);
    if std::fs::create_dir_all(&dir).is_ok() {
        let _ = std::fs::write(
            dir.join("operations.json"),
            format!("{{\"generated\": {operations}}}"),
        );
    }
    eprintln!("{group}: generated solves take {operations:.0} operations on average");
}

fn tracker_step(c: &mut Criterion) {
    let periods = periods();
    let data: Vec<StepData> = periods.iter().map(|p| tracker_data(&p.track)).collect();
    let n = periods.len() as f64;
    write_operations(
        "tracker_step",
        periods
            .iter()
            .map(|p| p.track.step.operations as f64)
            .sum::<f64>()
            / n,
    );
    let mut g = c.benchmark_group("tracker_step");
    let mut tracker = Box::new(AsrTrackerRti::new());
    let mut k = 0;
    g.bench_function("generated", |b| {
        b.iter(|| {
            k = (k + 1) % periods.len();
            let t = &periods[k].track;
            tracker.set_moves(&t.start_moves);
            tracker
                .solve(
                    black_box(&t.state),
                    black_box(&t.reference),
                    black_box(&t.params),
                )
                .map(|s| s.input.f1)
        })
    });
    g.bench_function("generic_clarabel", |b| {
        b.iter(|| {
            k = (k + 1) % data.len();
            witness::<AsrTrackerRti>(black_box(&data[k])).z[0]
        })
    });
    g.finish();
}

/// The replayed re-planner solve `p` by PANOC from the previous moves as `start` takes them:
/// its moves, and whether PANOC reports convergence. `calls` counts its objective and
/// gradient evaluations.
fn panoc(
    p: &Period,
    start: WarmStart,
    gradient_of: &RefCell<AsrReplanner>,
    cache: &mut PANOCCache,
    calls: &Cell<[usize; 2]>,
) -> ([f64; 2], bool) {
    let r = &p.replan;
    let to_moves = |u: &[f64]| [[u[0]], [u[1]]];
    let cost = |u: &[f64], c: &mut f64| {
        let [costs, gradients] = calls.get();
        calls.set([costs + 1, gradients]);
        *c = AsrReplanner::objective(&r.state, &to_moves(u), &r.reference, &r.params);
        Ok(())
    };
    let gradient = |u: &[f64], g: &mut [f64]| {
        let [costs, gradients] = calls.get();
        calls.set([costs, gradients + 1]);
        let d = gradient_of
            .borrow_mut()
            .objective_gradient(&r.state, &to_moves(u), &r.reference, &r.params)
            .map_err(|_| {
                optimization_engine::SolverError::NotFiniteComputation("the gradient is not finite")
            })?;
        g.copy_from_slice(&d);
        Ok(())
    };
    let (lo, hi) = ([-0.5; 2], [0.5; 2]);
    let bounds = Rectangle::new(Some(&lo), Some(&hi));
    let problem = Problem::new(&bounds, gradient, cost);
    let mut optimizer = PANOCOptimizer::new(problem, cache).with_max_iter(PANOC_MAX_ITER);
    // The re-planner starts from its previous moves as they were: `start_moves` are those.
    let mut u = r.start_moves.map(|m| m.r);
    start.apply(&mut u, <AsrReplanner as Model>::DESCRIPTION.blocks);
    let converged = optimizer
        .solve(&mut u)
        .is_ok_and(|s| s.exit_status() == ExitStatus::Converged);
    (u, converged)
}

/// PANOC from `start` on every period at the loosest tolerance with which each solve it
/// reports converged lands within 1e-6 of the generated answer: that tolerance, and what
/// the selection saw there (printed for the README).
fn panoc_tolerance(
    periods: &[Period],
    start: WarmStart,
    gradient_of: &RefCell<AsrReplanner>,
    label: &str,
) -> f64 {
    let calls = Cell::new([0usize; 2]);
    // Per solve: the distance to the generated answer, PANOC's verdict, its evaluations.
    let run = |tolerance: f64| -> Vec<(f64, bool, usize)> {
        let mut cache = PANOCCache::new(AsrReplanner::MOVES, tolerance, 5);
        periods
            .iter()
            .map(|p| {
                calls.set([0; 2]);
                let (u, converged) = panoc(p, start, gradient_of, &mut cache, &calls);
                let m = p.replan.step.moves;
                let distance = (u[0] - m[0].r).abs().max((u[1] - m[1].r).abs());
                (distance, converged, calls.get().iter().sum())
            })
            .collect()
    };
    let worst = |solves: &[(f64, bool, usize)]| {
        solves
            .iter()
            .filter(|s| s.1)
            .fold(0.0f64, |m, s| m.max(s.0))
    };
    let (tolerance, solves) = PANOC_TOLERANCES
        .iter()
        .map(|t| (*t, run(*t)))
        .find(|(_, solves)| worst(solves) <= 1e-6)
        .expect("PANOC reaches the generated optimum at some tolerance");
    let mut evaluations: Vec<usize> = solves.iter().map(|s| s.2).collect();
    evaluations.sort_unstable();
    let n = solves.len();
    eprintln!(
        "replanner_step/{label}: PANOC at tolerance {tolerance:e}: worst distance to the generated answer {:.1e} over the solves it converged on, {} of {n} not converged in {PANOC_MAX_ITER} iterations; evaluations (objectives + gradients) per solve: mean {:.1}, median {}, 90th percentile {}, largest {}",
        worst(&solves),
        solves.iter().filter(|s| !s.1).count(),
        evaluations.iter().sum::<usize>() as f64 / n as f64,
        evaluations[n / 2],
        evaluations[n * 9 / 10],
        evaluations[n - 1],
    );
    tolerance
}

fn replanner_step(c: &mut Criterion) {
    let periods = periods();
    let data: Vec<StepData> = periods.iter().map(|p| replanner_data(&p.replan)).collect();
    let n = periods.len() as f64;
    write_operations(
        "replanner_step",
        periods
            .iter()
            .map(|p| p.replan.step.operations as f64)
            .sum::<f64>()
            / n,
    );
    let iterations: usize = periods.iter().map(|p| p.replan.step.iterations).sum();
    eprintln!(
        "replanner_step/generated: {:.2} SQP iterations per solve",
        iterations as f64 / n
    );
    let gradient_of = RefCell::new(AsrReplanner::new());
    // `open` starts where the generated solve starts; `open_shift` from the previous moves
    // shifted by one stage, the other common warm start.
    let same = <AsrReplanner>::DESCRIPTION.mode.warm_start();
    let contenders = [("open", same), ("open_shift", WarmStart::Shift)].map(|(label, start)| {
        (
            label,
            start,
            panoc_tolerance(&periods, start, &gradient_of, label),
        )
    });
    let mut g = c.benchmark_group("replanner_step");
    let mut replanner = Box::new(AsrReplanner::new());
    let mut k = 0;
    g.bench_function("generated", |b| {
        b.iter(|| {
            k = (k + 1) % periods.len();
            let r = &periods[k].replan;
            replanner.set_moves(&r.start_moves);
            replanner
                .solve(
                    black_box(&r.state),
                    black_box(&r.reference),
                    black_box(&r.params),
                )
                .map(|s| s.input.r)
        })
    });
    let calls = Cell::new([0usize; 2]);
    for (label, start, tolerance) in contenders {
        let mut cache = PANOCCache::new(AsrReplanner::MOVES, tolerance, 5);
        g.bench_function(label, |b| {
            b.iter(|| {
                k = (k + 1) % periods.len();
                panoc(
                    black_box(&periods[k]),
                    start,
                    &gradient_of,
                    &mut cache,
                    &calls,
                )
                .0[0]
            })
        });
    }
    g.bench_function("generic_clarabel", |b| {
        b.iter(|| {
            k = (k + 1) % data.len();
            let d = black_box(&data[k]);
            sqp::<AsrReplanner>(d, &d.start_moves, 50, 1e-8).moves[0][0]
        })
    });
    g.finish();
}

fn two_layer_step(c: &mut Criterion) {
    let scenario = Scenario::a();
    let periods = record(&scenario, 2 * RECORDED);
    let mut g = c.benchmark_group("two_layer_step");
    let mut layers = TwoLayer::new(scenario.course.clone());
    let mut k = 0;
    g.bench_function("generated", |b| {
        b.iter(|| {
            // In order from a fresh loop, as it ran: the start point never moves back.
            if k == 0 {
                layers.reset();
            }
            let step = layers.step(black_box(&periods[k].state));
            k = (k + 1) % periods.len();
            step.map(|(_, thrust)| thrust.thrust[0])
        })
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .measurement_time(std::time::Duration::from_secs(5));
    targets = tracker_step, replanner_step, two_layer_step
}
criterion_main!(benches);
