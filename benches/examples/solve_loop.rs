//! Runs `count` closed-loop steps of one controller, for instruction counts under valgrind:
//! `valgrind --tool=callgrind target/release/examples/solve_loop <controller> <count>`, with
//! `<controller>` one of `unicycle`, `unicycle_looped`, `asr`, `asr_unrolled`, `replanner` and
//! `tracker` (the ASR re-planner and the ASR tracker (`AsrTrackerRti`) on the benchmarks'
//! recorded solves: 300 periods of scenario A, then 300 of B, replayed in order from their
//! recorded warm starts), `mass_spring_damper` (mode `qp`, a soft state bound) and
//! `obstacle_unicycle` (Gauss-Newton `sqp` past two obstacles), `two_mass_spring_damper`
//! (mode `qp`, 30 free moves and 60 soft rows, set-points 1 m apart), and the dense QP alone,
//! `qp_tracker` and `qp_tracker_factored` (the `qp_tracker` benchmark group's QPs), and the
//! long-horizon issue's ASR trackers without soft state limits, `tracker_blocked` (`control =
//! 2`) and `tracker_unblocked` (`control = 20`, the stage-wise condensing) on the recorded
//! periods of A and B, and with `_line` on the line run (each from its own warm starts);
//! `tracker_unblocked_dense` and `tracker_unblocked_dense_line` the unblocked tracker on the
//! dense path, `tracker_soft20` (with `_line`) the unblocked tracker with its two soft state
//! limits, and `hover_quadrotor_long` (the
//! hover quadrotor over 100 stages with 50 moves, between its start and its goal every 100
//! periods, the hand-written plant in the loop). The difference
//! between two counts divided by the difference in steps is the cost of one step, free of
//! the machine's timing noise.

use mpc_generated::asr_tracker::*;
use mpc_generated::asr_tracker_rti::{
    AsrTrackerBlocked, AsrTrackerSoft20, AsrTrackerUnblocked, AsrTrackerUnblockedDense,
};
use mpc_generated::mass_spring_damper::*;
use mpc_generated::obstacle_unicycle::*;
use mpc_generated::unicycle::*;
use mpc_runtime::mpc::{Controller, Model};
use mpc_runtime::reference::mpc::StepData;
use mpc_tests::asr::{line_run, tracker_periods};
use mpc_tests::replay::{solve_step, warm_started};

fn unicycle<C>(
    count: usize,
    mut solve: impl FnMut(&mut C, [f64; 3], [[f64; 3]; 15]) -> [f64; 2],
    c: &mut C,
) -> f64 {
    let mut x = [0.0, 0.3, 0.0];
    let mut sum = 0.0;
    for t in 0..count {
        let track = std::array::from_fn(|k| {
            let s = 0.02 * (t + k + 1) as f64;
            [s, 0.2 * s.sin(), 0.0]
        });
        let u = solve(c, x, track);
        x = Unicycle::step(&x, &u, &[]);
        sum += u[0];
    }
    sum
}

fn asr<C>(
    count: usize,
    mut solve: impl FnMut(&mut C, [f64; 5], [[f64; 3]; 20]) -> [f64; 4],
    c: &mut C,
) -> f64 {
    let mut x = [0.0, 0.1, 0.0, 0.15, 0.0];
    let mut sum = 0.0;
    for t in 0..count {
        let track = std::array::from_fn(|k| {
            let s = 0.3 * 0.05 * (t + k + 1) as f64;
            [s * 0.2f64.cos(), s * 0.2f64.sin(), 0.2]
        });
        let u = solve(c, x, track);
        x = AsrTracker::step(&x, &u, &[1.0]);
        sum += u[0];
    }
    sum
}

/// The mass-spring-damper steered between set-points 0.5 m apart every 40 steps, so that its
/// soft speed limit binds on every change.
fn mass_spring_damper(count: usize) -> f64 {
    let mut c = MassSpringDamper::new();
    let (mut x, mut previous, mut sum) = ([0.0, 0.0], 0.0, 0.0);
    for t in 0..count {
        let target = if (t / 40) % 2 == 0 { 0.5 } else { -0.5 };
        let r = MassSpringDamperReference {
            track: [[target, 0.0]; 30],
            previous_input: MassSpringDamperInput { f: previous },
            ..Default::default()
        };
        let u = c
            .solve(
                &MassSpringDamperState::from_array(x),
                &r,
                &Default::default(),
            )
            .map_or(0.0, |s| s.input.f);
        x = MassSpringDamper::step(&x, &[u], &[]);
        previous = u;
        sum += u;
    }
    sum
}

/// The obstacle unicycle along the line y = 0 at 0.5 m/s past two obstacles near it, restarted
/// every 120 steps.
fn obstacle_unicycle(count: usize) -> f64 {
    let mut c = ObstacleUnicycle::new();
    let mut params = ObstacleUnicycleParams::default();
    for o in [[2.0, 0.1, 0.3], [4.0, -0.1, 0.3]] {
        let _ = params
            .obstacles
            .push(ObstacleUnicycleObstaclesEntry::from_array(o));
    }
    let (mut x, mut sum) = ([0.0, 0.0, 0.0], 0.0);
    for t in 0..count {
        if t % 120 == 0 {
            x = [0.0, 0.0, 0.0];
            c.reset();
        }
        let s0 = 0.05 * (t % 120) as f64;
        let r = ObstacleUnicycleReference {
            track: std::array::from_fn(|k| [s0 + 0.05 * (k + 1) as f64, 0.0]),
            ..Default::default()
        };
        let u = c
            .solve(&ObstacleUnicycleState::from_array(x), &r, &params)
            .map_or([0.0; 2], |s| s.input.to_array());
        x = ObstacleUnicycle::step(&x, &u, &[]);
        sum += u[1];
    }
    sum
}

/// The dense QP alone: the 200 drifting box QPs of the `qp_tracker` benchmark group, solved
/// cold in order (`factored`: with the factor of each Hessian computed beforehand, as
/// `dense_factored` does).
fn qp_tracker(count: usize, factored: bool) -> f64 {
    use mpc_runtime::qp::{DenseQpSolver, QpFactor, QpProblem, Start};
    let steps = mpc_tests::mpc_like::tracker_steps(7, mpc_benches::INSTANCES);
    let problems: Vec<QpProblem<f64, 8, 0>> = steps
        .iter()
        .map(|s| mpc_tests::dense::to_problem(&mpc_tests::mpc_like::tracker_qp(s, false)))
        .collect();
    let factors: Vec<QpFactor<f64, 8>> = problems
        .iter()
        .map(|p| QpFactor::new(&p.h).expect("convex"))
        .collect();
    let mut solver = DenseQpSolver::<f64, 8, 0>::default();
    (0..count)
        .map(|k| {
            let k = k % problems.len();
            let solution = if factored {
                solver.solve_factored(&problems[k], &factors[k], Start::Cold)
            } else {
                solver.solve(&problems[k], Start::Cold)
            };
            solution.z[0]
        })
        .sum()
}

/// `count` steps of `steps` replayed in order through `c` from their start moves (see
/// `mpc_tests::replay`).
fn replay<C: Model + Controller<f64>>(c: &mut C, steps: &[StepData], count: usize) -> f64 {
    let d = C::DESCRIPTION;
    let mut z = vec![0.0; d.inputs.len() * d.control + d.slacks()];
    (0..count)
        .map(|k| solve_step(c, &steps[k % steps.len()], &mut z).map_or(0.0, |_| z[0]))
        .sum()
}

/// The long-horizon issue's ASR trackers on their sequences: `periods` (the recorded
/// periods of A and B) or the line run, warm-started by `c` itself.
fn tracker_sequence<C: Model + Controller<f64>>(c: &mut C, line: bool, count: usize) -> f64 {
    let steps = if line {
        line_run(&mut *Box::new(AsrTrackerUnblocked::new()), 300).expect("the loop runs")
    } else {
        tracker_periods()
    };
    let steps = warm_started(c, &steps).expect("the tracker solves");
    replay(c, &steps, count)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let which = args.get(1).map_or("unicycle", |s| s.as_str());
    let count: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(100);
    let sum = match which {
        "unicycle" => unicycle(
            count,
            |c: &mut Unicycle, x, track| {
                let r = UnicycleReference {
                    track,
                    ..Default::default()
                };
                c.solve(&UnicycleState::from_array(x), &r, &Default::default())
                    .map_or([0.0; 2], |s| s.input.to_array())
            },
            &mut Unicycle::new(),
        ),
        "unicycle_looped" => unicycle(
            count,
            |c: &mut UnicycleLooped, x, track| {
                let r = UnicycleLoopedReference {
                    track,
                    ..Default::default()
                };
                c.solve(&UnicycleLoopedState::from_array(x), &r, &Default::default())
                    .map_or([0.0; 2], |s| s.input.to_array())
            },
            &mut UnicycleLooped::new(),
        ),
        "asr" => asr(
            count,
            |c: &mut AsrTracker, x, track| {
                let r = AsrTrackerReference {
                    track,
                    ..Default::default()
                };
                c.solve(
                    &AsrTrackerState::from_array(x),
                    &r,
                    &AsrTrackerParams::from_scalars([1.0]),
                )
                .map_or([0.0; 4], |s| s.input.to_array())
            },
            &mut *Box::new(AsrTracker::new()),
        ),
        "asr_unrolled" => asr(
            count,
            |c: &mut AsrTrackerUnrolled, x, track| {
                let r = AsrTrackerUnrolledReference {
                    track,
                    ..Default::default()
                };
                c.solve(
                    &AsrTrackerUnrolledState::from_array(x),
                    &r,
                    &AsrTrackerUnrolledParams::from_scalars([1.0]),
                )
                .map_or([0.0; 4], |s| s.input.to_array())
            },
            &mut *Box::new(AsrTrackerUnrolled::new()),
        ),
        "replanner" => {
            // The ASR re-planner's solves of the benchmark's periods, replayed.
            let periods = mpc_tests::asr::record_a_then_b(300);
            let mut c = asr_models::controllers::AsrReplanner::new();
            (0..count)
                .map(|k| {
                    let r = &periods[k % periods.len()].replan;
                    c.set_moves(&r.start_moves);
                    c.solve(&r.state, &r.reference, &r.params)
                        .map_or(0.0, |s| s.input.r)
                })
                .sum()
        }
        "tracker" => {
            // The ASR tracker's solves of the benchmark's periods, replayed.
            let periods = mpc_tests::asr::record_a_then_b(300);
            let mut c = Box::new(asr_models::controllers::AsrTrackerRti::new());
            (0..count)
                .map(|k| {
                    let t = &periods[k % periods.len()].track;
                    c.set_moves(&t.start_moves);
                    c.solve(&t.state, &t.reference, &t.params)
                        .map_or(0.0, |s| s.input.f1)
                })
                .sum()
        }
        "mass_spring_damper" => mass_spring_damper(count),
        "obstacle_unicycle" => obstacle_unicycle(count),
        "two_mass_spring_damper" => {
            // Set-points 1 m apart every 8 s: the dense QP's many-iteration case (30 free
            // moves, 60 soft rows), the hand-written plant in the loop.
            let t = mpc_vehicles::two_mass_spring_damper::run(count).expect("the loop runs");
            t.inputs.iter().map(|u| u[0]).sum()
        }
        "tracker_blocked" => {
            tracker_sequence(&mut *Box::new(AsrTrackerBlocked::new()), false, count)
        }
        "tracker_unblocked" => {
            tracker_sequence(&mut *Box::new(AsrTrackerUnblocked::new()), false, count)
        }
        "tracker_blocked_line" => {
            tracker_sequence(&mut *Box::new(AsrTrackerBlocked::new()), true, count)
        }
        "tracker_unblocked_line" => {
            tracker_sequence(&mut *Box::new(AsrTrackerUnblocked::new()), true, count)
        }
        "tracker_unblocked_dense" => tracker_sequence(
            &mut *Box::new(AsrTrackerUnblockedDense::new()),
            false,
            count,
        ),
        "tracker_unblocked_dense_line" => {
            tracker_sequence(&mut *Box::new(AsrTrackerUnblockedDense::new()), true, count)
        }
        "tracker_soft20" => tracker_sequence(&mut *Box::new(AsrTrackerSoft20::new()), false, count),
        "tracker_soft20_line" => {
            tracker_sequence(&mut *Box::new(AsrTrackerSoft20::new()), true, count)
        }
        "hover_quadrotor_long" => {
            // 100 stages, 50 moves: the hover quadrotor to its goal and back, the
            // hand-written plant in the loop.
            use mpc_vehicles::hover_quadrotor::{GOAL, HOVER, START, plant};
            let mut c = Box::new(mpc_generated::hover_quadrotor::HoverQuadrotor100x50::new());
            let t = mpc_vehicles::closed_loop_between(
                &mut *c,
                &plant,
                &[],
                &START,
                &[HOVER; 4],
                count,
                &|k| {
                    (
                        if (k / 100) % 2 == 0 { GOAL } else { START }.to_vec(),
                        vec![HOVER; 4],
                    )
                },
            )
            .expect("the loop runs");
            t.inputs.iter().map(|u| u[0]).sum()
        }
        "qp_tracker" => qp_tracker(count, false),
        "qp_tracker_factored" => qp_tracker(count, true),
        other => panic!("unknown controller {other}"),
    };
    println!("{which}: {count} steps, sum of first inputs {sum}");
}
