//! What a run is judged by: clearance, path error, thrust use, limit violations, heading
//! oscillation near obstacles, and the two layers' solve times and iterations.

use serde::Serialize;

use crate::scenario::Scenario;
use crate::two_layer::Run;
use crate::two_layer::{Source, at_thrust_limit};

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
    /// What a controller under test failed at in this run: not reaching the end, touching an
    /// obstacle, leaving the soft state limits, or a thrust the loop had to clamp. Empty when
    /// the run succeeded.
    pub fn failures(&self) -> Vec<String> {
        let mut out = Vec::new();
        if !self.reached_end {
            out.push("did not reach the end".to_string());
        }
        let touching = self.min_clearance.iter().filter(|c| **c < 0.0).count();
        if touching > 0 {
            out.push(format!("touched {touching} obstacle(s)"));
        }
        if self.soft_limit_violations > 0 {
            let n = self.soft_limit_violations;
            out.push(format!("{n} period(s) beyond the soft state limits"));
        }
        if self.clamps > 0 {
            out.push(format!(
                "{} thrust(s) clamped after the tracker",
                self.clamps
            ));
        }
        out
    }

    /// The summary of `run` on `scenario`.
    pub fn new(scenario: &Scenario, run: &Run) -> Summary {
        let (rms_error, max_error) = run.path_error();
        let near = |p: [f64; 2]| scenario.obstacles.iter().any(|o| o.distance(p) <= 1.0);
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
        let layer = |f: &dyn Fn(&crate::two_layer::Record) -> f64| {
            Spread::of(run.records.iter().map(f).collect())
        };
        Summary {
            scenario: scenario.name.clone(),
            s_obs: scenario.s_obs,
            periods: run.records.len(),
            reached_end: run.reached_end,
            min_clearance: run.clearance(scenario),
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
                .filter(|r| r.state[3].abs() > scenario.u_max || r.state[4].abs() > scenario.r_max)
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

    /// `summaries` as JSON: an array of objects with the fields above, named as here
    /// (README gives the schema).
    pub fn json(summaries: &[Summary]) -> String {
        serde_json::to_string_pretty(summaries).expect("summaries serialise")
    }

    /// The header of [`Summary::markdown_row`].
    pub fn markdown_header() -> &'static str {
        "| scenario | S_obs | reached end | min clearance [m] | RMS / max error [m] | max thrust [N] | periods at a thrust limit (longest run) | soft-limit violations | clamps | fallbacks (re-planner, tracker) | heading oscillation | re-planner time median / p99 / max [us] | tracker time median / p99 / max [us] | re-planner iterations median / max |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
    }

    /// One Markdown table row.
    pub fn markdown_row(&self) -> String {
        let us = |s: &Spread| {
            format!(
                "{:.0} / {:.0} / {:.0}",
                s.median * 1e6,
                s.p99 * 1e6,
                s.max * 1e6
            )
        };
        let clearance: Vec<String> = self
            .min_clearance
            .iter()
            .map(|c| format!("{c:.3}"))
            .collect();
        format!(
            "| {} | {} | {} | {} | {:.3} / {:.3} | {:.3} | {} ({}) | {} | {} | {} | {} | {} | {} | {:.0} / {:.0} |",
            self.scenario,
            self.s_obs,
            if self.reached_end { "yes" } else { "no" },
            clearance.join(", "),
            self.rms_error,
            self.max_error,
            self.max_thrust,
            self.periods_at_thrust_limit,
            self.longest_at_thrust_limit,
            self.soft_limit_violations,
            self.clamps,
            fallbacks(&self.fallbacks),
            self.heading_oscillation,
            us(&self.solve_time.replanner),
            us(&self.solve_time.tracker),
            self.iterations.replanner.median,
            self.iterations.replanner.max,
        )
    }
}

/// Fallback counts as `none` or `re-planner s shifted + t safe, tracker ...`.
fn fallbacks(f: &Layers<Fallbacks>) -> String {
    let (p, t) = (f.replanner, f.tracker);
    if p == Fallbacks::default() && t == Fallbacks::default() {
        return "none".into();
    }
    format!(
        "{} + {}, {} + {} (shifted + safe)",
        p.shifted, p.safe, t.shifted, t.safe
    )
}

/// The run as CSV: time, state, start point, local plan, thrusts, errors, per-layer
/// iterations and solve times.
pub fn csv(run: &Run) -> String {
    let mut out = String::from(
        "time,x,y,theta,u,r,start_x,start_y,plan_x,plan_y,plan_theta,f1,f2,f3,f4,path_error,replanner_iterations,tracker_iterations,replanner_time,tracker_time,replanner_source,tracker_source\n",
    );
    for r in &run.records {
        let s = &r.state;
        out.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{:?},{:?}\n",
            r.time,
            s[0],
            s[1],
            s[2],
            s[3],
            s[4],
            r.start[0],
            r.start[1],
            r.local_plan[0][0],
            r.local_plan[0][1],
            r.local_plan[0][2],
            r.thrust[0],
            r.thrust[1],
            r.thrust[2],
            r.thrust[3],
            r.path_error,
            r.iterations[0],
            r.iterations[1],
            r.solve_time[0],
            r.solve_time[1],
            r.sources[0],
            r.sources[1]
        ));
    }
    out
}
