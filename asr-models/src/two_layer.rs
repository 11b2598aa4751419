//! The two-layer controller of the paper: each period `T` the re-planner bends the local
//! reference around the obstacles, its moves are rolled out over the tracker's horizon and
//! fitted by quintic least squares (the paper's "5 times multiform fitting"), and the
//! tracker follows that plan with the four thrusters; the plant integrates the thrusts.

use std::time::Instant;

use mpc_runtime::mpc::{SolveError, Status};

use crate::controllers::*;
use crate::params::{F_MAX, ROBOT_RADIUS, T};
use crate::path::unwrap_near;
use crate::plant::{Deviation, Plant};
use crate::scenario::{Planner, Scenario};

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

/// Whether some thruster is at its limit (within 1e-6 N).
pub fn at_thrust_limit(thrust: &[f64; 4]) -> bool {
    thrust.iter().any(|f| f.abs() >= F_MAX - 1e-6)
}

/// One control period's record.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Record {
    /// Time \[s\].
    pub time: f64,
    /// The plant's state `(x, y, theta, u, r)`.
    pub state: [f64; 5],
    /// The start point of the local reference on the global path.
    pub start: [f64; 2],
    /// The local plan handed to the tracker: its reference `(x, y, theta)` at stages
    /// `1..=20`.
    pub local_plan: [[f64; 3]; AsrTrackerRti::HORIZON],
    /// The thrusts applied \[N\].
    pub thrust: [f64; 4],
    /// Distance to the global path \[m\].
    pub path_error: f64,
    /// Re-planner and tracker iterations (SQP, 0 for the APF planner; QP for the tracker).
    pub iterations: [usize; 2],
    /// Re-planner and tracker solve times \[s\].
    pub solve_time: [f64; 2],
    /// Whether the re-planner converged.
    pub replanner_converged: bool,
    /// Whether the tracker's QP was solved (else it stopped at its iteration cap): its one
    /// real-time iteration was made in full.
    pub tracker_solved: bool,
    /// How far the tracker's raw QP thrusts lay outside [-3, 3] N (its `bound_projection`).
    pub bound_projection: f64,
    /// Where the re-planner's and the tracker's outputs came from.
    pub sources: [Source; 2],
}

/// A whole run.
#[derive(Clone, Debug, PartialEq)]
pub struct Run {
    /// One record per period.
    pub records: Vec<Record>,
    /// Whether the robot came within twice its radius of the path's last point.
    pub reached_end: bool,
    /// Thrusts changed by the loop after the tracker (none: the QP holds the limits).
    pub clamps: usize,
}

impl Run {
    /// The smallest distance between the robot's body and each obstacle \[m\] (negative: the
    /// body overlaps it).
    pub fn clearance(&self, scenario: &Scenario) -> Vec<f64> {
        scenario
            .obstacles
            .iter()
            .map(|o| {
                self.records
                    .iter()
                    .map(|r| o.distance([r.state[0], r.state[1]]) - ROBOT_RADIUS)
                    .fold(f64::INFINITY, f64::min)
            })
            .collect()
    }

    /// RMS and largest distance to the global path \[m\].
    pub fn path_error(&self) -> (f64, f64) {
        let n = self.records.len().max(1) as f64;
        let sq: f64 = self.records.iter().map(|r| r.path_error.powi(2)).sum();
        let max = self
            .records
            .iter()
            .map(|r| r.path_error)
            .fold(0.0, f64::max);
        ((sq / n).sqrt(), max)
    }

    /// The longest stretch of consecutive periods with some thruster at its limit.
    pub fn longest_at_thrust_limit(&self) -> usize {
        let (mut longest, mut current) = (0, 0);
        for r in &self.records {
            current = if at_thrust_limit(&r.thrust) {
                current + 1
            } else {
                0
            };
            longest = longest.max(current);
        }
        longest
    }

    /// The largest thrust magnitude \[N\].
    pub fn max_thrust(&self) -> f64 {
        self.records
            .iter()
            .flat_map(|r| r.thrust)
            .fold(0.0, |m, f| m.max(f.abs()))
    }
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

/// The two layers and what they carry from one period to the next; the tracker the paper's
/// unless `K` says otherwise.
pub struct TwoLayer<K: Tracker = AsrTrackerRti> {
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

impl TwoLayer {
    /// Both controllers fresh (the paper's tracker), the start point at the path's beginning.
    pub fn new() -> Self {
        Self::with_tracker()
    }
}

impl<K: Tracker> TwoLayer<K> {
    /// Both controllers fresh, the tracker a `K`, no start point yet.
    pub fn with_tracker() -> Self {
        Self {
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

    /// Back to a fresh loop's state: both controllers reset, no start point, no previous
    /// input.
    pub fn reset(&mut self) {
        *self = Self::with_tracker();
    }

    /// The tracker (the paper's: its last QP is [`AsrTrackerRti::qp`]).
    pub fn tracker(&self) -> &K {
        &self.tracker
    }

    /// The start point's arc length (Fig. 4): the crossing of the path with the lines
    /// through the robot parallel to the axes nearest the path's end, searched within
    /// `window` ahead of the previous start and never moving back; without a crossing
    /// there, the closest point of the path, held in the same window. The first period has
    /// no previous start: it takes the closest point (a window from the path's beginning
    /// would start the plan behind a robot that starts along the path, which the APF
    /// planner then drove back to).
    fn start_point(&mut self, scenario: &Scenario, p: [f64; 2]) -> f64 {
        let Some(previous) = self.s_start else {
            let s = scenario.path.closest(p).1;
            self.s_start = Some(s);
            return s;
        };
        let (lo, hi) = (previous, previous + scenario.window);
        let best = scenario
            .path
            .crossings(p)
            .into_iter()
            .filter(|s| (lo..=hi).contains(s))
            .fold(f64::NEG_INFINITY, f64::max);
        let s = if best.is_finite() {
            best
        } else {
            scenario.path.closest(p).1.clamp(lo, hi)
        };
        let s = s.max(previous);
        self.s_start = Some(s);
        s
    }

    /// The re-planner's moves from `state`, rolled out over the tracker's horizon, and its
    /// step.
    fn replan(
        &mut self,
        scenario: &Scenario,
        state: &[f64; 5],
        s0: f64,
    ) -> Result<(Vec<[f64; 3]>, AsrReplannerStep), SolveError> {
        // The re-planner's reference: the path from the start point at the speed over
        // ground, headed into the estimated current by the crab angle that holds the path.
        let aim = |s: f64| crab(scenario.path.heading(s), scenario.speed, self.current);
        let (mut s, mut here) = (s0, aim(s0));
        let track = std::array::from_fn(|_| {
            s += here.1 * T;
            here = aim(s);
            let q = scenario.path.point(s);
            [q[0], q[1], unwrap_near(here.0, state[2])]
        });
        let reference = AsrReplannerReference {
            track,
            input: Default::default(),
            previous_input: AsrReplannerInput { r: self.previous_r },
        };
        let mut params = AsrReplannerParams {
            u0: scenario.speed,
            s_obs: scenario.s_obs,
            cx: self.current[0],
            cy: self.current[1],
            ..Default::default()
        };
        for o in &scenario.obstacles {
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

    /// One period: plan locally (the re-planner, or the APF baseline), hand over, track.
    /// A layer that fails (an error, or a capped solve with a residual above
    /// [`TRUSTED_RESIDUAL`]) is replaced by its last trusted output shifted, then by a safe
    /// one; the record says which. `Err` only for a scenario the layers cannot take (more
    /// obstacles than the re-planner's capacity).
    pub fn step(&mut self, scenario: &Scenario, state: &[f64; 5]) -> Result<Record, SolveError> {
        self.estimate_current(scenario, state);
        let p = [state[0], state[1]];
        let s0 = self.start_point(scenario, p);
        let pose = [state[0], state[1], state[2]];
        let steps = AsrTrackerRti::HORIZON;
        let clock = Instant::now();
        self.last_replan = None;
        let planned = match &scenario.planner {
            Planner::Mpc => match self.replan(scenario, state, s0) {
                Ok((rollout, step)) => trusted(step.status, step.kkt_residual, Status::Converged)
                    .then_some((rollout, step.iterations, step.status == Status::Converged)),
                Err(SolveError::Dimensions) => return Err(SolveError::Dimensions),
                Err(_) => None,
            },
            Planner::Apf(apf) => Some((apf.rollout(scenario, s0, pose, steps, T), 0, true)),
        };
        let replan_time = clock.elapsed().as_secs_f64();
        let (rollout, replanner_iterations, replanner_converged, replanner_source) = match planned {
            Some((rollout, iterations, converged)) => {
                self.plan = Some((rollout.clone(), 0));
                (rollout, iterations, converged, Source::Solved)
            }
            None => {
                let (rollout, source) = self.fallback_plan(pose);
                (rollout, 0, false, source)
            }
        };
        // Hand-over: the local plan over the tracker's horizon, fitted.
        let fitted: Vec<Vec<f64>> = (0..3)
            .map(|i| quintic_fit(&rollout.iter().map(|x| x[i]).collect::<Vec<_>>()))
            .collect();
        let local_plan: [[f64; 3]; AsrTrackerRti::HORIZON] =
            std::array::from_fn(|k| [fitted[0][k + 1], fitted[1][k + 1], fitted[2][k + 1]]);
        let tracker_reference = AsrTrackerRtiReference {
            track: local_plan,
            input: Default::default(),
            previous_input: AsrTrackerRtiInput::from_array(self.previous_thrust),
        };
        let tracker_state = AsrTrackerRtiState::from_array(*state);
        let tracker_params = self.tracker_params(scenario);
        let start_moves = self.tracker.next_start();
        let clock = Instant::now();
        let solved = self
            .tracker
            .solve_step(&tracker_state, &tracker_reference, &tracker_params);
        let track_time = clock.elapsed().as_secs_f64();
        self.last_track = None;
        let trusted = solved
            .ok()
            .filter(|step| trusted(step.status, step.kkt_residual, Status::OneIteration));
        let (thrust, qp_iterations, tracker_solved, bound_projection, tracker_source) =
            match trusted {
                Some(step) => {
                    self.last_track = Some(Solved {
                        state: tracker_state,
                        reference: tracker_reference,
                        params: tracker_params,
                        start_moves,
                        step,
                    });
                    self.thrusts = Some((step.moves.map(|m| m.to_array()), 0));
                    (
                        step.input.to_array(),
                        step.qp_iterations,
                        step.status == Status::OneIteration,
                        step.bound_projection,
                        Source::Solved,
                    )
                }
                None => {
                    let (thrust, source) = self.fallback_thrust();
                    (thrust, 0, false, 0.0, source)
                }
            };
        self.previous_thrust = thrust;
        self.last_applied = state
            .iter()
            .all(|v| v.is_finite())
            .then_some((*state, thrust));
        Ok(Record {
            time: 0.0,
            state: *state,
            start: scenario.path.point(s0),
            local_plan,
            thrust,
            path_error: scenario.path.closest(p).0,
            iterations: [replanner_iterations, qp_iterations],
            solve_time: [replan_time, track_time],
            replanner_converged,
            tracker_solved,
            bound_projection,
            sources: [replanner_source, tracker_source],
        })
    }

    /// The current estimate, corrected by how far `state` lies from where the tracker's
    /// model (with the estimate) put it a period ago: an exponential average of that
    /// velocity error with gain [`CURRENT_GAIN`], bounded by [`CURRENT_BOUND`] (offset-free
    /// MPC's disturbance estimate, for the one disturbance the water brings).
    fn estimate_current(&mut self, scenario: &Scenario, state: &[f64; 5]) {
        let Some((last, thrust)) = self.last_applied else {
            return;
        };
        if !state.iter().all(|v| v.is_finite()) {
            return;
        }
        let predicted =
            AsrTrackerRti::step(&last, &thrust, &self.tracker_params(scenario).scalars());
        for i in 0..2 {
            let error = (state[i] - predicted[i]) / T;
            self.current[i] =
                (self.current[i] + CURRENT_GAIN * error).clamp(-CURRENT_BOUND, CURRENT_BOUND);
        }
    }

    /// The tracker's run-time parameters: the scenario's soft limits, the estimated current.
    fn tracker_params(&self, scenario: &Scenario) -> AsrTrackerRtiParams {
        AsrTrackerRtiParams {
            u_max: scenario.u_max,
            r_max: scenario.r_max,
            cx: self.current[0],
            cy: self.current[1],
        }
    }

    /// The current the loop estimates [m/s].
    pub fn current(&self) -> [f64; 2] {
        self.current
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

impl Default for TwoLayer {
    fn default() -> Self {
        Self::new()
    }
}

/// Runs `scenario` until the robot reaches the path's end or the scenario's duration.
pub fn run(scenario: &Scenario) -> Result<Run, SolveError> {
    run_with(scenario, &mut |_, _| {})
}

/// [`run`], showing `on_period` each period's index and the layers as it ends (for a
/// progress bar, or to check each period's solves).
pub fn run_with(
    scenario: &Scenario,
    on_period: &mut dyn FnMut(usize, &TwoLayer),
) -> Result<Run, SolveError> {
    run_measured(scenario, &mut |_, x| x, on_period)
}

/// [`run_with`], the layers given `measure(period, true state)` instead of the true state
/// (noise, faults); the records keep the true state and its distance to the path.
pub fn run_measured(
    scenario: &Scenario,
    measure: &mut dyn FnMut(usize, [f64; 5]) -> [f64; 5],
    on_period: &mut dyn FnMut(usize, &TwoLayer),
) -> Result<Run, SolveError> {
    run_off(scenario, &Deviation::default(), measure, on_period)
}

/// [`run_measured`] with a plant that deviates from the controllers' model by `deviation`.
pub fn run_off(
    scenario: &Scenario,
    deviation: &Deviation,
    measure: &mut dyn FnMut(usize, [f64; 5]) -> [f64; 5],
    on_period: &mut dyn FnMut(usize, &TwoLayer),
) -> Result<Run, SolveError> {
    run_layers(
        &mut TwoLayer::new(),
        scenario,
        deviation,
        measure,
        on_period,
    )
}

/// [`run_off`] with the tracker a `K` (`layers` fresh, or as a previous run left them).
pub fn run_layers<K: Tracker>(
    layers: &mut TwoLayer<K>,
    scenario: &Scenario,
    deviation: &Deviation,
    measure: &mut dyn FnMut(usize, [f64; 5]) -> [f64; 5],
    on_period: &mut dyn FnMut(usize, &TwoLayer<K>),
) -> Result<Run, SolveError> {
    let mut plant = Plant::new(scenario.start);
    plant.deviation = *deviation;
    let mut records = Vec::new();
    let mut clamps = 0;
    let mut reached_end = false;
    for k in 0..periods(scenario) {
        let mut record = layers.step(scenario, &measure(k, plant.state))?;
        record.time = k as f64 * T;
        record.state = plant.state;
        record.path_error = scenario.path.closest([plant.state[0], plant.state[1]]).0;
        // The tracker's QP holds the thrust limits: nothing here clamps (counted, to prove it).
        let applied = record.thrust.map(|f| f.clamp(-F_MAX, F_MAX));
        clamps += usize::from(applied != record.thrust);
        plant.advance(&applied, T);
        records.push(record);
        on_period(k, layers);
        // The end: the path's last point within reach (the body's radius twice over).
        let end = scenario.path.end();
        let to_end = ((plant.state[0] - end[0]).powi(2) + (plant.state[1] - end[1]).powi(2)).sqrt();
        if to_end <= 2.0 * ROBOT_RADIUS {
            reached_end = true;
            break;
        }
    }
    Ok(Run {
        records,
        reached_end,
        clamps,
    })
}

/// The most periods a run of `scenario` takes.
pub fn periods(scenario: &Scenario) -> usize {
    (scenario.duration / T).ceil() as usize
}
