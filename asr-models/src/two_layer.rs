//! The two-layer controller of the paper, on a [`Course`]: each period `T` the re-planner
//! bends the local reference around the obstacles ([`TwoLayer::plan`]), its moves are rolled
//! out over the tracker's horizon and fitted by quintic least squares (the paper's "5 times
//! multiform fitting", [`hand_over`]), and the tracker follows that plan with the four
//! thrusters ([`TwoLayer::track`]). A layer whose solve fails or is not to be trusted is
//! replaced by its last trusted output, then by a safe one: that is the controller's own
//! behaviour, which a deployed robot needs as much as a simulation. Running it against a
//! plant, and timing it, is [`simulation`](crate::simulation)'s.

use mpc_runtime::mpc::{SolveError, Status};

use crate::controllers::*;
use crate::course::{Course, Planner};
use crate::params::T;
use crate::path::unwrap_near;

/// Degree of the hand-over fit.
pub const FIT_DEGREE: usize = 5;

/// The least-squares polynomial of degree [`FIT_DEGREE`] through `values` at times
/// `k T` (`k = 0..`), evaluated back at the same times.
pub fn quintic_fit(values: &[f64]) -> Vec<f64> {
    let n = values.len();
    let horizon = T * (n - 1) as f64;
    // Normalised time in [0, 1] keeps the Vandermonde matrix well conditioned.
    let tau = |k: usize| k as f64 * T / horizon;
    let v = nalgebra::DMatrix::from_fn(n, FIT_DEGREE + 1, |k, j| tau(k).powi(j as i32));
    let y = nalgebra::DVector::from_column_slice(values);
    let coefficients = v
        .clone()
        .svd(true, true)
        .solve(&y, 1e-14)
        .expect("the SVD was computed with both factors");
    (v * coefficients).iter().copied().collect()
}

/// What a layer was given in a period, the moves it started from, and what it returned:
/// enough to pose the same step to the witness.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Solved<State, Reference, Params, Input, Step> {
    /// The measured state.
    pub state: State,
    /// The reference window.
    pub reference: Reference,
    /// The run-time parameters.
    pub params: Params,
    /// The moves the solve started from (the previous period's answer as the warm start
    /// takes it).
    pub start_moves: [Input; 2],
    /// What it returned.
    pub step: Step,
}

/// The re-planner's solve of a period.
pub type ReplannerSolve = Solved<
    AsrReplannerState,
    AsrReplannerReference,
    AsrReplannerParams,
    AsrReplannerInput,
    AsrReplannerStep,
>;

/// The tracker's solve of a period.
pub type TrackerSolve = Solved<
    AsrTrackerRtiState,
    AsrTrackerRtiReference,
    AsrTrackerRtiParams,
    AsrTrackerRtiInput,
    AsrTrackerRtiStep,
>;

/// A tracker the two-layer loop can drive: the ASR tracker's problem (its model, horizon,
/// moves, reference and run-time parameters) in its records, whatever its bounds say (the
/// state limits soft as the paper has them, or hard as a user may declare them).
pub trait Tracker {
    /// A fresh tracker.
    fn fresh() -> Box<Self>;
    /// One solve from `state`.
    fn solve_step(
        &mut self,
        state: &AsrTrackerRtiState,
        reference: &AsrTrackerRtiReference,
        params: &AsrTrackerRtiParams,
    ) -> Result<AsrTrackerRtiStep, SolveError>;
    /// The moves the next solve starts from.
    fn next_start(&self) -> [AsrTrackerRtiInput; 2];
}

impl Tracker for AsrTrackerRti {
    fn fresh() -> Box<Self> {
        Box::new(AsrTrackerRti::new())
    }

    fn solve_step(
        &mut self,
        state: &AsrTrackerRtiState,
        reference: &AsrTrackerRtiReference,
        params: &AsrTrackerRtiParams,
    ) -> Result<AsrTrackerRtiStep, SolveError> {
        self.solve(state, reference, params)
    }

    fn next_start(&self) -> [AsrTrackerRtiInput; 2] {
        self.start_moves()
    }
}

/// The two layers on a course and what they carry from one period to the next; the tracker
/// the paper's unless `K` says otherwise.
pub struct TwoLayer<K: Tracker = AsrTrackerRti> {
    course: Course,
    replanner: Box<AsrReplanner>,
    tracker: Box<K>,
    /// The last start point's arc length (`None` before the first period).
    s_start: Option<f64>,
    previous_r: f64,
    previous_thrust: [f64; 4],
    /// The water current as estimated so far, and the last measured state with the thrust
    /// applied from it (what the next measurement is predicted from).
    current: [f64; 2],
    last_applied: Option<([f64; 5], [f64; 4])>,
    /// The last period's re-planner solve (none with the APF planner).
    pub last_replan: Option<ReplannerSolve>,
    /// The last period's tracker solve.
    pub last_track: Option<TrackerSolve>,
    /// The last trusted local plan (`HORIZON + 1` poses from the robot) and the periods
    /// since it was made.
    plan: Option<(Vec<[f64; 3]>, usize)>,
    /// The last trusted thrust moves and the periods since they were computed.
    thrusts: Option<([[f64; 4]; 2], usize)>,
}

/// Where a layer's output came from in a period.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub enum Source {
    /// This period's solve, trusted.
    #[default]
    Solved,
    /// The solve failed or was not to be trusted: the last trusted plan, shifted by the
    /// periods since it was made.
    Shifted,
    /// That plan was exhausted too: the safe output (the re-planner: hold the robot's pose;
    /// the tracker: no thrust, the damping stops the robot).
    Safe,
}

/// Gain of the current estimate per period: a time constant of 100 periods (5 s), which
/// keeps the measurement noise's share of the estimate near 0.015 m/s.
pub const CURRENT_GAIN: f64 = 0.01;
/// The largest current the estimate admits [m/s].
pub const CURRENT_BOUND: f64 = 0.2;

/// The largest crab angle the reference asks for \[rad\]: beyond it the current is too
/// strong across the path to be held.
pub const MAX_CRAB: f64 = 1.0;

/// The heading that keeps a robot moving at `speed` through the water on a path of tangent
/// heading `path_heading` in `current`, and its speed along the path: the crab angle `c`
/// cancels the current across the path (`speed sin c = -current . normal`), the rest of the
/// speed and the current along the path move it on. With the path's own heading as the
/// reference, a cross current holds the robot off the path by as far as it takes the
/// heading error to cancel it (0.25 m at 0.04 m/s on B).
pub fn crab(path_heading: f64, speed: f64, current: [f64; 2]) -> (f64, f64) {
    let (sin, cos) = path_heading.sin_cos();
    let across = -current[0] * sin + current[1] * cos;
    let along = current[0] * cos + current[1] * sin;
    let c = (-across / speed)
        .clamp(-MAX_CRAB.sin(), MAX_CRAB.sin())
        .asin();
    // Always onward, however strong the current against the path.
    let ground = (speed * c.cos() + along).max(0.1 * speed);
    (path_heading + c, ground)
}

/// A capped solve whose scaled KKT residual exceeds this is not trusted.
pub const TRUSTED_RESIDUAL: f64 = 1e-3;

/// Whether a layer's solve is trusted: it ended as its mode intends (`done`: the
/// re-planner's SQP `Converged`, the tracker's real-time iteration `OneIteration`, its QP
/// solved), or its scaled KKT residual is at most [`TRUSTED_RESIDUAL`].
fn trusted(status: Status, kkt_residual: f64, done: Status) -> bool {
    status == done || kkt_residual <= TRUSTED_RESIDUAL
}

/// A period's local plan, as the upper layer hands it to the tracker.
#[derive(Clone, Debug, PartialEq)]
pub struct LocalPlan {
    /// The start point's arc length on the course's path.
    pub s_start: f64,
    /// `HORIZON + 1` poses `(x, y, theta)` from the robot's, one period apart: the
    /// re-planner's moves rolled out, the APF's trajectory, or a fallback.
    pub poses: Vec<[f64; 3]>,
    /// The re-planner's SQP iterations (0 for the APF planner and for a fallback).
    pub iterations: usize,
    /// Whether the re-planner converged (the APF planner always does).
    pub converged: bool,
    /// Where the plan came from.
    pub source: Source,
}

/// A period's thrusts, as the lower layer gives them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Thrust {
    /// The thrusts to apply \[N\].
    pub thrust: [f64; 4],
    /// The tracker's QP iterations (0 for a fallback).
    pub qp_iterations: usize,
    /// Whether the tracker's QP was solved (else it stopped at its iteration cap): its one
    /// real-time iteration was made in full.
    pub solved: bool,
    /// How far the tracker's raw QP thrusts lay outside its input box (its
    /// `bound_projection`).
    pub bound_projection: f64,
    /// Where the thrusts came from.
    pub source: Source,
}

/// The tracker's reference window: the local plan at stages `1..=HORIZON`, each coordinate
/// fitted by [`quintic_fit`] over the plan's `HORIZON + 1` poses.
pub fn hand_over(plan: &LocalPlan) -> [[f64; 3]; AsrTrackerRti::HORIZON] {
    let fitted: Vec<Vec<f64>> = (0..3)
        .map(|i| quintic_fit(&plan.poses.iter().map(|x| x[i]).collect::<Vec<_>>()))
        .collect();
    std::array::from_fn(|k| [fitted[0][k + 1], fitted[1][k + 1], fitted[2][k + 1]])
}

impl TwoLayer {
    /// Both controllers fresh on `course` (the paper's tracker), no start point yet.
    pub fn new(course: Course) -> Self {
        Self::with_tracker(course)
    }
}

impl<K: Tracker> TwoLayer<K> {
    /// Both controllers fresh on `course`, the tracker a `K`, no start point yet.
    pub fn with_tracker(course: Course) -> Self {
        Self {
            course,
            replanner: Box::new(AsrReplanner::new()),
            tracker: K::fresh(),
            s_start: None,
            previous_r: 0.0,
            previous_thrust: [0.0; 4],
            current: [0.0; 2],
            last_applied: None,
            last_replan: None,
            last_track: None,
            plan: None,
            thrusts: None,
        }
    }

    /// Back to a fresh controller's state on the same course: both layers reset, no start
    /// point, no previous input.
    pub fn reset(&mut self) {
        *self = Self::with_tracker(self.course.clone());
    }

    /// The course it follows.
    pub fn course(&self) -> &Course {
        &self.course
    }

    /// The tracker (the paper's: its last QP is [`AsrTrackerRti::qp`]).
    pub fn tracker(&self) -> &K {
        &self.tracker
    }

    /// The current the controller estimates [m/s].
    pub fn current(&self) -> [f64; 2] {
        self.current
    }

    /// One period, both layers: [`plan`](Self::plan), [`hand_over`], [`track`](Self::track).
    pub fn step(&mut self, state: &[f64; 5]) -> Result<(LocalPlan, Thrust), SolveError> {
        let plan = self.plan(state)?;
        let thrust = self.track(state, &hand_over(&plan));
        Ok((plan, thrust))
    }

    /// The upper layer's period from the measured `state`: the current estimate updated, the
    /// start point found, the local plan made by the course's planner, or the fallback's. `Err`
    /// only for a course the layers cannot take (more obstacles than the re-planner's
    /// capacity).
    pub fn plan(&mut self, state: &[f64; 5]) -> Result<LocalPlan, SolveError> {
        self.estimate_current(state);
        let s_start = self.start_point([state[0], state[1]]);
        let pose = [state[0], state[1], state[2]];
        self.last_replan = None;
        let planned = match self.course.planner {
            Planner::Mpc => match self.replan(state, s_start) {
                Ok((poses, step)) => trusted(step.status, step.kkt_residual, Status::Converged)
                    .then_some((poses, step.iterations, step.status == Status::Converged)),
                Err(SolveError::Dimensions) => return Err(SolveError::Dimensions),
                Err(_) => None,
            },
            Planner::Apf(apf) => {
                let c = &self.course;
                let poses = apf.rollout(
                    &c.path,
                    &c.obstacles,
                    c.speed,
                    s_start,
                    pose,
                    AsrTrackerRti::HORIZON,
                );
                Some((poses, 0, true))
            }
        };
        Ok(match planned {
            Some((poses, iterations, converged)) => {
                self.plan = Some((poses.clone(), 0));
                LocalPlan {
                    s_start,
                    poses,
                    iterations,
                    converged,
                    source: Source::Solved,
                }
            }
            None => {
                let (poses, source) = self.fallback_plan(pose);
                LocalPlan {
                    s_start,
                    poses,
                    iterations: 0,
                    converged: false,
                    source,
                }
            }
        })
    }

    /// The lower layer's period: the tracker's thrusts from the measured `state` along
    /// `reference` (the [`hand_over`] of this period's plan), or the fallback's.
    pub fn track(
        &mut self,
        state: &[f64; 5],
        reference: &[[f64; 3]; AsrTrackerRti::HORIZON],
    ) -> Thrust {
        let tracker_reference = AsrTrackerRtiReference {
            track: *reference,
            input: Default::default(),
            previous_input: AsrTrackerRtiInput::from_array(self.previous_thrust),
        };
        let tracker_state = AsrTrackerRtiState::from_array(*state);
        let tracker_params = self.tracker_params();
        let start_moves = self.tracker.next_start();
        let solved = self
            .tracker
            .solve_step(&tracker_state, &tracker_reference, &tracker_params);
        self.last_track = None;
        let trusted = solved
            .ok()
            .filter(|step| trusted(step.status, step.kkt_residual, Status::OneIteration));
        let thrust = match trusted {
            Some(step) => {
                self.last_track = Some(Solved {
                    state: tracker_state,
                    reference: tracker_reference,
                    params: tracker_params,
                    start_moves,
                    step,
                });
                self.thrusts = Some((step.moves.map(|m| m.to_array()), 0));
                Thrust {
                    thrust: step.input.to_array(),
                    qp_iterations: step.qp_iterations,
                    solved: step.status == Status::OneIteration,
                    bound_projection: step.bound_projection,
                    source: Source::Solved,
                }
            }
            None => {
                let (thrust, source) = self.fallback_thrust();
                Thrust {
                    thrust,
                    qp_iterations: 0,
                    solved: false,
                    bound_projection: 0.0,
                    source,
                }
            }
        };
        self.previous_thrust = thrust.thrust;
        self.last_applied = state
            .iter()
            .all(|v| v.is_finite())
            .then_some((*state, thrust.thrust));
        thrust
    }

    /// The start point's arc length (Fig. 4): the crossing of the path with the lines
    /// through the robot parallel to the axes nearest the path's end, searched within
    /// `window` ahead of the previous start and never moving back; without a crossing
    /// there, the closest point of the path, held in the same window. The first period has
    /// no previous start: it takes the closest point (a window from the path's beginning
    /// would start the plan behind a robot that starts along the path, which the APF
    /// planner then drove back to).
    fn start_point(&mut self, p: [f64; 2]) -> f64 {
        let Some(previous) = self.s_start else {
            let s = self.course.path.closest(p).1;
            self.s_start = Some(s);
            return s;
        };
        let (lo, hi) = (previous, previous + self.course.window);
        let best = self
            .course
            .path
            .crossings(p)
            .into_iter()
            .filter(|s| (lo..=hi).contains(s))
            .fold(f64::NEG_INFINITY, f64::max);
        let s = if best.is_finite() {
            best
        } else {
            self.course.path.closest(p).1.clamp(lo, hi)
        };
        let s = s.max(previous);
        self.s_start = Some(s);
        s
    }

    /// The re-planner's moves from `state`, rolled out over the tracker's horizon, and its
    /// step.
    fn replan(
        &mut self,
        state: &[f64; 5],
        s0: f64,
    ) -> Result<(Vec<[f64; 3]>, AsrReplannerStep), SolveError> {
        // The re-planner's reference: the path from the start point at the speed over
        // ground, headed into the estimated current by the crab angle that holds the path.
        let course = &self.course;
        let aim = |s: f64| crab(course.path.heading(s), course.speed, self.current);
        let (mut s, mut here) = (s0, aim(s0));
        let track = std::array::from_fn(|_| {
            s += here.1 * T;
            here = aim(s);
            let q = course.path.point(s);
            [q[0], q[1], unwrap_near(here.0, state[2])]
        });
        let reference = AsrReplannerReference {
            track,
            input: Default::default(),
            previous_input: AsrReplannerInput { r: self.previous_r },
        };
        let mut params = AsrReplannerParams {
            u0: course.speed,
            s_obs: course.s_obs,
            cx: self.current[0],
            cy: self.current[1],
            ..Default::default()
        };
        for o in &course.obstacles {
            let [ox, oy] = o.centre();
            let entry = AsrReplannerObstaclesEntry {
                ox,
                oy,
                radius: o.planning_radius(),
            };
            params
                .obstacles
                .push(entry)
                .map_err(|_| SolveError::Dimensions)?;
        }
        let pose = AsrReplannerState {
            x: state[0],
            y: state[1],
            theta: state[2],
        };
        let start_moves = self.replanner.start_moves();
        let plan = self.replanner.solve(&pose, &reference, &params)?;
        self.last_replan = Some(Solved {
            state: pose,
            reference,
            params,
            start_moves,
            step: plan,
        });
        self.previous_r = plan.input.r;
        let mut rollout = vec![[state[0], state[1], state[2]]];
        for k in 0..AsrTrackerRti::HORIZON {
            let m = plan.moves[k.min(AsrReplanner::MOVES - 1)].r;
            rollout.push(AsrReplanner::step(&rollout[k], &[m], &params.scalars()));
        }
        Ok((rollout, plan))
    }

    /// The current estimate, corrected by how far `state` lies from where the tracker's
    /// model (with the estimate) put it a period ago: an exponential average of that
    /// velocity error with gain [`CURRENT_GAIN`], bounded by [`CURRENT_BOUND`] (offset-free
    /// MPC's disturbance estimate, for the one disturbance the water brings).
    fn estimate_current(&mut self, state: &[f64; 5]) {
        let Some((last, thrust)) = self.last_applied else {
            return;
        };
        if !state.iter().all(|v| v.is_finite()) {
            return;
        }
        let predicted = AsrTrackerRti::step(&last, &thrust, &self.tracker_params().scalars());
        for i in 0..2 {
            let error = (state[i] - predicted[i]) / T;
            self.current[i] =
                (self.current[i] + CURRENT_GAIN * error).clamp(-CURRENT_BOUND, CURRENT_BOUND);
        }
    }

    /// The tracker's run-time parameters: the course's soft limits, the estimated current.
    fn tracker_params(&self) -> AsrTrackerRtiParams {
        AsrTrackerRtiParams {
            u_max: self.course.u_max,
            r_max: self.course.r_max,
            cx: self.current[0],
            cy: self.current[1],
        }
    }

    /// The last trusted local plan advanced by one more period (its last pose held), while
    /// it lasts; then the safe plan: hold `pose`.
    fn fallback_plan(&mut self, pose: [f64; 3]) -> (Vec<[f64; 3]>, Source) {
        let steps = AsrTrackerRti::HORIZON;
        match &mut self.plan {
            Some((plan, age)) if *age + 1 < steps => {
                *age += 1;
                let at = |k: usize| plan[(k + *age).min(steps)];
                ((0..=steps).map(at).collect(), Source::Shifted)
            }
            _ => {
                self.plan = None;
                // A pose that is not finite leaves the tracker without a state to solve
                // from too: its own fallback applies, whatever this plan says.
                let hold = if pose.iter().all(|v| v.is_finite()) {
                    pose
                } else {
                    [0.0; 3]
                };
                (vec![hold; steps + 1], Source::Safe)
            }
        }
    }

    /// The last trusted thrust moves advanced by one more period (the second move, held to
    /// the horizon), while they last; then no thrust.
    fn fallback_thrust(&mut self) -> ([f64; 4], Source) {
        match &mut self.thrusts {
            Some((moves, age)) if *age + 1 < AsrTrackerRti::HORIZON => {
                *age += 1;
                (moves[(*age).min(AsrTrackerRti::MOVES - 1)], Source::Shifted)
            }
            _ => {
                self.thrusts = None;
                ([0.0; 4], Source::Safe)
            }
        }
    }
}
