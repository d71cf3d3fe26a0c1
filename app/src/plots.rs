//! The plots of the selected agent, drawn with plotters into SVG strings the page inserts: the
//! scores of the futures, the error of every future against the recorded future over time, and
//! the speed profile of the selected future beside the recorded one.

use crate::palette;
use model::output::forecast::{AgentForecast, AgentTruth};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

const SIZE: (u32, u32) = (300, 170);
const AXIS: RGBColor = RGBColor(150, 156, 166);
const TRUTH: RGBColor = RGBColor(230, 230, 230);

/// `#rrggbb` → colour (grey for anything else).
fn colour(hex: &str) -> RGBColor {
    let channel = |i: usize| hex.get(i..i + 2).and_then(|h| u8::from_str_radix(h, 16).ok());
    match (hex.len(), channel(1), channel(3), channel(5)) {
        (7, Some(r), Some(g), Some(b)) => RGBColor(r, g, b),
        _ => AXIS,
    }
}

fn future_colour(k: usize) -> RGBColor {
    colour(palette::future(k))
}

/// Draws into an SVG string; plotters' errors become text.
fn svg(
    draw: impl FnOnce(DrawingArea<SVGBackend<'_>, plotters::coord::Shift>) -> Result<(), String>,
) -> Result<String, String> {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, SIZE).into_drawing_area();
        draw(root)?;
    }
    Ok(out)
}

fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// The scores of the futures (probabilities), the selected one outlined.
pub fn scores_svg(probabilities: &[f32], selected: Option<usize>) -> Result<String, String> {
    if probabilities.is_empty() {
        return Err("no futures to plot".into());
    }
    let n = probabilities.len();
    let top = probabilities.iter().copied().fold(0.0f32, f32::max).max(1e-3) as f64 * 1.15;
    svg(|root| {
        let mut chart = ChartBuilder::on(&root)
            .caption("scores of the futures", ("sans-serif", 13).into_font().color(&AXIS))
            .margin(6)
            .x_label_area_size(22)
            .y_label_area_size(36)
            .build_cartesian_2d(-0.5f64..n as f64 - 0.5, 0.0f64..top)
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(n)
            .x_label_formatter(&|x| format!("{}", x.round() as i64))
            .y_label_formatter(&|y| format!("{:.0}%", 100.0 * y))
            .axis_style(AXIS)
            .label_style(("sans-serif", 10).into_font().color(&AXIS))
            .draw()
            .map_err(err)?;
        chart
            .draw_series(probabilities.iter().enumerate().map(|(k, p)| {
                let c = future_colour(k);
                Rectangle::new([(k as f64 - 0.35, 0.0), (k as f64 + 0.35, *p as f64)], c.filled())
            }))
            .map_err(err)?;
        if let Some(k) = selected.filter(|&k| k < n) {
            let p = probabilities[k] as f64;
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(k as f64 - 0.42, 0.0), (k as f64 + 0.42, p)],
                    palette_selected().stroke_width(2),
                )))
                .map_err(err)?;
        }
        root.present().map_err(err)
    })
}

fn palette_selected() -> RGBColor {
    colour(palette::SELECTED)
}

/// A chart over `0 … t_end` seconds and `0 … y_max`, its axes drawn.
fn time_chart<'a, 'b>(
    root: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    caption: &str,
    t_end: f64,
    y_max: f64,
) -> Result<ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>, String> {
    let mut chart = ChartBuilder::on(root)
        .caption(caption, ("sans-serif", 13).into_font().color(&AXIS))
        .margin(6)
        .x_label_area_size(22)
        .y_label_area_size(36)
        .build_cartesian_2d(0.0f64..t_end, 0.0f64..y_max)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_label_formatter(&|x| format!("{x:.0} s"))
        .axis_style(AXIS)
        .label_style(("sans-serif", 10).into_font().color(&AXIS))
        .draw()
        .map_err(err)?;
    Ok(chart)
}

/// Distance of every future to the recorded future at each step with a recorded position;
/// `step_seconds` is the time between the model's steps. The selected future is drawn thick.
pub fn error_svg(
    forecast: &AgentForecast,
    truth: &AgentTruth,
    step_seconds: f64,
    selected: usize,
) -> Result<String, String> {
    let curves: Vec<Vec<(f64, f64)>> = forecast
        .positions
        .iter()
        .map(|future| {
            future
                .iter()
                .zip(&truth.positions)
                .zip(&truth.valid)
                .enumerate()
                .filter(|(_, (_, valid))| **valid)
                .map(|(i, ((p, t), _))| ((i + 1) as f64 * step_seconds, (p[0] - t[0]).hypot(p[1] - t[1]) as f64))
                .collect()
        })
        .collect();
    let points = curves.iter().flatten();
    let (t_end, e_max) = points.fold((0.0f64, 0.0f64), |(t, e), p| (t.max(p.0), e.max(p.1)));
    if t_end <= 0.0 {
        return Err("no recorded future to compare with".into());
    }
    svg(|root| {
        let mut chart = time_chart(&root, "error against the recorded future (m)", t_end, (e_max * 1.1).max(0.1))?;
        for (k, curve) in curves.iter().enumerate() {
            let width = if k == selected { 3 } else { 1 };
            chart
                .draw_series(LineSeries::new(curve.iter().copied(), future_colour(k).stroke_width(width)))
                .map_err(err)?;
        }
        root.present().map_err(err)
    })
}

/// Speed of future `selected` (from its consecutive positions) and the recorded speed, m/s.
pub fn speed_svg(
    forecast: &AgentForecast,
    truth: &AgentTruth,
    step_seconds: f64,
    selected: usize,
) -> Result<String, String> {
    let future = forecast.positions.get(selected).ok_or_else(|| format!("no future {selected}"))?;
    let predicted: Vec<(f64, f64)> = future
        .windows(2)
        .enumerate()
        .map(|(i, w)| {
            (
                (i + 1) as f64 * step_seconds + 0.5 * step_seconds,
                ((w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]) as f64) / step_seconds,
            )
        })
        .collect();
    let recorded: Vec<(f64, f64)> = truth
        .speeds
        .iter()
        .zip(&truth.valid)
        .enumerate()
        .filter(|(_, (s, valid))| **valid && s.is_finite())
        .map(|(i, (s, _))| ((i + 1) as f64 * step_seconds, *s as f64))
        .collect();
    let all = predicted.iter().chain(&recorded);
    let (t_end, v_max) = all.fold((0.0f64, 0.0f64), |(t, v), p| (t.max(p.0), v.max(p.1)));
    if predicted.is_empty() {
        return Err("a future of fewer than two steps has no speed profile".into());
    }
    svg(|root| {
        let title = format!("speed of future {selected} (m/s)");
        let mut chart = time_chart(&root, &title, t_end.max(step_seconds), (v_max * 1.15).max(0.5))?;
        chart
            .draw_series(LineSeries::new(predicted.iter().copied(), future_colour(selected).stroke_width(2)))
            .map_err(err)?;
        if !recorded.is_empty() {
            chart
                .draw_series(DashedLineSeries::new(recorded.iter().copied(), 4, 3, TRUTH.stroke_width(1)))
                .map_err(err)?;
        }
        root.present().map_err(err)
    })
}
