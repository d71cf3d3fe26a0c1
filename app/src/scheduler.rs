//! When inference runs: WebGPU's start and background warm-up, and the loop that runs one round
//! at a time whenever the inputs change (the latest query next, a drag waits for the pointer to
//! rest). The rounds themselves are [`InferenceService::predict`]'s.
//!
//! [`InferenceService::predict`]: crate::inference::InferenceService::predict

use crate::analysis::{Analysis, Round, WeightsState};
use crate::inference::{Backend, GpuStatus};
use crate::perf::now_ms;
use crate::query::Query;
use leptos::prelude::*;
use leptos::task::spawn_local;
use model::artifact::listing::ModelListing;

/// Where WebGPU's first run stands.
#[derive(Clone, Debug, PartialEq)]
pub enum Warmup {
    NotStarted,
    /// Running: the CPU answers meanwhile.
    Running,
    /// Done: the first run took `warmup_ms`; a second, timed run `webgpu_ms` against the CPU's
    /// last forward pass `cpu_ms` decided whether WebGPU took over (`switched`).
    Done {
        warmup_ms: f64,
        webgpu_ms: f64,
        cpu_ms: Option<f64>,
        switched: bool,
    },
    Failed(String),
}

/// While a drag moves, the model reruns once the pointer has rested this long (and on release):
/// the drag itself stays smooth, and neither a CPU inference on the page's thread nor the redraw
/// of a round's futures lands on every move.
pub const DRAG_PAUSE_MS: f64 = 120.0;

/// Tries WebGPU; the CPU answers first either way (WebGPU takes over after its warm-up).
pub fn start_webgpu(a: Analysis) {
    spawn_local(async move {
        let service = a.service.get_value();
        let status = service.init_webgpu().await;
        a.gpu.set(status.clone());
        if a.backend.get_untracked().is_none() {
            a.backend.set(Some(Backend::Cpu));
        }
    });
}

/// WebGPU's warm-up: its first run compiles every kernel (seconds on a software adapter), so it
/// runs once in the background on the first scene and model while the CPU answers; a second
/// run is timed, and WebGPU takes over where it is the faster (and the user has not picked a
/// backend meanwhile).
pub fn warm_up_webgpu(a: Analysis) {
    Effect::new(move |_| {
        let ready = a.gpu.get() == GpuStatus::Ready;
        let scene = a.scene();
        let model = a.selected_models.with(|m| m.first().cloned()).and_then(|m| {
            let loaded = matches!(a.weights.with(|w| w.get(&m).cloned()), Some(WeightsState::Ready(_)));
            loaded.then(|| a.model_item(&m)).flatten()
        });
        let (true, Some(scene), Some(item)) = (ready, scene, model) else { return };
        if a.gpu_warmup.get_untracked() != Warmup::NotStarted {
            return;
        }
        a.gpu_warmup.set(Warmup::Running);
        spawn_local(async move {
            let service = a.service.get_value();
            let query = Query::default();
            let agents = Analysis::shown_agents(&scene, &query, None);
            let (id, loss) = (&item.card.id, item.card.loss);
            let start = now_ms();
            let first = service.predict(id, loss, Backend::WebGpu, &scene, &query, &agents).await;
            let warmup_ms = now_ms() - start;
            let second = match first {
                Ok(_) => service.predict(id, loss, Backend::WebGpu, &scene, &query, &agents).await,
                Err(e) => Err(e),
            };
            match second {
                Ok(p) => {
                    // WebGPU takes over where it is faster than the CPU (a software adapter, such
                    // as SwiftShader, is not), unless the user picked a backend.
                    let cpu_ms = a.round.with_untracked(|r| {
                        r.predictions.iter().find(|p| p.backend == Backend::Cpu).map(|p| p.forward_ms)
                    });
                    let faster = cpu_ms.is_none_or(|cpu| p.forward_ms < cpu);
                    let switched = faster && !a.backend_chosen.get_value();
                    a.gpu_warmup.set(Warmup::Done { warmup_ms, webgpu_ms: p.forward_ms, cpu_ms, switched });
                    if switched {
                        a.backend.set(Some(Backend::WebGpu));
                    }
                }
                Err(e) => a.gpu_warmup.set(Warmup::Failed(e)),
            }
        });
    });
}

/// Whenever the inputs of a round change, schedules one: at most one in flight, the latest
/// inputs next.
pub fn schedule_inference(a: Analysis) {
    let generation = StoredValue::new(0u64);
    let running = StoredValue::new(false);
    Effect::new(move |_| {
        let _span = crate::perf::span("st:effect:schedule");
        let inputs = (
            a.scene().map(|s| s.id.clone()),
            a.query.get(),
            a.selected_models.get(),
            a.backend.get(),
            a.weights.get(),
            a.selected_agent.get(),
            a.show_rerun.get(),
        );
        let _ = inputs;
        a.last_change_ms.set_value(now_ms());
        generation.update_value(|g| *g += 1);
        if !running.get_value() {
            running.set_value(true);
            spawn_local(inference_loop(a, generation, running));
        }
    });
}

/// Waits for the next animation frame (the page paints the latest drag state).
async fn next_frame() {
    let promise = js_sys::Promise::new(&mut |resolve, _| {
        if let Some(w) = web_sys::window() {
            let _ = w.request_animation_frame(&resolve);
        }
    });
    let _ = wasm_bindgen_futures::JsFuture::from(promise).await;
}

/// Waits `ms`, or less when the drag ends first ([`Analysis::end_drag`]).
async fn rest_or_release(a: Analysis, ms: i32) {
    let promise = js_sys::Promise::new(&mut |resolve, _| {
        if let Some(w) = web_sys::window() {
            let _ = w.set_timeout_with_callback_and_timeout_and_arguments_0(&resolve, ms);
        }
        a.wake_inference.set_value(Some(resolve));
    });
    let _ = wasm_bindgen_futures::JsFuture::from(promise).await;
    a.wake_inference.set_value(None);
}

/// Runs rounds until the inputs stop changing: at most one in flight, the latest query next.
/// Between rounds the page gets a frame; during a drag, a round waits for the pointer to rest.
async fn inference_loop(a: Analysis, generation: StoredValue<u64>, running: StoredValue<bool>) {
    loop {
        // On the page's thread a round blocks it: let it paint the latest state first. In the
        // worker it does not: send the query at once, the worker runs while the page redraws.
        let blocks_page = !(a.backend.get_untracked() == Some(Backend::Cpu)
            && a.service.with_value(|s| s.cpu_in_worker()) == Ok(true));
        if blocks_page {
            next_frame().await;
        }
        while a.dragging.get_untracked() && now_ms() - a.last_change_ms.get_value() < DRAG_PAUSE_MS {
            let rest = DRAG_PAUSE_MS - (now_ms() - a.last_change_ms.get_value());
            rest_or_release(a, rest.ceil().max(1.0) as i32).await;
        }
        let started_at = generation.get_value();
        run_round(a).await;
        if generation.get_value() == started_at {
            break;
        }
    }
    running.set_value(false);
}

/// One round: every selected model on the current scene and query, once all their weights are
/// in.
async fn run_round(a: Analysis) {
    let _span = crate::perf::span("st:round");
    let Some(scene) = a.scene_untracked() else { return };
    // A report scene under the report's query: its stored futures, nothing run.
    let query = a.query.get_untracked();
    if let Some(p) = a.stored.with_untracked(|s| s.as_ref().and_then(|s| s.prediction(&scene, &query))) {
        a.inference_error.set(None);
        finish_round(a, &scene, query, vec![p]).await;
        return;
    }
    let Some(backend) = a.backend.get_untracked() else { return };
    let models = a.selected_models.get_untracked();
    let weights = a.weights.get_untracked();
    let ready: Vec<ModelListing> = models
        .iter()
        .filter(|m| matches!(weights.get(*m), Some(WeightsState::Ready(_))))
        .filter_map(|m| a.model_item(m))
        .collect();
    if ready.is_empty() || ready.len() != models.len() {
        return;
    }
    let agents = Analysis::shown_agents(&scene, &query, a.selected_agent.get_untracked());
    let service = a.service.get_value();
    a.busy.set(true);
    let mut predictions = Vec::new();
    for item in &ready {
        match service.predict(&item.card.id, item.card.loss, backend, &scene, &query, &agents).await {
            Ok(p) => predictions.push(p),
            Err(e) => {
                a.inference_error.set(Some(format!("{} on {}: {e}", item.card.id, backend.label())));
                a.busy.set(false);
                return;
            }
        }
    }
    a.inference_error.set(None);
    finish_round(a, &scene, query, predictions).await;
}

/// Makes `predictions` the round (keeping the one before a change of the query for the
/// influence view) and refreshes the simulator's re-run.
async fn finish_round(
    a: Analysis,
    scene: &scene::Scene,
    query: Query,
    predictions: Vec<crate::inference::ModelPrediction>,
) {
    let old = a.round.get_untracked();
    // The influence view compares with the round before the last change of the query.
    if old.scene_id == scene.id && old.query != query && !old.predictions.is_empty() {
        a.previous.set(Some(old.clone()));
    } else if old.scene_id != scene.id {
        a.previous.set(None);
    }
    a.round.set(Round { generation: old.generation + 1, scene_id: scene.id.clone(), query, predictions });
    a.busy.set(false);
    a.refresh_rerun().await;
}
