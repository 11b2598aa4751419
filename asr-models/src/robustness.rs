//! Robustness of the closed loop: many runs of a scenario with the plant off the
//! controllers' model (masses and damping off by up to [`MODEL_ERROR`], a constant current of
//! up to [`CURRENT`]) and noise on every measured state ([`NOISE`]), each run seeded so that
//! a sample is reproducible; and what they add up to ([`report`](crate::report) renders it).

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};
use serde::Serialize;

use crate::plant::Deviation;
use crate::scenario::Scenario;
use crate::simulation::run_off;
use crate::summary::{Layers, Spread, Summary};

/// The largest relative error of the masses and of the damping.
pub const MODEL_ERROR: f64 = 0.2;
/// The largest current [m/s].
pub const CURRENT: f64 = 0.05;
/// Standard deviations of the measurement noise on `(x, y, theta, u, r)`.
pub const NOISE: [f64; 5] = [0.01, 0.01, 0.01, 0.005, 0.01];

/// One run's draw: how the plant deviates, and the seed of its measurement noise.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Trial {
    /// The plant's deviation.
    pub deviation: Deviation,
    /// The noise's seed.
    pub seed: u64,
}

impl Trial {
    /// Run `k` of the sample seeded `seed`: masses and damping uniform in
    /// `1 +- MODEL_ERROR`, the current uniform in the disc of radius [`CURRENT`].
    pub fn draw(seed: u64, k: u64) -> Trial {
        let mut rng = StdRng::seed_from_u64(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ k);
        let factor = |rng: &mut StdRng| 1.0 + MODEL_ERROR * rng.random_range(-1.0..=1.0);
        let (mass, damping) = (factor(&mut rng), factor(&mut rng));
        let speed = CURRENT * rng.random_range(0.0f64..=1.0).sqrt();
        let angle = rng.random_range(0.0..std::f64::consts::TAU);
        Trial {
            deviation: Deviation {
                mass,
                damping,
                current: [speed * angle.cos(), speed * angle.sin()],
            },
            seed: rng.random(),
        }
    }
}

/// What one run came to.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Outcome {
    /// The draw.
    pub trial: Trial,
    /// The run's summary.
    pub summary: Summary,
    /// Whether the body touched an obstacle.
    pub collision: bool,
    /// Periods in which the tracker's thrust lay outside [-3, 3] N (the loop's clamps), or
    /// the robot beyond the soft state limits.
    pub violations: usize,
    /// Periods in which some layer fell back.
    pub fallbacks: usize,
}

/// Runs `scenario` with `trial`'s plant and noise.
pub fn run_trial(scenario: &Scenario, trial: &Trial) -> Outcome {
    let mut rng = StdRng::seed_from_u64(trial.seed);
    let noise: Vec<Normal<f64>> = NOISE
        .iter()
        .map(|s| Normal::new(0.0, *s).expect("a positive deviation"))
        .collect();
    let mut measure = |_: usize, x: [f64; 5]| -> [f64; 5] {
        std::array::from_fn(|i| x[i] + noise[i].sample(&mut rng))
    };
    // Time for the path against the strongest current: the surge speed through the water
    // is the re-planner's, so a current against the path slows the robot by up to CURRENT.
    let scenario = &Scenario {
        duration: scenario.duration * scenario.course.speed
            / (scenario.course.speed - CURRENT).max(0.5 * scenario.course.speed),
        ..scenario.clone()
    };
    let run = run_off(scenario, &trial.deviation, &mut measure, &mut |_, _| {})
        .expect("the scenario fits the layers");
    let summary = Summary::new(scenario, &run);
    Outcome {
        trial: *trial,
        collision: summary.min_clearance.iter().any(|c| *c <= 0.0),
        violations: summary.clamps + summary.soft_limit_violations,
        fallbacks: run
            .records
            .iter()
            .filter(|r| {
                r.sources
                    .iter()
                    .any(|s| *s != crate::two_layer::Source::Solved)
            })
            .count(),
        summary,
    }
}

/// A sample's totals.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    /// The scenario.
    pub scenario: String,
    /// Runs.
    pub runs: usize,
    /// Runs in which the body touched an obstacle.
    pub collisions: usize,
    /// Runs with a limit violation.
    pub runs_with_violations: usize,
    /// Runs that reached the end.
    pub reached_end: usize,
    /// Periods with a fallback, over all runs.
    pub fallback_periods: usize,
    /// The runs' RMS error to the path \[m\].
    pub rms_error: Spread,
    /// The runs' largest error to the path \[m\].
    pub max_error: Spread,
    /// The runs' smallest clearance \[m\].
    pub min_clearance: Spread,
    /// The runs' median re-planner and tracker solve times \[s\].
    pub solve_time: Layers<Spread>,
}

impl Report {
    /// The totals of `outcomes` of `scenario`.
    pub fn new(scenario: &str, outcomes: &[Outcome]) -> Report {
        let of = |f: &dyn Fn(&Outcome) -> f64| Spread::of(outcomes.iter().map(f).collect());
        Report {
            scenario: scenario.to_string(),
            runs: outcomes.len(),
            collisions: outcomes.iter().filter(|o| o.collision).count(),
            runs_with_violations: outcomes.iter().filter(|o| o.violations > 0).count(),
            reached_end: outcomes.iter().filter(|o| o.summary.reached_end).count(),
            fallback_periods: outcomes.iter().map(|o| o.fallbacks).sum(),
            rms_error: of(&|o| o.summary.rms_error),
            max_error: of(&|o| o.summary.max_error),
            min_clearance: of(&|o| o.summary.worst_clearance()),
            solve_time: Layers {
                replanner: of(&|o| o.summary.solve_time.replanner.median),
                tracker: of(&|o| o.summary.solve_time.tracker.median),
            },
        }
    }
}
