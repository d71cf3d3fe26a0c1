//! `scene-transformer eval --plot DIR`: SVG plots drawn with plotters — metrics against the
//! horizon and error against the number of agents (model beside constant velocity), and, given
//! the training log (`--training-log metrics.jsonl`), the loss curves and the validation
//! minADE through training.

use anyhow::Context;
use model::output::metrics::MetricsReport;
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use training::evaluate::{AGENT_COUNT_BIN, EvalReport};

const SIZE: (u32, u32) = (800, 500);
const MODEL: RGBColor = RGBColor(31, 119, 180);
const BASELINE: RGBColor = RGBColor(214, 39, 40);
const THIRD: RGBColor = RGBColor(44, 160, 44);

/// One line of a plot.
struct Series {
    label: String,
    color: RGBColor,
    dashed: bool,
    points: Vec<(f64, f64)>,
}

/// A line plot with a legend; `log_y` for loss curves.
fn line_plot(
    path: &Path,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[Series],
    log_y: bool,
) -> anyhow::Result<()> {
    let points = || series.iter().flat_map(|s| s.points.iter());
    anyhow::ensure!(points().next().is_some(), "{title}: nothing to plot");
    let (x0, x1) = points().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (y0, y1) = points().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.1), b.max(p.1)));
    let x_range = if x1 > x0 { x0..x1 } else { x0 - 1.0..x1 + 1.0 };
    let root = SVGBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    if log_y {
        let lo = if y0 > 0.0 { y0 * 0.8 } else { 1e-3 };
        let range = (lo..y1.max(lo * 10.0) * 1.25).log_scale();
        let mut chart = frame(&root, title).build_cartesian_2d(x_range, range)?;
        chart.configure_mesh().light_line_style(WHITE).x_label_formatter(&tick).x_desc(x_desc).y_desc(y_desc).draw()?;
        draw_series(&mut chart, series)?;
    } else {
        let lo = if y0 < 0.0 { y0 * 1.1 } else { 0.0 };
        let hi = if y1 > 0.0 { y1 * 1.1 } else { 0.0 };
        let mut chart = frame(&root, title).build_cartesian_2d(x_range, lo..hi.max(lo + 1e-6))?;
        chart.configure_mesh().light_line_style(WHITE).x_label_formatter(&tick).x_desc(x_desc).y_desc(y_desc).draw()?;
        draw_series(&mut chart, series)?;
    }
    root.present().with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// An axis tick: whole numbers without decimals.
fn tick(x: &f64) -> String {
    if x.fract() == 0.0 { format!("{x:.0}") } else { format!("{x:.1}") }
}

fn frame<'a, 'b>(root: &'a DrawingArea<SVGBackend<'b>, Shift>, title: &str) -> ChartBuilder<'a, 'b, SVGBackend<'b>> {
    let mut builder = ChartBuilder::on(root);
    builder.caption(title, ("sans-serif", 20)).margin(15).x_label_area_size(40).y_label_area_size(60);
    builder
}

fn draw_series<'a, DB, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    series: &[Series],
) -> anyhow::Result<()>
where
    DB: DrawingBackend + 'a,
    DB::ErrorType: 'static,
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    for s in series.iter().filter(|s| !s.points.is_empty()) {
        let color = s.color;
        let style = color.stroke_width(2);
        let drawn = if s.dashed {
            chart.draw_series(DashedLineSeries::new(s.points.iter().copied(), 6, 4, style))?
        } else {
            chart.draw_series(LineSeries::new(s.points.iter().copied(), style))?
        };
        drawn
            .label(s.label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
        chart.draw_series(s.points.iter().map(|&p| Circle::new(p, 3, color.filled())))?;
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    Ok(())
}

/// Seconds of a horizon label such as `8s`.
fn seconds(label: &str) -> anyhow::Result<f64> {
    label
        .strip_suffix('s')
        .and_then(|s| s.parse().ok())
        .with_context(|| format!("horizon label {label:?}: expected seconds like `8s`"))
}

fn by_horizon(
    report: &MetricsReport,
    pick: impl Fn(&model::output::metrics::MarginalRow) -> Option<f64>,
) -> anyhow::Result<Vec<(f64, f64)>> {
    let mut points = Vec::new();
    for row in report.marginal.iter().filter(|r| r.kind == "all") {
        if let Some(v) = pick(row) {
            points.push((seconds(&row.horizon)?, v));
        }
    }
    Ok(points)
}

/// One line of a training log (`metrics.jsonl`): a step or a validation record.
#[derive(Deserialize)]
struct LogLine {
    kind: String,
    step: usize,
    loss: Option<f64>,
    regression: Option<f64>,
    classification: Option<f64>,
    #[serde(default)]
    metrics: std::collections::BTreeMap<String, f64>,
}

/// Writes the plots of `report` (and of `training_log`, if given) into `dir`; returns the files.
pub fn write_plots(dir: &Path, report: &EvalReport, training_log: Option<&Path>) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut written = Vec::new();
    let (m, cv) = (&report.model, &report.constant_velocity);
    for (name, metric, pick) in [
        ("min_ade_vs_horizon.svg", "minADE (m)", (|r: &model::output::metrics::MarginalRow| r.min_ade) as fn(&_) -> _),
        ("min_fde_vs_horizon.svg", "minFDE (m)", |r| r.min_fde),
        ("miss_rate_vs_horizon.svg", "miss rate", |r| r.miss_rate),
    ] {
        let path = dir.join(name);
        let series = [
            Series { label: "model".into(), color: MODEL, dashed: false, points: by_horizon(m, pick)? },
            Series { label: "constant velocity".into(), color: BASELINE, dashed: true, points: by_horizon(cv, pick)? },
        ];
        line_plot(&path, &format!("{metric} against the horizon, all kinds"), "horizon (s)", metric, &series, false)?;
        written.push(path);
    }
    if !report.by_agent_count.is_empty() {
        let path = dir.join("error_vs_agents.svg");
        let mid = |r: &training::evaluate::AgentCountRow| (r.min_agents + r.max_agents) as f64 / 2.0;
        let pts = |f: fn(&training::evaluate::AgentCountRow) -> Option<f64>| {
            report.by_agent_count.iter().filter_map(|r| f(r).map(|v| (mid(r), v))).collect::<Vec<_>>()
        };
        let horizon = &report.by_agent_count[0].horizon;
        let series = [
            Series { label: "model".into(), color: MODEL, dashed: false, points: pts(|r| r.min_ade) },
            Series { label: "constant velocity".into(), color: BASELINE, dashed: true, points: pts(|r| r.cv_min_ade) },
        ];
        let title = format!("minADE@{horizon} against the agents in the scene (bins of {AGENT_COUNT_BIN})");
        line_plot(&path, &title, "agents in the scene", "minADE (m)", &series, false)?;
        written.push(path);
    }
    if let Some(log) = training_log {
        let text = std::fs::read_to_string(log).with_context(|| format!("cannot read {}", log.display()))?;
        let mut lines = Vec::new();
        for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
            let parsed: LogLine = serde_json::from_str(line)
                .with_context(|| format!("{} line {}: not a training-log record", log.display(), i + 1))?;
            lines.push(parsed);
        }
        let steps: Vec<&LogLine> = lines.iter().filter(|l| l.kind == "step").collect();
        let curve = |f: fn(&LogLine) -> Option<f64>| {
            steps.iter().filter_map(|l| f(l).map(|v| (l.step as f64, v))).collect::<Vec<_>>()
        };
        let path = dir.join("loss.svg");
        let series = [
            Series { label: "total".into(), color: MODEL, dashed: false, points: curve(|l| l.loss) },
            Series { label: "regression".into(), color: THIRD, dashed: true, points: curve(|l| l.regression) },
            Series {
                label: "classification".into(),
                color: BASELINE,
                dashed: false,
                points: curve(|l| l.classification),
            },
        ];
        // Log scale while every value is positive (the Laplace NLL goes negative as scales shrink).
        let positive = series.iter().flat_map(|s| &s.points).all(|p| p.1 > 0.0);
        line_plot(&path, &format!("training loss ({})", log.display()), "step", "loss per scene", &series, positive)?;
        written.push(path);
        let validations: Vec<&LogLine> = lines.iter().filter(|l| l.kind == "validation").collect();
        let key = validations
            .iter()
            .flat_map(|l| l.metrics.keys())
            .filter(|k| k.starts_with("minADE@"))
            .max_by(|a, b| {
                seconds(&a["minADE@".len()..]).unwrap_or(0.0).total_cmp(&seconds(&b["minADE@".len()..]).unwrap_or(0.0))
            })
            .cloned();
        if let Some(key) = key {
            let path = dir.join("validation.svg");
            let pick =
                |k: &str| validations.iter().filter_map(|l| l.metrics.get(k).map(|v| (l.step as f64, *v))).collect();
            let series = [
                Series { label: "model".into(), color: MODEL, dashed: false, points: pick(&key) },
                Series {
                    label: "constant velocity".into(),
                    color: BASELINE,
                    dashed: true,
                    points: pick(&format!("cv_{key}")),
                },
            ];
            line_plot(&path, &format!("validation {key} during training"), "step", "minADE (m)", &series, false)?;
            written.push(path);
        }
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::output::metrics::{JointRow, MarginalRow, OverlapRow};
    use training::evaluate::{AgentCountRow, EvalTask};

    fn report() -> EvalReport {
        let row = |h: &str, ade: f64| MarginalRow {
            horizon: h.into(),
            kind: "all".into(),
            agents: 10,
            min_ade: Some(ade),
            min_fde: Some(2.0 * ade),
            miss_rate: Some(0.5),
            map: Some(0.2),
        };
        let metrics = |k: f64| MetricsReport {
            marginal: vec![row("3s", k), row("5s", 2.0 * k), row("8s", 4.0 * k)],
            joint: vec![JointRow {
                horizon: "8s".into(),
                scenes: 3,
                min_sade: Some(k),
                min_sfde: Some(k),
                smr: Some(0.5),
            }],
            joint_pair: Vec::new(),
            overlap: OverlapRow { agents: 10, overlapping: 1, rate: Some(0.1) },
        };
        let bin = |lo: usize, ade: f64| AgentCountRow {
            min_agents: lo,
            max_agents: lo + 3,
            scenes: 2,
            horizon: "8s".into(),
            agents: 5,
            min_ade: Some(ade),
            cv_min_ade: Some(ade * 1.5),
        };
        EvalReport {
            task: EvalTask::Mp,
            scenes: 3,
            model: metrics(1.0),
            constant_velocity: metrics(1.5),
            by_agent_count: vec![bin(1, 2.0), bin(5, 3.0)],
            offroad_rate: Default::default(),
        }
    }

    #[test]
    fn writes_every_plot_with_both_lines() {
        let dir = std::env::temp_dir().join(format!("st-plots-{}", std::process::id()));
        let log = dir.join("metrics.jsonl");
        std::fs::create_dir_all(&dir).expect("dir");
        let lines = [
            r#"{"kind":"step","step":1,"loss":100.0,"regression":99.0,"classification":1.7}"#,
            r#"{"kind":"step","step":2,"loss":50.0,"regression":49.0,"classification":1.5}"#,
            r#"{"kind":"validation","step":2,"metrics":{"minADE@8s":4.0,"cv_minADE@8s":5.0,"minADE@3s":1.0}}"#,
        ];
        std::fs::write(&log, lines.join("\n")).expect("log");
        let written = write_plots(&dir, &report(), Some(&log)).expect("plots");
        let names: Vec<String> =
            written.iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
        assert_eq!(
            names,
            [
                "min_ade_vs_horizon.svg",
                "min_fde_vs_horizon.svg",
                "miss_rate_vs_horizon.svg",
                "error_vs_agents.svg",
                "loss.svg",
                "validation.svg"
            ]
        );
        for path in &written {
            let svg = std::fs::read_to_string(path).expect("svg");
            assert!(svg.starts_with("<svg"), "{}", path.display());
            assert!(
                svg.contains("constant velocity") || svg.contains("regression"),
                "{} has no legend",
                path.display()
            );
            assert!(svg.matches("<polyline").count() >= 2, "{} has fewer than two lines", path.display());
        }
        assert!(std::fs::read_to_string(dir.join("validation.svg")).expect("svg").contains("minADE@8s"));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_broken_log_line_is_named() {
        let dir = std::env::temp_dir().join(format!("st-plots-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let log = dir.join("metrics.jsonl");
        std::fs::write(&log, "{\"kind\":\"step\",\"step\":1}\nnot json\n").expect("log");
        let err = write_plots(&dir, &report(), Some(&log)).expect_err("broken log");
        assert!(format!("{err:#}").contains("line 2"), "{err:#}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
