//! The comparison as one figure (PNG and SVG): per variant, what it sends (log
//! axis; the ideal trigger's bar is its events) and the worst true funnel ratio
//! |δ|/ρ it reached (the funnel is left at 1), power and SoC side by side.

use super::Comparison;
use anyhow::{Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

const SIZE: (u32, u32) = (1400, 620);
const POWER: RGBColor = RGBColor(31, 119, 180);
const SOC: RGBColor = RGBColor(255, 127, 14);

/// Writes `DIR/compare.png` and `DIR/compare.svg`; returns them.
pub fn draw(c: &Comparison, dir: &Path) -> Result<Vec<PathBuf>> {
    crate::replay::plot::register_font()?;
    let png = dir.join("compare.png");
    page(c, &BitMapBackend::new(&png, SIZE).into_drawing_area())
        .with_context(|| format!("drawing {}", png.display()))?;
    let svg = dir.join("compare.svg");
    page(c, &SVGBackend::new(&svg, SIZE).into_drawing_area())
        .with_context(|| format!("drawing {}", svg.display()))?;
    Ok(vec![png, svg])
}

fn page<DB: DrawingBackend>(c: &Comparison, root: &DrawingArea<DB, Shift>) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let title = format!(
        "{}: {} batteries, {} ticks, five ways to communicate (blue: power, orange: SoC)",
        c.scenario, c.batteries, c.ticks
    );
    let inner = root.titled(&title, ("sans-serif", 22))?;
    let (left, right) = inner.split_horizontally(SIZE.0 / 2);
    let names: Vec<String> = c.rows.iter().map(|r| r.variant.clone()).collect();
    let sent: Vec<[f64; 2]> = c
        .rows
        .iter()
        .map(|r| {
            let v = if r.variant == super::Variant::Ideal.name() {
                r.events
            } else {
                r.messages_on_wire
            };
            [v[0] as f64, v[1] as f64]
        })
        .collect();
    let top = sent.iter().flatten().copied().fold(10.0, f64::max) * 3.0;
    bars(
        &left,
        &names,
        &sent,
        (1.0..top).log_scale(),
        "messages on the wire (ideal: its events), log axis",
        None,
    )?;
    let ratio: Vec<[f64; 2]> = c.rows.iter().map(|r| r.funnel_ratio_max).collect();
    let hi = ratio.iter().flatten().copied().fold(1.2, f64::max) * 1.1;
    bars(
        &right,
        &names,
        &ratio,
        0.0..hi,
        "max true funnel ratio |δ|/ρ (funnel left at 1)",
        Some(1.0),
    )?;
    root.present()?;
    Ok(())
}

/// Horizontal bars, power above SoC, one pair per variant; `mark`: a red line.
fn bars<DB: DrawingBackend, X>(
    area: &DrawingArea<DB, Shift>,
    names: &[String],
    values: &[[f64; 2]],
    x: X,
    caption: &str,
    mark: Option<f64>,
) -> Result<()>
where
    DB::ErrorType: 'static,
    X: plotters::coord::ranged1d::AsRangedCoord<Value = f64>,
    X::CoordDescType: plotters::coord::ranged1d::ValueFormatter<f64>,
{
    let n = names.len() as f64;
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 16))
        .margin(12)
        .x_label_area_size(35)
        .y_label_area_size(95)
        .build_cartesian_2d(x, -0.5..n - 0.5)?;
    let label = |y: &f64| {
        let i = y.round();
        if (y - i).abs() < 1e-6 && i >= 0.0 && i < n {
            names
                .get((n - 1.0 - i) as usize)
                .cloned()
                .unwrap_or_default()
        } else {
            String::new()
        }
    };
    let si = |x: &f64| {
        let x = *x;
        match x.abs() {
            a if a >= 1e6 => format!("{}M", x / 1e6),
            a if a >= 1e3 => format!("{}k", x / 1e3),
            _ => format!("{}", (x * 100.0).round() / 100.0),
        }
    };
    chart
        .configure_mesh()
        .disable_y_mesh()
        .y_labels(names.len() * 2 + 1)
        .y_label_formatter(&label)
        .x_label_formatter(&si)
        .label_style(("sans-serif", 13))
        .draw()?;
    let base = chart.x_range().start;
    for (k, colour) in [POWER, SOC].into_iter().enumerate() {
        chart.draw_series(values.iter().enumerate().map(|(i, v)| {
            // Row i is drawn at y = n − 1 − i, so the table's first row is on top.
            let y = n - 1.0 - i as f64;
            let (y0, y1) = if k == 0 { (y, y + 0.38) } else { (y - 0.38, y) };
            Rectangle::new([(base, y0), (v[k].max(base), y1)], colour.filled())
        }))?;
    }
    if let Some(m) = mark {
        chart.draw_series(LineSeries::new(
            vec![(m, -0.5), (m, n - 0.5)],
            RED.stroke_width(2),
        ))?;
    }
    Ok(())
}
