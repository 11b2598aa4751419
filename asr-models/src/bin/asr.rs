//! `asr`: runs the ASR's scenarios through the two-layer controller and writes, per run, a
//! CSV of every period and its figures (path with obstacles and local plans, thrusts with
//! their limits; SVG and PNG), and for all runs a summary (JSON and a Markdown table) and,
//! for a sweep, the S_obs figure.
//!
//! `asr run A`, `asr all` (A and B), `asr sweep` (scenario C: S_obs 10, 25, 50, 100, 200 on
//! A and B); `--out DIR` (default `results`).

use std::path::PathBuf;
use std::process::ExitCode;

use asr_models::figures::{run_figures, sweep_figure};
use asr_models::scenario::Scenario;
use asr_models::summary::{Summary, csv};
use asr_models::two_layer::run;
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(about = "Runs the amphibious spherical robot's scenarios through the two-layer MPC")]
struct Cli {
    /// Where the CSV files and the summary go.
    #[arg(long, default_value = "results", global = true)]
    out: PathBuf,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// One scenario: `A` or `B`.
    Run {
        /// The scenario's name.
        scenario: String,
    },
    /// Scenarios A and B at the default S_obs, and the S_obs sweep.
    All,
    /// The S_obs sweep (scenario C) on A and B.
    Sweep,
}

fn scenario(name: &str) -> Option<Scenario> {
    match name.to_ascii_uppercase().as_str() {
        "A" => Some(Scenario::a()),
        "B" => Some(Scenario::b()),
        _ => None,
    }
}

fn sweep() -> Vec<Scenario> {
    [Scenario::a(), Scenario::b()]
        .into_iter()
        .flat_map(|base| {
            [10.0, 25.0, 50.0, 100.0, 200.0].map(|s_obs| Scenario {
                name: format!("C{}-{s_obs}", base.name),
                s_obs,
                ..base.clone()
            })
        })
        .collect()
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let scenarios = match &cli.command {
        Command::Run { scenario: name } => match scenario(name) {
            Some(s) => vec![s],
            None => {
                eprintln!("unknown scenario `{name}`: use A or B");
                return ExitCode::FAILURE;
            }
        },
        Command::All => {
            let mut v = vec![Scenario::a(), Scenario::b()];
            v.extend(sweep());
            v
        }
        Command::Sweep => sweep(),
    };
    if let Err(e) = std::fs::create_dir_all(&cli.out) {
        eprintln!("{}: {e}", cli.out.display());
        return ExitCode::FAILURE;
    }
    let mut summaries = Vec::new();
    for (k, s) in scenarios.iter().enumerate() {
        eprintln!(
            "[{}/{}] scenario {} (S_obs {})",
            k + 1,
            scenarios.len(),
            s.name,
            s.s_obs
        );
        let result = match run(s) {
            Ok(r) => r,
            Err(e) => {
                eprintln!("scenario {}: {e}", s.name);
                return ExitCode::FAILURE;
            }
        };
        let path = cli.out.join(format!("{}.csv", s.name));
        if let Err(e) = std::fs::write(&path, csv(&result)) {
            eprintln!("{}: {e}", path.display());
            return ExitCode::FAILURE;
        }
        if let Err(e) = run_figures(&cli.out, s, &result) {
            eprintln!("figures of {}: {e}", s.name);
            return ExitCode::FAILURE;
        }
        summaries.push(Summary::new(s, &result));
    }
    // The sweep's figure: runs named `C<base>-<S_obs>`.
    let rows: Vec<(String, f64, f64, f64)> = summaries
        .iter()
        .filter_map(|s| {
            let base = s.scenario.strip_prefix('C')?.split('-').next()?.to_string();
            let clearance = s
                .min_clearance
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min);
            Some((base, s.s_obs, clearance, s.rms_error))
        })
        .collect();
    if !rows.is_empty()
        && let Err(e) = sweep_figure(&cli.out, &rows)
    {
        eprintln!("sweep figure: {e}");
        return ExitCode::FAILURE;
    }
    let mut markdown = format!("{}\n", Summary::markdown_header());
    for s in &summaries {
        markdown.push_str(&s.markdown_row());
        markdown.push('\n');
    }
    let json = serde_json::to_string_pretty(&summaries).expect("summaries serialise");
    for (name, text) in [("summary.json", json), ("summary.md", markdown.clone())] {
        if let Err(e) = std::fs::write(cli.out.join(name), text) {
            eprintln!("{name}: {e}");
            return ExitCode::FAILURE;
        }
    }
    print!("{markdown}");
    ExitCode::SUCCESS
}
