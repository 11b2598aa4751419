//! The ASR's two controllers (`asr-models`): their equations against the hand-written
//! plant, and their solves against the witness.

use asr_models::controllers::{AsrReplanner, AsrTrackerRti};
use asr_models::params::{F_MAX, R_MAX, S_OBS, T, U_MAX, U0};
use asr_models::plant::{Deviation, Plant, derivative, derivative_off};
use proptest::prelude::*;

use crate::config;
use crate::controllers::{Case, agree, in_box, relative_gap};
use crate::nonlinear::sqp_agree;

proptest! {
    #![proptest_config(config::cases(300))]

    /// The tracker's declared dynamics are the plant's (1e-12), in still water and in a
    /// current; its discrete step (RK4, 5 sub-steps of 10 ms) stays within 1e-3 of the plant
    /// integrated at 1 ms (the fast yaw pole, -58 1/s, makes its discretisation error the
    /// largest); the re-planner's kinematics are the plant's at the fixed surge.
    #[test]
    fn controllers_model_the_plant(
        x in in_box(vec![-5.0, -5.0, -3.2, -1.2, -2.5], vec![5.0, 5.0, 3.2, 1.2, 2.5]),
        f in prop::array::uniform4(-F_MAX..F_MAX),
        c in in_box(vec![-0.1, -0.1], vec![0.1, 0.1]),
    ) {
        let x: [f64; 5] = [x[0], x[1], x[2], x[3], x[4]];
        let water = Deviation { current: [c[0], c[1]], ..Deviation::default() };
        let p = [U_MAX, R_MAX, c[0], c[1]];
        let (declared, plant) = (AsrTrackerRti::dynamics(&x, &f, &p), derivative_off(&x, &f, &water));
        for i in 0..5 {
            prop_assert!((declared[i] - plant[i]).abs() <= 1e-12 * plant[i].abs().max(1.0));
        }
        let still = derivative(&x, &f);
        let declared = AsrTrackerRti::dynamics(&x, &f, &[U_MAX, R_MAX, 0.0, 0.0]);
        prop_assert!((0..5).all(|i| (declared[i] - still[i]).abs() <= 1e-12 * still[i].abs().max(1.0)));
        let step = AsrTrackerRti::step(&x, &f, &p);
        let mut fine = Plant::new(x);
        fine.deviation = water;
        fine.advance(&f, T);
        for i in 0..5 {
            prop_assert!((step[i] - fine.state[i]).abs() <= 1e-3 * fine.state[i].abs().max(1.0), "{i}: {} vs {}", step[i], fine.state[i]);
        }
        let kin = AsrReplanner::dynamics(&[x[0], x[1], x[2]], &[x[4]], &[U0, S_OBS, c[0], c[1]]);
        let want = [U0 * x[2].cos() + c[0], U0 * x[2].sin() + c[1], x[4]];
        for i in 0..3 {
            prop_assert!((kin[i] - want[i]).abs() <= 1e-12);
        }
    }
}

/// Random tracker steps: the robot near the path's start, the local plan along a line,
/// sometimes fast enough for the thrust limits or the soft speed limit to bind, in a current
/// of up to 0.05 m/s.
fn tracker_cases() -> impl Strategy<Value = Case> {
    (
        in_box(
            vec![-0.3, -0.3, -0.4, 0.0, -0.5],
            vec![0.3, 0.3, 0.4, 0.6, 0.5],
        ),
        (0.1..1.3f64, -0.5..0.5f64),
        (0.3..1.2f64, 0.5..2.0f64),
        prop::collection::vec(in_box(vec![-F_MAX; 4], vec![F_MAX; 4]), 2),
        in_box(vec![-0.05, -0.05], vec![0.05, 0.05]),
    )
        .prop_map(
            |(state, (speed, heading), (u_max, r_max), start_moves, current)| Case {
                start_states: Vec::new(),
                state,
                track: (1..=20)
                    .map(|k| {
                        let s = speed * T * k as f64;
                        vec![s * heading.cos(), s * heading.sin(), heading]
                    })
                    .collect(),
                input_reference: vec![0.0; 4],
                previous_input: vec![0.0; 4],
                params: vec![u_max, r_max, current[0], current[1]],
                start_moves,
                arrays: vec![],
            },
        )
}

#[test]
fn tracker_agrees_with_the_witness() {
    let t = agree(60, tracker_cases(), &mut *Box::new(AsrTrackerRti::new()));
    assert!(
        t.input_active * 5 >= t.cases,
        "thrust limits bind in too few cases"
    );
    assert!(t.soft_active > 0, "the soft state limits never bind");
}

/// Random re-planner steps: the robot on a straight path at the fixed surge, one to three
/// obstacles (circumscribed circles) just ahead, the obstacle weight of the S_obs sweep, a
/// current of up to 0.05 m/s.
fn replanner_cases() -> impl Strategy<Value = Case> {
    (
        in_box(vec![-0.05, -0.05, -0.3], vec![0.05, 0.05, 0.3]),
        prop::sample::select(vec![10.0, 25.0, 50.0, 100.0, 200.0]),
        prop::collection::vec(in_box(vec![0.1, -0.3, 0.05], vec![0.5, 0.3, 0.3]), 1..=3),
        prop::collection::vec(in_box(vec![-0.5], vec![0.5]), 2),
        in_box(vec![-0.05, -0.05], vec![0.05, 0.05]),
    )
        .prop_map(|(state, s_obs, obstacles, start_moves, current)| Case {
            start_states: Vec::new(),
            state,
            track: (1..=15)
                .map(|k| vec![U0 * T * k as f64, 0.0, 0.0])
                .collect(),
            input_reference: vec![0.0],
            previous_input: vec![0.0],
            params: vec![U0, s_obs, current[0], current[1]],
            start_moves,
            arrays: vec![obstacles],
        })
}

#[test]
fn replanner_is_optimal_for_the_witness() {
    let mut c = Box::new(AsrReplanner::new());
    // Active: the yaw rate moves off zero by more than 1% of its limit somewhere.
    let active = |_: &Case, z: &[f64]| z.iter().any(|r| r.abs() > 0.005);
    let t = sqp_agree(100, replanner_cases(), &mut *c, &active);
    assert!(
        t.active * 4 >= t.cases,
        "the obstacles matter in too few cases"
    );
    assert!(
        t.capped * 20 <= t.cases,
        "too many solves stop at the iteration cap"
    );
}

/// Scenarios A and B at the default S_obs: the body never touches an obstacle, the run
/// reaches the end of the path, the RMS error to the global path stays within 0.40 m (A)
/// and 0.50 m (B), the raw QP thrusts stay within [-3, 3] N (1e-9) and nothing clamps them.
#[test]
fn scenarios_a_and_b_reach_the_end_without_touching() {
    use asr_models::scenario::Scenario;
    use asr_models::simulation::run;
    for (scenario, rms_limit) in [(Scenario::a(), 0.40), (Scenario::b(), 0.50)] {
        let result = run(&scenario).expect("the loop runs");
        let clearance = result.clearance(&scenario.course.obstacles);
        let (rms, max) = result.path_error();
        let converged = result
            .records
            .iter()
            .filter(|r| r.replanner_converged)
            .count();
        let tracked = result.records.iter().filter(|r| r.tracker_solved).count();
        let qp_max = result
            .records
            .iter()
            .map(|r| r.iterations[1])
            .max()
            .unwrap_or(0);
        eprintln!(
            "scenario {}: tracker QP solved in {tracked} periods, at most {qp_max} QP iterations",
            scenario.name
        );
        assert_eq!(
            tracked,
            result.records.len(),
            "{}: the tracker's QP is always solved",
            scenario.name
        );
        eprintln!(
            "scenario {}: {} periods, reached end {}, clearance {:?}, RMS error {rms:.3} m, max {max:.3} m, max thrust {:.3} N, re-planner converged in {converged}",
            scenario.name,
            result.records.len(),
            result.reached_end,
            clearance,
            result.max_thrust()
        );
        assert!(result.reached_end, "{}: the end of the path", scenario.name);
        assert!(
            clearance.iter().all(|c| *c > 0.0),
            "{}: clearance {clearance:?}",
            scenario.name
        );
        assert!(rms <= rms_limit, "{}: RMS error {rms}", scenario.name);
        assert_eq!(result.clamps, 0);
        assert!(result.max_thrust() <= F_MAX + 1e-9);
        assert!(result.records.iter().all(|r| r.bound_projection <= 1e-9));
    }
}

/// Scenario C, the S_obs sweep on A and B: the minimum clearance and the RMS path error
/// both grow with S_obs at every step of the sweep (the paper's Fig. 12 claim), reported with
/// the weights where the body touches.
#[test]
fn larger_obstacle_weights_keep_further_away_and_track_worse() {
    use asr_models::scenario::Scenario;
    use asr_models::simulation::run;
    for base in [Scenario::a(), Scenario::b()] {
        let mut rows = Vec::new();
        for s_obs in [10.0, 25.0, 50.0, 100.0, 200.0] {
            let mut scenario = base.clone();
            scenario.course.s_obs = s_obs;
            let result = run(&scenario).expect("the loop runs");
            let clearance = result
                .clearance(&scenario.course.obstacles)
                .into_iter()
                .fold(f64::INFINITY, f64::min);
            let (rms, _) = result.path_error();
            rows.push((s_obs, clearance, rms, result.reached_end));
        }
        for (s_obs, clearance, rms, end) in &rows {
            eprintln!(
                "scenario {} S_obs {s_obs}: min clearance {clearance:.3} m{}, RMS error {rms:.3} m, reached end {end}",
                base.name,
                if *clearance <= 0.0 { " (touches)" } else { "" }
            );
        }
        for w in rows.windows(2) {
            assert!(
                w[1].1 > w[0].1,
                "{}: clearance grows with S_obs: {rows:?}",
                base.name
            );
            assert!(
                w[1].2 > w[0].2,
                "{}: RMS error grows with S_obs: {rows:?}",
                base.name
            );
        }
    }
}

/// The summary's metrics on a run made up to know its answers: a heading rate that changes
/// sign three times near the obstacle (twice counted: one change is below 0.05 rad/s), a
/// thrust at its limit, a speed beyond the soft limit.
#[test]
fn summary_metrics_count_what_they_say() {
    use asr_models::scenario::Scenario;
    use asr_models::simulation::{Record, Run};
    use asr_models::summary::{Spread, Summary};
    let scenario = Scenario::a();
    let record = |x: f64, u: f64, r: f64, f: f64| Record {
        time: 0.0,
        state: [x, 10.0, 0.0, u, r],
        start: [x, 10.0],
        local_plan: [[x, 10.0, 0.0]; 20],
        thrust: [f, 0.0, 0.0, 0.0],
        path_error: 0.1,
        iterations: [3, 5],
        solve_time: [1e-5, 2e-4],
        replanner_converged: true,
        tracker_solved: true,
        bound_projection: 0.0,
        sources: Default::default(),
    };
    let run = Run {
        records: vec![
            record(5.5, 0.2, 0.1, 0.5),
            record(5.6, 0.2, -0.1, 3.0),
            record(5.7, 0.2, 0.01, 0.5),
            record(5.8, 1.2, 0.2, 0.5),
            record(9.0, 0.2, -0.3, 0.5),
        ],
        reached_end: true,
        clamps: 0,
    };
    let s = Summary::new(&scenario, &run);
    assert_eq!(s.heading_oscillation, 2);
    assert_eq!(s.periods_at_thrust_limit, 1);
    assert_eq!(s.soft_limit_violations, 1);
    assert!((s.rms_error - 0.1).abs() < 1e-12 && s.max_thrust == 3.0);
    assert_eq!(
        Spread::of(vec![3.0, 1.0, 2.0]),
        Spread {
            min: 1.0,
            median: 2.0,
            p99: 3.0,
            max: 3.0
        }
    );
    let table = asr_models::report::summary_table(std::slice::from_ref(&s));
    assert!(
        table
            .lines()
            .nth(2)
            .is_some_and(|row| row.starts_with("| A | 50 | yes |"))
    );
    // Every field of the JSON is named: the layers and the fallbacks' kinds too.
    let json = asr_models::report::summary_json(std::slice::from_ref(&s));
    for field in [
        "\"fallbacks\": {",
        "\"replanner\": {",
        "\"tracker\": {",
        "\"shifted\": 0",
        "\"safe\": 0",
        "\"solve_time\": {",
        "\"median\": 0.0002",
    ] {
        assert!(json.contains(field), "{field} not in {json}");
    }
}

/// The figures render, text included, without system font libraries: a short run's path
/// and thrust figures and a sweep figure, in SVG and PNG.
#[test]
fn figures_render_in_svg_and_png() {
    use asr_models::figures::{run_figures, sweep_figure};
    use asr_models::scenario::Scenario;
    use asr_models::simulation::run;
    let scenario = Scenario {
        duration: 3.0,
        ..Scenario::a()
    };
    let result = run(&scenario).expect("the loop runs");
    let dir = std::env::temp_dir().join(format!("asr-figures-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    run_figures(&dir, &scenario, &result).expect("figures");
    sweep_figure(
        &dir,
        &[("A".into(), 10.0, 0.1, 0.2), ("A".into(), 50.0, 0.2, 0.3)],
    )
    .expect("sweep");
    for name in [
        "A_path.svg",
        "A_path.png",
        "A_thrust.svg",
        "A_thrust.png",
        "sweep.svg",
        "sweep.png",
    ] {
        let bytes = std::fs::read(dir.join(name)).unwrap_or_default();
        assert!(bytes.len() > 1000, "{name}: {} bytes", bytes.len());
    }
    let svg = std::fs::read_to_string(dir.join("A_path.svg")).unwrap();
    assert!(svg.contains("scenario A"), "the title is drawn as text");
    std::fs::remove_dir_all(&dir).ok();
}

/// Scenario A, period by period: every re-planner solve converges and passes the witness's
/// KKT check (1e-8); every tracker QP is the witness's QP at the same linearisation point
/// (1e-9) and its answer the witness's solution (1e-6); the raw QP thrusts lie within
/// [-3, 3] N to 1e-9.
#[test]
fn scenario_a_solves_are_the_witness_solves() {
    use asr_models::scenario::Scenario;
    use asr_models::simulation::run_with;
    use mpc_runtime::mpc::Status;
    use mpc_runtime::reference::mpc::{condensed, kkt_residual, solve as witness};
    use mpc_runtime::reference::qp::ReferenceStatus;
    use mpc_tests::asr::{replanner_data, tracker_data};

    let (mut periods, mut worst_kkt, mut worst_qp, mut worst_z) = (0, 0.0f64, 0.0f64, 0.0f64);
    let mut worst_projection = 0.0f64;
    let mut again = AsrReplanner::new();
    let result = run_with(&Scenario::a(), &mut |k, layers| {
        let r = layers.last_replan.as_ref().expect("the re-planner ran");
        assert_eq!(r.step.status, Status::Converged, "period {k}: re-planner");
        let moves: Vec<Vec<f64>> = r.step.moves.iter().map(|m| m.to_array().to_vec()).collect();
        let kkt = kkt_residual::<AsrReplanner>(&replanner_data(r), &moves);
        assert!(kkt <= 1e-8, "period {k}: witness KKT residual {kkt:e}");
        worst_kkt = worst_kkt.max(kkt);
        // Its warm start is the previous moves as they were: the same solve started from its
        // own answer stays there, in one QP.
        again.set_moves(&r.step.moves);
        let same = again
            .solve(&r.state, &r.reference, &r.params)
            .expect("the re-solve runs");
        let moved = (0..2).fold(0.0f64, |m, j| {
            m.max((same.moves[j].r - r.step.moves[j].r).abs())
        });
        assert!(
            same.iterations == 1 && moved <= 1e-7,
            "period {k}: re-solved from its answer in {} iterations, moved {moved:e}",
            same.iterations
        );

        let t = layers.last_track.as_ref().expect("the tracker ran");
        let data = tracker_data(t);
        let view = condensed::<AsrTrackerRti>(&data, &data.start_moves);
        let qp = layers.tracker().qp();
        let flat = |m: &Vec<Vec<f64>>| m.iter().flatten().copied().collect::<Vec<f64>>();
        let gap = relative_gap(qp.h.as_flattened(), &flat(&view.h))
            .max(relative_gap(&qp.g, &view.g))
            .max(relative_gap(qp.a.as_flattened(), &flat(&view.a)));
        assert!(
            gap <= 1e-9,
            "period {k}: QP differs from the witness's by {gap:e}"
        );
        worst_qp = worst_qp.max(gap);
        let w = witness::<AsrTrackerRti>(&data);
        assert_eq!(w.status, ReferenceStatus::Solved, "period {k}: witness");
        let z: Vec<f64> = t
            .step
            .moves
            .iter()
            .flat_map(|m| m.to_array())
            .chain(t.step.slacks)
            .collect();
        let zgap = mpc_tests::relative_gap(&z, &w.z);
        assert!(zgap <= 1e-6, "period {k}: solution gap {zgap:e}");
        worst_z = worst_z.max(zgap);
        assert!(
            t.step.bound_projection <= 1e-9,
            "period {k}: raw thrust outside by {:e}",
            t.step.bound_projection
        );
        worst_projection = worst_projection.max(t.step.bound_projection);
        periods += 1;
    })
    .expect("the loop runs");
    assert!(result.reached_end && periods == result.records.len());
    eprintln!(
        "scenario A: {periods} periods; re-planner worst witness KKT {worst_kkt:.1e}; tracker QP worst gap {worst_qp:.1e}, solution worst gap {worst_z:.1e}, raw thrust worst outside {worst_projection:.1e} N"
    );
}

/// The fast and far-off runs: some thruster sits at its limit for at least 10 consecutive
/// periods, the raw QP thrusts stay within [-3, 3] N (1e-9) with nothing clamping them,
/// and the robot still converges to the path (within 0.1 m over the last second) and
/// reaches its end without touching the obstacle.
#[test]
fn saturating_runs_hold_the_limits_and_converge() {
    use asr_models::scenario::Scenario;
    use asr_models::simulation::run;
    for scenario in [Scenario::fast(), Scenario::far_off()] {
        let result = run(&scenario).expect("the loop runs");
        let longest = result.longest_at_thrust_limit();
        let last: f64 = result
            .records
            .iter()
            .rev()
            .take(20)
            .map(|r| r.path_error)
            .fold(0.0, f64::max);
        let projection = result
            .records
            .iter()
            .map(|r| r.bound_projection)
            .fold(0.0, f64::max);
        let clearance = result.clearance(&scenario.course.obstacles);
        eprintln!(
            "scenario {}: {} periods, {longest} consecutive at a thrust limit, max thrust {:.4} N, raw QP outside by {projection:e}, path error over the last second {last:.3} m, clearance {clearance:?}",
            scenario.name,
            result.records.len(),
            result.max_thrust()
        );
        assert!(
            longest >= 10,
            "{}: {longest} periods at a limit",
            scenario.name
        );
        assert!(projection <= 1e-9 && result.clamps == 0);
        assert!(result.max_thrust() <= F_MAX + 1e-9);
        assert!(
            result.reached_end && last <= 0.1,
            "{}: last error {last}",
            scenario.name
        );
        assert!(clearance.iter().all(|c| *c > 0.0));
    }
}

/// The paper's Fig. 8 claim on A: the APF baseline, through the same tracker, oscillates
/// its heading more near the obstacle than the re-planner (and both keep the body clear).
#[test]
fn apf_oscillates_more_than_the_replanner_on_a() {
    use asr_models::apf::Apf;
    use asr_models::course::Planner;
    use asr_models::scenario::Scenario;
    use asr_models::simulation::run;
    use asr_models::summary::Summary;
    let mpc = Scenario::a();
    let mut apf = Scenario::a();
    apf.course.planner = Planner::Apf(Apf::default());
    let [m, a] = [&mpc, &apf].map(|s| Summary::new(s, &run(s).expect("the loop runs")));
    eprintln!(
        "scenario A: heading oscillation index MPC {} APF {}; clearance MPC {:?} APF {:?}; RMS error MPC {:.3} APF {:.3}",
        m.heading_oscillation,
        a.heading_oscillation,
        m.min_clearance,
        a.min_clearance,
        m.rms_error,
        a.rms_error
    );
    assert!(a.heading_oscillation > m.heading_oscillation);
    assert!(a.reached_end && a.min_clearance.iter().all(|c| *c > 0.0));
}

/// Sensor faults in scenario A: the measured state is NaN for 10 periods (both layers fall
/// back on their shifted plans), then for 40 (the plans run out and the safe outputs take
/// over: hold the pose, no thrust). The record says which, no thrust outside [-3, 3] N is
/// applied, and the run recovers: it reaches the end without touching the obstacle.
#[test]
fn sensor_faults_fall_back_and_recover() {
    use asr_models::scenario::Scenario;
    use asr_models::simulation::run_measured;
    use asr_models::summary::{Fallbacks, Summary};
    use asr_models::two_layer::Source;
    let faulty = |k: usize| (200..210).contains(&k) || (600..640).contains(&k);
    let scenario = Scenario::a();
    let result = run_measured(
        &scenario,
        &mut |k, x| if faulty(k) { [f64::NAN; 5] } else { x },
        &mut |_, _| {},
    )
    .expect("the loop runs");
    let sources = |range: std::ops::Range<usize>, layer: usize| -> Vec<Source> {
        result.records[range]
            .iter()
            .map(|r| r.sources[layer])
            .collect()
    };
    for layer in 0..2 {
        assert!(
            sources(200..210, layer)
                .iter()
                .all(|s| *s == Source::Shifted)
        );
        let long = sources(600..640, layer);
        assert!(long[..19].iter().all(|s| *s == Source::Shifted), "{long:?}");
        assert!(long[19..].iter().all(|s| *s == Source::Safe), "{long:?}");
        assert_eq!(result.records[640].sources[layer], Source::Solved);
    }
    let summary = Summary::new(&scenario, &result);
    let fallbacks = Fallbacks {
        shifted: 29,
        safe: 21,
    };
    assert_eq!(summary.fallbacks.replanner, fallbacks);
    assert_eq!(summary.fallbacks.tracker, fallbacks);
    let clearance = result.clearance(&scenario.course.obstacles);
    eprintln!(
        "scenario A with sensor faults: fallbacks {:?}, reached end {}, clearance {clearance:?}, max thrust {:.3} N, RMS error {:.3} m",
        summary.fallbacks,
        result.reached_end,
        result.max_thrust(),
        summary.rms_error
    );
    assert!(result.reached_end && clearance.iter().all(|c| *c > 0.0));
    assert!(result.max_thrust() <= F_MAX && result.clamps == 0);
}

/// A small sample of `asr robustness --seed 1`: its first three draws, and its hardest (the
/// runs that touched an obstacle or ran out of time before the planners kept the body's
/// radius clear and aimed into the current). With the plant's masses and damping off by up
/// to 20%, a current of up to 0.05 m/s and noise on every measured state, no run touches an
/// obstacle or violates a limit, and every run reaches the end.
#[test]
fn robustness_sample_has_no_collision_or_violation() {
    use asr_models::robustness::{Report, Trial, run_trial};
    use asr_models::scenario::Scenario;
    let hardest: [&[u64]; 2] = [&[121], &[27, 61, 187, 299, 313]];
    for (scenario, hardest) in [Scenario::a(), Scenario::b()].into_iter().zip(hardest) {
        let outcomes: Vec<_> = (0..3)
            .chain(hardest.iter().copied())
            .map(|k| run_trial(&scenario, &Trial::draw(1, k)))
            .collect();
        let report = Report::new(&scenario.name, &outcomes);
        let row = asr_models::report::robustness_table(std::slice::from_ref(&report));
        eprintln!("{row}");
        for o in &outcomes {
            eprintln!(
                "  mass x{:.3}, damping x{:.3}, current {:.3?}: clearance {:?}, RMS error {:.3} m, fallbacks {}",
                o.trial.deviation.mass,
                o.trial.deviation.damping,
                o.trial.deviation.current,
                o.summary.min_clearance,
                o.summary.rms_error,
                o.fallbacks
            );
        }
        assert_eq!(report.collisions, 0, "{row}");
        assert_eq!(report.runs_with_violations, 0, "{row}");
        assert_eq!(report.reached_end, report.runs, "{row}");
    }
}

/// Determinism: the same scenario gives bit-identical records (solve times aside) in two
/// runs on two threads.
#[test]
fn runs_are_bit_identical_across_threads() {
    use asr_models::scenario::Scenario;
    use asr_models::simulation::run;
    let scenario = Scenario {
        duration: 20.0,
        ..Scenario::b()
    };
    let runs: Vec<_> = (0..2)
        .map(|_| {
            let s = scenario.clone();
            std::thread::spawn(move || run(&s).expect("the loop runs"))
        })
        .map(|h| h.join().expect("the thread ends"))
        .collect();
    let strip = |r: &asr_models::simulation::Run| {
        r.records
            .iter()
            .map(|x| {
                let mut x = *x;
                x.solve_time = [0.0; 2];
                x
            })
            .collect::<Vec<_>>()
    };
    let (a, b) = (strip(&runs[0]), strip(&runs[1]));
    assert_eq!(a.len(), 400);
    for (x, y) in a.iter().zip(&b) {
        assert!(
            x.state
                .iter()
                .zip(&y.state)
                .all(|(p, q)| p.to_bits() == q.to_bits())
                && x.thrust
                    .iter()
                    .zip(&y.thrust)
                    .all(|(p, q)| p.to_bits() == q.to_bits()),
            "period {}: {x:?} vs {y:?}",
            x.time
        );
    }
    assert_eq!(a, b);
}

/// The controller stands on its own: `TwoLayer` on B's course, stepped by a plain loop of
/// this test's own (`step` from the plant's state, the thrusts into the plant), gives the
/// simulation harness's thrusts bit for bit over 200 periods, and its plans' start points,
/// sources and iterations.
#[test]
fn the_controller_steps_without_the_harness() {
    use asr_models::scenario::Scenario;
    use asr_models::simulation::run;
    use asr_models::two_layer::{Source, TwoLayer};
    let mut scenario = Scenario::b();
    scenario.duration = 200.0 * T;
    let harness = run(&scenario).expect("the loop runs");
    let mut controller = TwoLayer::new(scenario.course.clone());
    let mut plant = Plant::new(scenario.start);
    for record in &harness.records {
        let (plan, thrust) = controller.step(&plant.state).expect("B fits the layers");
        let start = scenario.course.path.point(plan.s_start);
        assert_eq!(
            thrust.thrust.map(f64::to_bits),
            record.thrust.map(f64::to_bits)
        );
        assert_eq!(start, record.start);
        assert_eq!([plan.source, thrust.source], [Source::Solved; 2]);
        assert_eq!([plan.iterations, thrust.qp_iterations], record.iterations);
        plant.advance(&thrust.thrust, T);
    }
    assert_eq!(harness.records.len(), 200);
}

/// The re-planner's reference heading in a current: the velocity through the water at the
/// crab angle plus the current points along the path, at the speed over ground reported;
/// in still water it is the path's own heading and the surge speed.
#[test]
fn crab_angle_holds_the_path_in_a_current() {
    use asr_models::two_layer::{MAX_CRAB, crab};
    assert_eq!(crab(0.3, 0.15, [0.0, 0.0]), (0.3, 0.15));
    for (heading, current) in [
        (0.0, [0.0, 0.05]),
        (1.2, [0.03, -0.04]),
        (-2.5, [-0.05, 0.01]),
        (0.7, [0.04, 0.04]),
    ] {
        let (aim, ground) = crab(heading, 0.15, current);
        let v = [0.15 * aim.cos() + current[0], 0.15 * aim.sin() + current[1]];
        let (tangent, normal) = (
            [heading.cos(), heading.sin()],
            [-heading.sin(), heading.cos()],
        );
        let across = v[0] * normal[0] + v[1] * normal[1];
        let along = v[0] * tangent[0] + v[1] * tangent[1];
        assert!(
            across.abs() <= 1e-15,
            "{heading} {current:?}: across {across}"
        );
        assert!((along - ground).abs() <= 1e-15, "{heading} {current:?}");
        assert!((aim - heading).abs() <= MAX_CRAB);
    }
    // A current across the path faster than the robot: the largest crab angle, still onward.
    let (aim, ground) = crab(0.0, 0.15, [0.0, -0.5]);
    assert!((aim - MAX_CRAB).abs() <= 1e-15 && ground > 0.0);
}

/// The tracker with its state limits declared `hard` (`AsrTrackerHard`, as a user who wants
/// them held in the prediction would write it), driven by the same two-layer loop.
struct HardLimits(Box<mpc_generated::asr_tracker_rti::AsrTrackerHard>);

impl asr_models::two_layer::Tracker for HardLimits {
    fn fresh() -> Box<Self> {
        Box::new(HardLimits(Box::new(
            mpc_generated::asr_tracker_rti::AsrTrackerHard::new(),
        )))
    }

    fn solve_step(
        &mut self,
        state: &asr_models::controllers::AsrTrackerRtiState,
        reference: &asr_models::controllers::AsrTrackerRtiReference,
        params: &asr_models::controllers::AsrTrackerRtiParams,
    ) -> Result<asr_models::controllers::AsrTrackerRtiStep, mpc_runtime::mpc::SolveError> {
        use asr_models::controllers::{AsrTrackerRtiInput, AsrTrackerRtiState, AsrTrackerRtiStep};
        use mpc_generated::asr_tracker_rti::{
            AsrTrackerHardInput, AsrTrackerHardParams, AsrTrackerHardReference, AsrTrackerHardState,
        };
        let hard_input = |i: &AsrTrackerRtiInput| AsrTrackerHardInput::from_array(i.to_array());
        let step = self.0.solve(
            &AsrTrackerHardState::from_array(state.to_array()),
            &AsrTrackerHardReference {
                track: reference.track,
                input: hard_input(&reference.input),
                previous_input: hard_input(&reference.previous_input),
            },
            &AsrTrackerHardParams::from_scalars(params.scalars()),
        )?;
        let input = |i: AsrTrackerHardInput| AsrTrackerRtiInput::from_array(i.to_array());
        Ok(AsrTrackerRtiStep {
            input: input(step.input),
            moves: step.moves.map(input),
            states: step
                .states
                .map(|x| AsrTrackerRtiState::from_array(x.to_array())),
            // The limits are rows: no slack, none of them used.
            slacks: [0.0; <asr_models::controllers::AsrTrackerRti>::SLACKS],
            objective: step.objective,
            iterations: step.iterations,
            qp_iterations: step.qp_iterations,
            kkt_residual: step.kkt_residual,
            step_length: step.step_length,
            status: step.status,
            max_row_violation: step.max_row_violation,
            bound_projection: step.bound_projection,
            operations: step.operations,
        })
    }

    fn next_start(&self) -> [asr_models::controllers::AsrTrackerRtiInput; 2] {
        self.0
            .start_moves()
            .map(|m| asr_models::controllers::AsrTrackerRtiInput::from_array(m.to_array()))
    }
}

/// With the state limits hard the same loop runs: on A and B they never bind (the soft
/// tracker's slacks are zero there too), the tracker solves every period, and the closed
/// loops are the soft tracker's; with the measurement lost for 10 and then 40 periods, the
/// hard tracker's `Err` falls back as the soft one's does (shifted, then safe) and solves
/// again when it is back. A surge measured at 4 u_max is still brought within the limit at
/// `x_1` (the damping and the thrust leave no state it cannot), so the QP stays feasible.
#[test]
fn hard_state_limits_run_the_same_loop() {
    use asr_models::scenario::Scenario;
    use asr_models::simulation::{Run, run_layers, run_measured};
    use asr_models::two_layer::{Source, TwoLayer};
    let hard = |scenario: &Scenario, measure: &mut dyn FnMut(usize, [f64; 5]) -> [f64; 5]| {
        let mut layers = TwoLayer::<HardLimits>::with_tracker(scenario.course.clone());
        run_layers(
            &mut layers,
            scenario,
            &Deviation::default(),
            measure,
            &mut |_, _| {},
        )
        .expect("the loop runs")
    };
    let tracker_sources =
        |run: &Run| -> Vec<Source> { run.records.iter().map(|r| r.sources[1]).collect() };
    let largest_gap = |a: &Run, b: &Run| {
        a.records
            .iter()
            .zip(&b.records)
            .flat_map(|(h, s)| h.state.iter().zip(&s.state))
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
    };
    for scenario in [Scenario::a(), Scenario::b()] {
        let (hard, soft) = (
            hard(&scenario, &mut |_, x| x),
            asr_models::simulation::run(&scenario).unwrap(),
        );
        let gap = largest_gap(&hard, &soft);
        eprintln!(
            "hard limits, {}: {} periods (soft {}), largest state gap {gap:.1e}",
            scenario.name,
            hard.records.len(),
            soft.records.len()
        );
        assert!(tracker_sources(&hard).iter().all(|s| *s == Source::Solved));
        assert_eq!(hard.records.len(), soft.records.len());
        assert!(
            gap <= 1e-6,
            "{}: the closed loops differ by {gap:e}",
            scenario.name
        );
    }
    let scenario = Scenario::a();
    let lost = |k: usize| (200..210).contains(&k) || (600..640).contains(&k);
    let mut faulty = |k: usize, x: [f64; 5]| if lost(k) { [f64::NAN; 5] } else { x };
    let (hard_run, soft_run) = (
        hard(&scenario, &mut faulty),
        run_measured(&scenario, &mut faulty, &mut |_, _| {}).expect("the loop runs"),
    );
    let sources = tracker_sources(&hard_run);
    assert_eq!(sources, tracker_sources(&soft_run));
    assert!(sources[200..210].iter().all(|s| *s == Source::Shifted));
    assert!(sources[619..640].iter().all(|s| *s == Source::Safe));
    assert_eq!(sources[640], Source::Solved);
    assert!(
        hard_run.reached_end
            && hard_run
                .clearance(&scenario.course.obstacles)
                .iter()
                .all(|c| *c > 0.0)
    );
    let surge = |k: usize, mut x: [f64; 5]| {
        if (300..304).contains(&k) {
            x[3] = 4.0 * U_MAX;
        }
        x
    };
    let spiked = hard(&scenario, &mut |k, x| surge(k, x));
    assert!(
        tracker_sources(&spiked)
            .iter()
            .all(|s| *s == Source::Solved)
    );
}

/// The thrust limit is written once in the tracker's spec (`-3.0 <= f1, f2, f3, f4 <= 3.0`);
/// `params::F_MAX`, which the loop's clamp check and the figures use, is that box, as the
/// tracker's own description holds it.
#[test]
fn the_thrust_limit_is_the_trackers_input_box() {
    use mpc_runtime::mpc::{Limit, Model, Quantity};
    let d = <AsrTrackerRti as Model>::DESCRIPTION;
    for i in 0..d.inputs.len() {
        let bound = (d.bounds.iter())
            .find(|b| b.quantity == Quantity::Input(i))
            .unwrap_or_else(|| panic!("{} has no box", d.inputs[i]));
        assert_eq!(
            (bound.lower, bound.upper),
            (Limit::Constant(-F_MAX), Limit::Constant(F_MAX)),
            "{}",
            d.inputs[i]
        );
    }
}
