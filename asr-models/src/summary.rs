//! What a run is judged by, as data: clearance, path error, thrust use, limit violations,
//! heading oscillation near obstacles, and the two layers' times and iterations; what a run
//! of a controller under test can fail at. [`report`](crate::report) renders it.

use serde::Serialize;

use crate::scenario::Scenario;
use crate::simulation::{Record, Run, at_thrust_limit};
use crate::two_layer::Source;

/// Smallest, median, 99th percentile and largest of a sample.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Spread {
    /// Smallest.
    pub min: f64,
    /// Median.
    pub median: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

impl Spread {
    /// Of `values` (empty gives zeros).
    pub fn of(mut values: Vec<f64>) -> Spread {
        if values.is_empty() {
            return Spread::default();
        }
        values.sort_by(f64::total_cmp);
        let at = |q: f64| values[((values.len() - 1) as f64 * q).round() as usize];
        Spread {
            min: values[0],
            median: at(0.5),
            p99: at(0.99),
            max: values[values.len() - 1],
        }
    }
}

/// One value per layer of the two-layer controller.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Layers<T> {
    /// The re-planner's.
    pub replanner: T,
    /// The tracker's.
    pub tracker: T,
}

impl<T> Layers<T> {
    /// `f` of each layer, the re-planner's index 0 and the tracker's 1 (as in a record).
    pub fn of(f: impl Fn(usize) -> T) -> Layers<T> {
        Layers {
            replanner: f(0),
            tracker: f(1),
        }
    }
}

/// Periods in which a layer's output came from a fallback, by kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Fallbacks {
    /// Its last trusted output, shifted by the periods since.
    pub shifted: usize,
    /// The safe output (hold the pose; no thrust).
    pub safe: usize,
}

/// What a run of a controller under test can fail at.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Failure {
    /// It did not reach the path's end in the scenario's time.
    DidNotReachEnd,
    /// The body touched this many obstacles.
    Touched(usize),
    /// This many periods beyond the soft state limits.
    BeyondSoftLimits(usize),
    /// This many thrusts clamped after the tracker.
    Clamped(usize),
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Failure::DidNotReachEnd => write!(f, "did not reach the end"),
            Failure::Touched(n) => write!(f, "touched {n} obstacle(s)"),
            Failure::BeyondSoftLimits(n) => write!(f, "{n} period(s) beyond the soft state limits"),
            Failure::Clamped(n) => write!(f, "{n} thrust(s) clamped after the tracker"),
        }
    }
}

/// The summary of one run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// The scenario's name.
    pub scenario: String,
    /// The obstacle weight.
    pub s_obs: f64,
    /// Periods run.
    pub periods: usize,
    /// Whether the end was reached.
    pub reached_end: bool,
    /// The body's smallest clearance to each obstacle \[m\] (negative: touching).
    pub min_clearance: Vec<f64>,
    /// RMS distance to the global path \[m\].
    pub rms_error: f64,
    /// Largest distance to the global path \[m\].
    pub max_error: f64,
    /// Largest thrust magnitude \[N\].
    pub max_thrust: f64,
    /// Periods with some thruster at its limit.
    pub periods_at_thrust_limit: usize,
    /// The longest stretch of consecutive periods with some thruster at its limit.
    pub longest_at_thrust_limit: usize,
    /// Periods beyond the scenario's soft state limits (by default |u| > 1 m/s or
    /// |r| > 2 rad/s).
    pub soft_limit_violations: usize,
    /// Thrusts the loop changed after the tracker (0: the QP holds the limits).
    pub clamps: usize,
    /// Periods in which the re-planner's and the tracker's output came from a fallback.
    pub fallbacks: Layers<Fallbacks>,
    /// Sign changes of the heading rate larger than 0.05 rad/s within 1 m of an obstacle.
    pub heading_oscillation: usize,
    /// Re-planner and tracker solve times \[s\].
    pub solve_time: Layers<Spread>,
    /// Re-planner SQP iterations and tracker QP iterations.
    pub iterations: Layers<Spread>,
}

impl Summary {
    /// The body's smallest clearance to any obstacle \[m\] (infinite without obstacles).
    pub fn worst_clearance(&self) -> f64 {
        self.min_clearance
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min)
    }

    /// What a controller under test failed at in this run: not reaching the end, touching an
    /// obstacle, leaving the soft state limits, or a thrust the loop had to clamp. Empty when
    /// the run succeeded.
    pub fn failures(&self) -> Vec<Failure> {
        let touching = self.min_clearance.iter().filter(|c| **c < 0.0).count();
        [
            (!self.reached_end).then_some(Failure::DidNotReachEnd),
            (touching > 0).then_some(Failure::Touched(touching)),
            (self.soft_limit_violations > 0)
                .then_some(Failure::BeyondSoftLimits(self.soft_limit_violations)),
            (self.clamps > 0).then_some(Failure::Clamped(self.clamps)),
        ]
        .into_iter()
        .flatten()
        .collect()
    }

    /// The summary of `run` on `scenario`.
    pub fn new(scenario: &Scenario, run: &Run) -> Summary {
        let (rms_error, max_error) = run.path_error();
        let course = &scenario.course;
        let near = |p: [f64; 2]| course.obstacles.iter().any(|o| o.distance(p) <= 1.0);
        let mut heading_oscillation = 0;
        let mut last_sign = 0.0;
        for r in &run.records {
            let rate = r.state[4];
            if rate.abs() > 0.05 && near([r.state[0], r.state[1]]) {
                let sign = rate.signum();
                if last_sign != 0.0 && sign != last_sign {
                    heading_oscillation += 1;
                }
                last_sign = sign;
            }
        }
        let layer = |f: &dyn Fn(&Record) -> f64| Spread::of(run.records.iter().map(f).collect());
        Summary {
            scenario: scenario.name.clone(),
            s_obs: course.s_obs,
            periods: run.records.len(),
            reached_end: run.reached_end,
            min_clearance: run.clearance(&course.obstacles),
            rms_error,
            max_error,
            max_thrust: run.max_thrust(),
            periods_at_thrust_limit: run
                .records
                .iter()
                .filter(|r| at_thrust_limit(&r.thrust))
                .count(),
            longest_at_thrust_limit: run.longest_at_thrust_limit(),
            soft_limit_violations: run
                .records
                .iter()
                .filter(|r| r.state[3].abs() > course.u_max || r.state[4].abs() > course.r_max)
                .count(),
            clamps: run.clamps,
            fallbacks: Layers::of(|layer| {
                let count = |kind| {
                    run.records
                        .iter()
                        .filter(|r| r.sources[layer] == kind)
                        .count()
                };
                Fallbacks {
                    shifted: count(Source::Shifted),
                    safe: count(Source::Safe),
                }
            }),
            heading_oscillation,
            solve_time: Layers::of(|l| layer(&|r| r.solve_time[l])),
            iterations: Layers::of(|l| layer(&|r| r.iterations[l] as f64)),
        }
    }
}
