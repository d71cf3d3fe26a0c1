//! Drawing a scene at one step on a 2D canvas: road graph by kind, signals, agents as oriented
//! boxes coloured by kind with a one-second trail, the AV and the agents to predict marked.

use crate::inference::{ModelPrediction, heading_to_world, to_world};
use crate::palette;
use crate::query::{AgentMode, Query};
use crate::view::ViewTransform;
use model::Scene;
use model::scene::PolylineFamily;
use wasm_bindgen::JsCast;
use web_sys::CanvasRenderingContext2d;

/// What one frame drew, reported to the page (and read by the end-to-end tests).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DrawStats {
    pub agents: usize,
    pub polylines: usize,
    pub signals: usize,
}

/// Smallest drawn box side in metres, so pedestrians stay visible.
const MIN_BOX_M: f64 = 0.6;
/// Trail length in steps (one second at 10 Hz).
const TRAIL_STEPS: usize = 10;

/// The road graph drawn once for one scene and view, blitted under every frame that keeps them
/// (a goal drag or a new round redraws the agents and futures only).
pub struct RoadLayer {
    key: RoadKey,
    canvas: web_sys::HtmlCanvasElement,
    polylines: usize,
}

/// What the road layer depends on: the scene, the view and the device pixels.
#[derive(Clone, Debug, PartialEq)]
struct RoadKey {
    scene: String,
    view: [f64; 5],
    pixel_ratio: f64,
}

impl RoadLayer {
    fn key(scene: &Scene, view: &ViewTransform, pixel_ratio: f64) -> RoadKey {
        RoadKey {
            scene: scene.id.clone(),
            view: [view.center_x, view.center_y, view.scale, view.width, view.height],
            pixel_ratio,
        }
    }

    /// The layer for `scene` under `view`: `cached` when it matches, else drawn anew (`None`
    /// when the page cannot make a canvas: the caller draws the road directly).
    pub fn get(cached: Option<RoadLayer>, scene: &Scene, view: &ViewTransform, pixel_ratio: f64) -> Option<RoadLayer> {
        let key = Self::key(scene, view, pixel_ratio);
        if let Some(layer) = cached.filter(|l| l.key == key) {
            return Some(layer);
        }
        let canvas = web_sys::window()?
            .document()?
            .create_element("canvas")
            .ok()?
            .dyn_into::<web_sys::HtmlCanvasElement>()
            .ok()?;
        canvas.set_width((view.width * pixel_ratio).round() as u32);
        canvas.set_height((view.height * pixel_ratio).round() as u32);
        let ctx = canvas.get_context("2d").ok()??.dyn_into::<CanvasRenderingContext2d>().ok()?;
        let _ = ctx.set_transform(pixel_ratio, 0.0, 0.0, pixel_ratio, 0.0, 0.0);
        let polylines = draw_road(&ctx, scene, view);
        Some(RoadLayer { key, canvas, polylines })
    }
}

/// Draws the road graph of `scene` (polylines by kind, crosswalks and areas filled); returns
/// how many polylines it drew.
pub fn draw_road(ctx: &CanvasRenderingContext2d, scene: &Scene, view: &ViewTransform) -> usize {
    let _span = crate::perf::span("st:draw:road");
    ctx.set_line_cap("round");
    ctx.set_line_join("round");
    let mut polylines = 0;
    for poly in &scene.road_graph.polylines {
        if poly.points.is_empty() {
            continue;
        }
        let family = poly.kind.family();
        let color = palette::polyline(family);
        ctx.begin_path();
        for (i, p) in poly.points.iter().enumerate() {
            let (sx, sy) = view.to_screen(p[0], p[1]);
            if i == 0 {
                ctx.move_to(sx, sy);
            } else {
                ctx.line_to(sx, sy);
            }
        }
        if poly.kind.is_polygon() {
            ctx.close_path();
            ctx.set_fill_style_str("rgba(120, 130, 150, 0.18)");
            ctx.fill();
        }
        let width_m = match family {
            PolylineFamily::Lane => 0.15,
            PolylineFamily::RoadLine => 0.15,
            PolylineFamily::RoadEdge => 0.3,
            PolylineFamily::Stop => 0.4,
            PolylineFamily::Area => 0.1,
        };
        ctx.set_line_width((width_m * view.scale).max(1.0));
        ctx.set_stroke_style_str(color);
        let dashed = family == PolylineFamily::Lane;
        if dashed {
            let _ = ctx.set_line_dash(&js_sys::Array::of2(&(2.0 * view.scale).into(), &(2.0 * view.scale).into()));
        }
        ctx.stroke();
        if dashed {
            let _ = ctx.set_line_dash(&js_sys::Array::new());
        }
        polylines += 1;
    }
    polylines
}

/// Draws `scene` at `step` onto `ctx`, whose canvas is `view.width` × `view.height` CSS pixels
/// times `pixel_ratio` device pixels: the road graph (from `road` when given, a layer made by
/// [`RoadLayer::get`] for this scene and view), signals and agents.
pub fn draw_scene(
    ctx: &CanvasRenderingContext2d,
    scene: &Scene,
    step: usize,
    view: &ViewTransform,
    pixel_ratio: f64,
    road: Option<&RoadLayer>,
) -> DrawStats {
    let mut stats = DrawStats::default();
    let _ = ctx.set_transform(pixel_ratio, 0.0, 0.0, pixel_ratio, 0.0, 0.0);
    ctx.set_fill_style_str(palette::BACKGROUND);
    ctx.fill_rect(0.0, 0.0, view.width, view.height);
    match road {
        Some(layer) => {
            let _ = ctx.set_transform(1.0, 0.0, 0.0, 1.0, 0.0, 0.0);
            let _ = ctx.draw_image_with_html_canvas_element(&layer.canvas, 0.0, 0.0);
            let _ = ctx.set_transform(pixel_ratio, 0.0, 0.0, pixel_ratio, 0.0, 0.0);
            stats.polylines = layer.polylines;
        }
        None => stats.polylines = draw_road(ctx, scene, view),
    }
    ctx.set_line_cap("round");
    ctx.set_line_join("round");

    let _agents_span = crate::perf::span("st:draw:agents");
    for signal in &scene.signals {
        let state = signal.states.get(step).copied().flatten();
        let (sx, sy) = view.to_screen(signal.stop_point[0], signal.stop_point[1]);
        ctx.begin_path();
        let _ = ctx.arc(sx, sy, (0.8 * view.scale).max(3.0), 0.0, std::f64::consts::TAU);
        ctx.set_fill_style_str(palette::signal(state));
        ctx.fill();
        stats.signals += 1;
    }

    for (i, agent) in scene.agents.iter().enumerate() {
        let tr = &agent.track;
        if !tr.valid.get(step).copied().unwrap_or(false) {
            continue;
        }
        let is_av = scene.av == Some(i);
        let color = if is_av { palette::AV } else { palette::agent(agent.kind) };

        // Trail over the last second.
        ctx.begin_path();
        let mut started = false;
        for t in step.saturating_sub(TRAIL_STEPS)..=step {
            if !tr.valid[t] {
                started = false;
                continue;
            }
            let (sx, sy) = view.to_screen(tr.x[t], tr.y[t]);
            if started {
                ctx.line_to(sx, sy);
            } else {
                ctx.move_to(sx, sy);
                started = true;
            }
        }
        ctx.set_stroke_style_str(color);
        ctx.set_global_alpha(0.5);
        ctx.set_line_width(2.0);
        ctx.stroke();
        ctx.set_global_alpha(1.0);

        let (sx, sy) = view.to_screen(tr.x[step], tr.y[step]);
        let len = (agent.length as f64).max(MIN_BOX_M);
        let wid = (agent.width as f64).max(MIN_BOX_M);
        let (l, w) = (len * view.scale, wid * view.scale);
        ctx.save();
        let _ = ctx.translate(sx, sy);
        let _ = ctx.rotate(-(tr.heading[step] as f64));
        ctx.set_fill_style_str(color);
        ctx.fill_rect(-0.5 * l, -0.5 * w, l, w);
        // Nose mark: the heading at a glance.
        ctx.set_fill_style_str("rgba(0, 0, 0, 0.45)");
        ctx.fill_rect(0.25 * l, -0.5 * w, 0.25 * l, w);
        if scene.to_predict.contains(&i) || is_av {
            ctx.set_stroke_style_str(palette::PREDICTED_OUTLINE);
            ctx.set_line_width(if is_av { 2.5 } else { 1.5 });
            ctx.stroke_rect(-0.5 * l - 1.5, -0.5 * w - 1.5, l + 3.0, w + 3.0);
        }
        ctx.restore();
        stats.agents += 1;
    }
    stats
}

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
}

/// Radius of a goal star in CSS pixels (also its hit radius).
pub const STAR_RADIUS: f64 = 11.0;
/// Radius of a waypoint handle in CSS pixels.
pub const HANDLE_RADIUS: f64 = 6.0;

fn path(ctx: &CanvasRenderingContext2d, view: &ViewTransform, points: impl Iterator<Item = [f64; 2]>) {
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

/// The agent's last valid position at or before step `s`.
fn position_at(scene: &Scene, a: usize, s: usize) -> Option<[f64; 2]> {
    let t = &scene.agents.get(a)?.track;
    (0..=s.min(t.len().saturating_sub(1))).rev().find(|&k| t.valid[k]).map(|k| [t.x[k], t.y[k]])
}

fn star(ctx: &CanvasRenderingContext2d, sx: f64, sy: f64, r: f64) {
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

fn box_outline(ctx: &CanvasRenderingContext2d, scene: &Scene, a: usize, step: usize, view: &ViewTransform, pad: f64) {
    let agent = &scene.agents[a];
    let tr = &agent.track;
    if !tr.valid.get(step).copied().unwrap_or(false) {
        return;
    }
    let (sx, sy) = view.to_screen(tr.x[step], tr.y[step]);
    let l = (agent.length as f64).max(MIN_BOX_M) * view.scale + 2.0 * pad;
    let w = (agent.width as f64).max(MIN_BOX_M) * view.scale + 2.0 * pad;
    ctx.save();
    let _ = ctx.translate(sx, sy);
    let _ = ctx.rotate(-(tr.heading[step] as f64));
    ctx.stroke_rect(-0.5 * l, -0.5 * w, l, w);
    ctx.restore();
}

/// Draws `overlay` over a scene drawn by [`draw_scene`] at `step`.
pub fn draw_overlay(
    ctx: &CanvasRenderingContext2d,
    scene: &Scene,
    step: usize,
    view: &ViewTransform,
    overlay: &Overlay,
) {
    let _span = crate::perf::span("st:draw:overlay");
    let c = scene.timing.current_step;
    ctx.set_line_cap("round");
    ctx.set_line_join("round");

    // Influence: a halo whose strength is the displacement (saturating at 3 m).
    for &(a, d) in &overlay.influence {
        if a >= scene.agents.len() || d < 0.05 {
            continue;
        }
        let Some(p) = position_at(scene, a, step) else { continue };
        let (sx, sy) = view.to_screen(p[0], p[1]);
        let strength = (d / 3.0).min(1.0);
        ctx.begin_path();
        let _ = ctx.arc(sx, sy, 8.0 + 14.0 * strength, 0.0, std::f64::consts::TAU);
        ctx.set_fill_style_str(&format!("rgba(255, 200, 40, {:.3})", 0.15 + 0.45 * strength));
        ctx.fill();
    }

    // Ground truth of the shown agents.
    if overlay.show_truth {
        let _span = crate::perf::span("st:draw:truth");
        let shown: Vec<usize> =
            overlay.predictions.iter().flat_map(|(p, _)| p.forecast.agents.iter().map(|a| a.agent)).collect();
        // One dashed path for all of them: one stroke.
        ctx.begin_path();
        for &a in &shown {
            let tr = &scene.agents[a].track;
            let pts: Vec<[f64; 2]> = (c..tr.len()).filter(|&s| tr.valid[s]).map(|s| [tr.x[s], tr.y[s]]).collect();
            if pts.len() < 2 {
                continue;
            }
            for (i, p) in pts.iter().enumerate() {
                let (sx, sy) = view.to_screen(p[0], p[1]);
                if i == 0 {
                    ctx.move_to(sx, sy);
                } else {
                    ctx.line_to(sx, sy);
                }
            }
        }
        ctx.set_stroke_style_str(palette::TRUTH);
        ctx.set_line_width(1.5);
        ctx.set_line_cap("butt");
        let _ = ctx.set_line_dash(&js_sys::Array::of2(&2.0.into(), &4.0.into()));
        ctx.stroke();
        let _ = ctx.set_line_dash(&js_sys::Array::new());
        ctx.set_line_cap("round");
    }

    let futures_span = crate::perf::span("st:draw:futures");
    for (prediction, dashed) in &overlay.predictions {
        let frame = prediction.frame;
        let stride = prediction.time_stride;
        let forecast = &prediction.forecast;
        let best = forecast.best_futures();
        for (i, agent) in forecast.agents.iter().enumerate() {
            let a = agent.agent;
            if overlay.query.mode(a) == AgentMode::Condition {
                continue;
            }
            let Some(start) = position_at(scene, a, c) else { continue };
            let max_p = agent.probabilities.iter().copied().fold(0.0f32, f32::max).max(1e-6);
            let highlighted = |f: usize| match overlay.selected_future {
                Some(sel) => sel == f && (forecast.joint.is_some() || overlay.selected_agent.is_none_or(|s| s == a)),
                None => false,
            };
            // Least likely first, so the likely ones are on top.
            let mut order: Vec<usize> = (0..agent.positions.len()).collect();
            order.sort_by(|&x, &y| agent.probabilities[x].total_cmp(&agent.probabilities[y]));
            for f in order {
                let world: Vec<[f64; 2]> = agent.positions[f].iter().map(|p| to_world(&frame, *p)).collect();
                let alpha = 0.12 + 0.88 * (agent.probabilities[f] / max_p) as f64;
                let hl = highlighted(f);
                ctx.set_global_alpha(if hl { 1.0 } else { alpha });
                ctx.set_stroke_style_str(palette::future(f));
                ctx.set_line_width(if hl {
                    4.0
                } else if f == best[i] {
                    2.5
                } else {
                    1.6
                });
                if *dashed {
                    let _ = ctx.set_line_dash(&js_sys::Array::of2(&6.0.into(), &4.0.into()));
                }
                path(ctx, view, std::iter::once(start).chain(world.iter().copied()));
                ctx.stroke();
                if *dashed {
                    let _ = ctx.set_line_dash(&js_sys::Array::new());
                }
                // A dot per predicted step (0.5 s apart for the small preset).
                // One path for all of them: one fill instead of one per dot.
                ctx.set_fill_style_str(palette::future(f));
                let r = if hl { 2.8 } else { 1.8 };
                ctx.begin_path();
                for p in &world {
                    let (sx, sy) = view.to_screen(p[0], p[1]);
                    ctx.move_to(sx + r, sy);
                    let _ = ctx.arc(sx, sy, r, 0.0, std::f64::consts::TAU);
                }
                ctx.fill();
                ctx.set_global_alpha(1.0);
            }
            let shown_future = match overlay.selected_future {
                Some(f) if f < agent.positions.len() => f,
                _ => best[i],
            };
            // Laplace scales along the predicted heading, one ellipse per step.
            if overlay.show_uncertainty {
                let _span = crate::perf::span("st:draw:uncertainty");
                ctx.set_stroke_style_str(palette::future(shown_future));
                ctx.set_line_width(1.0);
                ctx.set_global_alpha(0.6);
                // One path of closed ellipses: one stroke for the agent.
                ctx.begin_path();
                for (k, p) in agent.positions[shown_future].iter().enumerate() {
                    let w = to_world(&frame, *p);
                    let (sx, sy) = view.to_screen(w[0], w[1]);
                    let [bx, by] = agent.scales[shown_future][k];
                    let h = heading_to_world(&frame, agent.headings[shown_future][k]);
                    let (rx, ry) = ((bx as f64 * view.scale).max(1.0), (by as f64 * view.scale).max(1.0));
                    // Start each ellipse at its own first point (no line from the previous one).
                    ctx.move_to(sx + rx * h.cos(), sy - rx * h.sin());
                    let _ = ctx.ellipse(sx, sy, rx, ry, -h, 0.0, std::f64::consts::TAU);
                }
                ctx.stroke();
                ctx.set_global_alpha(1.0);
            }
            // The predicted box at the shown step, when it is in the future.
            if step > c {
                let k = (step - c) as f64 / stride as f64 - 1.0;
                let pts = &agent.positions[shown_future];
                if !pts.is_empty() && k <= (pts.len() - 1) as f64 {
                    let at = |i: isize| {
                        if i < 0 { start } else { to_world(&frame, pts[i as usize]) }
                    };
                    let i0 = k.floor() as isize;
                    let frac = k - i0 as f64;
                    let (p0, p1) = (at(i0), at(i0 + 1));
                    let p = [p0[0] + frac * (p1[0] - p0[0]), p0[1] + frac * (p1[1] - p0[1])];
                    let (sx, sy) = view.to_screen(p[0], p[1]);
                    let ag = &scene.agents[a];
                    let heading = heading_to_world(
                        &frame,
                        agent.headings[shown_future][(i0.max(0) as usize + 1).min(pts.len() - 1)],
                    );
                    ctx.save();
                    let _ = ctx.translate(sx, sy);
                    let _ = ctx.rotate(-heading);
                    let (l, w) =
                        ((ag.length as f64).max(MIN_BOX_M) * view.scale, (ag.width as f64).max(MIN_BOX_M) * view.scale);
                    ctx.set_stroke_style_str(palette::future(shown_future));
                    ctx.set_line_width(2.0);
                    ctx.stroke_rect(-0.5 * l, -0.5 * w, l, w);
                    ctx.restore();
                }
            }
        }
    }

    drop(futures_span);
    let _marks_span = crate::perf::span("st:draw:marks");
    // Mask states and highlights on the boxes at the shown step.
    for a in 0..scene.agents.len() {
        match overlay.query.mode(a) {
            AgentMode::Condition => {
                ctx.set_stroke_style_str(palette::CONDITIONED);
                ctx.set_line_width(2.5);
                box_outline(ctx, scene, a, step, view, 3.0);
                let pts = crate::query::conditioned_future(scene, overlay.query, a);
                path(ctx, view, pts.into_iter());
                ctx.set_line_width(3.0);
                ctx.stroke();
            }
            AgentMode::Remove => {
                if let Some(p) = position_at(scene, a, step) {
                    let (sx, sy) = view.to_screen(p[0], p[1]);
                    ctx.set_stroke_style_str(palette::REMOVED);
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
    for &a in &overlay.overlapping {
        if a < scene.agents.len() {
            ctx.set_stroke_style_str(palette::OVERLAP);
            ctx.set_line_width(2.0);
            let _ = ctx.set_line_dash(&js_sys::Array::of2(&3.0.into(), &3.0.into()));
            box_outline(ctx, scene, a, step, view, 6.0);
            let _ = ctx.set_line_dash(&js_sys::Array::new());
        }
    }
    if let Some(a) = overlay.selected_agent.filter(|&a| a < scene.agents.len()) {
        ctx.set_stroke_style_str(palette::SELECTED);
        ctx.set_line_width(1.5);
        box_outline(ctx, scene, a, step, view, 9.0);
    }

    // Waypoint handles of the edited future.
    for p in &overlay.handles {
        let (sx, sy) = view.to_screen(p[0], p[1]);
        ctx.begin_path();
        let _ = ctx.arc(sx, sy, HANDLE_RADIUS, 0.0, std::f64::consts::TAU);
        ctx.set_fill_style_str(palette::CONDITIONED);
        ctx.fill();
        ctx.set_stroke_style_str("#000");
        ctx.set_line_width(1.0);
        ctx.stroke();
    }

    // Goal stars, with a line from the agent to its star.
    for &(a, p, set) in &overlay.stars {
        let (sx, sy) = view.to_screen(p[0], p[1]);
        if let Some(q) = position_at(scene, a, c) {
            let (qx, qy) = view.to_screen(q[0], q[1]);
            ctx.begin_path();
            ctx.move_to(qx, qy);
            ctx.line_to(sx, sy);
            ctx.set_stroke_style_str(palette::STAR);
            ctx.set_global_alpha(0.35);
            ctx.set_line_width(1.0);
            ctx.stroke();
            ctx.set_global_alpha(1.0);
        }
        star(ctx, sx, sy, STAR_RADIUS);
        ctx.set_fill_style_str(palette::STAR);
        ctx.set_global_alpha(if set { 1.0 } else { 0.65 });
        ctx.fill();
        ctx.set_global_alpha(1.0);
        ctx.set_stroke_style_str(if set { "#ffffff" } else { "#000000" });
        ctx.set_line_width(1.5);
        ctx.stroke();
    }
}
