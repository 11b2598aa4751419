//! What every `solve` promises, whatever it is given: no allocation, no panic, a typed error
//! for an unusable argument or outcome, a finite input within the hard bounds otherwise, and
//! a controller that a failed call leaves exactly as it was.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use mpc_generated::asr_tracker::*;
use mpc_generated::bicycle::*;
use mpc_generated::double_integrator::*;
use mpc_generated::mass_spring::*;
use mpc_generated::obstacle_unicycle::*;
use mpc_generated::rate_limited::*;
use mpc_generated::soft_circle::*;
use mpc_generated::unicycle::*;
use mpc_runtime::mpc::{Argument, SolveError};

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

/// The system allocator, counting the allocations of each thread.
pub struct Counting;

// SAFETY: every call is forwarded unchanged to the system allocator; the count is a
// thread-local `Cell` without a destructor, so touching it cannot allocate or re-enter.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: the caller's contract is the system allocator's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Allocations made by this thread so far.
fn allocations() -> usize {
    ALLOCATIONS.with(|c| c.get())
}

/// Runs `f` and returns how many allocations it made on this thread.
fn counted(f: impl FnOnce()) -> usize {
    let before = allocations();
    f();
    allocations() - before
}

#[test]
fn solves_allocate_nothing() {
    // Controllers and data are made first; only the solves are counted.
    let mut di = Box::new(DoubleIntegrator::new());
    let mut ms = Box::new(MassSpring::new());
    let mut uni = Box::new(Unicycle::new());
    let mut rl = Box::new(RateLimited::new());
    let mut asr = Box::new(AsrTracker::new());
    let mut asr_unrolled = Box::new(AsrTrackerUnrolled::new());
    let ms_params = MassSpringParams::from_scalars([1.0, 0.5]);
    let rl_params = RateLimitedParams::from_scalars([0.2]);
    let asr_params = AsrTrackerParams::from_scalars([0.8]);
    let asr_unrolled_params = AsrTrackerUnrolledParams::from_scalars([0.8]);
    let mut obstacle = Box::new(ObstacleUnicycle::new());
    let mut circle = Box::new(SoftCircle::new());
    let mut bike = Box::new(Bicycle::new());
    let mut obstacles = ObstacleUnicycleParams::default();
    for o in [[0.6, 0.05, 0.2], [1.0, -0.3, 0.1]] {
        obstacles
            .obstacles
            .push(ObstacleUnicycleObstaclesEntry::from_array(o))
            .unwrap();
    }
    let circle_params = SoftCircleParams::from_scalars([0.8, 0.0, 0.09]);
    let mut solved = 0;
    let n = counted(|| {
        for k in 0..50 {
            let s = 0.1 * k as f64 - 2.0;
            solved += usize::from(
                di.solve(
                    &DoubleIntegratorState { p: s, v: 0.0 },
                    &DoubleIntegratorReference::constant([1.0, 0.0]),
                    &DoubleIntegratorParams::default(),
                )
                .is_ok(),
            );
            solved += usize::from(
                ms.solve(
                    &MassSpringState { x: s, v: 0.1 },
                    &MassSpringReference::constant([0.8]),
                    &ms_params,
                )
                .is_ok(),
            );
            solved += usize::from(
                uni.solve(
                    &UnicycleState {
                        x: s,
                        y: 0.1,
                        theta: 0.2,
                    },
                    &UnicycleReference::constant([0.5, 0.0, 0.0]),
                    &UnicycleParams::default(),
                )
                .is_ok(),
            );
            solved += usize::from(
                rl.solve(
                    &RateLimitedState {
                        h1: 1.0 + 0.01 * s,
                        h2: 1.5,
                    },
                    &RateLimitedReference::constant([2.0, 1.0]),
                    &rl_params,
                )
                .is_ok(),
            );
            let x = AsrTrackerState {
                x: 0.01 * s,
                y: 0.0,
                theta: 0.1,
                u: 0.15,
                r: 0.0,
            };
            solved += usize::from(
                asr.solve(
                    &x,
                    &AsrTrackerReference::constant([0.5, 0.1, 0.0]),
                    &asr_params,
                )
                .is_ok(),
            );
            let xu = AsrTrackerUnrolledState::from_array(x.to_array());
            solved += usize::from(
                asr_unrolled
                    .solve(
                        &xu,
                        &AsrTrackerUnrolledReference::constant([0.5, 0.1, 0.0]),
                        &asr_unrolled_params,
                    )
                    .is_ok(),
            );
        }
    });
    let nonlinear = counted(|| {
        for k in 0..20 {
            let s = 0.01 * k as f64;
            fn track<const P: usize>(v: f64) -> [[f64; 2]; P] {
                std::array::from_fn(|j| [v * 0.1 * (j + 1) as f64, 0.0])
            }
            let r = ObstacleUnicycleReference {
                track: track(0.6),
                ..Default::default()
            };
            solved += usize::from(
                obstacle
                    .solve(
                        &ObstacleUnicycleState {
                            x: s,
                            y: 0.0,
                            theta: 0.0,
                        },
                        &r,
                        &obstacles,
                    )
                    .is_ok(),
            );
            let r = SoftCircleReference {
                track: track(1.5),
                ..Default::default()
            };
            solved += usize::from(
                circle
                    .solve(&SoftCircleState { x: s, y: 0.01 }, &r, &circle_params)
                    .is_ok(),
            );
            let r = BicycleReference::constant([1.0, 0.2, 0.0, 0.5]);
            solved += usize::from(
                bike.solve(
                    &BicycleState {
                        x: s,
                        y: 0.0,
                        psi: 0.0,
                        v: 0.3,
                    },
                    &r,
                    &Default::default(),
                )
                .is_ok(),
            );
        }
    });
    assert_eq!(solved, 360, "every solve succeeds");
    assert_eq!(
        n, 0,
        "allocations during 300 solves of the linear and linearised modes"
    );
    assert_eq!(nonlinear, 0, "allocations during 60 sqp and rti solves");
    // The counter counts: a heap allocation is seen.
    assert!(counted(|| drop(std::hint::black_box(vec![1u8; 16]))) >= 1);
}

#[test]
fn non_finite_arguments_are_errors_that_change_nothing() {
    let mut c = MassSpring::new();
    let good_x = MassSpringState { x: 0.3, v: 0.0 };
    let good_r = MassSpringReference::constant([1.0]);
    let good_p = MassSpringParams::from_scalars([1.0, 0.5]);
    c.solve(&good_x, &good_r, &good_p).unwrap();
    let before = c.clone();
    let nan = f64::NAN;
    let mut bad_r = good_r;
    bad_r.track[7][0] = f64::INFINITY;
    let mut bad_prev = good_r;
    bad_prev.previous_input.f = nan;
    let mut bad_uref = good_r;
    bad_uref.input.f = f64::NEG_INFINITY;
    let cases: [(
        MassSpringState,
        MassSpringReference,
        MassSpringParams,
        Argument,
    ); 5] = [
        (
            MassSpringState { x: nan, v: 0.0 },
            good_r,
            good_p,
            Argument::State,
        ),
        (good_x, bad_r, good_p, Argument::Reference),
        (good_x, bad_uref, good_p, Argument::Reference),
        (good_x, bad_prev, good_p, Argument::PreviousInput),
        (
            good_x,
            good_r,
            MassSpringParams::from_scalars([1.0, nan]),
            Argument::Params,
        ),
    ];
    for (x, r, p, which) in cases {
        assert_eq!(c.solve(&x, &r, &p), Err(SolveError::NonFinite(which)));
    }
    // The next good call answers as the controller before the bad calls does.
    let mut fresh = before.clone();
    assert_eq!(
        c.solve(&good_x, &good_r, &good_p),
        fresh.solve(&good_x, &good_r, &good_p)
    );
}

/// `set_moves` sets exactly where the next solve starts, `start_moves` tells it, and a solve
/// leaves its answer there as the controller's warm start takes it: shifted by one stage
/// for `ObstacleUnicycle`, as it was for the ASR re-planner (`warm_start = previous`). An
/// SQP started at its own answer stays there in one iteration.
#[test]
fn set_moves_sets_the_next_start() {
    let mut c = ObstacleUnicycle::new();
    let chosen = [[0.4, 0.1], [0.5, -0.2], [0.6, 0.3]].map(ObstacleUnicycleInput::from_array);
    c.set_moves(&chosen);
    assert_eq!(c.start_moves(), chosen);
    let mut params = ObstacleUnicycleParams::default();
    let _ = params
        .obstacles
        .push(ObstacleUnicycleObstaclesEntry::from_array([0.8, 0.05, 0.2]));
    let reference = ObstacleUnicycleReference {
        track: std::array::from_fn(|k| [0.1 * (k + 1) as f64, 0.0]),
        ..Default::default()
    };
    let state = ObstacleUnicycleState::default();
    let step = c
        .solve(&state, &reference, &params)
        .expect("the solve runs");
    let m = step.moves;
    assert_eq!(c.start_moves(), [m[1], m[2], m[2]], "shifted by one stage");
    assert!(
        step.iterations > 1,
        "{} iterations from the chosen start",
        step.iterations
    );
    c.set_moves(&m);
    let again = c
        .solve(&state, &reference, &params)
        .expect("the re-solve runs");
    let moved = (0..3).fold(0.0f64, |d, j| {
        let (a, b) = (again.moves[j].to_array(), m[j].to_array());
        d.max((a[0] - b[0]).abs()).max((a[1] - b[1]).abs())
    });
    assert_eq!(again.iterations, 1, "started at its answer");
    assert!(moved <= 1e-7, "moved {moved:e} from its own answer");
    c.reset();
    assert_eq!(c.start_moves(), [ObstacleUnicycleInput::default(); 3]);

    let mut replanner = asr_models::controllers::AsrReplanner::new();
    let plan = replanner
        .solve(
            &Default::default(),
            &Default::default(),
            &asr_models::controllers::AsrReplannerParams::from_scalars([0.15, 0.5, 0.0, 0.0]),
        )
        .expect("the re-planner solves");
    assert_eq!(replanner.start_moves(), plan.moves, "as they were");
}

/// `SolveError` is an error type: it goes into a `Box<dyn Error>` with its message.
#[test]
fn solve_error_is_an_error() {
    let e: Box<dyn std::error::Error> = Box::new(SolveError::Infeasible);
    assert_eq!(e.to_string(), "the hard constraints contradict each other");
}
