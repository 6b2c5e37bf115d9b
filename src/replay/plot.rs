//! `replay plot`: the paper's figures from a run's [`Trace`], as PNG and SVG
//! (crate `plotters`): estimates against the true averages they track, each
//! edge's consensus error |δ_l| under its funnel ρ_l (log axis), events per
//! directed edge as a raster, SoC per battery, and output power with ΣP vs ΣD.

use crate::report::trace::Trace;
use anyhow::{anyhow, Context, Result};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Where a sans-serif TTF font is looked for (text needs one; `BESS_FONT` first).
const FONT_PATHS: [&str; 4] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
];

pub(crate) fn register_font() -> Result<()> {
    static DONE: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    DONE.get_or_init(|| {
        let candidates: Vec<PathBuf> = std::env::var_os("BESS_FONT")
            .map(PathBuf::from)
            .into_iter()
            .chain(FONT_PATHS.iter().map(PathBuf::from))
            .collect();
        let path = candidates.iter().find(|p| p.exists()).ok_or_else(|| {
            format!(
                "no TTF font for the figures' text: looked at {candidates:?}; \
                 install fonts-dejavu-core or set BESS_FONT=/path/to/font.ttf"
            )
        })?;
        let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
            .map_err(|_| format!("{}: not a usable TTF font", path.display()))
    })
    .clone()
    .map_err(|e| anyhow!(e))
}

const SIZE: (u32, u32) = (1200, 800);
const ESTIMATORS: [&str; 2] = ["power", "SoC"];

/// The figures, by file name.
pub const FIGURES: [&str; 5] = ["estimates", "funnel", "events", "soc", "power"];

fn draw<DB: DrawingBackend>(name: &str, trace: &Trace, area: &DrawingArea<DB, Shift>) -> Result<()>
where
    DB::ErrorType: 'static,
{
    match name {
        "estimates" => estimates(trace, area),
        "funnel" => funnel(trace, area),
        "events" => events(trace, area),
        "soc" => soc(trace, area),
        _ => power(trace, area),
    }
}

/// Writes every figure as `DIR/<name>.png` and `DIR/<name>.svg`; returns the files.
pub fn plot(trace: &Trace, title: &str, dir: &Path) -> Result<Vec<PathBuf>> {
    register_font()?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    if trace.samples.is_empty() {
        anyhow::bail!("the run has no ticks to plot");
    }
    let mut files = Vec::new();
    for name in FIGURES {
        let png = dir.join(format!("{name}.png"));
        page(
            trace,
            title,
            name,
            &BitMapBackend::new(&png, SIZE).into_drawing_area(),
        )
        .with_context(|| format!("drawing {}", png.display()))?;
        let svg = dir.join(format!("{name}.svg"));
        page(
            trace,
            title,
            name,
            &SVGBackend::new(&svg, SIZE).into_drawing_area(),
        )
        .with_context(|| format!("drawing {}", svg.display()))?;
        files.extend([png, svg]);
    }
    Ok(files)
}

fn page<DB: DrawingBackend>(
    trace: &Trace,
    title: &str,
    name: &str,
    root: &DrawingArea<DB, Shift>,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let inner = root.titled(title, ("sans-serif", 22))?;
    draw(name, trace, &inner)?;
    root.present()?;
    Ok(())
}

fn t_range(trace: &Trace) -> std::ops::Range<f64> {
    let end = trace.samples.last().map_or(1.0, |s| s.time);
    0.0..end.max(1e-9)
}

/// Finite min..max of some values, padded by 5 %.
fn y_range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return 0.0..1.0;
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    (lo - pad)..(hi + pad)
}

fn colour(i: usize) -> RGBAColor {
    Palette99::pick(i).to_rgba()
}

/// Splits a series at NaN into runs (a dead agent or a down link leaves a gap).
fn runs(points: impl Iterator<Item = (f64, f64)>) -> Vec<Vec<(f64, f64)>> {
    let mut out = vec![Vec::new()];
    for (x, y) in points {
        if y.is_finite() {
            if let Some(last) = out.last_mut() {
                last.push((x, y));
            }
        } else if out.last().is_some_and(|r| !r.is_empty()) {
            out.push(Vec::new());
        }
    }
    out.retain(|r| !r.is_empty());
    out
}

/// Draws one labelled series (possibly with gaps).
fn series<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate<From = (f64, f64)>>(
    chart: &mut ChartContext<'a, DB, CT>,
    points: Vec<(f64, f64)>,
    style: ShapeStyle,
    label: Option<String>,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let mut first = true;
    for run in runs(points.into_iter()) {
        let drawn = chart.draw_series(LineSeries::new(run, style))?;
        if first {
            if let Some(l) = &label {
                drawn
                    .label(l.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
            }
            first = false;
        }
    }
    Ok(())
}

fn legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()?;
    Ok(())
}

/// A chart over the run's time with a linear y axis fitted to `ys`.
type TimeChart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

fn time_chart<'a, DB: DrawingBackend + 'a>(
    area: &'a DrawingArea<DB, Shift>,
    trace: &Trace,
    caption: &str,
    y_desc: &str,
    ys: impl Iterator<Item = f64>,
) -> Result<TimeChart<'a, DB>>
where
    DB::ErrorType: 'static,
{
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(35)
        .y_label_area_size(70)
        .build_cartesian_2d(t_range(trace), y_range(ys))?;
    chart
        .configure_mesh()
        .x_desc("time [h]")
        .y_desc(y_desc)
        .label_style(("sans-serif", 12))
        .draw()?;
    Ok(chart)
}

/// One labelled line per battery of `value(sample, battery index)`.
fn per_battery<'a, DB: DrawingBackend + 'a>(
    chart: &mut TimeChart<'a, DB>,
    trace: &Trace,
    width: u32,
    label: &str,
    value: impl Fn(&crate::report::trace::TraceSample, usize) -> f64,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    for (i, id) in trace.ids.iter().enumerate() {
        let pts = trace
            .samples
            .iter()
            .map(|x| (x.time, value(x, i)))
            .collect();
        series(
            chart,
            pts,
            colour(i).stroke_width(width),
            Some(format!("{label}{id}")),
        )?;
    }
    Ok(())
}

/// Estimates of every battery against the true averages (black, dashed look).
fn estimates<DB: DrawingBackend>(trace: &Trace, root: &DrawingArea<DB, Shift>) -> Result<()>
where
    DB::ErrorType: 'static,
{
    for (k, area) in root.split_evenly((2, 1)).iter().enumerate() {
        let s = &trace.samples;
        let ys = s.iter().flat_map(|x| {
            x.estimate
                .iter()
                .map(move |e| e[k])
                .chain(x.truth.iter().map(move |t| t[k]))
        });
        let mut chart = time_chart(
            area,
            trace,
            &format!("{} estimates x̂_i vs true average", ESTIMATORS[k]),
            if k == 0 { "power [p.u.]" } else { "SoC" },
            ys,
        )?;
        per_battery(&mut chart, trace, 1, "x̂ battery ", |x, i| {
            x.estimate[i][k]
        })?;
        for i in 0..trace.ids.len() {
            let pts = s.iter().map(|x| (x.time, x.truth[i][k])).collect();
            let label = (i == 0).then(|| "true average".to_string());
            series(&mut chart, pts, BLACK.stroke_width(2), label)?;
        }
        legend(&mut chart)?;
    }
    Ok(())
}

/// |δ_l| per edge with its funnel ρ_l, log axis.
fn funnel<DB: DrawingBackend>(trace: &Trace, root: &DrawingArea<DB, Shift>) -> Result<()>
where
    DB::ErrorType: 'static,
{
    for (k, area) in root.split_evenly((2, 1)).iter().enumerate() {
        let s = &trace.samples;
        let positive = s
            .iter()
            .flat_map(|x| {
                x.delta
                    .iter()
                    .map(move |d| d[k])
                    .chain(x.rho.iter().map(move |r| r[k]))
            })
            .filter(|v| v.is_finite() && *v > 0.0);
        let (lo, hi) = positive.fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
        let (lo, hi) = if lo.is_finite() {
            (lo.max(hi * 1e-9), hi)
        } else {
            (1e-9, 1.0)
        };
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!(
                    "{} consensus error |δ_l| per edge under its funnel ρ_l",
                    ESTIMATORS[k]
                ),
                ("sans-serif", 16),
            )
            .margin(8)
            .x_label_area_size(35)
            .y_label_area_size(70)
            .build_cartesian_2d(t_range(trace), (lo * 0.5..hi * 2.0).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("time [h]")
            .y_desc("|δ|, ρ")
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .label_style(("sans-serif", 12))
            .draw()?;
        for (l, &(a, b)) in trace.edges.iter().enumerate() {
            // log axis: zeros (exact agreement) are left out rather than clamped.
            let d = s
                .iter()
                .map(|x| {
                    (
                        x.time,
                        if x.delta[l][k] > 0.0 {
                            x.delta[l][k]
                        } else {
                            f64::NAN
                        },
                    )
                })
                .collect();
            series(
                &mut chart,
                d,
                colour(l).stroke_width(1),
                Some(format!("|δ| {a}–{b}")),
            )?;
            // Funnels of equal parameters coincide; one black line each, labelled once.
            let r = s.iter().map(|x| (x.time, x.rho[l][k])).collect();
            let label = (l == 0).then(|| "funnel ρ_l".to_string());
            series(&mut chart, r, BLACK.stroke_width(2), label)?;
        }
        legend(&mut chart)?;
    }
    Ok(())
}

/// Events per directed edge: one mark per message (binned to the pixel grid).
fn events<DB: DrawingBackend>(trace: &Trace, root: &DrawingArea<DB, Shift>) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let mut rows: Vec<(u32, u32)> = trace
        .edges
        .iter()
        .flat_map(|&(a, b)| [(a, b), (b, a)])
        .collect();
    rows.sort_unstable();
    let end = t_range(trace).end;
    const BINS: usize = 1500;
    for (k, area) in root.split_evenly((2, 1)).iter().enumerate() {
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!("{} estimator: messages per directed edge", ESTIMATORS[k]),
                ("sans-serif", 16),
            )
            .margin(8)
            .x_label_area_size(35)
            .y_label_area_size(110)
            .build_cartesian_2d(0.0..end, 0.0..rows.len() as f64)?;
        let counts: Vec<usize> = rows
            .iter()
            .map(|&(a, b)| {
                trace
                    .events
                    .iter()
                    .filter(|e| (e.1, e.2, e.3 as usize) == (a, b, k))
                    .count()
            })
            .collect();
        let labels: Vec<String> = rows
            .iter()
            .zip(&counts)
            .map(|((a, b), c)| format!("{a}→{b} ({c})"))
            .collect();
        // A label at each row's middle (y = r + 0.5).
        chart
            .configure_mesh()
            .disable_y_mesh()
            .x_desc("time [h]")
            .y_desc("directed edge (messages)")
            .y_labels(2 * rows.len() + 1)
            .y_label_formatter(&move |y| {
                let r = y.floor() as usize;
                if (y - y.floor() - 0.5).abs() < 1e-6 {
                    labels.get(r).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .label_style(("sans-serif", 11))
            .draw()?;
        let mut occupied = vec![vec![false; BINS]; rows.len()];
        for &(t, from, to, est) in &trace.events {
            if est as usize != k {
                continue;
            }
            if let Ok(r) = rows.binary_search(&(from, to)) {
                let bin = ((t / end) * BINS as f64).clamp(0.0, (BINS - 1) as f64) as usize;
                occupied[r][bin] = true;
            }
        }
        let w = end / BINS as f64;
        chart.draw_series(occupied.iter().enumerate().flat_map(|(r, bins)| {
            bins.iter()
                .enumerate()
                .filter(|(_, &o)| o)
                .map(move |(b, _)| {
                    let x = b as f64 * w;
                    Rectangle::new(
                        [(x, r as f64 + 0.15), (x + w, r as f64 + 0.85)],
                        colour(r).filled(),
                    )
                })
        }))?;
    }
    Ok(())
}

fn soc<DB: DrawingBackend>(trace: &Trace, root: &DrawingArea<DB, Shift>) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let mut chart = time_chart(
        root,
        trace,
        "SoC per battery",
        "SoC",
        trace.samples.iter().flat_map(|x| x.soc.iter().copied()),
    )?;
    per_battery(&mut chart, trace, 2, "battery ", |x, i| x.soc[i])?;
    legend(&mut chart)?;
    Ok(())
}

fn power<DB: DrawingBackend>(trace: &Trace, root: &DrawingArea<DB, Shift>) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let s = &trace.samples;
    let areas = root.split_evenly((2, 1));
    let mut chart = time_chart(
        &areas[0],
        trace,
        "output power P_i per battery",
        "P [p.u.]",
        s.iter().flat_map(|x| x.power.iter().copied()),
    )?;
    per_battery(&mut chart, trace, 2, "battery ", |x, i| x.power[i])?;
    legend(&mut chart)?;
    let mut chart = time_chart(
        &areas[1],
        trace,
        "supply ΣP_i vs demand ΣD_i",
        "[p.u.]",
        s.iter().flat_map(|x| [x.supply, x.demand]),
    )?;
    series(
        &mut chart,
        s.iter().map(|x| (x.time, x.demand)).collect(),
        BLACK.stroke_width(4),
        Some("ΣD (demand)".into()),
    )?;
    series(
        &mut chart,
        s.iter().map(|x| (x.time, x.supply)).collect(),
        RED.stroke_width(2),
        Some("ΣP (supply)".into()),
    )?;
    legend(&mut chart)?;
    Ok(())
}
