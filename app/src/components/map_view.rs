//! The map: a canvas that draws the scene at the current step with the predictions over it.
//! Drag a goal star to move a goal, drag a waypoint to edit a future, click an agent to select
//! it, drag anywhere else to pan, wheel to zoom, double-click (or F) to fit. Its container
//! reports what was drawn in `data-*` attributes (read by the end-to-end tests). Its SVG and PNG
//! buttons save the view as a figure ([`crate::figure`]).

use crate::analysis::Analysis;
use crate::draw::{DrawStats, HANDLE_RADIUS, Overlay, RoadLayer, STAR_RADIUS, draw_overlay, draw_scene};
use crate::figure::{self, Figure};
use crate::inference::ModelPrediction;
use crate::view::{ViewTransform, scene_bounds};
use leptos::html::Canvas;
use leptos::prelude::*;
use scene::Scene;
use std::sync::Arc;
use wasm_bindgen::JsCast;

/// Everything one drawing of the map needs, gathered when its inputs change and drawn in the
/// next animation frame (and kept after it, for an exported figure).
#[derive(Clone)]
struct MapFrame {
    scene: Arc<Scene>,
    step: usize,
    view: ViewTransform,
    ratio: f64,
    predictions: Vec<(ModelPrediction, bool)>,
    query: crate::query::Query,
    selected_agent: Option<usize>,
    selected_future: Option<usize>,
    show_truth: bool,
    show_uncertainty: bool,
    overlapping: Vec<usize>,
    influence: Vec<(usize, f64)>,
    stars: Vec<(usize, [f64; 2], bool)>,
    handles: Vec<[f64; 2]>,
    rerun: Option<Arc<crate::analysis::rerun::RerunView>>,
}

impl MapFrame {
    fn overlay(&self) -> Overlay<'_> {
        Overlay {
            predictions: self.predictions.iter().map(|(p, d)| (p, *d)).collect(),
            query: &self.query,
            selected_agent: self.selected_agent,
            selected_future: self.selected_future,
            show_truth: self.show_truth,
            show_uncertainty: self.show_uncertainty,
            overlapping: self.overlapping.clone(),
            influence: self.influence.clone(),
            stars: self.stars.clone(),
            handles: self.handles.clone(),
            rerun: self.rerun.clone(),
        }
    }
}

/// What a pointer drag does.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Drag {
    Pan {
        x: f64,
        y: f64,
    },
    Goal {
        agent: usize,
    },
    Waypoint {
        agent: usize,
        index: usize,
    },
    /// Pressed on an agent: a click selects it unless the pointer moves.
    Agent {
        agent: usize,
        x: f64,
        y: f64,
    },
}

#[component]
pub fn MapView(
    /// DOM id of the container (`map` for the first map).
    map_id: &'static str,
    /// Which of the round's predictions this map draws: all (`None`) or one.
    model_index: impl Fn() -> Option<usize> + Send + Sync + Copy + 'static,
) -> impl IntoView {
    let a = expect_context::<Analysis>();
    let canvas = NodeRef::<Canvas>::new();
    // What the last drawn frame held, and which scene and step it showed (`scene-id@step`): the
    // canvas is drawn in the next animation frame, so these lag `data-scene-id`/`data-step` by one
    // frame, and a reader checks the counts against the frame they belong to.
    let (drawn, set_drawn) = signal((DrawStats::default(), String::new()));
    let (resized, set_resized) = signal(0u32);
    let drag = StoredValue::new(None::<Drag>);
    // The road graph under the current scene and view, drawn once (the page's thread only).
    let road_layer = StoredValue::new_local(None::<RoadLayer>);
    let (star_screen, set_star_screen) = signal(String::new());
    let last_frame = StoredValue::new_local(None::<MapFrame>);
    let (export_state, set_export_state) = signal(String::new());

    let handle = window_event_listener(leptos::ev::resize, move |_| set_resized.update(|n| *n += 1));
    on_cleanup(move || handle.remove());

    let canvas_size = move || {
        canvas.get_untracked().map(|c| {
            let rect = c.get_bounding_client_rect();
            (rect.width().max(1.0), rect.height().max(1.0))
        })
    };
    // The shared view at this canvas's size.
    let local_view = move || -> Option<ViewTransform> {
        let (w, h) = canvas_size()?;
        a.view.get_untracked().map(|v| v.resized(w, h))
    };
    let fit = move || {
        if let (Some(s), Some((w, h))) = (a.scene_untracked(), canvas_size()) {
            a.view.set(scene_bounds(&s).map(|b| ViewTransform::fit(b, w, h)));
        }
    };
    Effect::new(move |prev: Option<u32>| {
        let n = a.fit_request.get();
        if prev != Some(n) && map_id == "map" {
            fit();
        }
        n
    });

    // The predictions this map draws, and whether dashed.
    let shown = move || -> Vec<(ModelPrediction, bool)> {
        a.round.with(|r| match model_index() {
            Some(i) => r.predictions.get(i).cloned().map(|p| vec![(p, false)]).unwrap_or_default(),
            None => r.predictions.iter().enumerate().map(|(i, p)| (p.clone(), i > 0)).collect(),
        })
    };

    // On any change, the inputs of the next frame; the canvas is drawn in the next animation
    // frame, once however many changes came before it (a drag moves the star several times a
    // frame; a round's query goes to the inference worker before the redraw starts).
    let next_frame = StoredValue::new_local(None::<MapFrame>);
    let frame_requested = StoredValue::new(false);
    let draw_frame = move || {
        frame_requested.set_value(false);
        let Some(f) = next_frame.try_update_value(Option::take).flatten() else { return };
        let _span = crate::perf::span("st:render:map");
        let Some(c) = canvas.get_untracked() else { return };
        let (pw, ph) = ((f.view.width * f.ratio).round() as u32, (f.view.height * f.ratio).round() as u32);
        if c.width() != pw || c.height() != ph {
            c.set_width(pw);
            c.set_height(ph);
        }
        let Some(ctx) =
            c.get_context("2d").ok().flatten().and_then(|ctx| ctx.dyn_into::<web_sys::CanvasRenderingContext2d>().ok())
        else {
            return;
        };
        let layer = RoadLayer::get(road_layer.try_update_value(Option::take).flatten(), &f.scene, &f.view, f.ratio);
        let stats = draw_scene(&ctx, &f.scene, f.step, &f.view, f.ratio, layer.as_ref());
        road_layer.set_value(layer);
        draw_overlay(&ctx, &f.scene, f.step, &f.view, &f.overlay());
        set_drawn.set((stats, format!("{}@{}", f.scene.id, f.step)));
        last_frame.set_value(Some(f));
    };
    // The figure of what was drawn last: SVG or PNG, offered as a download.
    let export = move |format: &'static str| {
        let result = last_frame.with_value(|f| {
            let Some(f) = f else { return Err("nothing is drawn yet".to_string()) };
            let figure = Figure { scene: &f.scene, step: f.step, view: f.view, overlay: f.overlay() };
            let name = figure::file_name(&figure, format);
            if format == "svg" {
                // What the file holds, counted in it.
                let svg = figure::svg(&figure);
                figure::download_text(&name, "image/svg+xml", &svg)
                    .map(|()| format!("{} futures", svg.matches("class=\"future\"").count()))
            } else {
                let size = |css: f64| (css * figure::PNG_SCALE).round();
                figure::download(&name, &figure::png_data_url(&figure)?)
                    .map(|()| format!("{}×{} px", size(f.view.width), size(f.view.height)))
            }
        });
        match result {
            Ok(what) => set_export_state.set(format!("{format}: {what}")),
            Err(e) => set_export_state.set(format!("{format} failed: {e}")),
        }
    };
    Effect::new(move |_| {
        let _span = crate::perf::span("st:effect:map");
        resized.track();
        let (Some(_), Some(s), Some(tf)) = (canvas.get(), a.scene(), a.view.get()) else {
            return;
        };
        let Some((w, h)) = canvas_size() else { return };
        let ratio = web_sys::window().map_or(1.0, |w| w.device_pixel_ratio());
        let tf = tf.resized(w, h);
        let step = a.step.get();
        let predictions = shown();
        let query = a.query.get();
        let selected_agent = a.selected_agent.get();
        let stars: Vec<(usize, [f64; 2], bool)> = a
            .star_agents(&s)
            .into_iter()
            .filter_map(|ag| Some((ag, a.star_position(&s, ag)?, query.goals.contains_key(&ag))))
            .collect();
        if let Some(&(_, p, _)) = stars.iter().find(|(ag, _, _)| Some(*ag) == s.av) {
            let (sx, sy) = tf.to_screen(p[0], p[1]);
            set_star_screen.set(format!("{sx:.2},{sy:.2}"));
        } else {
            set_star_screen.set(String::new());
        }
        let handles = match selected_agent {
            Some(ag) if a.editing.get() && ag < s.agents.len() => a.waypoints(&s, ag),
            _ => Vec::new(),
        };
        let overlapping: Vec<usize> = predictions
            .iter()
            .flat_map(|(p, _)| p.forecast.agents.iter().zip(&p.overlaps).filter(|(_, o)| **o).map(|(x, _)| x.agent))
            .collect();
        let influence = a.influence();
        next_frame.set_value(Some(MapFrame {
            scene: s,
            step,
            view: tf,
            ratio,
            predictions,
            query,
            selected_agent,
            selected_future: a.selected_future.get(),
            show_truth: a.show_truth.get(),
            show_uncertainty: a.show_uncertainty.get(),
            overlapping,
            influence,
            stars,
            handles,
            rerun: a.rerun.with(|r| match r {
                crate::analysis::rerun::RerunState::Ready(v) => Some(v.clone()),
                _ => None,
            }),
        }));
        if !frame_requested.get_value() {
            frame_requested.set_value(true);
            let callback = wasm_bindgen::closure::Closure::once_into_js(draw_frame);
            if let Some(w) = web_sys::window()
                && w.request_animation_frame(callback.unchecked_ref()).is_err()
            {
                draw_frame();
            }
        }
    });

    let hit = move |sx: f64, sy: f64| -> Option<Drag> {
        let s = a.scene_untracked()?;
        let tf = local_view()?;
        let near = |p: [f64; 2], r: f64| {
            let (px, py) = tf.to_screen(p[0], p[1]);
            (px - sx).hypot(py - sy) <= r
        };
        if let Some(ag) = a.selected_agent.get_untracked()
            && a.editing.get_untracked()
            && ag < s.agents.len()
        {
            let pts = a.waypoints(&s, ag);
            if let Some(i) = pts.iter().rposition(|p| near(*p, HANDLE_RADIUS + 3.0)) {
                return Some(Drag::Waypoint { agent: ag, index: i });
            }
        }
        for ag in a.star_agents(&s).into_iter().rev() {
            if let Some(p) = a.star_position(&s, ag)
                && near(p, STAR_RADIUS + 3.0)
            {
                return Some(Drag::Goal { agent: ag });
            }
        }
        let step = a.step.get_untracked();
        let (wx, wy) = tf.to_world(sx, sy);
        let mut best: Option<(f64, usize)> = None;
        for (i, ag) in s.agents.iter().enumerate() {
            let t = &ag.track;
            if !t.valid.get(step).copied().unwrap_or(false) {
                continue;
            }
            let d = (t.x[step] - wx).hypot(t.y[step] - wy);
            let reach = 0.5 * (ag.length.max(ag.width) as f64).max(1.0) + 6.0 / tf.scale;
            if d <= reach && best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, i));
            }
        }
        best.map(|(_, i)| Drag::Agent { agent: i, x: sx, y: sy })
    };

    let on_wheel = move |ev: web_sys::WheelEvent| {
        ev.prevent_default();
        let factor = (-ev.delta_y() * 0.0015).exp();
        if let Some(mut tf) = local_view() {
            tf.zoom_at(ev.offset_x() as f64, ev.offset_y() as f64, factor);
            a.view.set(Some(tf));
        }
    };
    let offset = move |ev: &web_sys::PointerEvent| -> (f64, f64) {
        let rect = canvas.get_untracked().map(|c| c.get_bounding_client_rect());
        let (l, t) = rect.map_or((0.0, 0.0), |r| (r.left(), r.top()));
        (ev.client_x() as f64 - l, ev.client_y() as f64 - t)
    };
    let on_pointer_down = move |ev: web_sys::PointerEvent| {
        let (sx, sy) = offset(&ev);
        let d = hit(sx, sy).unwrap_or(Drag::Pan { x: ev.client_x() as f64, y: ev.client_y() as f64 });
        drag.set_value(Some(d));
        a.begin_drag(matches!(d, Drag::Goal { .. } | Drag::Waypoint { .. }));
        if let Some(c) = canvas.get_untracked() {
            let _ = c.set_pointer_capture(ev.pointer_id());
            let _ = c.class_list().add_1("dragging");
        }
    };
    let move_to = move |d: Drag, ev: &web_sys::PointerEvent| {
        let (sx, sy) = offset(ev);
        let Some(tf) = local_view() else { return };
        let (wx, wy) = tf.to_world(sx, sy);
        match d {
            Drag::Pan { x: x0, y: y0 } => {
                let (x, y) = (ev.client_x() as f64, ev.client_y() as f64);
                drag.set_value(Some(Drag::Pan { x, y }));
                let mut tf = tf;
                tf.pan(x - x0, y - y0);
                a.view.set(Some(tf));
            }
            Drag::Goal { agent } => a.move_goal(agent, [wx, wy]),
            Drag::Waypoint { agent, index } => a.move_waypoint(agent, index, [wx, wy]),
            Drag::Agent { agent, x, y } => {
                if (sx - x).hypot(sy - y) > 4.0 {
                    // Not a click: pan from here.
                    let _ = agent;
                    drag.set_value(Some(Drag::Pan { x: ev.client_x() as f64, y: ev.client_y() as f64 }));
                }
            }
        }
    };
    let on_pointer_move = move |ev: web_sys::PointerEvent| {
        if let Some(d) = drag.get_value() {
            move_to(d, &ev);
        }
    };
    let on_pointer_up = move |ev: web_sys::PointerEvent| {
        let _span = crate::perf::span("st:input:pointerup");
        match drag.get_value() {
            Some(Drag::Agent { agent, .. }) => a.click_agent(agent),
            Some(d @ (Drag::Goal { .. } | Drag::Waypoint { .. })) => move_to(d, &ev),
            _ => {}
        }
        drag.set_value(None);
        a.end_drag();
        if let Some(c) = canvas.get_untracked() {
            let _ = c.class_list().remove_1("dragging");
        }
    };

    let scene: Memo<Option<Arc<Scene>>> = Memo::new(move |_| a.scene());
    view! {
        <div
            id=map_id
            class="map-canvas"
            style="width:100%;height:100%"
            data-scene-id=move || scene.get().map(|s| s.id.clone()).unwrap_or_default()
            data-step=move || a.step.get().to_string()
            data-drawn-frame=move || drawn.with(|d| d.1.clone())
            data-drawn-agents=move || drawn.with(|d| d.0.agents.to_string())
            data-drawn-polylines=move || drawn.with(|d| d.0.polylines.to_string())
            data-goal-star=move || star_screen.get()
            data-export=move || export_state.get()
            data-view=move || {
                a.view.get().map(|tf| format!("{:.4},{:.4},{:.6}", tf.center_x, tf.center_y, tf.scale)).unwrap_or_default()
            }
        >
            <canvas
                node_ref=canvas
                on:wheel=on_wheel
                on:pointerdown=on_pointer_down
                on:pointermove=on_pointer_move
                on:pointerup=on_pointer_up
                on:pointercancel=move |_| {
                    drag.set_value(None);
                    a.end_drag();
                }
                on:dblclick=move |_| fit()
            ></canvas>
            <div class="overlay" style="left:auto;right:8px">
                {move || {
                    let d = drawn.with(|d| d.0);
                    let label = match model_index() {
                        Some(i) => a.round.with(|r| r.predictions.get(i).map(|p| format!("{} · ", p.model))).unwrap_or_default(),
                        None => String::new(),
                    };
                    format!("{label}{} agents · {} road elements · {} signals", d.agents, d.polylines, d.signals)
                }}
            </div>
            <div class="export" title="Save this view as a figure: the scene, the futures with their scores, a legend and a scale bar">
                <button id=format!("{map_id}-export-svg") on:click=move |_| export("svg")>"SVG"</button>
                <button id=format!("{map_id}-export-png") on:click=move |_| export("png")>"PNG"</button>
            </div>
        </div>
    }
}
