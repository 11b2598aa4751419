//! Scenario files (TOML): a user's path (a polyline, a graph `y = f(x)` or a parametric
//! curve, the formulas in `mpc!`'s expression language), obstacles (points, circles,
//! rectangles), the start state and the controller settings. Every mistake is an error
//! naming its line.
//!
//! ```toml
//! name = "zigzag"                      # optional: the file's stem (letters, digits, _ - .)
//! start = [0.0, 0.0, 0.0, 0.15, 0.0]   # x, y, theta, u, r
//! duration = 120.0                     # optional [s]
//!
//! [path]
//! kind = "graph"                       # or "polyline" (points = [[x, y], ...]) or
//! y = "1 - cos(2 * pi * x / 8)"        # "parametric" (x = "...", y = "...", t = [t0, t1])
//! x = [0.0, 12.0]
//!
//! [[obstacles]]
//! kind = "rectangle"                   # or "circle" (centre, radius) or "point" (at)
//! centre = [4.0, 2.05]
//! size = [0.4, 0.4]
//!
//! [controller]                         # optional; these are the defaults
//! speed = 0.15                         # the re-planner's surge speed [m/s]
//! s_obs = 50.0
//! window = 0.25                        # the start-point window [m]
//! u_max = 1.0                          # the tracker's soft limits
//! r_max = 2.0
//! planner = "mpc"                      # or "apf" (gains in an optional [apf] table)
//! ```

use std::ops::Range;

use mpc_codegen::formula::Formula;
use serde::Deserialize;
use toml::Spanned;

use crate::apf::Apf;
use crate::controllers::AsrReplannerParams;
use crate::course::Planner;
use crate::obstacle::Obstacle;
use crate::params::ROBOT_RADIUS;
use crate::path::Path;
use crate::scenario::Scenario;

/// A mistake in a scenario file, at a line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FileError {
    /// The line (from 1).
    pub line: usize,
    /// What is wrong.
    pub message: String,
}

impl std::fmt::Display for FileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "line {}: {}", self.line, self.message)
    }
}

impl std::error::Error for FileError {}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    name: Option<Spanned<String>>,
    start: Spanned<[f64; 5]>,
    duration: Option<Spanned<f64>>,
    path: PathSpec,
    #[serde(default)]
    obstacles: Vec<Spanned<ObstacleSpec>>,
    #[serde(default)]
    controller: Option<Controller>,
    apf: Option<ApfSpec>,
}

/// A path table. Its fields are flat (not a tagged enum) so that the TOML reader keeps
/// every field's position for its errors; [`path`] checks which fields a kind needs.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PathSpec {
    kind: Spanned<String>,
    points: Option<Vec<[f64; 2]>>,
    x: Option<Spanned<toml::Value>>,
    y: Option<Spanned<String>>,
    t: Option<Spanned<[f64; 2]>>,
    step: Option<f64>,
    samples: Option<usize>,
}

/// An obstacle table, flat for the same reason.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObstacleSpec {
    kind: Spanned<String>,
    at: Option<Spanned<[f64; 2]>>,
    centre: Option<Spanned<[f64; 2]>>,
    radius: Option<Spanned<f64>>,
    size: Option<Spanned<[f64; 2]>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Controller {
    speed: Option<Spanned<f64>>,
    s_obs: Option<Spanned<f64>>,
    window: Option<Spanned<f64>>,
    u_max: Option<Spanned<f64>>,
    r_max: Option<Spanned<f64>>,
    planner: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ApfSpec {
    attraction: Option<f64>,
    repulsion: Option<f64>,
    influence: Option<f64>,
    lookahead: Option<f64>,
}

/// Samples of a graph path per metre of x unless the file says otherwise.
const GRAPH_STEP: f64 = 0.01;
/// Samples of a parametric path unless the file says otherwise.
const PARAMETRIC_SAMPLES: usize = 2000;

/// The longest run name: the run's files add a suffix (`_thrust.png`, `-apf`) to it.
pub const MAX_NAME: usize = 64;

/// A run's name names its files inside the output folder, so it is a plain file name:
/// ASCII letters, digits, `_`, `-` and `.`, not starting with `.`, at most [`MAX_NAME`]
/// characters. No path separator, `..`, NUL or absolute path can reach a file name, so
/// nothing a scenario file says writes outside the output folder.
pub fn check_name(name: &str) -> Result<(), String> {
    let plain = |c: char| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.');
    if name.is_empty() {
        Err("a name cannot be empty".into())
    } else if name.len() > MAX_NAME {
        Err(format!(
            "a name is at most {MAX_NAME} characters, not {}",
            name.len()
        ))
    } else if let Some(c) = name.chars().find(|c| !plain(*c)) {
        Err(format!(
            "{c:?} cannot be in a name: use letters, digits, `_`, `-` and `.`"
        ))
    } else if name.starts_with('.') {
        Err("a name cannot start with `.`".into())
    } else {
        Ok(())
    }
}

/// Reads a scenario from the text of a TOML file; `stem` names it when the file does not.
pub fn parse(text: &str, stem: &str) -> Result<Scenario, FileError> {
    let line = |span: Range<usize>| text[..span.start.min(text.len())].matches('\n').count() + 1;
    let at = |span: Range<usize>, message: String| FileError {
        line: line(span),
        message,
    };
    let file: File = toml::from_str(text).map_err(|e| FileError {
        line: e.span().map_or(1, line),
        message: e.message().trim().to_string(),
    })?;
    let name = match file.name {
        Some(n) => {
            let span = n.span();
            let name = n.into_inner();
            check_name(&name).map_err(|m| at(span, format!("`name`: {m}")))?;
            name
        }
        None => {
            check_name(stem).map_err(|m| FileError {
                line: 1,
                message: format!(
                    "the file's stem `{stem}` cannot name the run ({m}): give `name = \"...\"`"
                ),
            })?;
            stem.to_string()
        }
    };
    let mut scenario = Scenario {
        name,
        ..Scenario::a()
    };
    scenario.course.obstacles.clear();
    let span = file.start.span();
    scenario.start = *file.start.get_ref();
    if !scenario.start.iter().all(|x| x.is_finite()) {
        return Err(at(span, "`start` must be finite".into()));
    }
    if !on_the_map(&scenario.start[..2]) {
        return Err(at(span, format!("`start`'s position {OFF_THE_MAP}")));
    }
    if let Some(d) = file.duration {
        scenario.duration = within(d, &at, "duration", MAX_DURATION, "s")?;
    }
    scenario.course.path = path(file.path).map_err(|(span, m)| at(span, m))?;
    for o in file.obstacles {
        let span = o.span();
        let obstacle = obstacle(o.into_inner()).map_err(|(span, m)| at(span, m))?;
        let start = [scenario.start[0], scenario.start[1]];
        let clearance = obstacle.distance(start) - ROBOT_RADIUS;
        if clearance < 0.0 {
            return Err(at(
                span,
                format!(
                    "the robot (radius {ROBOT_RADIUS} m) starts inside this obstacle: it \
                     overlaps the body by {:.3} m at `start`",
                    -clearance
                ),
            ));
        }
        scenario.course.obstacles.push(obstacle);
    }
    let capacity = AsrReplannerParams::<f64>::default().obstacles.capacity();
    if scenario.course.obstacles.len() > capacity {
        return Err(FileError {
            line: 1,
            message: format!(
                "{} obstacles: the re-planner takes at most {capacity}",
                scenario.course.obstacles.len()
            ),
        });
    }
    if let Some(c) = file.controller {
        let top = crate::params::top_speed();
        let course = &mut scenario.course;
        for (field, value, name, max, unit) in [
            (&mut course.speed, c.speed, "speed", top, "m/s"),
            (&mut course.s_obs, c.s_obs, "s_obs", MAX_S_OBS, ""),
            (&mut course.window, c.window, "window", MAX_WINDOW, "m"),
            (&mut course.u_max, c.u_max, "u_max", top, "m/s"),
            (&mut course.r_max, c.r_max, "r_max", MAX_YAW_RATE, "rad/s"),
        ] {
            if let Some(v) = value {
                *field = within(v, &at, name, max, unit)?;
            }
        }
        if let Some(p) = c.planner {
            let span = p.span();
            scenario.course.planner = match p.into_inner().as_str() {
                "mpc" => Planner::Mpc,
                "apf" => Planner::Apf(Apf::default()),
                other => {
                    return Err(at(
                        span,
                        format!("unknown planner `{other}`: use \"mpc\" or \"apf\""),
                    ));
                }
            };
        }
    }
    if let (Some(gains), Planner::Apf(apf)) = (file.apf, &mut scenario.course.planner) {
        for (field, value) in [
            (&mut apf.attraction, gains.attraction),
            (&mut apf.repulsion, gains.repulsion),
            (&mut apf.influence, gains.influence),
            (&mut apf.lookahead, gains.lookahead),
        ] {
            if let Some(v) = value {
                *field = v;
            }
        }
    }
    Ok(scenario)
}

/// Reads the scenario file at `path`.
pub fn read(path: &std::path::Path) -> Result<Scenario, Box<dyn std::error::Error>> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("file");
    parse(&text, stem).map_err(|e| format!("{}: {e}", path.display()).into())
}

/// The largest coordinate, size or radius a file may give \[m\]: positions within 10 km.
pub const MAX_COORDINATE: f64 = 1e4;
/// The most samples a path may have.
pub const MAX_SAMPLES: usize = 1_000_000;
const OFF_THE_MAP: &str = "must be finite and within 10,000 m of the origin in x and y";

/// Whether every coordinate is finite and within [`MAX_COORDINATE`].
fn on_the_map(v: &[f64]) -> bool {
    v.iter().all(|x| x.abs() <= MAX_COORDINATE)
}

/// The longest run a file may ask for \[s\]: an hour, 72,000 control periods.
pub const MAX_DURATION: f64 = 3600.0;
/// The largest obstacle weight `s_obs`.
pub const MAX_S_OBS: f64 = 1e6;
/// The widest start-point window \[m\].
pub const MAX_WINDOW: f64 = 10.0;
/// The largest yaw-rate limit `r_max` [rad/s].
pub const MAX_YAW_RATE: f64 = 100.0;

/// `v` when it is a number in `(0, max]`, else the error at its line, with the range.
fn within(
    v: Spanned<f64>,
    at: &dyn Fn(Range<usize>, String) -> FileError,
    name: &str,
    max: f64,
    unit: &str,
) -> Result<f64, FileError> {
    let span = v.span();
    let v = v.into_inner();
    if v.is_finite() && v > 0.0 && v <= max {
        Ok(v)
    } else {
        let unit = if unit.is_empty() {
            String::new()
        } else {
            format!(" {unit}")
        };
        Err(at(
            span,
            format!("`{name}` must be a positive number at most {max}{unit}, not {v}"),
        ))
    }
}

/// `v` if `ok` holds for it, else the `message` about it at its line.
fn checked<T>(
    v: Spanned<T>,
    ok: impl Fn(&T) -> bool,
    message: impl FnOnce(&T) -> String,
) -> Result<T, (Range<usize>, String)> {
    let span = v.span();
    let v = v.into_inner();
    if ok(&v) {
        Ok(v)
    } else {
        Err((span, message(&v)))
    }
}

/// The obstacle a table describes, or what is wrong with it and where: each position on the
/// map and each size in `[0, MAX_COORDINATE]`, at its own line.
fn obstacle(spec: ObstacleSpec) -> Result<Obstacle, (Range<usize>, String)> {
    let span = spec.kind.span();
    let missing = |what: &str, kind: &str| (span.clone(), format!("a {kind} needs `{what}`"));
    let position = |v: Option<Spanned<[f64; 2]>>, name: &str, kind: &str| {
        let v = v.ok_or_else(|| missing(name, kind))?;
        checked(v, |v| on_the_map(v), |_| format!("`{name}` {OFF_THE_MAP}"))
    };
    let size = |v: &[f64]| v.iter().all(|x| (0.0..=MAX_COORDINATE).contains(x));
    let sizes = |name: &str, v: &dyn std::fmt::Debug| {
        format!("`{name}` must be at least 0 and at most {MAX_COORDINATE} m, not {v:?}")
    };
    match spec.kind.get_ref().as_str() {
        "point" => Ok(Obstacle::Point {
            at: position(spec.at, "at", "point")?,
        }),
        "circle" => {
            let radius = spec.radius.ok_or_else(|| missing("radius", "circle"))?;
            Ok(Obstacle::Circle {
                centre: position(spec.centre, "centre", "circle")?,
                radius: checked(radius, |r| size(&[*r]), |r| sizes("radius", r))?,
            })
        }
        "rectangle" => {
            let size_spec = spec.size.ok_or_else(|| missing("size", "rectangle"))?;
            Ok(Obstacle::Rectangle {
                size: checked(size_spec, |s| size(s), |s| sizes("size", s))?,
                centre: position(spec.centre, "centre", "rectangle")?,
            })
        }
        other => Err((
            span.clone(),
            format!("unknown obstacle kind `{other}`: use \"point\", \"circle\" or \"rectangle\""),
        )),
    }
}

/// The path a table describes, or what is wrong with it and where.
fn path(spec: PathSpec) -> Result<Path, (Range<usize>, String)> {
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    let kind = spec.kind.span();
    let missing = |what: &str| {
        (
            kind.clone(),
            format!("a {} path needs `{what}`", spec.kind.get_ref()),
        )
    };
    let formula = |f: &Spanned<String>, variable: &str, name: &str| {
        Formula::parse(f.get_ref(), &[variable])
            .map_err(|m| (f.span(), format!("in `{name}`: {m}")))
    };
    let formula_in = |v: &Spanned<toml::Value>, variable: &str| match v.get_ref() {
        toml::Value::String(text) => {
            Formula::parse(text, &[variable]).map_err(|m| (v.span(), format!("in `x`: {m}")))
        }
        _ => Err((
            v.span(),
            "`x` must be a formula in `t` (a string)".to_string(),
        )),
    };
    match spec.kind.get_ref().as_str() {
        "polyline" => {
            let points = spec.points.ok_or_else(|| missing("points"))?;
            if points.len() < 2 || !points.iter().all(|p| on_the_map(p)) {
                return Err((
                    kind,
                    format!("a polyline needs at least two points, each {OFF_THE_MAP}"),
                ));
            }
            Ok(Path::polyline(points))
        }
        "graph" => {
            let y = spec.y.ok_or_else(|| missing("y"))?;
            let f = formula(&y, "x", "y")?;
            let x = spec.x.ok_or_else(|| missing("x"))?;
            let range: Option<[f64; 2]> = x.get_ref().clone().try_into().ok();
            let step = spec.step.unwrap_or(GRAPH_STEP);
            match range {
                Some(r) if !on_the_map(&r) => Err((x.span(), format!("`x` {OFF_THE_MAP}"))),
                Some(r)
                    if r[1] > r[0] && step > 0.0 && (r[1] - r[0]) / step > MAX_SAMPLES as f64 =>
                {
                    Err((
                        x.span(),
                        format!(
                            "`x` over `step` makes more than {MAX_SAMPLES} samples: take a longer `step`"
                        ),
                    ))
                }
                Some(r) if r[1] > r[0] && step > 0.0 && step.is_finite() => {
                    sampled(Path::graph(|v| f.eval(&[v]), r[0], r[1], step))
                        .map_err(|m| (y.span(), m))
                }
                _ => Err((
                    x.span(),
                    "`x` must be [x0, x1] with x0 < x1, `step` positive".into(),
                )),
            }
        }
        "parametric" => {
            let (x, y) = (
                spec.x.ok_or_else(|| missing("x"))?,
                spec.y.ok_or_else(|| missing("y"))?,
            );
            let (fx, fy) = (formula_in(&x, "t")?, formula(&y, "t", "y")?);
            let t = spec.t.ok_or_else(|| missing("t"))?;
            let (span, t) = (t.span(), *t.get_ref());
            let n = spec.samples.unwrap_or(PARAMETRIC_SAMPLES);
            if !(finite(&t) && t[1] > t[0] && (2..=MAX_SAMPLES).contains(&n)) {
                return Err((
                    span,
                    format!("`t` must be [t0, t1] with t0 < t1, `samples` from 2 to {MAX_SAMPLES}"),
                ));
            }
            let points = (0..n)
                .map(|k| {
                    let s = t[0] + (t[1] - t[0]) * k as f64 / (n - 1) as f64;
                    [fx.eval(&[s]), fy.eval(&[s])]
                })
                .collect();
            sampled(Path::polyline(points)).map_err(|m| (x.span(), m))
        }
        other => Err((
            kind.clone(),
            format!("unknown path kind `{other}`: use \"polyline\", \"graph\" or \"parametric\""),
        )),
    }
}

/// A sampled path whose every point is on the map (a formula may divide by zero).
fn sampled(path: Path) -> Result<Path, String> {
    if path.points().iter().all(|p| on_the_map(p)) {
        Ok(path)
    } else {
        Err(format!(
            "the path's formula is not finite and within {MAX_COORDINATE} m everywhere on its interval"
        ))
    }
}
