//! The figures of a run, in SVG and PNG: the paths with the obstacles and the local plans
//! (the paper's Figs. 5, 6, 9, 10), the thrusts over time with their limits (Figs. 7, 11),
//! and the S_obs sweep (Fig. 12). Text is drawn with the DejaVu Sans font the crate
//! carries (`assets/`), so no system font library is needed.

use std::path::Path;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::course::Planner;
use crate::obstacle::Obstacle;
use crate::params::{F_MAX, ROBOT_RADIUS};
use crate::scenario::Scenario;
use crate::simulation::{Record, Run};

/// Periods between the local plans drawn.
const PLAN_EVERY: usize = 20;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers the carried font as `sans-serif` (once; later calls do nothing).
fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The font is a valid TrueType file, checked into the crate.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

/// Draws with `draw` into `stem.svg` and `stem.png`.
fn both(
    stem: &Path,
    size: (u32, u32),
    draw: &dyn Fn(&DrawingArea<SVGBackend, Shift>) -> Result<()>,
    draw_png: &dyn Fn(&DrawingArea<BitMapBackend, Shift>) -> Result<()>,
) -> Result<()> {
    register_font();
    let svg = stem.with_extension("svg");
    {
        let area = SVGBackend::new(&svg, size).into_drawing_area();
        area.fill(&WHITE)?;
        draw(&area)?;
        area.present()?;
    }
    let png = stem.with_extension("png");
    let area = BitMapBackend::new(&png, size).into_drawing_area();
    area.fill(&WHITE)?;
    draw_png(&area)?;
    area.present()?;
    Ok(())
}

/// The robots' colours in a path figure, in the order of its runs.
const TRACES: [RGBColor; 2] = [BLUE, MAGENTA];

/// The chart's margin and label areas \[px\]: the plotting area is what they leave.
const MARGIN: u32 = 10;
const X_LABELS: u32 = 35;
const Y_LABELS: u32 = 45;
/// The width of the legend panel beside each chart \[px\].
const LEGEND_WIDTH: u32 = 250;

/// How a legend entry's sample is drawn.
#[derive(Clone, Copy)]
enum Mark {
    Line,
    Dashed,
    Fill,
}

/// A legend entry: its text, colour and sample.
struct Entry {
    label: String,
    colour: RGBAColor,
    mark: Mark,
}

impl Entry {
    fn new(label: impl Into<String>, colour: impl Color, mark: Mark) -> Entry {
        Entry {
            label: label.into(),
            colour: colour.to_rgba(),
            mark,
        }
    }
}

/// The area under `title`, split into the chart's and, on its right, the legend's: the
/// legend never covers the data.
fn titled_with_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
) -> Result<(DrawingArea<DB, Shift>, DrawingArea<DB, Shift>)>
where
    DB::ErrorType: 'static,
{
    let body = area.titled(title, ("sans-serif", 20))?;
    let width = body.dim_in_pixel().0;
    Ok(body.split_horizontally(width.saturating_sub(LEGEND_WIDTH)))
}

/// The entries one under another in `panel`, each a short sample and its text.
fn draw_legend<DB: DrawingBackend>(panel: &DrawingArea<DB, Shift>, entries: &[Entry]) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let text = ("sans-serif", 14).into_font();
    for (k, e) in entries.iter().enumerate() {
        let y = MARGIN as i32 + 12 + 22 * k as i32;
        let style = ShapeStyle::from(e.colour).stroke_width(2);
        match e.mark {
            Mark::Line => panel.draw(&PathElement::new(vec![(8, y), (38, y)], style))?,
            Mark::Dashed => {
                for x in [8, 20, 32] {
                    panel.draw(&PathElement::new(vec![(x, y), (x + 6, y)], style))?;
                }
            }
            Mark::Fill => panel.draw(&Rectangle::new(
                [(8, y - 6), (38, y + 6)],
                e.colour.filled(),
            ))?,
        }
        panel.draw(&Text::new(e.label.clone(), (46, y - 8), text.clone()))?;
    }
    Ok(())
}

/// The ranges around `x` and `y` that a plotting area of `pixels` shows at one scale in
/// both axes (a circle drawn round): the tighter one widened about its centre.
fn equal_scale(x: (f64, f64), y: (f64, f64), pixels: (u32, u32)) -> ((f64, f64), (f64, f64)) {
    let (w, h) = (f64::from(pixels.0.max(1)), f64::from(pixels.1.max(1)));
    let per_pixel = ((x.1 - x.0) / w).max((y.1 - y.0) / h);
    let widen = |(a, b): (f64, f64), n: f64| {
        let (c, half) = ((a + b) / 2.0, per_pixel * n / 2.0);
        (c - half, c + half)
    };
    (widen(x, w), widen(y, h))
}

/// The pixels of the plotting area a chart with this module's margin and label areas
/// leaves in `area`, as plotters lays it out.
fn plotting_pixels<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>) -> Result<(u32, u32)>
where
    DB::ErrorType: 'static,
{
    let probe = ChartBuilder::on(area)
        .margin(MARGIN)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS)
        .build_cartesian_2d(0.0..1.0, 0.0..1.0)?;
    Ok(probe.plotting_area().dim_in_pixel())
}

/// A circle of `radius` about `c` as a closed line in data coordinates.
fn ring(c: [f64; 2], radius: f64) -> Vec<(f64, f64)> {
    (0..=64)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / 64.0;
            (c[0] + radius * a.cos(), c[1] + radius * a.sin())
        })
        .collect()
}

/// The smallest box holding `points`.
fn extent(points: impl Iterator<Item = (f64, f64)>) -> ((f64, f64), (f64, f64)) {
    let far = (f64::INFINITY, f64::NEG_INFINITY);
    points.fold((far, far), |((x0, x1), (y0, y1)), (x, y)| {
        ((x0.min(x), x1.max(x)), (y0.min(y), y1.max(y)))
    })
}

/// What a path figure shows: the global path sampled, the planners' circles, and the box
/// around them and the robots' paths (padded).
struct PathView {
    global: Vec<(f64, f64)>,
    circles: Vec<Vec<(f64, f64)>>,
    x: (f64, f64),
    y: (f64, f64),
}

impl PathView {
    fn new(scenario: &Scenario, runs: &[(&str, &Run)]) -> PathView {
        let n = 400;
        let global: Vec<(f64, f64)> = (0..=n)
            .map(|k| {
                let p = (scenario.course.path)
                    .point(scenario.course.path.length() * k as f64 / n as f64);
                (p[0], p[1])
            })
            .collect();
        let circles: Vec<Vec<(f64, f64)>> = (scenario.course.obstacles.iter())
            .map(|o| ring(o.centre(), o.planning_radius()))
            .collect();
        let robots =
            (runs.iter()).flat_map(|(_, r)| r.records.iter().map(|r| (r.state[0], r.state[1])));
        let all = robots
            .chain(global.iter().copied())
            .chain(circles.iter().flatten().copied());
        let ((x0, x1), (y0, y1)) = extent(all);
        let pad = 0.3;
        PathView {
            global,
            circles,
            x: (x0 - pad, x1 + pad),
            y: (y0 - pad, y1 + pad),
        }
    }

    /// A figure `width` wide whose plotting area has about the box's aspect, within 300 to
    /// 800 pixels high (equal scale then wastes little of it).
    fn size(&self, width: u32) -> (u32, u32) {
        let plot_width = f64::from(width - LEGEND_WIDTH - 2 * MARGIN - Y_LABELS);
        let aspect = (self.y.1 - self.y.0) / (self.x.1 - self.x.0).max(1e-9);
        let height = plot_width * aspect + f64::from(2 * MARGIN + X_LABELS) + 30.0;
        (width, height.clamp(300.0, 800.0) as u32)
    }
}

/// The global path, the obstacles with the planners' grown circles, the local plans of the
/// first of `runs`, and the robot's path of each with its body where it came closest to
/// each obstacle; at one scale in x and y, the legend beside the chart.
fn path_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    scenario: &Scenario,
    runs: &[(&str, &Run)],
    view: &PathView,
    title: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (plot, panel) = titled_with_legend(area, title)?;
    let (xs, ys) = equal_scale(view.x, view.y, plotting_pixels(&plot)?);
    let mut chart = ChartBuilder::on(&plot)
        .margin(MARGIN)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS)
        .build_cartesian_2d(xs.0..xs.1, ys.0..ys.1)?;
    chart
        .configure_mesh()
        .x_desc("x [m]")
        .y_desc("y [m]")
        .light_line_style(BLACK.mix(0.04))
        .draw()?;
    let mut legend = vec![Entry::new("global path", BLACK.mix(0.6), Mark::Line)];
    chart.draw_series(LineSeries::new(view.global.iter().copied(), BLACK.mix(0.6)))?;
    draw_obstacles(&mut chart, scenario, &view.circles)?;
    legend.push(Entry::new("obstacle", RED.mix(0.5), Mark::Fill));
    legend.push(Entry::new(
        "planning circle (+0.15 m body)",
        RGBColor(230, 120, 0),
        Mark::Dashed,
    ));
    // The local plans, one a second (every 20th period), each as the curve handed over.
    for r in runs[0].1.records.iter().step_by(PLAN_EVERY) {
        let plan = r.local_plan.iter().map(|p| (p[0], p[1]));
        chart.draw_series(LineSeries::new(plan, GREEN.mix(0.8).stroke_width(2)))?;
    }
    legend.push(Entry::new(
        "local plans (one a second)",
        GREEN.mix(0.8),
        Mark::Line,
    ));
    for ((label, run), colour) in runs.iter().zip(TRACES) {
        let trace = run.records.iter().map(|r| (r.state[0], r.state[1]));
        chart.draw_series(LineSeries::new(trace, colour))?;
        for o in &scenario.course.obstacles {
            let closest = (run.records.iter()).min_by(|a, b| {
                let d = |r: &&Record| o.distance([r.state[0], r.state[1]]);
                d(a).total_cmp(&d(b))
            });
            if let Some(r) = closest {
                let body = ring([r.state[0], r.state[1]], ROBOT_RADIUS);
                chart.draw_series(LineSeries::new(body, colour.mix(0.7)))?;
            }
        }
        legend.push(Entry::new(*label, colour, Mark::Line));
    }
    if !scenario.course.obstacles.is_empty() {
        legend.push(Entry::new(
            "body at closest approach",
            BLUE.mix(0.7),
            Mark::Line,
        ));
    }
    draw_legend(&panel, &legend)
}

/// The obstacles filled, and each one's circle the planners keep the robot's centre out of
/// (its circumscribed circle grown by the robot's radius), dashed.
fn draw_obstacles<DB: DrawingBackend>(
    chart: &mut ChartContext<DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    scenario: &Scenario,
    circles: &[Vec<(f64, f64)>],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let fill = RED.mix(0.5).filled();
    for (o, circle) in scenario.course.obstacles.iter().zip(circles) {
        match *o {
            Obstacle::Rectangle { centre: c, size: s } => {
                let corners = [
                    (c[0] - s[0] / 2.0, c[1] - s[1] / 2.0),
                    (c[0] + s[0] / 2.0, c[1] + s[1] / 2.0),
                ];
                chart.draw_series(std::iter::once(Rectangle::new(corners, fill)))?;
            }
            // Circles as polygons in data coordinates, a point as a small dot.
            _ => {
                let shape = ring(o.centre(), o.circumradius().max(0.03));
                chart.draw_series(std::iter::once(Polygon::new(shape, fill)))?;
            }
        }
        let style = ShapeStyle::from(RGBColor(230, 120, 0)).stroke_width(1);
        chart.draw_series(DashedLineSeries::new(circle.iter().copied(), 6, 4, style))?;
    }
    Ok(())
}

/// The thrusts over time with their limits. Thrusters whose forces agree at every period
/// (to 1e-9 N: the allocation's pairs under a symmetric answer) share one line, and the
/// legend says so, rather than one line hiding the other.
fn thrust_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    run: &Run,
    title: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (plot, panel) = titled_with_legend(area, title)?;
    let t1 = run.records.last().map_or(1.0, |r| r.time).max(1.0);
    let mut chart = ChartBuilder::on(&plot)
        .margin(MARGIN)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS)
        .build_cartesian_2d(0.0..t1, -(F_MAX + 0.5)..(F_MAX + 0.5))?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("thrust [N]")
        .draw()?;
    let limit_colour = RED.mix(0.7);
    for limit in [-F_MAX, F_MAX] {
        let style = ShapeStyle::from(limit_colour).stroke_width(1);
        chart.draw_series(DashedLineSeries::new(
            [(0.0, limit), (t1, limit)],
            8,
            5,
            style,
        ))?;
    }
    let mut legend = vec![Entry::new(
        format!("limits ±{F_MAX} N"),
        limit_colour,
        Mark::Dashed,
    )];
    const COLOURS: [RGBColor; 4] = [BLUE, GREEN, MAGENTA, CYAN];
    for (group, colour) in thrust_groups(run).into_iter().zip(COLOURS) {
        let i = group[0];
        let series = run.records.iter().map(|r| (r.time, r.thrust[i]));
        chart.draw_series(LineSeries::new(series, colour))?;
        let names: Vec<String> = group.iter().map(|j| format!("f{}", j + 1)).collect();
        legend.push(Entry::new(names.join(" = "), colour, Mark::Line));
    }
    draw_legend(&panel, &legend)
}

/// The thrusters in groups whose forces agree at every period to 1e-9 N, in order.
fn thrust_groups(run: &Run) -> Vec<Vec<usize>> {
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for i in 0..4 {
        let same =
            |j: usize| (run.records.iter()).all(|r| (r.thrust[i] - r.thrust[j]).abs() <= 1e-9);
        match groups.iter_mut().find(|g| same(g[0])) {
            Some(g) => g.push(i),
            None => groups.push(vec![i]),
        }
    }
    groups
}

/// What planned a run, for its figures' titles.
fn planner_of(scenario: &Scenario) -> String {
    match scenario.course.planner {
        Planner::Mpc => format!("the MPC re-planner (S_obs = {})", scenario.course.s_obs),
        Planner::Apf(_) => "the APF planner".to_string(),
    }
}

/// `stem_path.{svg,png}` and `stem_thrust.{svg,png}` for one run.
pub fn run_figures(dir: &Path, scenario: &Scenario, run: &Run) -> Result<()> {
    let title = format!(
        "scenario {}: {} and the MPC tracker",
        scenario.name,
        planner_of(scenario)
    );
    let stem = dir.join(format!("{}_path", scenario.name));
    let traces = [("robot", run)];
    let view = PathView::new(scenario, &traces);
    both(
        &stem,
        view.size(1000),
        &|a| path_chart(a, scenario, &traces, &view, &title),
        &|a| path_chart(a, scenario, &traces, &view, &title),
    )?;
    let stem = dir.join(format!("{}_thrust", scenario.name));
    let title = format!(
        "scenario {}: the MPC tracker's thrusts, planned by {}",
        scenario.name,
        planner_of(scenario)
    );
    both(
        &stem,
        (1000, 400),
        &|a| thrust_chart(a, run, &title),
        &|a| thrust_chart(a, run, &title),
    )
}

/// `stem_apf.{svg,png}`: the robot's path under the re-planner and under the APF baseline
/// through the same tracker (the paper's Fig. 8), the re-planner's local plans drawn.
pub fn comparison_figure(dir: &Path, scenario: &Scenario, mpc: &Run, apf: &Run) -> Result<()> {
    let title = format!(
        "scenario {}: MPC re-planner (S_obs = {}) against APF, both with the MPC tracker",
        scenario.name, scenario.course.s_obs
    );
    let runs = [("robot, MPC re-planner", mpc), ("robot, APF planner", apf)];
    let view = PathView::new(scenario, &runs);
    both(
        &dir.join(format!("{}_apf", scenario.name)),
        view.size(1000),
        &|a| path_chart(a, scenario, &runs, &view, &title),
        &|a| path_chart(a, scenario, &runs, &view, &title),
    )
}

/// One point of the sweep: base scenario, S_obs, minimum clearance, RMS error.
pub type SweepRow = (String, f64, f64, f64);

fn sweep_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    rows: &[(String, f64, f64, f64)],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let title =
        "scenario C: the MPC re-planner's obstacle weight S_obs against clearance and error";
    let (plot, panel) = titled_with_legend(area, title)?;
    let top = rows.iter().map(|r| r.2.max(r.3)).fold(0.0, f64::max) + 0.1;
    let bottom = rows.iter().map(|r| r.2.min(r.3)).fold(0.0, f64::min) - 0.05;
    // A log axis by hand: x is log10(S_obs), labelled at the swept values only.
    let weights: Vec<f64> = {
        let mut v: Vec<f64> = rows.iter().map(|r| r.1).collect();
        v.sort_by(f64::total_cmp);
        v.dedup();
        v
    };
    let (lo, hi) = (
        weights.first().copied().unwrap_or(1.0),
        weights.last().copied().unwrap_or(10.0),
    );
    let (x0, x1) = (lo.log10() - 0.15, hi.log10() + 0.15);
    let mut chart = ChartBuilder::on(&plot)
        .margin(MARGIN)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS)
        .build_cartesian_2d(x0..x1, bottom..top)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .x_desc("S_obs (log scale)")
        .y_desc("[m]")
        .draw()?;
    // The x axis's ticks and grid lines at the swept weights, labelled with them.
    let (base_x, base_y) = plot.get_base_pixel();
    let font = ("sans-serif", 14).into_font();
    for w in &weights {
        let x = w.log10();
        chart.draw_series(LineSeries::new([(x, bottom), (x, top)], BLACK.mix(0.15)))?;
        let (px, py) = chart.backend_coord(&(x, bottom));
        let label = format!("{w}");
        // About 8 px a character at this size: centred under the tick.
        let half = 4 * label.len() as i32;
        plot.draw(&Text::new(
            label,
            (px - base_x - half, py - base_y + 6),
            font.clone(),
        ))?;
    }
    let names: Vec<String> = {
        let mut v: Vec<String> = rows.iter().map(|r| r.0.clone()).collect();
        v.dedup();
        v
    };
    let mut legend = Vec::new();
    for (k, name) in names.iter().enumerate() {
        let c = [BLUE, RED][k % 2];
        let of = |f: &dyn Fn(&SweepRow) -> f64| -> Vec<(f64, f64)> {
            (rows.iter().filter(|r| &r.0 == name))
                .map(|r| (r.1.log10(), f(r)))
                .collect()
        };
        for (points, colour, what) in [
            (of(&|r| r.2), c.mix(1.0), "min clearance"),
            (of(&|r| r.3), c.mix(0.45), "RMS error"),
        ] {
            chart.draw_series(LineSeries::new(points.clone(), colour.stroke_width(2)))?;
            chart.draw_series(points.iter().map(|p| Circle::new(*p, 3, colour.filled())))?;
            legend.push(Entry::new(format!("{name}: {what}"), colour, Mark::Line));
        }
    }
    draw_legend(&panel, &legend)
}

/// `sweep.{svg,png}`: per base scenario, minimum clearance and RMS error against S_obs;
/// `rows` are (base scenario, S_obs, min clearance, RMS error).
pub fn sweep_figure(dir: &Path, rows: &[SweepRow]) -> Result<()> {
    both(
        &dir.join("sweep"),
        (1000, 450),
        &|a| sweep_chart(a, rows),
        &|a| sweep_chart(a, rows),
    )
}

/// A bin width of 1, 2 or 5 times a power of ten, the first at least `span / bins`.
fn nice_step(span: f64, bins: usize) -> f64 {
    let raw = (span / bins as f64).max(1e-12);
    let power = 10f64.powf(raw.log10().floor());
    ([1.0, 2.0, 5.0, 10.0].into_iter())
        .map(|m| m * power)
        .find(|s| *s >= raw * (1.0 - 1e-12))
        .unwrap_or(10.0 * power)
}

/// Histograms of each sample over bins of a round width spanning the data (not from zero),
/// drawn over each other, the legend beside them.
fn histogram_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    unit: &str,
    samples: &[(String, Vec<f64>)],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (plot, panel) = titled_with_legend(area, title)?;
    let values = || samples.iter().flat_map(|(_, v)| v.iter().copied());
    let lo = values().fold(f64::INFINITY, f64::min);
    let hi = values().fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
    let step = nice_step(hi - lo, 25);
    let start = (lo / step).floor() * step;
    let bins = ((hi - start) / step).floor() as usize + 1;
    let counts: Vec<Vec<usize>> = (samples.iter())
        .map(|(_, v)| {
            let mut c = vec![0; bins];
            for x in v {
                c[(((x - start) / step).floor() as usize).min(bins - 1)] += 1;
            }
            c
        })
        .collect();
    let highest = counts.iter().flatten().copied().max().unwrap_or(1).max(1);
    let end = start + bins as f64 * step;
    let mut chart = ChartBuilder::on(&plot)
        .margin(MARGIN)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS)
        .build_cartesian_2d(start..end, 0..highest + highest / 10 + 1)?;
    chart
        .configure_mesh()
        .x_desc(format!("{unit} (bins of {step})"))
        .y_desc("runs")
        .draw()?;
    let mut legend = Vec::new();
    for ((name, _), (c, colour)) in samples.iter().zip(counts.iter().zip([BLUE, RED])) {
        let fill = colour.mix(0.45);
        let bars = c.iter().enumerate().filter(|(_, n)| **n > 0).map(|(k, n)| {
            let x = start + k as f64 * step;
            Rectangle::new([(x, 0), (x + step, *n)], fill.filled())
        });
        chart.draw_series(bars)?;
        legend.push(Entry::new(
            format!("{name} ({} runs)", c.iter().sum::<usize>()),
            fill,
            Mark::Fill,
        ));
    }
    draw_legend(&panel, &legend)
}

fn robustness_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    clearance: &[(String, Vec<f64>)],
    rms: &[(String, Vec<f64>)],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let halves = area.split_evenly((2, 1));
    histogram_chart(
        &halves[0],
        "robustness: each run's smallest clearance of the body to an obstacle",
        "m",
        clearance,
    )?;
    histogram_chart(
        &halves[1],
        "robustness: each run's RMS error to the path",
        "m",
        rms,
    )
}

/// `robustness.{svg,png}`: per scenario, histograms of the runs' smallest clearance (what
/// the runs are about) and of their RMS error to the path.
pub fn robustness_figure(
    dir: &Path,
    clearance: &[(String, Vec<f64>)],
    rms: &[(String, Vec<f64>)],
) -> Result<()> {
    both(
        &dir.join("robustness"),
        (1000, 800),
        &|a| robustness_chart(a, clearance, rms),
        &|a| robustness_chart(a, clearance, rms),
    )
}
