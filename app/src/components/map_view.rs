//! The map: a canvas that draws the scene at the current step, with drag to pan, wheel to zoom
//! and double-click to fit. Its container reports what was drawn in `data-*` attributes.

use crate::draw::{DrawStats, draw_scene};
use crate::view::{ViewTransform, scene_bounds};
use leptos::html::Canvas;
use leptos::prelude::*;
use model::Scene;
use std::sync::Arc;
use wasm_bindgen::JsCast;

#[component]
pub fn MapView(scene: Memo<Option<Arc<Scene>>>, step: ReadSignal<usize>) -> impl IntoView {
    let canvas = NodeRef::<Canvas>::new();
    let (view_tf, set_view_tf) = signal(None::<ViewTransform>);
    let (drawn, set_drawn) = signal(DrawStats::default());
    let (resized, set_resized) = signal(0u32);
    let drag = StoredValue::new(None::<(f64, f64)>);

    let handle = window_event_listener(leptos::ev::resize, move |_| set_resized.update(|n| *n += 1));
    on_cleanup(move || handle.remove());

    let canvas_size = move || {
        canvas.get_untracked().map(|c| {
            let rect = c.get_bounding_client_rect();
            (rect.width().max(1.0), rect.height().max(1.0))
        })
    };
    let fit = move || {
        if let (Some(s), Some((w, h))) = (scene.get_untracked(), canvas_size()) {
            set_view_tf.set(scene_bounds(&s).map(|b| ViewTransform::fit(b, w, h)));
        }
    };

    // A new scene: fit it.
    Effect::new(move |_| {
        scene.track();
        fit();
    });

    // Redraw on any change of scene, step, view or size.
    Effect::new(move |_| {
        resized.track();
        let (Some(c), Some(s), Some(tf)) = (canvas.get(), scene.get(), view_tf.get()) else {
            return;
        };
        let Some((w, h)) = canvas_size() else { return };
        let ratio = web_sys::window().map_or(1.0, |w| w.device_pixel_ratio());
        let (pw, ph) = ((w * ratio).round() as u32, (h * ratio).round() as u32);
        if c.width() != pw || c.height() != ph {
            c.set_width(pw);
            c.set_height(ph);
        }
        let tf = tf.resized(w, h);
        let Some(ctx) =
            c.get_context("2d").ok().flatten().and_then(|ctx| ctx.dyn_into::<web_sys::CanvasRenderingContext2d>().ok())
        else {
            return;
        };
        set_drawn.set(draw_scene(&ctx, &s, step.get(), &tf, ratio));
    });

    let on_wheel = move |ev: web_sys::WheelEvent| {
        ev.prevent_default();
        let factor = (-ev.delta_y() * 0.0015).exp();
        set_view_tf.update(|tf| {
            if let Some(tf) = tf {
                tf.zoom_at(ev.offset_x() as f64, ev.offset_y() as f64, factor);
            }
        });
    };
    let on_pointer_down = move |ev: web_sys::PointerEvent| {
        drag.set_value(Some((ev.client_x() as f64, ev.client_y() as f64)));
        if let Some(c) = canvas.get_untracked() {
            let _ = c.set_pointer_capture(ev.pointer_id());
            let _ = c.class_list().add_1("dragging");
        }
    };
    let on_pointer_move = move |ev: web_sys::PointerEvent| {
        let Some((x0, y0)) = drag.get_value() else { return };
        let (x, y) = (ev.client_x() as f64, ev.client_y() as f64);
        drag.set_value(Some((x, y)));
        set_view_tf.update(|tf| {
            if let Some(tf) = tf {
                tf.pan(x - x0, y - y0);
            }
        });
    };
    let on_pointer_up = move |_ev: web_sys::PointerEvent| {
        drag.set_value(None);
        if let Some(c) = canvas.get_untracked() {
            let _ = c.class_list().remove_1("dragging");
        }
    };

    view! {
        <div
            id="map"
            style="width:100%;height:100%"
            data-scene-id=move || scene.get().map(|s| s.id.clone()).unwrap_or_default()
            data-step=move || step.get().to_string()
            data-drawn-agents=move || drawn.get().agents.to_string()
            data-drawn-polylines=move || drawn.get().polylines.to_string()
            data-view=move || {
                view_tf.get().map(|tf| format!("{:.4},{:.4},{:.6}", tf.center_x, tf.center_y, tf.scale)).unwrap_or_default()
            }
        >
            <canvas
                node_ref=canvas
                on:wheel=on_wheel
                on:pointerdown=on_pointer_down
                on:pointermove=on_pointer_move
                on:pointerup=on_pointer_up
                on:pointercancel=on_pointer_up
                on:dblclick=move |_| fit()
            ></canvas>
            <div class="overlay" style="left:auto;right:8px">
                {move || {
                    let d = drawn.get();
                    format!("{} agents · {} road elements · {} signals", d.agents, d.polylines, d.signals)
                }}
            </div>
        </div>
    }
}
