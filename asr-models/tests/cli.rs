//! The `asr` command as a user calls it: what it refuses, and that a refused scenario file
//! writes nothing, inside or outside `--out`.

use std::path::PathBuf;
use std::process::{Command, Output};

fn asr(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_asr"))
        .args(args)
        .output()
        .expect("asr runs")
}

/// A fresh folder of this test's own under the system's temporary folder.
fn folder(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("asr-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("a temporary folder");
    dir
}

#[test]
fn version_is_printed() {
    let out = asr(&["--version"]);
    assert_eq!(out.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("asr-models "));
}

#[test]
fn zero_robustness_runs_are_refused() {
    let out = asr(&["robustness", "--runs", "0"]);
    // 1, a bad argument: 2 would say a run failed.
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--runs"));
}

#[test]
fn a_missing_scenario_file_is_named() {
    let dir = folder("missing");
    let missing = dir.join("nowhere.toml");
    let out = asr(&[
        "run",
        missing.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("nowhere.toml"));
}

#[test]
fn a_name_that_climbs_out_of_the_output_folder_writes_nothing() {
    let dir = folder("escape");
    let file = dir.join("evil.toml");
    std::fs::write(
        &file,
        "name = \"../../escape\"\nstart = [0.0, 0.0, 0.0, 0.15, 0.0]\nduration = 1.0\n\
         [path]\nkind = \"polyline\"\npoints = [[0.0, 0.0], [5.0, 0.0]]\n",
    )
    .unwrap();
    let out_dir = dir.join("a").join("b");
    let out = asr(&[
        "run",
        file.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("line 1") && stderr.contains("name"),
        "{stderr}"
    );
    // Only the scenario file and the (empty) output folder exist under the test's folder.
    let mut found = Vec::new();
    let mut stack = vec![dir.clone()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                found.push(p);
            }
        }
    }
    assert_eq!(found, vec![file], "files written");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A run that does not reach the end exits 2 with the reason, its outputs written.
#[test]
fn a_failed_run_exits_two_and_says_why() {
    let dir = folder("failed");
    let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/b.toml");
    let text = std::fs::read_to_string(shipped).expect("the shipped scenario B");
    let short = with_duration(&text, "duration = 2.0");
    let file = dir.join("short.toml");
    std::fs::write(&file, short).expect("a scenario file");
    let out_dir = dir.join("out");
    let out = asr(&[
        "run",
        file.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("did not reach the end"), "{stderr}");
    assert!(out_dir.join("summary-B-file.md").exists() && out_dir.join("B-file.csv").exists());
}

/// Each invocation writes the summary named after it: a second run into the same folder
/// leaves the first's summary as it was.
#[test]
fn summaries_do_not_replace_each_other() {
    let dir = folder("summaries");
    let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/b.toml");
    let text = std::fs::read_to_string(shipped).expect("the shipped scenario B");
    let file = dir.join("short.toml");
    std::fs::write(&file, with_duration(&text, "duration = 1.0")).expect("a scenario file");
    let out_dir = dir.join("out");
    let run = |apf: bool| {
        let mut args = vec![
            "run",
            file.to_str().unwrap(),
            "--out",
            out_dir.to_str().unwrap(),
        ];
        if apf {
            args.push("--apf");
        }
        asr(&args)
    };
    run(false);
    let first = std::fs::read_to_string(out_dir.join("summary-B-file.md")).expect("written");
    run(true);
    let again = std::fs::read_to_string(out_dir.join("summary-B-file.md")).expect("kept");
    assert_eq!(first, again);
    let apf = std::fs::read_to_string(out_dir.join("summary-B-file-apf.md")).expect("its own");
    assert!(apf.contains("| B-file-apf |"), "{apf}");
    assert!(out_dir.join("summary-B-file-apf.json").exists());
}

/// `text` with its `duration = ..` line replaced (or one added before the first table).
fn with_duration(text: &str, duration: &str) -> String {
    match text.lines().find(|l| l.starts_with("duration")) {
        Some(line) => text.replacen(line, duration, 1),
        None => text.replacen("\n[", &format!("\n{duration}\n\n["), 1),
    }
}
