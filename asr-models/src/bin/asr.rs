//! `asr`: runs the ASR's scenarios through the two-layer controller and writes, per run, a
//! CSV of every period and its figures (path with obstacles and local plans, thrusts with
//! their limits; SVG and PNG), and for all runs a summary named after the command
//! (`summary-all`, `summary-sweep`, `summary-<run>`; JSON and a Markdown table), the APF
//! comparisons and, for a sweep, the S_obs figure.
//!
//! `asr run A` (or `B`, `fast`, `far`, or a scenario file `path.toml`; `--apf` for the APF
//! baseline), `asr all` (A, B, the fast and far-off runs, A and B with APF, and the sweep),
//! `asr sweep` (scenario C: S_obs 10, 25, 50, 100, 200 on A and B), `asr robustness [--runs
//! N] [--seed S]` (A and B with model error, current and noise); `--out DIR` (default
//! `results`).

use std::path::PathBuf;
use std::process::ExitCode;

use asr_models::apf::Apf;
use asr_models::course::Planner;
use asr_models::figures::{comparison_figure, robustness_figure, run_figures, sweep_figure};
use asr_models::report::{csv, summary_json, summary_table};
use asr_models::scenario::Scenario;
use asr_models::scenario_file;
use asr_models::simulation::{Run, run_with};
use asr_models::summary::Summary;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

#[derive(Parser)]
#[command(
    version,
    about = "Runs the amphibious spherical robot's scenarios through the two-layer MPC",
    after_help = "Exit status: 0 when every judged run succeeded (reached the end, touched no \
                  obstacle, stayed within the soft state limits, no thrust clamped); 2 when one \
                  did not (the outputs are written, the failures printed); 1 on a bad argument \
                  or scenario file, or a failed write. `run` judges its run, `--apf` included; \
                  `all` judges A, B, fast and far and reports the APF baselines and the sweep's \
                  points without judging them; `sweep` judges its points; `robustness` \
                  reports."
)]
struct Cli {
    /// Where the CSV files and the summary go.
    #[arg(long, default_value = "results", global = true)]
    out: PathBuf,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// One scenario: `A`, `B`, `fast`, `far`, or a scenario file (`.toml`).
    Run {
        /// The scenario's name or file.
        scenario: String,
        /// Plan locally with the APF baseline instead of the re-planner.
        #[arg(long)]
        apf: bool,
    },
    /// A, B, the fast and far-off runs, A and B with the APF baseline, and the S_obs sweep.
    All,
    /// The S_obs sweep (scenario C) on A and B.
    Sweep,
    /// Robustness: many runs of A and B with the plant's masses and damping off by up to
    /// 20%, a current of up to 0.05 m/s and noise on every measured state (in parallel).
    Robustness {
        /// Runs per scenario (at least 1).
        #[arg(long, default_value_t = 500, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
        runs: u64,
        /// Seed of the sample.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

/// What a run is within an invocation: what decides whether it is judged and which figures
/// it joins.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Role {
    /// A run of the controller under test.
    Test,
    /// The APF baseline of the experiment at this index, drawn beside it.
    Baseline { of: usize },
    /// A point of the S_obs sweep on the base scenario called `base`.
    SweepPoint { base: &'static str },
}

/// A run to make: the scenario and its role.
struct Experiment {
    scenario: Scenario,
    role: Role,
}

impl Experiment {
    fn test(scenario: Scenario) -> Experiment {
        Experiment {
            scenario,
            role: Role::Test,
        }
    }

    /// Whether this run's outcome decides the exit status: a run of the controller under
    /// test, and the sweep's points when the sweep is what was asked for; baselines are
    /// reported, not judged.
    fn judged(&self, command: &Command) -> bool {
        match self.role {
            Role::Test => true,
            Role::Baseline { .. } => false,
            Role::SweepPoint { .. } => matches!(command, Command::Sweep),
        }
    }
}

/// Scenario C: S_obs 10, 25, 50, 100, 200 on A and B, named `C<base>-<S_obs>`.
fn sweep() -> Vec<Experiment> {
    [("A", Scenario::a()), ("B", Scenario::b())]
        .into_iter()
        .flat_map(|(base, scenario)| {
            [10.0, 25.0, 50.0, 100.0, 200.0].map(|s_obs| {
                let mut point = scenario.clone();
                point.name = format!("C{base}-{s_obs}");
                point.course.s_obs = s_obs;
                Experiment {
                    scenario: point,
                    role: Role::SweepPoint { base },
                }
            })
        })
        .collect()
}

/// `scenario` planned by the APF baseline, named `<name>-apf`.
fn with_apf(scenario: &Scenario) -> Scenario {
    let mut apf = scenario.clone();
    apf.name = format!("{}-apf", scenario.name);
    apf.course.planner = Planner::Apf(Apf::default());
    apf
}

/// The runs a command makes.
fn experiments(command: &Command) -> Result<Vec<Experiment>, String> {
    Ok(match command {
        Command::Run { scenario, apf } => {
            let s = match Scenario::named(scenario) {
                Some(s) => s,
                None if scenario.ends_with(".toml") => {
                    scenario_file::read(std::path::Path::new(scenario))
                        .map_err(|e| e.to_string())?
                }
                None => {
                    return Err(format!(
                        "unknown scenario `{scenario}`: use A, B, fast, far or a .toml file"
                    ));
                }
            };
            vec![Experiment::test(if *apf { with_apf(&s) } else { s })]
        }
        Command::All => {
            let mut v: Vec<Experiment> = [
                Scenario::a(),
                Scenario::b(),
                Scenario::fast(),
                Scenario::far_off(),
            ]
            .into_iter()
            .map(Experiment::test)
            .collect();
            for of in 0..2 {
                let scenario = with_apf(&v[of].scenario);
                v.push(Experiment {
                    scenario,
                    role: Role::Baseline { of },
                });
            }
            v.extend(sweep());
            v
        }
        Command::Sweep => sweep(),
        Command::Robustness { .. } => vec![Scenario::a(), Scenario::b()]
            .into_iter()
            .map(Experiment::test)
            .collect(),
    })
}

/// `robustness.json`: the totals per scenario, and every run's outcome per scenario.
#[derive(serde::Serialize)]
struct RobustnessJson<'a, R, O> {
    reports: &'a [R],
    runs: &'a [Vec<O>],
}

/// `runs` robustness runs of each scenario, in parallel, with one progress bar; writes
/// `robustness.json`, `robustness.md` and the histograms, and returns the Markdown table.
fn robustness(
    scenarios: &[&Scenario],
    runs: usize,
    seed: u64,
    out: &std::path::Path,
) -> Result<String, String> {
    use asr_models::report::robustness_table;
    use asr_models::robustness::{Report, Trial, run_trial};
    use rayon::prelude::*;
    let bar = ProgressBar::new((runs * scenarios.len()) as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "robustness [{bar:40}] {pos}/{len} runs ({elapsed}, {eta} left)",
        )
        .expect("a valid template")
        .progress_chars("=> "),
    );
    let mut reports = Vec::new();
    let mut rms = Vec::new();
    let mut clearance = Vec::new();
    let mut all = Vec::new();
    for s in scenarios {
        let outcomes: Vec<_> = (0..runs as u64)
            .into_par_iter()
            .map(|k| {
                let o = run_trial(s, &Trial::draw(seed, k));
                bar.inc(1);
                o
            })
            .collect();
        rms.push((
            s.name.clone(),
            outcomes.iter().map(|o| o.summary.rms_error).collect(),
        ));
        clearance.push((
            s.name.clone(),
            outcomes
                .iter()
                .map(|o| o.summary.worst_clearance())
                .collect(),
        ));
        reports.push(Report::new(&s.name, &outcomes));
        all.push(outcomes);
    }
    bar.finish();
    robustness_figure(out, &clearance, &rms).map_err(|e| format!("robustness figure: {e}"))?;
    let markdown = robustness_table(&reports);
    let json = serde_json::to_string_pretty(&RobustnessJson {
        reports: &reports,
        runs: &all,
    })
    .expect("reports serialise");
    for (name, text) in [
        ("robustness.json", json),
        ("robustness.md", markdown.clone()),
    ] {
        std::fs::write(out.join(name), text).map_err(|e| format!("{name}: {e}"))?;
    }
    Ok(markdown)
}

/// Runs `scenario` with a progress bar over its periods.
fn run_with_progress(scenario: &Scenario, k: usize, of: usize) -> Result<Run, String> {
    let bar = ProgressBar::new(scenario.periods() as u64);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} periods ({elapsed})")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    bar.set_message(format!("[{k}/{of}] {}", scenario.name));
    let result = run_with(scenario, &mut |p, _| bar.set_position(p as u64 + 1));
    // Saying how the run ended.
    let ended = match &result {
        Ok(run) if run.reached_end => "reached the end",
        Ok(_) => "stopped at the time cap",
        Err(_) => "failed",
    };
    if let Ok(run) = &result {
        // The bar ends where the run did, not at the time cap.
        bar.set_length(run.records.len() as u64);
        bar.set_position(run.records.len() as u64);
    }
    bar.set_message(format!("[{k}/{of}] {}: {ended}", scenario.name));
    bar.abandon();
    result.map_err(|e| format!("scenario {}: {e}", scenario.name))
}

fn main() -> ExitCode {
    // A bad argument exits 1 as the help says, not clap's 2, which here means a failed run.
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let code = if e.use_stderr() {
                ExitCode::FAILURE
            } else {
                ExitCode::SUCCESS
            };
            let _ = e.print();
            return code;
        }
    };
    match run(cli) {
        Ok((markdown, failures)) => {
            print!("{markdown}");
            if failures.is_empty() {
                return ExitCode::SUCCESS;
            }
            for f in &failures {
                eprintln!("{f}");
            }
            ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("{e}");
            ExitCode::FAILURE
        }
    }
}

/// The name of the summary an invocation writes (`.md` and `.json`), after its command:
/// `summary-all`, `summary-sweep`, `summary-<run>` (the run's own files are `<run>.csv` and
/// `<run>_*.png`/`.svg`, so the two never meet), so that one command's summary never
/// replaces another's.
fn summary_name(command: &Command, experiments: &[Experiment]) -> String {
    match command {
        Command::All => "summary-all".into(),
        Command::Sweep => "summary-sweep".into(),
        Command::Run { .. } | Command::Robustness { .. } => {
            let first = experiments.first().map(|e| e.scenario.name.as_str());
            format!("summary-{}", first.unwrap_or("run"))
        }
    }
}

/// The Markdown summary, and what the judged runs failed at (one line per run).
fn run(cli: Cli) -> Result<(String, Vec<String>), String> {
    let experiments = experiments(&cli.command)?;
    let scenarios: Vec<&Scenario> = experiments.iter().map(|e| &e.scenario).collect();
    for (k, s) in scenarios.iter().enumerate() {
        if scenarios[..k].iter().any(|t| t.name == s.name) {
            return Err(format!(
                "two runs are named `{}`: their files would clash",
                s.name
            ));
        }
    }
    let out = &cli.out;
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    if let Command::Robustness { runs, seed } = cli.command {
        return robustness(&scenarios, runs as usize, seed, out).map(|m| (m, Vec::new()));
    }
    let mut summaries = Vec::new();
    let mut runs = Vec::new();
    for (k, s) in scenarios.iter().enumerate() {
        let result = run_with_progress(s, k + 1, scenarios.len())?;
        let path = out.join(format!("{}.csv", s.name));
        std::fs::write(&path, csv(&result)).map_err(|e| format!("{}: {e}", path.display()))?;
        run_figures(out, s, &result).map_err(|e| format!("figures of {}: {e}", s.name))?;
        summaries.push(Summary::new(s, &result));
        runs.push(result);
    }
    let mut sweep_rows = Vec::new();
    for (k, e) in experiments.iter().enumerate() {
        match e.role {
            Role::Test => {}
            Role::Baseline { of } => {
                comparison_figure(out, scenarios[of], &runs[of], &runs[k])
                    .map_err(|e| format!("comparison figure of {}: {e}", scenarios[of].name))?;
            }
            Role::SweepPoint { base } => {
                let s = &summaries[k];
                sweep_rows.push((base.to_string(), s.s_obs, s.worst_clearance(), s.rms_error));
            }
        }
    }
    if !sweep_rows.is_empty() {
        sweep_figure(out, &sweep_rows).map_err(|e| format!("sweep figure: {e}"))?;
    }
    let markdown = summary_table(&summaries);
    let name = summary_name(&cli.command, &experiments);
    for (file, text) in [
        (format!("{name}.json"), summary_json(&summaries)),
        (format!("{name}.md"), markdown.clone()),
    ] {
        std::fs::write(out.join(&file), text).map_err(|e| format!("{file}: {e}"))?;
    }
    let failures = experiments
        .iter()
        .zip(&summaries)
        .filter(|(e, _)| e.judged(&cli.command))
        .filter_map(|(e, summary)| {
            let f: Vec<String> = summary.failures().iter().map(|f| f.to_string()).collect();
            (!f.is_empty()).then(|| format!("{} failed: {}", e.scenario.name, f.join(", ")))
        })
        .collect();
    Ok((markdown, failures))
}
