//! The other vehicles (`mpc-vehicles`): each declared model against its hand-written one,
//! each controller against the witness on random steps, each closed loop (the hand-written
//! model as the plant) to its goal within its limits, and the differential drive in `f32`
//! against `f64`.

use mpc_vehicles::Trajectory;
use mpc_vehicles::diff_drive::{self, DiffDrive};
use mpc_vehicles::diff_drive::{DiffDriveInput, DiffDriveReference, DiffDriveState};
use mpc_vehicles::hover_quadrotor::{self, HoverQuadrotor};
use mpc_vehicles::mass_spring_damper::{self, MassSpringDamper};
use mpc_vehicles::quadrotor::{self, Quadrotor};
use mpc_vehicles::two_mass_spring_damper::{self, TwoMassSpringDamper};
use mpc_vehicles::vessel::{self, Vessel};
use proptest::prelude::*;

use crate::config;
use crate::controllers::{Case, agree, in_box};

/// Whether two vectors agree to `tol` relative to `max(1, |b_i|)`.
fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.iter()
        .zip(b)
        .all(|(x, y)| (x - y).abs() <= tol * y.abs().max(1.0))
}

proptest! {
    #![proptest_config(config::cases(300))]

    /// Each declared `dynamics` is the hand-written model's (1e-12).
    #[test]
    fn declared_models_are_the_hand_written_ones(
        s in in_box(vec![-5.0, -5.0, -3.2, -2.0, -2.0, -2.0], vec![5.0, 5.0, 3.2, 2.0, 2.0, 2.0]),
        u in in_box(vec![-10.0, -10.0], vec![10.0, 10.0]),
        current in in_box(vec![-0.3, -0.3], vec![0.3, 0.3]),
        s12 in in_box(vec![-2.0; 12], vec![2.0; 12]),
        f4 in in_box(vec![0.0; 4], vec![6.0; 4]),
    ) {
        let d = DiffDrive::dynamics(&[s[0], s[1], s[2]], &[u[0], u[1]], &[]);
        prop_assert!(close(&d, &diff_drive::derivative(&[s[0], s[1], s[2]], &[u[0], u[1]]), 1e-12));
        let x6: [f64; 6] = std::array::from_fn(|i| s[i]);
        let d = Vessel::dynamics(&x6, &[u[0], u[1]], &[current[0], current[1]]);
        prop_assert!(close(&d, &vessel::derivative(&x6, &[u[0], u[1]], &[current[0], current[1]]), 1e-12));
        let d = Quadrotor::dynamics(&x6, &[u[0], u[1]], &[]);
        prop_assert!(close(&d, &quadrotor::derivative(&x6, &[u[0], u[1]]), 1e-12));
        let d = MassSpringDamper::dynamics(&[s[0], s[3]], &[u[0]], &[]);
        prop_assert!(close(&d, &mass_spring_damper::derivative(&[s[0], s[3]], &[u[0]]), 1e-12));
        let x4: [f64; 4] = std::array::from_fn(|i| s[i + 2]);
        let d = TwoMassSpringDamper::dynamics(&x4, &[u[0]], &[]);
        prop_assert!(close(&d, &two_mass_spring_damper::derivative(&x4, &[u[0]]), 1e-12));
        let (x12, f): ([f64; 12], [f64; 4]) = (std::array::from_fn(|i| s12[i]), std::array::from_fn(|i| f4[i]));
        let d = HoverQuadrotor::dynamics(&x12, &f, &[]);
        prop_assert!(close(&d, &hover_quadrotor::derivative(&x12, &f), 1e-12));
    }
}

/// Random steps: a state in `state`, the goal row in `goal` at every stage, previous moves
/// in `moves` (one box per input), `params` run-time parameters in their box.
fn cases(
    state: (Vec<f64>, Vec<f64>),
    goal: (Vec<f64>, Vec<f64>),
    moves: (Vec<f64>, Vec<f64>),
    control: usize,
    prediction: usize,
    input_reference: Vec<f64>,
    params: (Vec<f64>, Vec<f64>),
) -> impl Strategy<Value = Case> {
    (
        in_box(state.0, state.1),
        in_box(goal.0, goal.1),
        prop::collection::vec(in_box(moves.0.clone(), moves.1.clone()), control),
        in_box(moves.0, moves.1),
        in_box(params.0, params.1),
    )
        .prop_map(
            move |(state, goal, start_moves, previous_input, params)| Case {
                start_states: Vec::new(),
                state,
                track: vec![goal; prediction],
                input_reference: input_reference.clone(),
                previous_input,
                params,
                start_moves,
                arrays: vec![],
            },
        )
}

#[test]
fn vehicles_agree_with_the_witness() {
    let t = agree(
        100,
        cases(
            (vec![-1.0, -1.0, -1.0], vec![1.0, 1.0, 1.0]),
            (vec![-2.0, -2.0, -1.0], vec![2.0, 2.0, 1.0]),
            (vec![-10.0; 2], vec![10.0; 2]),
            3,
            20,
            vec![0.0; 2],
            (vec![], vec![]),
        ),
        &mut DiffDrive::new(),
    );
    assert!(t.input_active > 0 && t.rate_active > 0, "{t:?}");
    let t = agree(
        100,
        cases(
            (
                vec![-1.0, -1.0, -1.0, 0.0, -0.2, -0.3],
                vec![1.0, 1.0, 1.0, 1.5, 0.2, 0.3],
            ),
            (vec![-10.0, -10.0], vec![10.0, 10.0]),
            (vec![-2.0, -0.5], vec![4.0, 0.5]),
            3,
            25,
            vec![0.0; 2],
            (vec![-0.2, -0.2], vec![0.2, 0.2]),
        ),
        &mut *Box::new(Vessel::new()),
    );
    assert!(t.input_active > 0 && t.soft_active > 0, "{t:?}");
    let t = agree(
        100,
        cases(
            (
                vec![-1.0, -1.0, -0.5, -1.0, -1.0, -2.0],
                vec![1.0, 1.0, 0.5, 1.0, 1.0, 2.0],
            ),
            (
                vec![-1.0, -1.0, 0.0, 0.0, 0.0, 0.0],
                vec![1.0, 1.0, 0.0, 0.0, 0.0, 0.0],
            ),
            (vec![0.0; 2], vec![4.0; 2]),
            3,
            20,
            vec![quadrotor::HOVER; 2],
            (vec![], vec![]),
        ),
        &mut *Box::new(Quadrotor::new()),
    );
    assert!(t.input_active > 0 && t.soft_active > 0, "{t:?}");
    let t = agree(
        100,
        cases(
            (vec![-1.0, -1.0], vec![1.0, 1.0]),
            (vec![-1.0, -0.5], vec![1.0, 0.5]),
            (vec![-3.0], vec![3.0]),
            4,
            30,
            vec![0.0],
            (vec![], vec![]),
        ),
        &mut MassSpringDamper::new(),
    );
    assert!(t.input_active > 0 && t.soft_active > 0, "{t:?}");
    // Every move free and 60 soft rows: the reference columns are [p2, p1, v1, v2].
    let t = agree(
        60,
        cases(
            (vec![-1.0, -0.5, -1.0, -0.5], vec![1.0, 0.5, 1.0, 0.5]),
            (vec![-1.0, -1.0, -0.2, -0.2], vec![1.0, 1.0, 0.2, 0.2]),
            (vec![-3.0], vec![3.0]),
            30,
            30,
            vec![0.0],
            (vec![], vec![]),
        ),
        &mut *Box::new(TwoMassSpringDamper::new()),
    );
    assert!(t.input_active > 0 && t.soft_active > 0, "{t:?}");
    // Twelve states, the thrust limits active where the goal is far.
    let (near, far) = (vec![-1.0, -1.0, -1.0, -0.3], vec![1.0, 1.0, 1.0, 0.3]);
    let t = agree(
        60,
        cases(
            (vec![-0.5; 12], vec![0.5; 12]),
            ([near, vec![0.0; 8]].concat(), [far, vec![0.0; 8]].concat()),
            (vec![0.0; 4], vec![hover_quadrotor::F_MAX; 4]),
            5,
            20,
            vec![hover_quadrotor::HOVER; 4],
            (vec![], vec![]),
        ),
        &mut *Box::new(HoverQuadrotor::new()),
    );
    assert!(t.input_active > 0 && t.none_active > 0, "{t:?}");
}

/// The hover quadrotor over 100 stages with 50 moves (`HoverQuadrotor100x50`, 200 QP
/// variables: its Hessian and factor made when the controller is, its linear term by the
/// adjoint) on random steps: each witness solve polishes a 2,600-row KKT system densely, so
/// a few cases.
#[test]
fn the_long_hover_quadrotor_agrees_with_the_witness() {
    use mpc_generated::hover_quadrotor::HoverQuadrotor100x50;
    let (near, far) = (vec![-1.0, -1.0, -1.0, -0.3], vec![1.0, 1.0, 1.0, 0.3]);
    let t = agree(
        4,
        cases(
            (vec![-0.5; 12], vec![0.5; 12]),
            ([near, vec![0.0; 8]].concat(), [far, vec![0.0; 8]].concat()),
            (vec![0.0; 4], vec![hover_quadrotor::F_MAX; 4]),
            50,
            100,
            vec![hover_quadrotor::HOVER; 4],
            (vec![], vec![]),
        ),
        &mut *Box::new(HoverQuadrotor100x50::new()),
    );
    assert!(t.input_active > 0, "{t:?}");
}

/// A controller too large for a small thread's stack (`HoverQuadrotor100x50`, 1.3 MB) is
/// built where it is kept: in a `static` from `new()` (a `const fn`) and prepared there, and
/// (in an optimised build) in a `Box` that its first solve prepares, each on a thread whose
/// stack is a fifth of the controller; each runs the closed loop exactly as one held and
/// prepared on a large thread's stack does.
#[test]
fn a_large_controller_is_built_and_prepared_where_it_is_kept() {
    use mpc_generated::hover_quadrotor::HoverQuadrotor100x50;
    use mpc_vehicles::hover_quadrotor::{GOAL, HOVER, START, plant};
    use std::sync::Mutex;
    const STACK: usize = 256 * 1024;
    assert!(size_of::<HoverQuadrotor100x50>() >= 5 * STACK);
    fn run(c: &mut HoverQuadrotor100x50) -> Trajectory {
        let goal = |_| (GOAL.to_vec(), vec![HOVER; 4]);
        mpc_vehicles::closed_loop_between(c, &plant, &[], &START, &[HOVER; 4], 6, &goal)
            .expect("the loop runs")
    }
    let on_thread = |stack: usize, f: fn() -> Trajectory| {
        let thread = std::thread::Builder::new().stack_size(stack).spawn(f);
        thread.expect("a thread").join().expect("the loop runs")
    };
    let on_stack = on_thread(16 * size_of::<HoverQuadrotor100x50>(), || {
        let mut c = HoverQuadrotor100x50::new();
        c.prepare();
        run(&mut c)
    });
    static SHARED: Mutex<HoverQuadrotor100x50> = Mutex::new(HoverQuadrotor100x50::new());
    let in_static = on_thread(STACK, || {
        let mut c = SHARED.lock().expect("not poisoned");
        c.prepare();
        run(&mut c)
    });
    assert_eq!(in_static, on_stack);
    if cfg!(not(debug_assertions)) {
        let boxed = on_thread(STACK, || run(&mut Box::new(HoverQuadrotor100x50::new())));
        assert_eq!(boxed, on_stack);
    }
    let moved = on_stack.states.last().expect("states")[2] - START[2];
    assert!(moved.abs() > 1e-3, "{on_stack:?}");
}

/// The largest input magnitude of a run, per input.
fn largest(t: &Trajectory) -> Vec<f64> {
    let n = t.inputs[0].len();
    (0..n)
        .map(|i| t.inputs.iter().map(|u| u[i].abs()).fold(0.0, f64::max))
        .collect()
}

/// Each closed loop, the hand-written model as the plant integrated finely, reaches its
/// goal and stays there, every input within its limits.
#[test]
fn closed_loops_reach_their_goals_within_their_limits() {
    let t = diff_drive::run(150).expect("the loop runs");
    let end = t.states.last().unwrap();
    let miss = (end[0] - diff_drive::GOAL[0]).hypot(end[1] - diff_drive::GOAL[1]);
    eprintln!(
        "diff drive: end {end:.3?}, {miss:.3} m from the goal, wheels at most {:.2?} rad/s",
        largest(&t)
    );
    assert!(miss <= 0.05 && end[2].abs() <= 0.2, "{end:?}");
    assert!(largest(&t).iter().all(|w| *w <= diff_drive::W_MAX + 1e-9));

    let t = vessel::run(300).expect("the loop runs");
    let end = t.states.last().unwrap();
    let miss = (end[0] - vessel::GOAL[0]).hypot(end[1] - vessel::GOAL[1]);
    let tau = t.inputs.iter().fold([f64::MAX, f64::MIN, 0.0], |m, u| {
        [m[0].min(u[0]), m[1].max(u[0]), m[2].max(u[1].abs())]
    });
    eprintln!(
        "vessel: end {end:.3?}, {miss:.3} m from the goal, tau_u in [{:.2}, {:.2}] N, |tau_r| <= {:.2} N m",
        tau[0], tau[1], tau[2]
    );
    // Underactuated in a current, it circles the goal: within 0.5 m at the end, within
    // 1 m over the last 10 s.
    let roam = t.states[t.states.len() - 50..]
        .iter()
        .map(|x| (x[0] - vessel::GOAL[0]).hypot(x[1] - vessel::GOAL[1]))
        .fold(0.0, f64::max);
    eprintln!("vessel: within {roam:.2} m of the goal over the last 10 s");
    assert!(miss <= 0.5 && roam <= 1.0, "{end:?}, {roam}");
    assert!(tau[0] >= -2.0 - 1e-9 && tau[1] <= 4.0 + 1e-9 && tau[2] <= 0.5 + 1e-9);

    let t = quadrotor::run(100).expect("the loop runs");
    let end = t.states.last().unwrap();
    let miss = (end[0] - quadrotor::GOAL[0]).hypot(end[1] - quadrotor::GOAL[1]);
    let (lo, hi) = t
        .inputs
        .iter()
        .flatten()
        .fold((f64::MAX, f64::MIN), |(a, b), f| (a.min(*f), b.max(*f)));
    eprintln!(
        "quadrotor: end {end:.3?}, {miss:.4} m from the goal, thrusts in [{lo:.2}, {hi:.2}] N"
    );
    assert!(miss <= 0.02 && end[2].abs() <= 0.02, "{end:?}");
    assert!(lo >= -1e-9 && hi <= quadrotor::T_MAX + 1e-9);
    assert!(
        lo <= 1e-9 || hi >= quadrotor::T_MAX - 1e-9,
        "the thrust limits bind somewhere"
    );

    let t = hover_quadrotor::run(200).expect("the loop runs");
    let end = t.states.last().unwrap();
    let (lo, hi) = t
        .inputs
        .iter()
        .flatten()
        .fold((f64::MAX, f64::MIN), |(a, b), f| (a.min(*f), b.max(*f)));
    let miss = (0..3)
        .map(|i| end[i] - hover_quadrotor::GOAL[i])
        .fold(0.0f64, |m, e| m.hypot(e));
    eprintln!(
        "hover quadrotor: end {end:.3?}, {miss:.4} m from the goal, thrusts in [{lo:.2}, {hi:.2}] N"
    );
    assert!(
        miss <= 0.02 && (end[5] - hover_quadrotor::GOAL[3]).abs() <= 0.02,
        "{end:?}"
    );
    assert!(lo >= -1e-9 && hi <= hover_quadrotor::F_MAX + 1e-9);
    assert!(
        lo <= 1e-9 || hi >= hover_quadrotor::F_MAX - 1e-9,
        "the thrust limits bind somewhere"
    );

    let t = mass_spring_damper::run(80).expect("the loop runs");
    let end = t.states.last().unwrap();
    eprintln!(
        "mass-spring-damper: end {end:.4?}, force at most {:.3?} N",
        largest(&t)
    );
    assert!(
        (end[0] - mass_spring_damper::GOAL[0]).abs() <= 1e-2 && end[1].abs() <= 1e-2,
        "{end:?}"
    );
    assert!(largest(&t)[0] <= mass_spring_damper::F_MAX + 1e-9);

    // Two masses between set-points 1 m apart: each reached by the end of its phase, the
    // force within its limits, the soft speed limits binding (the many-iteration case).
    use two_mass_spring_damper::{SWITCH, V_MAX, set_point};
    let t = two_mass_spring_damper::run(4 * SWITCH).expect("the loop runs");
    let mut sorted = t.qp_iterations.clone();
    sorted.sort_unstable();
    let speed = t
        .states
        .iter()
        .map(|x| x[1].abs().max(x[3].abs()))
        .fold(0.0, f64::max);
    eprintln!(
        "two-mass spring-damper: QP working-set changes median {} / max {}, force at most {:.3} N, speed at most {speed:.3} m/s",
        sorted[sorted.len() / 2],
        sorted[sorted.len() - 1],
        largest(&t)[0]
    );
    for phase in 1..=4 {
        let k = phase * SWITCH;
        let (goal, _) = set_point(k - 1);
        let x = &t.states[k];
        assert!(
            (x[2] - goal[2]).abs() <= 1e-2 && x[3].abs() <= 1e-2,
            "period {k}: {x:?}"
        );
    }
    assert!(largest(&t)[0] <= two_mass_spring_damper::F_MAX + 1e-9);
    assert!(speed >= V_MAX, "the soft speed limits bind");
}

/// The differential drive in `f32`: its closed loop follows the `f64` one within 1e-3 m
/// and reaches the same goal.
#[test]
fn f32_differential_drive_follows_the_f64_one() {
    let reference = diff_drive::run(150).expect("the loop runs");
    let mut c = DiffDrive::<f32>::default();
    let goal = diff_drive::GOAL.map(|v| v as f32);
    let mut x = diff_drive::START.to_vec();
    let mut previous = DiffDriveInput {
        wl: 0.0f32,
        wr: 0.0,
    };
    let mut worst = 0.0f64;
    for k in 0..150 {
        let state = DiffDriveState {
            x: x[0] as f32,
            y: x[1] as f32,
            theta: x[2] as f32,
        };
        let r = DiffDriveReference {
            track: [goal; 20],
            input: Default::default(),
            previous_input: previous,
        };
        let step = c
            .solve(&state, &r, &Default::default())
            .expect("the f32 loop solves");
        previous = step.input;
        let gap = (x[0] - reference.states[k][0]).hypot(x[1] - reference.states[k][1]);
        worst = worst.max(gap);
        x = diff_drive::plant(&x, &[f64::from(step.input.wl), f64::from(step.input.wr)]);
    }
    let miss = (x[0] - diff_drive::GOAL[0]).hypot(x[1] - diff_drive::GOAL[1]);
    eprintln!(
        "diff drive in f32: worst distance to the f64 loop {worst:.1e} m, {miss:.3} m from the goal at the end"
    );
    assert!(worst <= 1e-3 && miss <= 0.05);
}
