//! What is drawn over the scene ([`super::draw_scene`]): each model's futures with their
//! uncertainty and predicted boxes, the recorded futures, influence halos, mask states,
//! highlights, waypoint handles and goal stars.

use super::MIN_BOX_M;
use super::Painter;
use crate::analysis::rerun::{REACTION_THRESHOLD_M, RerunView};
use crate::inference::ModelPrediction;
use crate::palette;
use crate::query::{AgentMode, Query};
use crate::view::ViewTransform;
use model::input::frame::SceneFrame;
use model::output::forecast::AgentForecast;
use scene::Scene;

/// What is drawn over the scene: predictions, ground truth, goals, masks and highlights.
pub struct Overlay<'a> {
    /// The predictions shown on this map and whether each is drawn dashed (the second model of
    /// an overlay).
    pub predictions: Vec<(&'a ModelPrediction, bool)>,
    pub query: &'a Query,
    pub selected_agent: Option<usize>,
    pub selected_future: Option<usize>,
    pub show_truth: bool,
    pub show_uncertainty: bool,
    /// Agents whose most likely futures overlap another's (any shown model).
    pub overlapping: Vec<usize>,
    /// Influence of the last change: agent, mean displacement in metres.
    pub influence: Vec<(usize, f64)>,
    /// Goal stars: agent, world position, whether the user set it.
    pub stars: Vec<(usize, [f64; 2], bool)>,
    /// Draggable waypoints of an edited future (world).
    pub handles: Vec<[f64; 2]>,
    /// The simulator's re-run of the current edit, when shown.
    pub rerun: Option<std::sync::Arc<RerunView>>,
}

/// Radius of a goal star in CSS pixels (also its hit radius).
pub const STAR_RADIUS: f64 = 11.0;
/// Radius of a waypoint handle in CSS pixels.
pub const HANDLE_RADIUS: f64 = 6.0;

fn path(ctx: &dyn Painter, view: &ViewTransform, points: impl Iterator<Item = [f64; 2]>) {
    ctx.begin_path();
    for (i, p) in points.enumerate() {
        let (sx, sy) = view.to_screen(p[0], p[1]);
        if i == 0 {
            ctx.move_to(sx, sy);
        } else {
            ctx.line_to(sx, sy);
        }
    }
}

/// Adds `points` to the current path as one more subpath (several are stroked at once).
fn subpath(ctx: &dyn Painter, view: &ViewTransform, points: &[[f64; 2]]) {
    for (i, p) in points.iter().enumerate() {
        let (sx, sy) = view.to_screen(p[0], p[1]);
        if i == 0 {
            ctx.move_to(sx, sy);
        } else {
            ctx.line_to(sx, sy);
        }
    }
}

/// The agent's last valid position at or before step `s`.
fn position_at(scene: &Scene, a: usize, s: usize) -> Option<[f64; 2]> {
    let t = &scene.agents.get(a)?.track;
    (0..=s.min(t.len().saturating_sub(1))).rev().find(|&k| t.valid[k]).map(|k| [t.x[k], t.y[k]])
}

fn star(ctx: &dyn Painter, sx: f64, sy: f64, r: f64) {
    ctx.begin_path();
    for i in 0..10 {
        let rad = if i % 2 == 0 { r } else { 0.45 * r };
        let ang = -std::f64::consts::FRAC_PI_2 + i as f64 * std::f64::consts::PI / 5.0;
        let (x, y) = (sx + rad * ang.cos(), sy + rad * ang.sin());
        if i == 0 {
            ctx.move_to(x, y);
        } else {
            ctx.line_to(x, y);
        }
    }
    ctx.close_path();
}

fn box_outline(ctx: &dyn Painter, scene: &Scene, a: usize, step: usize, view: &ViewTransform, pad: f64) {
    let agent = &scene.agents[a];
    let tr = &agent.track;
    if !tr.valid.get(step).copied().unwrap_or(false) {
        return;
    }
    let (sx, sy) = view.to_screen(tr.x[step], tr.y[step]);
    let l = (agent.length as f64).max(MIN_BOX_M) * view.scale + 2.0 * pad;
    let w = (agent.width as f64).max(MIN_BOX_M) * view.scale + 2.0 * pad;
    ctx.save();
    ctx.translate(sx, sy);
    ctx.rotate(-(tr.heading[step] as f64));
    ctx.stroke_rect(-0.5 * l, -0.5 * w, l, w);
    ctx.restore();
}

/// Draws `overlay` over a scene drawn by [`draw_scene`] at `step`: influence halos, the
/// recorded futures, each prediction's futures, the masks and highlights, the waypoint handles
/// and the goal stars, in that order (later on top).
pub fn draw_overlay(ctx: &dyn Painter, scene: &Scene, step: usize, view: &ViewTransform, overlay: &Overlay) {
    let _span = crate::perf::span("st:draw:overlay");
    ctx.set_line_cap("round");
    ctx.set_line_join("round");
    draw_influence(ctx, scene, step, view, &overlay.influence);
    if overlay.show_truth {
        draw_truth(ctx, scene, view, &overlay.predictions);
    }
    if let Some(rerun) = &overlay.rerun {
        draw_rerun(ctx, scene, view, rerun, &overlay.predictions);
    }
    let futures_span = crate::perf::span("st:draw:futures");
    for (prediction, dashed) in &overlay.predictions {
        draw_prediction(ctx, scene, step, view, overlay, prediction, *dashed);
    }
    drop(futures_span);
    let _marks_span = crate::perf::span("st:draw:marks");
    draw_masks(ctx, scene, step, view, overlay.query);
    draw_highlights(ctx, scene, step, view, &overlay.overlapping, overlay.selected_agent);
    draw_handles(ctx, view, &overlay.handles);
    draw_stars(ctx, scene, view, &overlay.stars);
}

/// Influence: a halo whose strength is the displacement (saturating at 3 m).
fn draw_influence(ctx: &dyn Painter, scene: &Scene, step: usize, view: &ViewTransform, influence: &[(usize, f64)]) {
    for &(a, d) in influence {
        if a >= scene.agents.len() || d < 0.05 {
            continue;
        }
        let Some(p) = position_at(scene, a, step) else { continue };
        let (sx, sy) = view.to_screen(p[0], p[1]);
        let strength = (d / 3.0).min(1.0);
        ctx.begin_path();
        ctx.arc(sx, sy, 8.0 + 14.0 * strength, 0.0, std::f64::consts::TAU);
        ctx.set_fill_style(&format!("rgba(255, 200, 40, {:.3})", 0.15 + 0.45 * strength));
        ctx.fill();
    }
}

/// The recorded future of the agents the predictions show, as one dashed path (one stroke).
fn draw_truth(ctx: &dyn Painter, scene: &Scene, view: &ViewTransform, predictions: &[(&ModelPrediction, bool)]) {
    let _span = crate::perf::span("st:draw:truth");
    let c = scene.timing.current_step;
    let shown: Vec<usize> = predictions.iter().flat_map(|(p, _)| p.forecast.agents.iter().map(|a| a.agent)).collect();
    ctx.begin_path();
    for &a in &shown {
        let tr = &scene.agents[a].track;
        let pts: Vec<[f64; 2]> = (c..tr.len()).filter(|&s| tr.valid[s]).map(|s| [tr.x[s], tr.y[s]]).collect();
        if pts.len() < 2 {
            continue;
        }
        subpath(ctx, view, &pts);
    }
    ctx.set_stroke_style(palette::TRUTH);
    ctx.set_line_width(1.5);
    ctx.set_line_cap("butt");
    ctx.set_line_dash(&[2.0, 4.0]);
    ctx.name_next("recorded");
    ctx.stroke();
    ctx.name_next("");
    ctx.set_line_dash(&[]);
    ctx.set_line_cap("round");
}

/// The simulator's re-run: the future of every agent the predictions show and of every agent
/// that reacts, from its current position, dotted in the re-run colour (one stroke).
fn draw_rerun(
    ctx: &dyn Painter,
    scene: &Scene,
    view: &ViewTransform,
    rerun: &RerunView,
    predictions: &[(&ModelPrediction, bool)],
) {
    let _span = crate::perf::span("st:draw:rerun");
    let c = scene.timing.current_step;
    let shown: Vec<usize> = predictions.iter().flat_map(|(p, _)| p.forecast.agents.iter().map(|a| a.agent)).collect();
    let reacting: Vec<&str> =
        rerun.rows.iter().filter(|r| r.max_shift_m > REACTION_THRESHOLD_M).map(|r| r.id.as_str()).collect();
    ctx.begin_path();
    for (a, future) in &rerun.futures {
        let Some(agent) = scene.agents.get(*a) else { continue };
        if !shown.contains(a) && !reacting.contains(&agent.id.as_str()) {
            continue;
        }
        let Some(start) = position_at(scene, *a, c) else { continue };
        let points: Vec<[f64; 2]> = std::iter::once(start).chain(future.iter().flatten().copied()).collect();
        subpath(ctx, view, &points);
    }
    ctx.set_stroke_style(palette::RERUN);
    ctx.set_line_width(2.0);
    ctx.set_line_dash(&[1.0, 4.0]);
    ctx.name_next("rerun");
    ctx.stroke();
    ctx.name_next("");
    ctx.set_line_dash(&[]);
}

/// One model's futures of every agent it predicts (conditioned agents are drawn by
/// [`draw_masks`]): the paths, the uncertainty of the shown future and its box at `step`.
fn draw_prediction(
    ctx: &dyn Painter,
    scene: &Scene,
    step: usize,
    view: &ViewTransform,
    overlay: &Overlay,
    prediction: &ModelPrediction,
    dashed: bool,
) {
    let c = scene.timing.current_step;
    let forecast = &prediction.forecast;
    let best = forecast.best_futures();
    for (i, agent) in forecast.agents.iter().enumerate() {
        let a = agent.agent;
        if overlay.query.mode(a) == AgentMode::Condition {
            continue;
        }
        let Some(start) = position_at(scene, a, c) else { continue };
        let highlighted = |f: usize| match overlay.selected_future {
            Some(sel) => sel == f && (forecast.joint.is_some() || overlay.selected_agent.is_none_or(|s| s == a)),
            None => false,
        };
        draw_futures(ctx, view, &prediction.frame, agent, start, best[i], highlighted, dashed);
        let shown_future = match overlay.selected_future {
            Some(f) if f < agent.positions.len() => f,
            _ => best[i],
        };
        if overlay.show_uncertainty {
            draw_uncertainty(ctx, view, &prediction.frame, agent, shown_future);
        }
        if step > c {
            draw_predicted_box(ctx, scene, step, view, prediction, agent, start, shown_future);
        }
    }
}

/// Every future of `agent` from `start`, least likely first (so the likely ones are on top),
/// opacity by score; the most likely (`best`) and `highlighted` ones thicker, a dot per
/// predicted step.
#[allow(clippy::too_many_arguments)]
fn draw_futures(
    ctx: &dyn Painter,
    view: &ViewTransform,
    frame: &SceneFrame,
    agent: &AgentForecast,
    start: [f64; 2],
    best: usize,
    highlighted: impl Fn(usize) -> bool,
    dashed: bool,
) {
    let max_p = agent.probabilities.iter().copied().fold(0.0f32, f32::max).max(1e-6);
    let mut order: Vec<usize> = (0..agent.positions.len()).collect();
    order.sort_by(|&x, &y| agent.probabilities[x].total_cmp(&agent.probabilities[y]));
    for f in order {
        let world: Vec<[f64; 2]> = agent.positions[f].iter().map(|p| frame.to_world(*p)).collect();
        let alpha = 0.12 + 0.88 * (agent.probabilities[f] / max_p) as f64;
        let hl = highlighted(f);
        ctx.set_global_alpha(if hl { 1.0 } else { alpha });
        ctx.set_stroke_style(palette::future(f));
        ctx.set_line_width(if hl {
            4.0
        } else if f == best {
            2.5
        } else {
            1.6
        });
        if dashed {
            ctx.set_line_dash(&[6.0, 4.0]);
        }
        path(ctx, view, std::iter::once(start).chain(world.iter().copied()));
        ctx.name_next("future");
        ctx.stroke();
        ctx.name_next("future-steps");
        if dashed {
            ctx.set_line_dash(&[]);
        }
        // A dot per predicted step (0.5 s apart for the small preset).
        // One path for all of them: one fill instead of one per dot.
        ctx.set_fill_style(palette::future(f));
        let r = if hl { 2.8 } else { 1.8 };
        ctx.begin_path();
        for p in &world {
            let (sx, sy) = view.to_screen(p[0], p[1]);
            ctx.move_to(sx + r, sy);
            ctx.arc(sx, sy, r, 0.0, std::f64::consts::TAU);
        }
        ctx.fill();
        ctx.name_next("");
        ctx.set_global_alpha(1.0);
    }
}

/// Laplace scales of future `shown` along the predicted heading, one ellipse per step (one path
/// of closed ellipses: one stroke for the agent).
fn draw_uncertainty(ctx: &dyn Painter, view: &ViewTransform, frame: &SceneFrame, agent: &AgentForecast, shown: usize) {
    let _span = crate::perf::span("st:draw:uncertainty");
    ctx.set_stroke_style(palette::future(shown));
    ctx.set_line_width(1.0);
    ctx.set_global_alpha(0.6);
    ctx.begin_path();
    for (k, p) in agent.positions[shown].iter().enumerate() {
        let w = frame.to_world(*p);
        let (sx, sy) = view.to_screen(w[0], w[1]);
        let [bx, by] = agent.scales[shown][k];
        let h = frame.heading_to_world(agent.headings[shown][k]);
        let (rx, ry) = ((bx as f64 * view.scale).max(1.0), (by as f64 * view.scale).max(1.0));
        // Start each ellipse at its own first point (no line from the previous one).
        ctx.move_to(sx + rx * h.cos(), sy - rx * h.sin());
        ctx.ellipse(sx, sy, rx, ry, -h, 0.0, std::f64::consts::TAU);
    }
    ctx.stroke();
    ctx.set_global_alpha(1.0);
}

/// The predicted box of `agent` on future `shown` at `step` (after the current step),
/// interpolated between the model's steps from `start`; nothing past the model's horizon.
#[allow(clippy::too_many_arguments)]
fn draw_predicted_box(
    ctx: &dyn Painter,
    scene: &Scene,
    step: usize,
    view: &ViewTransform,
    prediction: &ModelPrediction,
    agent: &AgentForecast,
    start: [f64; 2],
    shown: usize,
) {
    let frame = &prediction.frame;
    // Index into the predicted steps (0 is the first future step; fractional between them).
    let k = prediction.stride.steps_after_current(step) - 1.0;
    let pts = &agent.positions[shown];
    if pts.is_empty() || k > (pts.len() - 1) as f64 {
        return;
    }
    let at = |i: isize| {
        if i < 0 { start } else { frame.to_world(pts[i as usize]) }
    };
    let i0 = k.floor() as isize;
    let frac = k - i0 as f64;
    let (p0, p1) = (at(i0), at(i0 + 1));
    let p = [p0[0] + frac * (p1[0] - p0[0]), p0[1] + frac * (p1[1] - p0[1])];
    let (sx, sy) = view.to_screen(p[0], p[1]);
    let ag = &scene.agents[agent.agent];
    let heading = frame.heading_to_world(agent.headings[shown][(i0.max(0) as usize + 1).min(pts.len() - 1)]);
    ctx.save();
    ctx.translate(sx, sy);
    ctx.rotate(-heading);
    let (l, w) = ((ag.length as f64).max(MIN_BOX_M) * view.scale, (ag.width as f64).max(MIN_BOX_M) * view.scale);
    ctx.set_stroke_style(palette::future(shown));
    ctx.set_line_width(2.0);
    ctx.stroke_rect(-0.5 * l, -0.5 * w, l, w);
    ctx.restore();
}

/// Mask states on the boxes at `step`: conditioned agents outlined with the future they are
/// shown, removed ones crossed out.
fn draw_masks(ctx: &dyn Painter, scene: &Scene, step: usize, view: &ViewTransform, query: &Query) {
    for a in 0..scene.agents.len() {
        match query.mode(a) {
            AgentMode::Condition => {
                ctx.set_stroke_style(palette::CONDITIONED);
                ctx.set_line_width(2.5);
                box_outline(ctx, scene, a, step, view, 3.0);
                let pts = crate::query::conditioned_future(scene, query, a);
                path(ctx, view, pts.into_iter());
                ctx.set_line_width(3.0);
                ctx.stroke();
            }
            AgentMode::Remove => {
                if let Some(p) = position_at(scene, a, step) {
                    let (sx, sy) = view.to_screen(p[0], p[1]);
                    ctx.set_stroke_style(palette::REMOVED);
                    ctx.set_line_width(2.5);
                    ctx.begin_path();
                    ctx.move_to(sx - 7.0, sy - 7.0);
                    ctx.line_to(sx + 7.0, sy + 7.0);
                    ctx.move_to(sx + 7.0, sy - 7.0);
                    ctx.line_to(sx - 7.0, sy + 7.0);
                    ctx.stroke();
                }
            }
            AgentMode::Predict => {}
        }
    }
}

/// Dashed outlines of the agents whose futures overlap, and the selected agent's outline.
fn draw_highlights(
    ctx: &dyn Painter,
    scene: &Scene,
    step: usize,
    view: &ViewTransform,
    overlapping: &[usize],
    selected: Option<usize>,
) {
    for &a in overlapping {
        if a < scene.agents.len() {
            ctx.set_stroke_style(palette::OVERLAP);
            ctx.set_line_width(2.0);
            ctx.set_line_dash(&[3.0, 3.0]);
            box_outline(ctx, scene, a, step, view, 6.0);
            ctx.set_line_dash(&[]);
        }
    }
    if let Some(a) = selected.filter(|&a| a < scene.agents.len()) {
        ctx.set_stroke_style(palette::SELECTED);
        ctx.set_line_width(1.5);
        box_outline(ctx, scene, a, step, view, 9.0);
    }
}

/// Waypoint handles of the edited future.
fn draw_handles(ctx: &dyn Painter, view: &ViewTransform, handles: &[[f64; 2]]) {
    for p in handles {
        let (sx, sy) = view.to_screen(p[0], p[1]);
        ctx.begin_path();
        ctx.arc(sx, sy, HANDLE_RADIUS, 0.0, std::f64::consts::TAU);
        ctx.set_fill_style(palette::CONDITIONED);
        ctx.fill();
        ctx.set_stroke_style("#000");
        ctx.set_line_width(1.0);
        ctx.stroke();
    }
}

/// Goal stars, with a line from the agent to its star (faint when the user set no goal).
fn draw_stars(ctx: &dyn Painter, scene: &Scene, view: &ViewTransform, stars: &[(usize, [f64; 2], bool)]) {
    let c = scene.timing.current_step;
    for &(a, p, set) in stars {
        let (sx, sy) = view.to_screen(p[0], p[1]);
        if let Some(q) = position_at(scene, a, c) {
            let (qx, qy) = view.to_screen(q[0], q[1]);
            ctx.begin_path();
            ctx.move_to(qx, qy);
            ctx.line_to(sx, sy);
            ctx.set_stroke_style(palette::STAR);
            ctx.set_global_alpha(0.35);
            ctx.set_line_width(1.0);
            ctx.stroke();
            ctx.set_global_alpha(1.0);
        }
        star(ctx, sx, sy, STAR_RADIUS);
        ctx.name_next("goal");
        ctx.set_fill_style(palette::STAR);
        ctx.set_global_alpha(if set { 1.0 } else { 0.65 });
        ctx.fill();
        ctx.set_global_alpha(1.0);
        ctx.set_stroke_style(if set { "#ffffff" } else { "#000000" });
        ctx.set_line_width(1.5);
        ctx.stroke();
        ctx.name_next("");
    }
}
