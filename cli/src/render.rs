//! `scene-transformer render`: a figure of a model's prediction for every scene of a directory,
//! natively (plotters' SVG backend), for a paper's appendix: the road graph, the agents at the
//! current step (the AV marked), every future of every predicted agent (opacity by its score,
//! the most likely one thicker), the recorded futures dashed (the AV's too: under CMP, the future
//! the model is shown), the AV's goal under GCP, a legend
//! with the scores and a scale bar. One `<scene>.svg` per scene.

use crate::findings::load;
use crate::scene_sets::scene_set;
use anyhow::Context;
use data::synthetic::Split;
use model::input::masks::{Goal, TaskMask};
use model::nn::loss::LossFormulation;
use plotters::prelude::*;
use scene::{PolylineFamily, Scene};
use std::path::PathBuf;
use training::evaluate::{EvalOptions, predict_with_masks};

/// The task the figures show.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum RenderTask {
    /// Motion prediction.
    Mp,
    /// The AV's recorded future shown (conditional motion prediction).
    Cmp,
    /// The AV's goal shown (its recorded final position, or --goal).
    Gcp,
}

#[derive(clap::Args)]
pub struct RenderArgs {
    /// Weights (`.stw`) with their model card beside them.
    #[arg(long)]
    weights: PathBuf,
    /// Scene directories (repeatable).
    #[arg(long = "scenes", value_name = "DIR", required = true)]
    scene_dirs: Vec<PathBuf>,
    /// Where the SVGs go.
    #[arg(long)]
    out: PathBuf,
    /// The task.
    #[arg(long, value_enum, default_value = "mp")]
    task: RenderTask,
    /// The AV's goal for `--task gcp`, world metres `x,y` (default: its recorded final position).
    #[arg(long, value_name = "X,Y")]
    goal: Option<String>,
    /// Width and height of each figure in pixels.
    #[arg(long, default_value_t = 900)]
    size: u32,
    /// CPU backend.
    #[arg(long, value_enum, default_value = "flex")]
    backend: crate::backend::Backend,
}

/// One predicted agent: its scene index, each future's world points, each future's score.
struct AgentFutures {
    agent: usize,
    world: Vec<Vec<[f64; 2]>>,
    probabilities: Vec<f32>,
}

/// The colour of future `k`, as the app draws it.
fn future_colour(k: usize) -> RGBColor {
    const FUTURES: [(u8, u8, u8); 8] = [
        (0x00, 0xd5, 0xff),
        (0xff, 0x7a, 0xd9),
        (0xb6, 0xf2, 0x3a),
        (0xff, 0x9d, 0x2e),
        (0xa7, 0x8b, 0xff),
        (0x4d, 0xff, 0xc3),
        (0xff, 0xd8, 0x4d),
        (0xff, 0x60, 0x60),
    ];
    let (r, g, b) = FUTURES[k % FUTURES.len()];
    RGBColor(r, g, b)
}

fn parse_goal(text: &str) -> anyhow::Result<[f64; 2]> {
    let parts: Vec<&str> = text.split(',').collect();
    let numbers: Vec<f64> = parts.iter().filter_map(|p| p.trim().parse().ok()).collect();
    anyhow::ensure!(
        parts.len() == 2 && numbers.len() == 2 && numbers.iter().all(|v| v.is_finite()),
        "--goal {text:?}: expected two numbers x,y (world metres)"
    );
    Ok([numbers[0], numbers[1]])
}

/// The length of a scale bar of about `target` metres: 1, 2 or 5 times a power of ten.
fn scale_bar(target: f64) -> f64 {
    let power = 10f64.powf(target.max(1e-3).log10().floor());
    [5.0, 2.0, 1.0].into_iter().map(|m| m * power).find(|&m| m <= target).unwrap_or(power)
}

pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    let device = args.backend.device();
    let loaded = load(&args.weights, &device)?;
    let goal = args.goal.as_deref().map(parse_goal).transpose()?;
    anyhow::ensure!(goal.is_none() || args.task == RenderTask::Gcp, "--goal needs --task gcp");
    let set = scene_set(&args.scene_dirs, None, Split::Test, 0)?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let id = args.weights.file_stem().and_then(|s| s.to_str()).unwrap_or("model").to_string();
    let mut written = 0;
    for i in 0..set.len() {
        let scene = loaded.config.prepare(&set.get(i)?);
        let Some(av) = scene.av else {
            eprintln!("{}: no AV, left out", scene.id);
            continue;
        };
        let mask = match args.task {
            RenderTask::Mp => TaskMask::motion_prediction(&scene),
            RenderTask::Cmp => TaskMask::conditional(&scene, &[av]),
            RenderTask::Gcp => match goal {
                Some([x, y]) => {
                    let c = scene.timing.current_step;
                    let z = scene.agents[av].track.z[c];
                    let step = scene.timing.num_steps - 1;
                    TaskMask::with_goals(&scene, vec![Goal { agent: av, step, position: [x, y, z], heading: None }])
                }
                None => TaskMask::goal_conditioned(&scene, &[av]),
            },
        };
        let scored: Vec<usize> = match args.task {
            RenderTask::Mp | RenderTask::Gcp => scene.to_predict.clone(),
            RenderTask::Cmp => scene.to_predict.iter().copied().filter(|&a| a != av).collect(),
        };
        let goal_shown = mask.goals.first().map(|g| [g.position[0], g.position[1]]);
        let options = EvalOptions { batch_size: 1, ..EvalOptions::default() };
        let prediction = predict_with_masks(
            &loaded.model,
            &loaded.config,
            std::slice::from_ref(&scene),
            std::slice::from_ref(&mask),
            std::slice::from_ref(&scored),
            &options,
            &device,
        )?
        .remove(0);
        let forecast = match loaded.loss {
            LossFormulation::Joint => &prediction.joint,
            LossFormulation::Marginal => &prediction.marginal,
        };
        let path = args.out.join(format!("{}.svg", scene.id.replace(['/', '\\'], "_")));
        let frame = prediction.features.frame;
        let futures: Vec<AgentFutures> = forecast
            .agents
            .iter()
            .map(|a| AgentFutures {
                agent: a.agent,
                world: a.positions.iter().map(|f| f.iter().map(|p| frame.to_world(*p)).collect()).collect(),
                probabilities: a.probabilities.clone(),
            })
            .collect();
        let scores = forecast.joint.clone();
        let title = format!("{} · {} ({:?}) · {:?}", scene.id, id, loaded.loss, args.task);
        draw(&path, args.size, &scene, &futures, scores.as_deref(), goal_shown, &title)
            .with_context(|| format!("cannot write {}", path.display()))?;
        written += 1;
    }
    eprintln!("wrote {written} figures to {}", args.out.display());
    Ok(())
}

/// One figure: a square view around the scene's agents and predictions, metres on both axes.
fn draw(
    path: &std::path::Path,
    size: u32,
    scene: &Scene,
    futures: &[AgentFutures],
    joint_scores: Option<&[f32]>,
    goal: Option<[f64; 2]>,
    title: &str,
) -> anyhow::Result<()> {
    let c = scene.timing.current_step;
    // The view: every agent at the current step, every predicted point and the goal, 10 m around.
    let mut points: Vec<[f64; 2]> = futures.iter().flat_map(|f| f.world.iter().flatten().copied()).collect();
    points.extend(scene.agents.iter().filter(|a| a.track.valid[c]).map(|a| [a.track.x[c], a.track.y[c]]));
    points.extend(goal);
    anyhow::ensure!(!points.is_empty(), "{}: nothing to draw", scene.id);
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in &points {
        for d in 0..2 {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
    }
    let half = 0.5 * (hi[0] - lo[0]).max(hi[1] - lo[1]) + 10.0;
    let centre = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
    let (x_range, y_range) = (centre[0] - half..centre[0] + half, centre[1] - half..centre[1] + half);
    let root = SVGBackend::new(path, (size, size)).into_drawing_area();
    root.fill(&RGBColor(0x14, 0x17, 0x1c))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 16).into_font().color(&RGBColor(0xe6, 0xe6, 0xe6)))
        .margin(10)
        .build_cartesian_2d(x_range.clone(), y_range.clone())?;
    let grey = |v: u8| RGBColor(v, v, v);
    // Road graph.
    for poly in &scene.road_graph.polylines {
        let colour = match poly.kind.family() {
            PolylineFamily::Lane => grey(0x3a),
            PolylineFamily::RoadLine => RGBColor(0xc8, 0xc8, 0xb4),
            PolylineFamily::RoadEdge => grey(0x6b),
            PolylineFamily::Stop => RGBColor(0xd0, 0x40, 0x40),
            PolylineFamily::Area => grey(0x5a),
        };
        let line: Vec<(f64, f64)> = poly.points.iter().map(|p| (p[0], p[1])).collect();
        chart.draw_series(std::iter::once(PathElement::new(line, colour.stroke_width(1))))?;
    }
    // Recorded futures of the predicted agents and the AV (its shown future under CMP), dashed.
    let recorded = futures.iter().map(|f| f.agent).chain(scene.av.filter(|av| futures.iter().all(|f| f.agent != *av)));
    for agent in recorded {
        let t = &scene.agents[agent].track;
        let line: Vec<(f64, f64)> = (c..t.len()).filter(|&s| t.valid[s]).map(|s| (t.x[s], t.y[s])).collect();
        chart.draw_series(DashedLineSeries::new(line, 4, 4, grey(0xe6).stroke_width(1)))?;
    }
    // Futures, least likely first, opacity by score.
    for AgentFutures { agent, world, probabilities } in futures {
        let t = &scene.agents[*agent].track;
        let start = (t.x[c], t.y[c]);
        let max_p = probabilities.iter().copied().fold(0.0f32, f32::max).max(1e-6);
        let best = (0..world.len()).max_by(|&x, &y| probabilities[x].total_cmp(&probabilities[y])).unwrap_or(0);
        let mut order: Vec<usize> = (0..world.len()).collect();
        order.sort_by(|&x, &y| probabilities[x].total_cmp(&probabilities[y]));
        for k in order {
            let alpha = 0.15 + 0.85 * (probabilities[k] / max_p) as f64;
            let line: Vec<(f64, f64)> = std::iter::once(start).chain(world[k].iter().map(|p| (p[0], p[1]))).collect();
            let style = future_colour(k).mix(alpha).stroke_width(if k == best { 3 } else { 2 });
            chart.draw_series(std::iter::once(PathElement::new(line, style)))?;
        }
    }
    // Agents at the current step: oriented boxes, the AV in its colour.
    for (i, agent) in scene.agents.iter().enumerate() {
        let t = &agent.track;
        if !t.valid[c] {
            continue;
        }
        let (h, x, y) = (t.heading[c] as f64, t.x[c], t.y[c]);
        let (l, w) = (0.5 * (agent.length as f64).max(0.6), 0.5 * (agent.width as f64).max(0.6));
        let (s, k) = h.sin_cos();
        let corner = |u: f64, v: f64| (x + k * u - s * v, y + s * u + k * v);
        let outline = vec![corner(l, w), corner(-l, w), corner(-l, -w), corner(l, -w)];
        let colour = if scene.av == Some(i) { RGBColor(0xe8, 0x45, 0x7c) } else { RGBColor(0x4c, 0x9b, 0xe8) };
        chart.draw_series(std::iter::once(Polygon::new(outline, colour.filled())))?;
    }
    if let Some([gx, gy]) = goal {
        let star = RGBColor(0xff, 0xc4, 0x00);
        chart.draw_series(std::iter::once(TriangleMarker::new((gx, gy), 9, star.filled())))?;
    }
    // Legend: the scores (joint: the scene's; marginal: the first predicted agent's).
    let scores: Vec<f32> = match joint_scores {
        Some(s) => s.to_vec(),
        None => futures.first().map(|f| f.probabilities.clone()).unwrap_or_default(),
    };
    let whose = if joint_scores.is_some() { "joint scores" } else { "scores of the first predicted agent" };
    let text = |s: &str, at: (i32, i32)| {
        Text::new(s.to_string(), at, ("sans-serif", 13).into_font().color(&RGBColor(0xe6, 0xe6, 0xe6)))
    };
    root.draw(&text(whose, (20, 40)))?;
    for (k, p) in scores.iter().enumerate() {
        let y = 58 + 16 * k as i32;
        root.draw(&PathElement::new(vec![(20, y), (38, y)], future_colour(k).stroke_width(3)))?;
        root.draw(&text(&format!("future {k}: {p:.2}"), (44, y - 6)))?;
    }
    // Scale bar: about a fifth of the view.
    let metres = scale_bar(2.0 * half / 5.0);
    let bar_y = centre[1] - 0.92 * half;
    let bar_x = centre[0] - 0.92 * half;
    chart.draw_series(std::iter::once(PathElement::new(
        vec![(bar_x, bar_y), (bar_x + metres, bar_y)],
        grey(0xe6).stroke_width(2),
    )))?;
    chart.draw_series(std::iter::once(Text::new(
        format!("{metres} m"),
        (bar_x + metres + 0.01 * half, bar_y),
        ("sans-serif", 13).into_font().color(&grey(0xe6)),
    )))?;
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn goals_and_scale_bars() {
        assert_eq!(parse_goal("3.5,-2").unwrap(), [3.5, -2.0]);
        assert!(parse_goal("3.5").unwrap_err().to_string().contains("two numbers"));
        assert!(parse_goal("a,b").is_err());
        assert_eq!(scale_bar(37.0), 20.0);
        assert_eq!(scale_bar(60.0), 50.0);
        assert_eq!(scale_bar(9.0), 5.0);
    }
}
