//! The runs rendered as text: the summary table (Markdown) and its JSON, the robustness
//! table, and a run's CSV of every period. The figures are [`figures`](crate::figures)'.

use crate::robustness::Report;
use crate::simulation::Run;
use crate::summary::{Fallbacks, Layers, Spread, Summary};

/// `summaries` as JSON: an array of objects with [`Summary`]'s fields, named as there
/// (README gives the schema).
pub fn summary_json(summaries: &[Summary]) -> String {
    serde_json::to_string_pretty(summaries).expect("summaries serialise")
}

/// `summaries` as a Markdown table, one row each.
pub fn summary_table(summaries: &[Summary]) -> String {
    table(SUMMARY_HEADER, summaries.iter().map(summary_row))
}

/// `reports` as a Markdown table, one row each.
pub fn robustness_table(reports: &[Report]) -> String {
    table(ROBUSTNESS_HEADER, reports.iter().map(robustness_row))
}

/// A header, then each row on its own line.
fn table(header: &str, rows: impl Iterator<Item = String>) -> String {
    let mut out = format!("{header}\n");
    for row in rows {
        out.push_str(&row);
        out.push('\n');
    }
    out
}

const SUMMARY_HEADER: &str = "| scenario | S_obs | reached end | min clearance [m] | RMS / max error [m] | max thrust [N] | periods at a thrust limit (longest run) | soft-limit violations | clamps | fallbacks (re-planner, tracker) | heading oscillation | re-planner time median / p99 / max [us] | tracker time median / p99 / max [us] | re-planner iterations median / max |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |";

fn summary_row(summary: &Summary) -> String {
    let us = |s: &Spread| {
        format!(
            "{:.0} / {:.0} / {:.0}",
            s.median * 1e6,
            s.p99 * 1e6,
            s.max * 1e6
        )
    };
    let clearance: Vec<String> = summary
        .min_clearance
        .iter()
        .map(|c| format!("{c:.3}"))
        .collect();
    format!(
        "| {} | {} | {} | {} | {:.3} / {:.3} | {:.3} | {} ({}) | {} | {} | {} | {} | {} | {} | {:.0} / {:.0} |",
        summary.scenario,
        summary.s_obs,
        if summary.reached_end { "yes" } else { "no" },
        clearance.join(", "),
        summary.rms_error,
        summary.max_error,
        summary.max_thrust,
        summary.periods_at_thrust_limit,
        summary.longest_at_thrust_limit,
        summary.soft_limit_violations,
        summary.clamps,
        fallbacks(&summary.fallbacks),
        summary.heading_oscillation,
        us(&summary.solve_time.replanner),
        us(&summary.solve_time.tracker),
        summary.iterations.replanner.median,
        summary.iterations.replanner.max,
    )
}

const ROBUSTNESS_HEADER: &str = "| scenario | runs | collisions | runs with a limit violation | reached the end | fallback periods | RMS error median / p99 / max [m] | max error median / p99 / max [m] | min clearance median / worst [m] | median solve time re-planner / tracker [us] |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |";

fn robustness_row(report: &Report) -> String {
    let m = |s: &Spread| format!("{:.3} / {:.3} / {:.3}", s.median, s.p99, s.max);
    format!(
        "| {} | {} | {} | {} | {} | {} | {} | {} | {:.3} / {:.3} | {:.0} / {:.0} |",
        report.scenario,
        report.runs,
        report.collisions,
        report.runs_with_violations,
        report.reached_end,
        report.fallback_periods,
        m(&report.rms_error),
        m(&report.max_error),
        report.min_clearance.median,
        report.min_clearance.min,
        report.solve_time.replanner.median * 1e6,
        report.solve_time.tracker.median * 1e6,
    )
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
