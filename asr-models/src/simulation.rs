//! The simulation harness: the two-layer controller against the plant, period by period,
//! each layer timed, until the robot reaches the path's end or the scenario's time runs out;
//! what each period was ([`Record`]) and what a run measured ([`Run`]).

use std::time::Instant;

use mpc_runtime::mpc::SolveError;

use crate::controllers::AsrTrackerRti;
use crate::obstacle::Obstacle;
use crate::params::{F_MAX, ROBOT_RADIUS, T};
use crate::path::Path;
use crate::plant::{Deviation, Plant};
use crate::scenario::Scenario;
use crate::two_layer::{Source, Tracker, TwoLayer, hand_over};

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
    /// The upper layer's time (start point, re-planner or APF, roll-out) and the lower
    /// layer's (the tracker) \[s\].
    pub solve_time: [f64; 2],
    /// Whether the re-planner converged.
    pub replanner_converged: bool,
    /// Whether the tracker's QP was solved (else it stopped at its iteration cap): its one
    /// real-time iteration was made in full.
    pub tracker_solved: bool,
    /// How far the tracker's raw QP thrusts lay outside its input box (its
    /// `bound_projection`).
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
    /// The smallest distance between the robot's body and each of `obstacles` \[m\]
    /// (negative: the body overlaps it).
    pub fn clearance(&self, obstacles: &[Obstacle]) -> Vec<f64> {
        obstacles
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
    let mut layers = TwoLayer::new(scenario.course.clone());
    run_layers(&mut layers, scenario, deviation, measure, on_period)
}

/// [`run_off`] with the tracker a `K` (`layers` on the scenario's course, fresh or as a
/// previous run left them).
pub fn run_layers<K: Tracker>(
    layers: &mut TwoLayer<K>,
    scenario: &Scenario,
    deviation: &Deviation,
    measure: &mut dyn FnMut(usize, [f64; 5]) -> [f64; 5],
    on_period: &mut dyn FnMut(usize, &TwoLayer<K>),
) -> Result<Run, SolveError> {
    let path = &scenario.course.path;
    let mut plant = Plant::new(scenario.start);
    plant.deviation = *deviation;
    let mut records = Vec::new();
    let mut clamps = 0;
    let mut reached_end = false;
    for k in 0..scenario.periods() {
        let record = period(layers, path, &measure(k, plant.state), &plant.state, k)?;
        // The tracker's QP holds the thrust limits: nothing here clamps (counted, to prove it).
        let applied = record.thrust.map(|f| f.clamp(-F_MAX, F_MAX));
        clamps += usize::from(applied != record.thrust);
        plant.advance(&applied, T);
        records.push(record);
        on_period(k, layers);
        // The end: the path's last point within reach (the body's radius twice over).
        let end = path.end();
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

/// Period `k` of `layers` from the `measured` state, each layer timed; the record keeps the
/// `true_state` and its distance to `path`.
fn period<K: Tracker>(
    layers: &mut TwoLayer<K>,
    path: &Path,
    measured: &[f64; 5],
    true_state: &[f64; 5],
    k: usize,
) -> Result<Record, SolveError> {
    let clock = Instant::now();
    let plan = layers.plan(measured)?;
    let plan_time = clock.elapsed().as_secs_f64();
    let local_plan = hand_over(&plan);
    let clock = Instant::now();
    let thrust = layers.track(measured, &local_plan);
    let track_time = clock.elapsed().as_secs_f64();
    Ok(Record {
        time: k as f64 * T,
        state: *true_state,
        start: path.point(plan.s_start),
        local_plan,
        thrust: thrust.thrust,
        path_error: path.closest([true_state[0], true_state[1]]).0,
        iterations: [plan.iterations, thrust.qp_iterations],
        solve_time: [plan_time, track_time],
        replanner_converged: plan.converged,
        tracker_solved: thrust.solved,
        bound_projection: thrust.bound_projection,
        sources: [plan.source, thrust.source],
    })
}
