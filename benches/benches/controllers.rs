//! Generated controllers against the generic path (the witness: the same step built
//! uncondensed from the run-time description and solved by Clarabel): the unicycle and the
//! ASR tracker sketch (each also in the other form of the condensing code, unrolled or
//! looped), and the other vehicles of `mpc-vehicles`, their data recorded in closed loops
//! with their hand-written plants; the long-horizon issue's unblocked ASR tracker
//! (`tracker20_step`) and the quadrotor at hover over 100 stages (`quadrotor_long_step`).
//!
//! Each group replays `STEPS` consecutive steps of a closed loop (the model as the plant,
//! the reference moving along a line), so warm starts meet realistic, changing problems.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use mpc_generated::asr_tracker::*;
use mpc_generated::inverted_pendulum::*;
use mpc_generated::unicycle::*;
use mpc_runtime::mpc::{Arguments, Controller, Model};
use mpc_runtime::reference::mpc::{StepData, discrete_step, solve as witness};
use mpc_vehicles::{Setup, closed_loop};

/// Closed-loop steps replayed per group.
const STEPS: usize = 500;

/// One recorded step of the ASR tracker.
#[derive(Clone)]
struct Recorded<S, R, I> {
    state: S,
    reference: R,
    moves: I,
    data: StepData,
}

fn asr_steps() -> Vec<Recorded<AsrTrackerState, AsrTrackerReference, [AsrTrackerInput; 2]>> {
    let mut c = AsrTracker::new();
    let params = AsrTrackerParams::from_scalars([1.0]);
    let mut x = [0.0, 0.1, 0.0, 0.15, 0.0];
    let mut u_prev = [0.0; 4];
    let (speed, heading) = (0.3, 0.2f64);
    (0..STEPS)
        .map(|t| {
            let track = std::array::from_fn(|k| {
                let s = speed * 0.05 * (t + k + 1) as f64;
                [s * heading.cos(), s * heading.sin(), heading]
            });
            let reference = AsrTrackerReference {
                track,
                input: Default::default(),
                previous_input: AsrTrackerInput::from_array(u_prev),
            };
            let moves = c.start_moves();
            let state = AsrTrackerState::from_array(x);
            let data = StepData {
                start_states: Vec::new(),
                state: x.to_vec(),
                track: track.iter().map(|r| r.to_vec()).collect(),
                input_reference: vec![0.0; 4],
                previous_input: u_prev.to_vec(),
                params: vec![1.0],
                start_moves: moves.iter().map(|m| m.to_array().to_vec()).collect(),
                arrays: vec![vec![]],
            };
            let step = c
                .solve(&state, &reference, &params)
                .expect("the loop solves");
            u_prev = step.input.to_array();
            x = AsrTracker::step(&x, &u_prev, &[1.0]);
            Recorded {
                state,
                reference,
                moves,
                data,
            }
        })
        .collect()
}

fn unicycle_steps() -> Vec<Recorded<UnicycleState, UnicycleReference, [UnicycleInput; 3]>> {
    let mut c = Unicycle::new();
    let mut x = [0.0, 0.3, 0.0];
    let mut u_prev = [0.0; 2];
    (0..STEPS)
        .map(|t| {
            let track = std::array::from_fn(|k| {
                let s = 0.02 * (t + k + 1) as f64;
                [s, 0.2 * s.sin(), 0.0]
            });
            let reference = UnicycleReference {
                track,
                input: Default::default(),
                previous_input: UnicycleInput::from_array(u_prev),
            };
            let moves = c.start_moves();
            let state = UnicycleState::from_array(x);
            let data = StepData {
                start_states: Vec::new(),
                state: x.to_vec(),
                track: track.iter().map(|r| r.to_vec()).collect(),
                input_reference: vec![0.0; 2],
                previous_input: u_prev.to_vec(),
                params: vec![],
                start_moves: moves.iter().map(|m| m.to_array().to_vec()).collect(),
                arrays: vec![],
            };
            let step = c
                .solve(&state, &reference, &Default::default())
                .expect("the loop solves");
            u_prev = step.input.to_array();
            x = Unicycle::step(&x, &u_prev, &[]);
            Recorded {
                state,
                reference,
                moves,
                data,
            }
        })
        .collect()
}

fn asr_tracker(c: &mut Criterion) {
    let steps = asr_steps();
    let params = AsrTrackerParams::from_scalars([1.0]);
    let mut g = c.benchmark_group("asr_tracker_ltv_step");
    let mut looped = Box::new(AsrTracker::new());
    let mut k = 0;
    g.bench_function("generated_looped", |b| {
        b.iter(|| {
            k = (k + 1) % STEPS;
            let s = &steps[k];
            looped.set_moves(&s.moves);
            looped
                .solve(black_box(&s.state), black_box(&s.reference), &params)
                .map(|s| s.objective)
        })
    });
    let mut unrolled = Box::new(AsrTrackerUnrolled::new());
    let u_params = AsrTrackerUnrolledParams::from_scalars([1.0]);
    let u_steps: Vec<_> = steps
        .iter()
        .map(|s| {
            (
                AsrTrackerUnrolledState::from_array(s.state.to_array()),
                AsrTrackerUnrolledReference {
                    track: s.reference.track,
                    input: Default::default(),
                    previous_input: AsrTrackerUnrolledInput::from_array(
                        s.reference.previous_input.to_array(),
                    ),
                },
                s.moves
                    .map(|m| AsrTrackerUnrolledInput::from_array(m.to_array())),
            )
        })
        .collect();
    g.bench_function("generated_unrolled", |b| {
        b.iter(|| {
            k = (k + 1) % STEPS;
            let (x, r, m) = &u_steps[k];
            unrolled.set_moves(m);
            unrolled
                .solve(black_box(x), black_box(r), &u_params)
                .map(|s| s.objective)
        })
    });
    g.bench_function("generic_clarabel", |b| {
        b.iter(|| {
            k = (k + 1) % STEPS;
            witness::<AsrTracker>(black_box(&steps[k].data)).z[0]
        })
    });
    g.finish();
}

fn unicycle(c: &mut Criterion) {
    let steps = unicycle_steps();
    let mut g = c.benchmark_group("unicycle_ltv_step");
    let mut ctl = Unicycle::new();
    let mut k = 0;
    g.bench_function("generated", |b| {
        b.iter(|| {
            k = (k + 1) % STEPS;
            let s = &steps[k];
            ctl.set_moves(&s.moves);
            ctl.solve(
                black_box(&s.state),
                black_box(&s.reference),
                &Default::default(),
            )
            .map(|s| s.objective)
        })
    });
    let mut looped = UnicycleLooped::new();
    let l_steps: Vec<_> = steps
        .iter()
        .map(|s| {
            (
                UnicycleLoopedState::from_array(s.state.to_array()),
                UnicycleLoopedReference {
                    track: s.reference.track,
                    input: Default::default(),
                    previous_input: UnicycleLoopedInput::from_array(
                        s.reference.previous_input.to_array(),
                    ),
                },
                s.moves
                    .map(|m| UnicycleLoopedInput::from_array(m.to_array())),
            )
        })
        .collect();
    g.bench_function("generated_looped", |b| {
        b.iter(|| {
            k = (k + 1) % STEPS;
            let (x, r, m) = &l_steps[k];
            looped.set_moves(m);
            looped
                .solve(black_box(x), black_box(r), &Default::default())
                .map(|s| s.objective)
        })
    });
    g.bench_function("generic_clarabel", |b| {
        b.iter(|| {
            k = (k + 1) % STEPS;
            witness::<Unicycle>(black_box(&steps[k].data)).z[0]
        })
    });
    g.finish();
}

/// One vehicle's group: closed loops from `starts` (the hand-written plant, `periods`
/// each) recorded, then every step replayed in order with its recorded starting moves,
/// `generated` against `generic_clarabel` on identical data.
fn vehicle<C: Model + Controller<f64> + Default>(
    c: &mut Criterion,
    group: &str,
    setup: &Setup,
    starts: &[Vec<f64>],
    periods: usize,
) {
    let steps = recorded_steps::<C>(setup, starts, periods);
    let mut g = c.benchmark_group(group);
    bench_generated::<C>(&mut g, "generated", &steps);
    bench_witness::<C>(&mut g, "generic_clarabel", &steps);
    g.finish();
}

/// The steps of closed loops of `C` from `starts` (the hand-written plant, `periods` each),
/// each with the start moves its solve began from.
fn recorded_steps<C: Model + Controller<f64> + Default>(
    setup: &Setup,
    starts: &[Vec<f64>],
    periods: usize,
) -> Vec<StepData> {
    let d = C::DESCRIPTION;
    let (nu, nc) = (d.inputs.len(), d.control);
    let mut steps: Vec<StepData> = Vec::new();
    for start in starts {
        let t = closed_loop(&mut C::default(), setup, start, periods).expect("the loop solves");
        for k in 0..periods {
            let previous = |v: &Vec<Vec<f64>>, fallback: Vec<f64>| {
                k.checked_sub(1).map_or(fallback, |j| v[j].clone())
            };
            let mut start_moves: Vec<Vec<f64>> = previous(&t.moves, vec![0.0; nu * nc])
                .chunks(nu)
                .map(|m| m.to_vec())
                .collect();
            d.mode.warm_start().apply(&mut start_moves, d.blocks);
            steps.push(StepData {
                start_states: Vec::new(),
                state: t.states[k].clone(),
                track: vec![setup.goal.to_vec(); d.prediction],
                input_reference: setup.input_reference.to_vec(),
                previous_input: previous(&t.inputs, setup.input_reference.to_vec()),
                params: setup.params.to_vec(),
                start_moves,
                arrays: vec![],
            });
        }
    }
    steps
}

/// `C` replaying `steps` in order from their start moves.
fn bench_generated<C: Model + Controller<f64> + Default>(
    g: &mut criterion::BenchmarkGroup<criterion::measurement::WallTime>,
    name: &str,
    steps: &[StepData],
) {
    let d = C::DESCRIPTION;
    let flat: Vec<(Vec<f64>, Vec<f64>)> = steps
        .iter()
        .map(|s| {
            (
                s.track.iter().flatten().copied().collect(),
                s.start_moves.iter().flatten().copied().collect(),
            )
        })
        .collect();
    let mut ctl = Box::new(C::default());
    let mut z = vec![0.0; d.inputs.len() * d.control + d.slacks()];
    let mut k = 0;
    g.bench_function(name, |b| {
        b.iter(|| {
            k = (k + 1) % steps.len();
            let (s, (track, moves)) = (&steps[k], &flat[k]);
            ctl.set_moves_flat(moves).expect("the moves fit");
            let args = Arguments {
                state: black_box(&s.state),
                track: black_box(track),
                input_reference: &s.input_reference,
                previous_input: &s.previous_input,
                params: &s.params,
                arrays: &[],
            };
            ctl.solve_flat(&args, &mut z).map(|o| o.objective)
        })
    });
}

/// The generic path (the witness) on `steps`, in order.
fn bench_witness<C: Model>(
    g: &mut criterion::BenchmarkGroup<criterion::measurement::WallTime>,
    name: &str,
    steps: &[StepData],
) {
    let mut k = 0;
    g.bench_function(name, |b| {
        b.iter(|| {
            k = (k + 1) % steps.len();
            witness::<C>(black_box(&steps[k])).z[0]
        })
    });
}

/// Starts around `start`: `count` of them, each coordinate moved by up to `spread`.
fn starts(start: &[f64], spread: &[f64], count: usize) -> Vec<Vec<f64>> {
    (0..count)
        .map(|j| {
            let t = j as f64 / count as f64;
            start
                .iter()
                .zip(spread)
                .enumerate()
                .map(|(i, (x, s))| x + s * (std::f64::consts::TAU * t + i as f64).sin())
                .collect()
        })
        .collect()
}

fn vehicles(c: &mut Criterion) {
    use mpc_vehicles::{diff_drive, mass_spring_damper, quadrotor, vessel};
    let setup = Setup {
        plant: &diff_drive::plant,
        goal: &diff_drive::GOAL,
        input_reference: &[0.0; 2],
        params: &[],
    };
    let s = starts(&diff_drive::START, &[0.5, 0.5, 0.5], 5);
    vehicle::<diff_drive::DiffDrive>(c, "diff_drive_step", &setup, &s, 100);
    let setup = Setup {
        plant: &vessel::plant,
        goal: &vessel::GOAL,
        input_reference: &[0.0; 2],
        params: &vessel::CURRENT,
    };
    let s = starts(&vessel::START, &[2.0, 2.0, 1.0, 0.2, 0.0, 0.0], 5);
    vehicle::<vessel::Vessel>(c, "vessel_step", &setup, &s, 100);
    let setup = Setup {
        plant: &quadrotor::plant,
        goal: &quadrotor::GOAL,
        input_reference: &[quadrotor::HOVER; 2],
        params: &[],
    };
    let s = starts(&quadrotor::START, &[0.5, 0.5, 0.1, 0.2, 0.2, 0.0], 5);
    vehicle::<quadrotor::Quadrotor>(c, "quadrotor_step", &setup, &s, 100);
    let setup = Setup {
        plant: &mass_spring_damper::plant,
        goal: &mass_spring_damper::GOAL,
        input_reference: &[0.0],
        params: &[],
    };
    let s = starts(&mass_spring_damper::START, &[0.5, 0.5], 5);
    vehicle::<mass_spring_damper::MassSpringDamper>(c, "mass_spring_damper_step", &setup, &s, 100);
}

/// The long-horizon issue's large model: the quadrotor linearised at hover over 100 stages,
/// with 5 moves (`HoverQuadrotor100`) and 50 (`HoverQuadrotor100x50`), each on closed loops
/// of its own to its goal; the generic path on the first's (its dense polish of the
/// 2,600-row KKT system takes seconds).
fn quadrotor_long(c: &mut Criterion) {
    use mpc_generated::hover_quadrotor::{HoverQuadrotor100, HoverQuadrotor100x50};
    use mpc_vehicles::hover_quadrotor::{GOAL, HOVER, START, plant};
    let setup = Setup {
        plant: &plant,
        goal: &GOAL,
        input_reference: &[HOVER; 4],
        params: &[],
    };
    let spread = [&[0.5; 3][..], &[0.1; 3], &[0.0; 6]].concat();
    let s = starts(&START, &spread, 5);
    let few = recorded_steps::<HoverQuadrotor100>(&setup, &s, 100);
    let many = recorded_steps::<HoverQuadrotor100x50>(&setup, &s, 100);
    let mut g = c.benchmark_group("quadrotor_long_step");
    bench_generated::<HoverQuadrotor100>(&mut g, "dense_100_5", &few);
    bench_generated::<HoverQuadrotor100x50>(&mut g, "dense_100_50", &many);
    bench_witness::<HoverQuadrotor100>(&mut g, "generic_clarabel_100_5", &few);
    g.finish();
}

/// The ASR tracker unblocked (`control = 20`, 80 moves, mode `rti`, no soft state limits) on
/// the recorded periods of A and B (`stagewise`, `dense`, `generic_clarabel`) and on the
/// line run (`_line`): the stage-wise condensing (its default) and the dense one, each step
/// from the start moves its own solve of the step before left.
fn tracker20(c: &mut Criterion) {
    use mpc_generated::asr_tracker_rti::{AsrTrackerUnblocked, AsrTrackerUnblockedDense};
    use mpc_tests::asr::{line_run, tracker_periods};
    use mpc_tests::replay::warm_started;
    let mut stagewise = Box::new(AsrTrackerUnblocked::new());
    let mut dense = Box::new(AsrTrackerUnblockedDense::new());
    let recorded = tracker_periods();
    let line = line_run(&mut *Box::new(AsrTrackerUnblocked::new()), 300).expect("the loop runs");
    let own = |c: &mut dyn FnMut(&[_]) -> Vec<_>| (c(&recorded), c(&line));
    let (periods, line_steps) =
        own(&mut |s| warm_started(&mut *stagewise, s).expect("the tracker solves"));
    let (dense_periods, dense_line) =
        own(&mut |s| warm_started(&mut *dense, s).expect("the tracker solves"));
    let mut g = c.benchmark_group("tracker20_step");
    bench_generated::<AsrTrackerUnblocked>(&mut g, "stagewise", &periods);
    bench_generated::<AsrTrackerUnblocked>(&mut g, "stagewise_line", &line_steps);
    bench_generated::<AsrTrackerUnblockedDense>(&mut g, "dense", &dense_periods);
    bench_generated::<AsrTrackerUnblockedDense>(&mut g, "dense_line", &dense_line);
    bench_witness::<AsrTrackerUnblocked>(&mut g, "generic_clarabel", &periods);
    g.finish();
}

/// The cart-pole of the unstable-plants issue from `(0, 0, 0.3, 0)`, the model as the plant:
/// one step of a controller's own closed loop per iteration (after 200 steps, or a failed
/// one, the loop starts again), so each meets the problems its loop makes. The data a step
/// starts from, for the generic path.
struct CartPoleLoop<C> {
    controller: Box<C>,
    x: Vec<f64>,
    previous: f64,
    steps: usize,
}

impl<C: Model + Controller<f64> + Default> CartPoleLoop<C> {
    const START: [f64; 4] = [0.0, 0.0, 0.3, 0.0];

    fn new() -> Self {
        CartPoleLoop {
            controller: Box::default(),
            x: Self::START.to_vec(),
            previous: 0.0,
            steps: 0,
        }
    }

    /// One step: the solve, then the plant moved by the input it applies.
    fn step(&mut self) -> f64 {
        let d = C::DESCRIPTION;
        let track = vec![0.0; d.prediction * d.reference.len()];
        let mut z = vec![0.0; d.inputs.len() * d.control + d.slacks()];
        let args = Arguments {
            state: black_box(&self.x),
            track: &track,
            input_reference: &[0.0],
            previous_input: &[self.previous],
            params: &[],
            arrays: &[],
        };
        let solved = self.controller.solve_flat(&args, &mut z);
        let mut u = [0.0];
        let applied = solved.and_then(|_| self.controller.input_flat(&mut u));
        self.steps += 1;
        if applied.is_err() || self.steps == 200 {
            self.controller.reset();
            (self.x, self.previous, self.steps) = (Self::START.to_vec(), 0.0, 0);
        } else {
            self.x = discrete_step::<C>(&self.x, &u, &[]);
            self.previous = u[0];
        }
        u[0]
    }

    /// The step's data for the generic path (the start moves the controller holds).
    fn data(&self, start_moves: Vec<Vec<f64>>) -> StepData {
        let d = C::DESCRIPTION;
        StepData {
            start_states: Vec::new(),
            state: self.x.clone(),
            track: vec![vec![0.0; d.reference.len()]; d.prediction],
            input_reference: vec![0.0],
            previous_input: vec![self.previous],
            params: vec![],
            start_moves,
            arrays: vec![],
        }
    }
}

/// `cartpole_step`: single shooting (`rti`, 30 stages, 5 moves), multiple shooting (30 / 5),
/// the pre-stabilising feedback (`feedback lqr`, 50 / 5), and the generic path on the
/// feedback loop's steps.
fn cartpole(c: &mut Criterion) {
    let mut g = c.benchmark_group("cartpole_step");
    let mut single = CartPoleLoop::<InvertedPendulum>::new();
    g.bench_function("rti_single_30_5", |b| b.iter(|| single.step()));
    let mut multiple = CartPoleLoop::<InvertedPendulumMultiple>::new();
    g.bench_function("rti_multiple_30_5", |b| b.iter(|| multiple.step()));
    let mut feedback = CartPoleLoop::<InvertedPendulumFeedback50>::new();
    g.bench_function("rti_feedback_50_5", |b| b.iter(|| feedback.step()));
    let mut recorded = CartPoleLoop::<InvertedPendulumFeedback50>::new();
    let steps: Vec<StepData> = (0..200)
        .map(|_| {
            let moves = recorded.controller.start_moves().map(|m| vec![m.f]);
            let data = recorded.data(moves.to_vec());
            recorded.step();
            data
        })
        .collect();
    let mut k = 0;
    g.bench_function("generic_clarabel_feedback_50_5", |b| {
        b.iter(|| {
            k = (k + 1) % steps.len();
            witness::<InvertedPendulumFeedback50>(black_box(&steps[k])).z[0]
        })
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .measurement_time(std::time::Duration::from_secs(5));
    targets = asr_tracker, unicycle, vehicles, cartpole, tracker20, quadrotor_long
}
criterion_main!(benches);
