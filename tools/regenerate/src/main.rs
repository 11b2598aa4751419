//! `cargo run -p mpc-regenerate`: rewrites every expansion under `generated/src` and prints
//! what each controller cost to generate (expansion time, emitted lines).
//!
//! `cargo run --release -p mpc-regenerate -- --compile-times` also compiles each controller
//! alone, in release, in a scratch crate under `target/generation-cost` (its dependencies
//! built first), and prints the time of that compilation.
//!
//! `cargo run -p mpc-regenerate -- expand path/to/spec.rs` prints the formatted expansion of
//! every top-level `mpc!` invocation in any file (a user's own), and to stderr each
//! controller's sizes and operation counts; a mistake in the spec is its message at the
//! line and column of the offending token, and exit code 1.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

/// Compiles `code` alone as a release library and returns the seconds it took.
fn compile_time(root: &Path, name: &str, code: &str) -> Result<f64, String> {
    let dir = root.join(name.to_lowercase());
    std::fs::create_dir_all(dir.join("src")).map_err(|e| e.to_string())?;
    let runtime = mpc_regenerate::generated_dir().join("../mpc-runtime");
    let runtime = runtime.canonicalize().map_err(|e| e.to_string())?;
    let manifest = format!(
        "[package]\nname = \"cost-{}\"\nversion = \"0.0.0\"\nedition = \"2024\"\n\n[dependencies]\n\
         mpc-runtime = {{ path = {:?}, default-features = false }}\n\n[workspace]\n",
        name.to_lowercase(),
        runtime.display().to_string()
    );
    std::fs::write(dir.join("Cargo.toml"), manifest).map_err(|e| e.to_string())?;
    let build = |lib: &str| -> Result<f64, String> {
        std::fs::write(dir.join("src/lib.rs"), lib).map_err(|e| e.to_string())?;
        let start = Instant::now();
        let status = Command::new(env!("CARGO"))
            .args(["build", "--release", "--quiet", "--manifest-path"])
            .arg(dir.join("Cargo.toml"))
            .env("CARGO_TARGET_DIR", root.join("target"))
            .status()
            .map_err(|e| e.to_string())?;
        if !status.success() {
            return Err(format!("{name} does not compile"));
        }
        Ok(start.elapsed().as_secs_f64())
    };
    // Dependencies first, so that the second build compiles the controller alone.
    build("#![no_std]\n")?;
    // A generic controller is compiled to machine code only where it is used: use it in f64.
    let user = format!(
        "pub fn solve_once(x: &{name}State, r: &{name}Reference, p: &{name}Params) -> Option<f64> {{\n\
         let mut c = {name}::new();\n    c.solve(x, r, p).ok().map(|s| s.objective)\n}}\n"
    );
    build(&format!("#![no_std]\n{code}\n{user}"))
}

/// What `expand` reports of each controller, in this order.
const SIZES: &[&str] = &[
    "STATES",
    "INPUTS",
    "HORIZON",
    "MOVES",
    "SLACKS",
    "QP_VARIABLES",
    "QP_ROWS",
    "GENERATED_OPERATIONS",
    "GRADIENT_OPERATIONS",
    "OBJECTIVE_OPERATIONS",
];

/// `expand FILE`: the expansion on stdout, the sizes on stderr.
fn expand(path: &Path) -> std::process::ExitCode {
    match mpc_regenerate::expand_file(path) {
        Ok(controllers) => {
            for c in &controllers {
                println!("{}", c.code);
                let sizes: Vec<String> = mpc_regenerate::declared_sizes(&c.code, SIZES)
                    .iter()
                    .map(|(name, v)| format!("{} {v}", name.to_lowercase()))
                    .collect();
                eprintln!(
                    "{}: {} lines, expanded in {:.1} ms; {}",
                    c.name,
                    c.lines,
                    c.expand_time.as_secs_f64() * 1e3,
                    sizes.join(", ")
                );
            }
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("{e}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn main() -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().is_some_and(|a| a == "expand") {
        let [_, file] = args.as_slice() else {
            eprintln!("usage: mpc-regenerate expand path/to/spec.rs");
            return std::process::ExitCode::from(2);
        };
        return expand(Path::new(file));
    }
    let compile = args.iter().any(|a| a == "--compile-times");
    let reference = mpc_regenerate::language_reference().and_then(|text| {
        let path = mpc_regenerate::language_reference_path();
        std::fs::write(&path, text).map_err(|e| format!("{}: {e}", path.display()))
    });
    if let Err(err) = reference {
        eprintln!("{err}");
        return std::process::ExitCode::FAILURE;
    }
    let root = mpc_regenerate::generated_dir().join("../target/generation-cost");
    let mut failed = false;
    println!(
        "| controller | expansion time | emitted lines |{}",
        if compile {
            " compile time (release) |"
        } else {
            ""
        }
    );
    println!("| --- | --- | --- |{}", if compile { " --- |" } else { "" });
    for spec in mpc_regenerate::specs() {
        let e = match mpc_regenerate::expansion(&spec) {
            Ok(e) => e,
            Err(err) => {
                eprintln!("{}: {err}", spec.display());
                failed = true;
                continue;
            }
        };
        let path = mpc_regenerate::expansion_path(&e.module);
        if let Err(err) = std::fs::write(&path, &e.text) {
            eprintln!("{}: {err}", path.display());
            failed = true;
        }
        for c in &e.controllers {
            let cost = if compile {
                match compile_time(&root, &c.name, &c.code) {
                    Ok(s) => format!(" {s:.1} s |"),
                    Err(err) => {
                        eprintln!("{err}");
                        failed = true;
                        " failed |".to_string()
                    }
                }
            } else {
                String::new()
            };
            println!(
                "| {} | {:.1} ms | {} |{cost}",
                c.name,
                c.expand_time.as_secs_f64() * 1e3,
                c.lines
            );
        }
    }
    if failed {
        std::process::ExitCode::FAILURE
    } else {
        std::process::ExitCode::SUCCESS
    }
}
