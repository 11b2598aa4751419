//! Scenario files (`asr_models::scenario_file`) and the run-time formulas their paths are
//! written in (`mpc_codegen::formula`): what they read, and the line each mistake names.

use asr_models::course::Planner;
use asr_models::obstacle::Obstacle;
use asr_models::params::top_speed;
use asr_models::scenario::Scenario;
use asr_models::scenario_file::{
    FileError, MAX_DURATION, MAX_NAME, MAX_S_OBS, MAX_WINDOW, MAX_YAW_RATE, parse,
};
use mpc_codegen::formula::Formula;
use proptest::prelude::*;

use crate::config;

proptest! {
    #![proptest_config(config::cases(300))]

    /// A formula's value is the closed form's, with every operator and function of the
    /// language and the constant `pi`.
    #[test]
    fn formulas_evaluate_what_they_say(x in -3.0..3.0f64, t in 0.1..2.0f64) {
        let f = Formula::parse(
            "1 - cos(2 * pi * x / 8) + x^3 / t - sqrt(t) * exp(-x) + atan2(x, t) + min(x, t) * abs(x) + ln(t) + tanh(x) - max(x, -t)",
            &["x", "t"],
        )
        .unwrap();
        let want = 1.0 - (2.0 * std::f64::consts::PI * x / 8.0).cos() + x.powi(3) / t
            - t.sqrt() * (-x).exp()
            + x.atan2(t)
            + x.min(t) * x.abs()
            + t.ln()
            + x.tanh()
            - x.max(-t);
        prop_assert!((f.eval(&[x, t]) - want).abs() <= 1e-12 * want.abs().max(1.0));
    }
}

/// Formula mistakes name the token and the fix.
#[test]
fn formula_mistakes_say_what_to_write() {
    let err = |text: &str| Formula::parse(text, &["x"]).unwrap_err();
    assert!(
        err("1 + q").contains("unknown name `q`: use `x` or `pi`"),
        "{}",
        err("1 + q")
    );
    assert!(err("sin(x, x)").contains("`sin` takes 1 argument, not 2"));
    assert!(err("sinh(x)").contains("unsupported function `sinh`"));
    assert!(err("x +").contains("`x +`"));
    assert!(err("x y").contains("`x y`"));
    assert!(err("sin(x").contains("the `(` at character 4 is never closed"));
    assert!(err("x)").contains("`)` at character 2 closes nothing"));
    assert!(err("(x]").contains("`]` at character 3 does not close the `(` at character 1"));
}

/// The shipped example files read, and `b.toml` is scenario B: the same path to 1e-12,
/// the same obstacles and start.
#[test]
fn shipped_files_read_and_b_is_scenario_b() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../asr-models/scenarios");
    let mut names = Vec::new();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let s = asr_models::scenario_file::read(&path).unwrap_or_else(|e| panic!("{e}"));
        names.push(s.name);
    }
    names.sort();
    assert_eq!(names, ["B-file", "arc", "slalom"]);
    let file = asr_models::scenario_file::read(&dir.join("b.toml")).unwrap();
    let b = Scenario::b();
    assert_eq!(file.course.obstacles, b.course.obstacles);
    assert_eq!(
        (
            file.start,
            file.course.speed,
            file.course.s_obs,
            file.course.planner
        ),
        (b.start, b.course.speed, b.course.s_obs, b.course.planner)
    );
    let (p, q) = (file.course.path.points(), b.course.path.points());
    assert_eq!(p.len(), q.len());
    for (a, b) in p.iter().zip(q) {
        assert!((a[0] - b[0]).abs() <= 1e-12 && (a[1] - b[1]).abs() <= 1e-12);
    }
}

const GOOD: &str = r#"
start = [0.0, 0.0, 0.0, 0.15, 0.0]
duration = 30.0

[path]
kind = "parametric"
x = "t"
y = "0.5 * sin(t)"
t = [0.0, 6.0]
samples = 300

[[obstacles]]
kind = "point"
at = [3.0, 0.1]

[[obstacles]]
kind = "circle"
centre = [5.0, -0.5]
radius = 0.2

[controller]
speed = 0.2
planner = "apf"

[apf]
repulsion = 0.08
"#;

/// Every setting of a file arrives where it belongs.
#[test]
fn a_file_sets_what_it_says() {
    let s = parse(GOOD, "good").unwrap();
    assert_eq!(s.name, "good");
    assert_eq!(s.duration, 30.0);
    assert_eq!(s.course.speed, 0.2);
    assert_eq!(s.course.path.points().len(), 300);
    let end = s.course.path.end();
    assert!((end[0] - 6.0).abs() < 1e-12 && (end[1] - 0.5 * 6.0f64.sin()).abs() < 1e-12);
    assert_eq!(
        s.course.obstacles,
        vec![
            Obstacle::Point { at: [3.0, 0.1] },
            Obstacle::Circle {
                centre: [5.0, -0.5],
                radius: 0.2
            }
        ]
    );
    match s.course.planner {
        Planner::Apf(a) => assert_eq!(a.repulsion, 0.08),
        Planner::Mpc => panic!("the file asks for the APF planner"),
    }
}

/// Each mistake, put into the good file at a known line, is an error naming that line.
#[test]
fn mistakes_name_their_line() {
    let cases: [(&str, &str, &str); 9] = [
        (
            "duration = 30.0",
            "duration = -1.0",
            "`duration` must be a positive number",
        ),
        (
            "start = [0.0, 0.0, 0.0, 0.15, 0.0]",
            "start = [0.0, 0.0]",
            "expected an array of length 5",
        ),
        (
            "y = \"0.5 * sin(t)\"",
            "y = \"0.5 * sin(q)\"",
            "unknown name `q`",
        ),
        ("kind = \"parametric\"", "kind = \"spiral\"", "spiral"),
        ("radius = 0.2", "radius = 0.2\ncolour = 3", "colour"),
        ("speed = 0.2", "speed = \"fast\"", "invalid type"),
        (
            "planner = \"apf\"",
            "planner = \"rrt\"",
            "unknown planner `rrt`",
        ),
        ("t = [0.0, 6.0]", "t = [6.0, 0.0]", "t0 < t1"),
        (
            "at = [3.0, 0.1]",
            "at = [3.0 0.1]",
            "string values must be quoted",
        ),
    ];
    for (good, bad, says) in cases {
        let text = GOOD.replacen(good, bad, 1);
        let err: FileError = parse(&text, "bad").expect_err(bad);
        // The line of the offending text (the last of the replacement), or of the table
        // holding it.
        let lines: Vec<&str> = text.lines().collect();
        let offending = bad.lines().last().unwrap();
        let line = lines.iter().position(|l| *l == offending).unwrap() + 1;
        let table = lines[..line]
            .iter()
            .rposition(|l| l.starts_with('['))
            .map(|k| k + 1);
        assert!(err.message.contains(says), "`{bad}`: {err}");
        assert!(
            err.line == line || Some(err.line) == table,
            "`{bad}`: reported line {}, the mistake is on line {line} (its table on {table:?}): {err}",
            err.line
        );
    }
}

/// A run's name becomes its file names in the output folder: a name that could reach outside
/// it (a separator, `..`, an absolute path, NUL) or that is empty or very long is an error at
/// the `name` line, and a file without a name whose stem is such a name is one too.
#[test]
fn names_that_could_leave_the_output_folder_are_refused() {
    let long = "x".repeat(MAX_NAME + 1);
    for bad in [
        "../../escape",
        "..",
        "a/b",
        "/tmp/abs",
        "a\\b",
        "nul\u{0}byte",
        ".hidden",
        "",
        "tab\there",
        "é",
        long.as_str(),
    ] {
        let text = format!("name = {}\n{GOOD}", toml_string(bad));
        let err = parse(&text, "ok").expect_err(bad);
        assert_eq!(err.line, 1, "{bad:?}: {err}");
        assert!(err.message.starts_with("`name`"), "{bad:?}: {err}");
        let err = parse(GOOD, bad).expect_err(bad);
        assert!(
            err.message.contains("give `name"),
            "{bad:?} as a stem: {err}"
        );
    }
    let good = "zig-zag_1.2";
    assert_eq!(
        parse(&format!("name = \"{good}\"\n{GOOD}"), "ok")
            .unwrap()
            .name,
        good
    );
    let longest = "y".repeat(MAX_NAME);
    assert_eq!(parse(GOOD, &longest).unwrap().name, longest);
}

/// `s` as a TOML basic string.
fn toml_string(s: &str) -> String {
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if c.is_control() => out.push_str(&format!("\\u{:04X}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// Every number setting has a range: its largest value is taken, a value just above it, zero,
/// a negative one and NaN are errors at its line that state the range.
#[test]
fn settings_outside_their_range_are_errors_at_their_line() {
    let top = top_speed();
    assert!((top - 1.155).abs() < 1e-3, "top steady speed {top}");
    for (key, max) in [
        ("duration", MAX_DURATION),
        ("speed", top),
        ("s_obs", MAX_S_OBS),
        ("window", MAX_WINDOW),
        ("u_max", top),
        ("r_max", MAX_YAW_RATE),
    ] {
        let line_of = |text: &str| {
            text.lines()
                .position(|l| l.starts_with(&format!("{key} = ")))
                .map(|k| k + 1)
        };
        let with = |v: f64| {
            let value = if v.is_nan() {
                "nan".to_string()
            } else {
                format!("{v:?}")
            };
            let setting = format!("{key} = {value}");
            match GOOD.lines().find(|l| l.starts_with(&format!("{key} = "))) {
                Some(old) => GOOD.replacen(old, &setting, 1),
                None => GOOD.replacen("[controller]", &format!("[controller]\n{setting}"), 1),
            }
        };
        assert!(parse(&with(max), "ok").is_ok(), "{key} = {max}");
        for bad in [max * (1.0 + 1e-9), 0.0, -1.0, f64::NAN] {
            let text = with(bad);
            let err = parse(&text, "ok").expect_err(&format!("{key} = {bad}"));
            assert_eq!(Some(err.line), line_of(&text), "{key} = {bad}: {err}");
            assert!(
                err.message.contains(&format!("at most {max}")),
                "{key} = {bad}: {err}"
            );
        }
    }
}

/// Positions, sizes and sample counts a file gives are on the map and at most 1e4 m (or
/// 1e6 samples), each error at the line of the value; an obstacle the robot starts in is
/// an error at its table.
#[test]
fn geometry_off_the_map_is_an_error_at_its_line() {
    let line_of =
        |text: &str, key: &str| text.lines().position(|l| l.starts_with(key)).map(|k| k + 1);
    let cases = [
        ("radius = 0.2", "radius = nan", "radius = "),
        ("radius = 0.2", "radius = -0.1", "radius = "),
        ("radius = 0.2", "radius = 1e5", "radius = "),
        (
            "centre = [5.0, -0.5]",
            "centre = [1e300, -0.5]",
            "centre = ",
        ),
        ("at = [3.0, 0.1]", "at = [3.0, 2e4]", "at = "),
        ("samples = 300", "samples = 1000000000", "t = "),
        (
            "start = [0.0, 0.0, 0.0, 0.15, 0.0]",
            "start = [2e4, 0.0, 0.0, 0.15, 0.0]",
            "start = ",
        ),
        ("x = \"t\"", "x = \"1e300 * t\"", "x = "),
    ];
    for (old, new, key) in cases {
        let text = GOOD.replacen(old, new, 1);
        let err = parse(&text, "ok").expect_err(new);
        assert_eq!(Some(err.line), line_of(&text, key), "{new}: {err}");
    }
    // A graph over x up to 1e300 was a capacity overflow; now it is refused at `x`.
    let graph = GOOD.replacen(
        "kind = \"parametric\"\nx = \"t\"\ny = \"0.5 * sin(t)\"\nt = [0.0, 6.0]\nsamples = 300",
        "kind = \"graph\"\nx = [0.0, 1e300]\ny = \"0.5 * sin(x)\"",
        1,
    );
    let err = parse(&graph, "ok").expect_err("a graph off the map");
    assert_eq!(Some(err.line), line_of(&graph, "x = "), "{err}");
    let dense = graph.replacen("x = [0.0, 1e300]", "x = [0.0, 100.0]\nstep = 1e-5", 1);
    let err = parse(&dense, "ok").expect_err("ten million samples");
    assert!(err.message.contains("samples"), "{err}");
    // The robot (0.15 m) at the origin, a circle of 0.2 m 0.3 m away: 0.05 m of overlap.
    let on_start = GOOD.replacen("centre = [5.0, -0.5]", "centre = [0.3, 0.0]", 1);
    let err = parse(&on_start, "ok").expect_err("an obstacle on the start");
    assert!(err.message.contains("starts inside"), "{err}");
    // At the table's header, the line before its `kind`.
    assert_eq!(
        Some(err.line),
        on_start.lines().position(|l| l == "kind = \"circle\""),
        "{err}"
    );
    assert!(
        parse(
            &GOOD.replacen("centre = [5.0, -0.5]", "centre = [0.36, 0.0]", 1),
            "ok"
        )
        .is_ok()
    );
}
