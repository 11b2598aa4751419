//! The figures of a run, in SVG and PNG: the paths with the obstacles and the local plans
//! (the paper's Figs. 5, 6, 9, 10), the thrusts over time with their limits (Figs. 7, 11),
//! and the S_obs sweep (Fig. 12). Text is drawn with the DejaVu Sans font the crate
//! carries (`assets/`), so no system font library is needed.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::params::F_MAX;
use crate::scenario::{Obstacle, Scenario};
use crate::two_layer::Run;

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

/// The global path, the obstacles, the local plans of the first of `runs`, and the robot's
/// path of each (labelled).
fn path_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    scenario: &Scenario,
    runs: &[(&str, &Run)],
    title: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let run = runs[0].1;
    let xs = runs
        .iter()
        .flat_map(|(_, r)| r.records.iter().map(|r| r.state[0]));
    let ys = runs
        .iter()
        .flat_map(|(_, r)| r.records.iter().map(|r| r.state[1]));
    let (mut x0, mut x1) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY);
    for (x, y) in xs.zip(ys) {
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    let n = 400;
    let global: Vec<(f64, f64)> = (0..=n)
        .map(|k| {
            let p = scenario
                .path
                .point(scenario.path.length() * k as f64 / n as f64);
            (x0, x1, y0, y1) = (x0.min(p[0]), x1.max(p[0]), y0.min(p[1]), y1.max(p[1]));
            (p[0], p[1])
        })
        .collect();
    let pad = 0.5;
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d((x0 - pad)..(x1 + pad), (y0 - pad)..(y1 + pad))?;
    chart
        .configure_mesh()
        .x_desc("x [m]")
        .y_desc("y [m]")
        .draw()?;
    chart
        .draw_series(LineSeries::new(global, BLACK.mix(0.6)))?
        .label("global path")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    let fill = RED.mix(0.5).filled();
    for o in &scenario.obstacles {
        match *o {
            Obstacle::Rectangle { centre: c, size: s } => {
                chart.draw_series(std::iter::once(Rectangle::new(
                    [
                        (c[0] - s[0] / 2.0, c[1] - s[1] / 2.0),
                        (c[0] + s[0] / 2.0, c[1] + s[1] / 2.0),
                    ],
                    fill,
                )))?;
            }
            _ => {
                // Circles and points as polygons in data coordinates (a point as a dot).
                let (c, r) = (o.centre(), o.circumradius().max(0.03));
                let ring = (0..48).map(|k| {
                    let a = std::f64::consts::TAU * k as f64 / 48.0;
                    (c[0] + r * a.cos(), c[1] + r * a.sin())
                });
                chart.draw_series(std::iter::once(Polygon::new(
                    ring.collect::<Vec<_>>(),
                    fill,
                )))?;
            }
        }
    }
    // The local plans, one a second (every 20th period), each as the curve handed over.
    for (k, r) in run.records.iter().step_by(PLAN_EVERY).enumerate() {
        let series = chart.draw_series(LineSeries::new(
            r.local_plan.iter().map(|p| (p[0], p[1])),
            GREEN.mix(0.8).stroke_width(2),
        ))?;
        if k == 0 {
            series
                .label("local plans (one a second)")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], GREEN));
        }
    }
    for ((label, run), colour) in runs.iter().zip(TRACES) {
        chart
            .draw_series(LineSeries::new(
                run.records.iter().map(|r| (r.state[0], r.state[1])),
                colour,
            ))?
            .label(*label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

fn thrust_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    run: &Run,
    title: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let t1 = run.records.last().map_or(1.0, |r| r.time).max(1.0);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(0.0..t1, -(F_MAX + 0.5)..(F_MAX + 0.5))?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("thrust [N]")
        .draw()?;
    for limit in [-F_MAX, F_MAX] {
        chart.draw_series(LineSeries::new([(0.0, limit), (t1, limit)], RED.mix(0.7)))?;
    }
    const COLOURS: [RGBColor; 4] = [BLUE, GREEN, MAGENTA, CYAN];
    for (i, colour) in COLOURS.into_iter().enumerate() {
        chart
            .draw_series(LineSeries::new(
                run.records.iter().map(|r| (r.time, r.thrust[i])),
                colour,
            ))?
            .label(format!("f{}", i + 1))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

/// `stem_path.{svg,png}` and `stem_thrust.{svg,png}` for one run.
pub fn run_figures(dir: &Path, scenario: &Scenario, run: &Run) -> Result<()> {
    let title = format!("scenario {} (S_obs = {})", scenario.name, scenario.s_obs);
    let stem = dir.join(format!("{}_path", scenario.name));
    both(
        &stem,
        (900, 500),
        &|a| path_chart(a, scenario, &[("robot", run)], &title),
        &|a| path_chart(a, scenario, &[("robot", run)], &title),
    )?;
    let stem = dir.join(format!("{}_thrust", scenario.name));
    let title = format!("thrusts, scenario {}", scenario.name);
    both(&stem, (900, 400), &|a| thrust_chart(a, run, &title), &|a| {
        thrust_chart(a, run, &title)
    })
}

/// `stem_apf.{svg,png}`: the robot's path under the re-planner and under the APF baseline
/// through the same tracker (the paper's Fig. 8), the re-planner's local plans drawn.
pub fn comparison_figure(dir: &Path, scenario: &Scenario, mpc: &Run, apf: &Run) -> Result<()> {
    let title = format!("scenario {}: re-planner against APF", scenario.name);
    let runs = [("robot, re-planner (MPC)", mpc), ("robot, APF", apf)];
    both(
        &dir.join(format!("{}_apf", scenario.name)),
        (900, 500),
        &|a| path_chart(a, scenario, &runs, &title),
        &|a| path_chart(a, scenario, &runs, &title),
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
    let top = rows.iter().map(|r| r.2.max(r.3)).fold(0.0, f64::max) + 0.1;
    let bottom = rows.iter().map(|r| r.2.min(r.3)).fold(0.0, f64::min) - 0.05;
    let mut chart = ChartBuilder::on(area)
        .caption(
            "S_obs sweep: clearance and tracking error",
            ("sans-serif", 20),
        )
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d((5.0f64..300.0).log_scale(), bottom..top)?;
    chart
        .configure_mesh()
        .x_desc("S_obs")
        .y_desc("[m]")
        .draw()?;
    let names: Vec<String> = {
        let mut v: Vec<String> = rows.iter().map(|r| r.0.clone()).collect();
        v.dedup();
        v
    };
    let colours = [BLUE, RED];
    for (k, name) in names.iter().enumerate() {
        let c = colours[k % 2];
        let of = |f: &dyn Fn(&SweepRow) -> f64| -> Vec<(f64, f64)> {
            rows.iter()
                .filter(|r| &r.0 == name)
                .map(|r| (r.1, f(r)))
                .collect()
        };
        chart
            .draw_series(LineSeries::new(of(&|r| r.2), c))?
            .label(format!("{name}: min clearance"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
        chart
            .draw_series(LineSeries::new(of(&|r| r.3), c.mix(0.5)))?
            .label(format!("{name}: RMS error"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.mix(0.5)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

/// `sweep.{svg,png}`: per base scenario, minimum clearance and RMS error against S_obs;
/// `rows` are (base scenario, S_obs, min clearance, RMS error).
pub fn sweep_figure(dir: &Path, rows: &[SweepRow]) -> Result<()> {
    both(
        &dir.join("sweep"),
        (800, 450),
        &|a| sweep_chart(a, rows),
        &|a| sweep_chart(a, rows),
    )
}

/// Counts of `values` in `bins` equal bins over `[0, top]` (the last bin takes the rest).
fn binned(values: &[f64], top: f64, bins: usize) -> Vec<(usize, usize)> {
    let mut counts = vec![0; bins];
    for v in values {
        let k = ((v / top) * bins as f64)
            .floor()
            .clamp(0.0, (bins - 1) as f64) as usize;
        counts[k] += 1;
    }
    counts.into_iter().enumerate().collect()
}

fn histogram_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    unit: &str,
    samples: &[(String, Vec<f64>)],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    const BINS: usize = 30;
    let top = samples
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .fold(0.0, f64::max)
        .max(1e-12)
        * 1.05;
    let counts: Vec<Vec<(usize, usize)>> =
        samples.iter().map(|(_, v)| binned(v, top, BINS)).collect();
    let highest = counts
        .iter()
        .flatten()
        .map(|c| c.1)
        .max()
        .unwrap_or(1)
        .max(1);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d((0..BINS).into_segmented(), 0..highest + 1)?;
    chart
        .configure_mesh()
        .x_desc(format!("{unit} (bins of {:.3})", top / BINS as f64))
        .y_desc("runs")
        .x_label_formatter(&|x| match x {
            SegmentValue::Exact(k) | SegmentValue::CenterOf(k) => {
                format!("{:.2}", top * *k as f64 / BINS as f64)
            }
            SegmentValue::Last => String::new(),
        })
        .draw()?;
    let colours = [BLUE.mix(0.5), RED.mix(0.5)];
    for (k, ((name, _), c)) in samples.iter().zip(&counts).enumerate() {
        let colour = colours[k % 2];
        chart
            .draw_series(
                Histogram::vertical(&chart)
                    .style(colour.filled())
                    .data(c.iter().copied()),
            )?
            .label(name.as_str())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 15, y + 5)], colour.filled()));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

fn robustness_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    rms: &[(String, Vec<f64>)],
    tracker_us: &[(String, Vec<f64>)],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let halves = area.split_evenly((2, 1));
    histogram_chart(&halves[0], "robustness: RMS error to the path", "m", rms)?;
    histogram_chart(
        &halves[1],
        "robustness: median tracker solve time",
        "us",
        tracker_us,
    )
}

/// `robustness.{svg,png}`: per scenario, histograms of the runs' RMS error to the path and
/// of their median tracker solve time.
pub fn robustness_figure(
    dir: &Path,
    rms: &[(String, Vec<f64>)],
    tracker_us: &[(String, Vec<f64>)],
) -> Result<()> {
    both(
        &dir.join("robustness"),
        (900, 800),
        &|a| robustness_chart(a, rms, tracker_us),
        &|a| robustness_chart(a, rms, tracker_us),
    )
}
