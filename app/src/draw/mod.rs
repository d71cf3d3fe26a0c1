//! Drawing a scene at one step on a 2D canvas: road graph by kind, signals, agents as oriented
//! boxes coloured by kind with a one-second trail, the AV and the agents to predict marked; and
//! over it ([`overlay`]) the predictions, ground truth, goals, masks and highlights; on the page's
//! canvas or, for an exported figure, into SVG ([`painter`]).

mod overlay;
mod painter;

pub use overlay::{HANDLE_RADIUS, Overlay, STAR_RADIUS, draw_overlay};
pub use painter::{Painter, SvgPainter};

use crate::palette;
use crate::view::ViewTransform;
use scene::{PolylineFamily, Scene};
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
        let size = |css: f64| (css * pixel_ratio).round() as u32;
        let (canvas, ctx) = offscreen_canvas(size(view.width), size(view.height))?;
        let _ = ctx.set_transform(pixel_ratio, 0.0, 0.0, pixel_ratio, 0.0, 0.0);
        let polylines = draw_road(&ctx, scene, view);
        Some(RoadLayer { key, canvas, polylines })
    }
}

/// A canvas of `width` × `height` device pixels that is not on the page, with its 2D context
/// (`None` where the page cannot make one).
pub fn offscreen_canvas(width: u32, height: u32) -> Option<(web_sys::HtmlCanvasElement, CanvasRenderingContext2d)> {
    let canvas =
        web_sys::window()?.document()?.create_element("canvas").ok()?.dyn_into::<web_sys::HtmlCanvasElement>().ok()?;
    canvas.set_width(width);
    canvas.set_height(height);
    let ctx = canvas.get_context("2d").ok()??.dyn_into::<CanvasRenderingContext2d>().ok()?;
    Some((canvas, ctx))
}

/// Draws the road graph of `scene` (polylines by kind, crosswalks and areas filled); returns
/// how many polylines it drew.
pub fn draw_road(ctx: &dyn Painter, scene: &Scene, view: &ViewTransform) -> usize {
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
            ctx.set_fill_style("rgba(120, 130, 150, 0.18)");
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
        ctx.set_stroke_style(color);
        let dashed = family == PolylineFamily::Lane;
        if dashed {
            ctx.set_line_dash(&[2.0 * view.scale, 2.0 * view.scale]);
        }
        ctx.stroke();
        if dashed {
            ctx.set_line_dash(&[]);
        }
        polylines += 1;
    }
    polylines
}

/// Draws `scene` at `step` onto `ctx` (a canvas, or an SVG figure), whose canvas is `view.width` × `view.height` CSS pixels
/// times `pixel_ratio` device pixels: the road graph (from `road` when given, a layer made by
/// [`RoadLayer::get`] for this scene and view), signals and agents.
pub fn draw_scene(
    ctx: &dyn Painter,
    scene: &Scene,
    step: usize,
    view: &ViewTransform,
    pixel_ratio: f64,
    road: Option<&RoadLayer>,
) -> DrawStats {
    let mut stats = DrawStats::default();
    ctx.set_transform(pixel_ratio, 0.0, 0.0, pixel_ratio, 0.0, 0.0);
    ctx.set_fill_style(palette::BACKGROUND);
    ctx.fill_rect(0.0, 0.0, view.width, view.height);
    match road {
        Some(layer) if ctx.draw_layer(&layer.canvas) => stats.polylines = layer.polylines,
        _ => stats.polylines = draw_road(ctx, scene, view),
    }
    ctx.set_line_cap("round");
    ctx.set_line_join("round");

    let _agents_span = crate::perf::span("st:draw:agents");
    for signal in &scene.signals {
        let state = signal.states.get(step).copied().flatten();
        let (sx, sy) = view.to_screen(signal.stop_point[0], signal.stop_point[1]);
        ctx.begin_path();
        ctx.arc(sx, sy, (0.8 * view.scale).max(3.0), 0.0, std::f64::consts::TAU);
        ctx.set_fill_style(palette::signal(state));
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
        ctx.set_stroke_style(color);
        ctx.set_global_alpha(0.5);
        ctx.set_line_width(2.0);
        ctx.stroke();
        ctx.set_global_alpha(1.0);

        let (sx, sy) = view.to_screen(tr.x[step], tr.y[step]);
        let len = (agent.length as f64).max(MIN_BOX_M);
        let wid = (agent.width as f64).max(MIN_BOX_M);
        let (l, w) = (len * view.scale, wid * view.scale);
        ctx.save();
        ctx.translate(sx, sy);
        ctx.rotate(-(tr.heading[step] as f64));
        ctx.set_fill_style(color);
        ctx.fill_rect(-0.5 * l, -0.5 * w, l, w);
        // Nose mark: the heading at a glance.
        ctx.set_fill_style("rgba(0, 0, 0, 0.45)");
        ctx.fill_rect(0.25 * l, -0.5 * w, 0.25 * l, w);
        if scene.to_predict.contains(&i) || is_av {
            ctx.set_stroke_style(palette::PREDICTED_OUTLINE);
            ctx.set_line_width(if is_av { 2.5 } else { 1.5 });
            ctx.stroke_rect(-0.5 * l - 1.5, -0.5 * w - 1.5, l + 3.0, w + 3.0);
        }
        ctx.restore();
        stats.agents += 1;
    }
    stats
}
