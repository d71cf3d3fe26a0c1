//! The app's components. [`App`] owns the state ([`Analysis`], a bundle of `Copy` signals shared
//! by context), keeps the URL in sync with it, and schedules inference through the
//! [`InferenceService`]; the panels and the map only read and write signals.

mod analysis_panel;
mod map_view;
mod model_panel;
mod plots_panel;
mod scene_picker;
mod timeline;

pub use analysis_panel::{AgentPanel, ComparePanel, FuturesPanel, InfluencePanel};
pub use map_view::MapView;
pub use model_panel::ModelPanel;
pub use plots_panel::PlotsPanel;
pub use scene_picker::ScenePicker;
pub use timeline::Timeline;

use crate::api::{self, ModelListItem, WeightsSource};
use crate::inference::{Backend, GpuStatus, InferenceService, ModelPrediction};
use crate::query::Query;
use crate::share::{Layout, ShareState, SharedView};
use crate::view::ViewTransform;
use leptos::prelude::*;
use leptos::task::spawn_local;
use model::Scene;
use std::collections::BTreeMap;
use std::sync::Arc;

/// State of the scene being viewed.
#[derive(Clone, Debug)]
pub enum Loaded {
    Nothing,
    Loading(String),
    Ready(Arc<Scene>),
    Failed(String),
}

/// Where a model's weights are.
#[derive(Clone, Debug, PartialEq)]
pub enum WeightsState {
    Downloading { bytes: usize, total: usize },
    Ready(WeightsSource),
    Failed(String),
}

/// The last inference round: one prediction per selected model.
#[derive(Clone, Debug, Default)]
pub struct Round {
    /// Increases with every finished round.
    pub generation: u64,
    pub scene_id: String,
    pub query: Query,
    pub predictions: Vec<ModelPrediction>,
}

/// The shared state, all `Copy` handles.
#[derive(Clone, Copy)]
pub struct Analysis {
    pub loaded: RwSignal<Loaded>,
    pub step: RwSignal<usize>,
    pub playing: RwSignal<bool>,
    pub view: RwSignal<Option<ViewTransform>>,
    /// Incremented to ask the maps to fit the scene.
    pub fit_request: RwSignal<u32>,
    pub query: RwSignal<Query>,
    pub selected_agent: RwSignal<Option<usize>>,
    pub selected_future: RwSignal<Option<usize>>,
    /// Edit the selected agent's future by dragging waypoints.
    pub editing: RwSignal<bool>,
    pub show_truth: RwSignal<bool>,
    pub show_uncertainty: RwSignal<bool>,
    pub layout: RwSignal<Layout>,
    pub models: RwSignal<Option<Result<Vec<ModelListItem>, String>>>,
    /// Models to run, in order (one, or two to compare).
    pub selected_models: RwSignal<Vec<String>>,
    pub weights: RwSignal<BTreeMap<String, WeightsState>>,
    pub gpu: RwSignal<GpuStatus>,
    /// WebGPU's first run (it compiles every kernel, once), done in the background.
    pub gpu_warmup: RwSignal<Warmup>,
    /// The backend in use; `None` until WebGPU has answered.
    pub backend: RwSignal<Option<Backend>>,
    /// The user picked the backend: the warm-up does not switch it.
    pub backend_chosen: StoredValue<bool>,
    pub round: RwSignal<Round>,
    /// The round before the last change (for the influence view).
    pub previous: RwSignal<Option<Round>>,
    pub busy: RwSignal<bool>,
    pub inference_error: RwSignal<Option<String>>,
    /// Problems of the link the page was opened with.
    pub link_problems: RwSignal<Vec<String>>,
    pub show_help: RwSignal<bool>,
    /// A goal or waypoint drag is in progress.
    pub dragging: RwSignal<bool>,
    /// `performance.now()` of the last change of the query.
    pub last_change_ms: StoredValue<f64>,
    pub service: StoredValue<InferenceService, LocalStorage>,
    /// Resolves the inference loop's wait for a drag to rest (set while it waits).
    pub wake_inference: StoredValue<Option<js_sys::Function>, LocalStorage>,
}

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

impl Analysis {
    /// A goal or waypoint drag ended: the inference loop stops waiting for the pointer to rest
    /// and runs the released query at once.
    pub fn end_drag(&self) {
        self.dragging.set(false);
        if let Some(wake) = self.wake_inference.try_update_value(Option::take).flatten() {
            let _ = wake.call0(&wasm_bindgen::JsValue::NULL);
        }
    }

    pub fn scene(&self) -> Option<Arc<Scene>> {
        match self.loaded.get() {
            Loaded::Ready(s) => Some(s),
            _ => None,
        }
    }

    pub fn scene_untracked(&self) -> Option<Arc<Scene>> {
        match self.loaded.get_untracked() {
            Loaded::Ready(s) => Some(s),
            _ => None,
        }
    }

    /// The card of a served model.
    pub fn model_item(&self, id: &str) -> Option<ModelListItem> {
        self.models.with_untracked(|m| m.as_ref().and_then(|m| m.as_ref().ok()?.iter().find(|x| x.id == id).cloned()))
    }

    /// Agents whose futures are shown: the AV, the agents to predict, every agent with a goal
    /// or a mode, and the selected one.
    pub fn shown_agents(scene: &Scene, query: &Query, selected: Option<usize>) -> Vec<usize> {
        let mut v: Vec<usize> = scene.av.into_iter().chain(scene.to_predict.iter().copied()).collect();
        v.extend(query.goals.keys().copied());
        v.extend(query.modes.keys().copied());
        v.extend(selected);
        v.retain(|&a| a < scene.agents.len());
        v.sort_unstable();
        v.dedup();
        v
    }

    /// The share state of everything now.
    pub fn share_state(&self) -> ShareState {
        let mut s = ShareState::new();
        if let Some(scene) = self.scene_untracked() {
            s.scene = Some(scene.id.clone());
            s.set_query(&scene, &self.query.get_untracked());
            s.selected_agent =
                self.selected_agent.get_untracked().and_then(|a| scene.agents.get(a)).map(|a| a.id.clone());
        }
        s.models = self.selected_models.get_untracked();
        s.layout = self.layout.get_untracked();
        s.selected_future = self.selected_future.get_untracked();
        s.step = Some(self.step.get_untracked());
        s.view = self.view.get_untracked().map(|v| SharedView {
            center_x: v.center_x,
            center_y: v.center_y,
            scale: v.scale,
        });
        s.show_truth = self.show_truth.get_untracked();
        s.show_uncertainty = self.show_uncertainty.get_untracked();
        s
    }
}

fn location_hash() -> String {
    web_sys::window().and_then(|w| w.location().hash().ok()).unwrap_or_default()
}

/// The page URL with `fragment`.
pub fn link_with(fragment: &str) -> String {
    let Some(window) = web_sys::window() else { return String::new() };
    let loc = window.location();
    let base = format!(
        "{}{}{}",
        loc.origin().unwrap_or_default(),
        loc.pathname().unwrap_or_default(),
        loc.search().unwrap_or_default()
    );
    format!("{base}#{fragment}")
}

#[component]
pub fn App() -> impl IntoView {
    let (initial, mut problems) = ShareState::parse(&location_hash());
    let a = Analysis {
        loaded: RwSignal::new(Loaded::Nothing),
        step: RwSignal::new(0),
        playing: RwSignal::new(false),
        view: RwSignal::new(None),
        fit_request: RwSignal::new(0),
        query: RwSignal::new(Query::default()),
        selected_agent: RwSignal::new(None),
        selected_future: RwSignal::new(initial.selected_future),
        editing: RwSignal::new(false),
        show_truth: RwSignal::new(initial.show_truth),
        show_uncertainty: RwSignal::new(initial.show_uncertainty),
        layout: RwSignal::new(initial.layout),
        models: RwSignal::new(None),
        selected_models: RwSignal::new(Vec::new()),
        weights: RwSignal::new(BTreeMap::new()),
        gpu: RwSignal::new(GpuStatus::NotTried),
        gpu_warmup: RwSignal::new(Warmup::NotStarted),
        backend_chosen: StoredValue::new(false),
        backend: RwSignal::new(None),
        round: RwSignal::new(Round::default()),
        previous: RwSignal::new(None),
        busy: RwSignal::new(false),
        inference_error: RwSignal::new(None),
        link_problems: RwSignal::new(Vec::new()),
        show_help: RwSignal::new(false),
        dragging: RwSignal::new(false),
        last_change_ms: StoredValue::new(0.0),
        service: StoredValue::new_local(if crate::worker::wanted() {
            InferenceService::with_worker(crate::worker::WORKER_URL)
        } else {
            InferenceService::new()
        }),
        wake_inference: StoredValue::new_local(None),
    };
    provide_context(a);
    let pending_link = StoredValue::new(Some(initial.clone()));

    let scene_list = LocalResource::new(api::list_scenes);
    let (selected, set_selected) = signal(None::<String>);

    // WebGPU first; the CPU when it is not there.
    spawn_local(async move {
        let service = a.service.get_value();
        let status = service.init_webgpu().await;
        a.gpu.set(status.clone());
        // The CPU answers first; WebGPU takes over once its first run (the warm-up below) is done.
        if a.backend.get_untracked().is_none() {
            a.backend.set(Some(Backend::Cpu));
        }
    });

    // WebGPU's warm-up: its first run compiles every kernel (seconds on a software adapter), so
    // it runs once in the background on the first scene and model while the CPU answers; a
    // second run is timed, and WebGPU takes over where it is the faster (and the user has not
    // picked a backend meanwhile).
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
            let start = now_ms();
            let first = service.predict(&item.id, item.loss, Backend::WebGpu, &scene, &query, &agents).await;
            let warmup_ms = now_ms() - start;
            let second = match first {
                Ok(_) => service.predict(&item.id, item.loss, Backend::WebGpu, &scene, &query, &agents).await,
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

    // The model list, then the weights of the selected models.
    spawn_local(async move {
        let list = api::list_models().await;
        if let Ok(models) = &list {
            let wanted: Vec<String> = if pending_link.with_value(|l| l.as_ref().is_some_and(|l| !l.models.is_empty())) {
                let asked = pending_link.with_value(|l| l.as_ref().map(|l| l.models.clone()).unwrap_or_default());
                let (known, unknown): (Vec<String>, Vec<String>) =
                    asked.into_iter().partition(|m| models.iter().any(|x| &x.id == m));
                if !unknown.is_empty() {
                    a.link_problems.update(|p| {
                        p.push(format!("models: the server has no model {}; left out", unknown.join(", ")))
                    });
                }
                known
            } else {
                Vec::new()
            };
            let wanted = if wanted.is_empty() {
                let joint = models.iter().find(|m| m.loss == model::loss::LossFormulation::Joint);
                joint.or(models.first()).map(|m| vec![m.id.clone()]).unwrap_or_default()
            } else {
                wanted
            };
            a.selected_models.set(wanted);
        }
        a.models.set(Some(list));
    });

    // Fetch the weights of every selected model once.
    Effect::new(move |_| {
        let wanted = a.selected_models.get();
        for id in wanted {
            if a.weights.with_untracked(|w| w.contains_key(&id)) {
                continue;
            }
            let Some(item) = a.model_item(&id) else { continue };
            a.weights.update(|w| {
                w.insert(id.clone(), WeightsState::Downloading { bytes: 0, total: item.size_bytes });
            });
            spawn_local(async move {
                let progress = |bytes: usize, total: usize| {
                    a.weights.update(|w| {
                        w.insert(item.id.clone(), WeightsState::Downloading { bytes, total });
                    })
                };
                match api::fetch_weights(&item.weights_url, item.size_bytes, progress).await {
                    Ok((bytes, source)) => {
                        let service = a.service.get_value();
                        match model::weights::read_header(&bytes) {
                            Ok(_) => {
                                service.add_weights(&item.id, bytes);
                                a.weights.update(|w| {
                                    w.insert(item.id.clone(), WeightsState::Ready(source));
                                });
                            }
                            Err(e) => a.weights.update(|w| {
                                w.insert(item.id.clone(), WeightsState::Failed(format!("{}: {e}", item.id)));
                            }),
                        }
                    }
                    Err(e) => a.weights.update(|w| {
                        w.insert(item.id.clone(), WeightsState::Failed(e));
                    }),
                }
            });
        }
    });

    // Fetch the chosen scene; a late answer for a scene no longer selected is dropped. A link's
    // state is applied to the scene it names once that scene arrives.
    let select = move |id: String| {
        set_selected.set(Some(id.clone()));
        a.loaded.set(Loaded::Loading(id.clone()));
        spawn_local(async move {
            let result = api::fetch_scene(&id).await;
            if selected.get_untracked().as_deref() != Some(id.as_str()) {
                return;
            }
            match result {
                Ok(scene) => open_scene(a, Arc::new(scene), pending_link.try_update_value(|l| l.take()).flatten()),
                Err(e) => a.loaded.set(Loaded::Failed(e)),
            }
        });
    };

    // Open the link's scene (or the first) once the list arrives.
    Effect::new(move |_| {
        if let Some(Ok(list)) = scene_list.get()
            && selected.get_untracked().is_none()
            && let Some(first) = list.first()
        {
            let asked = pending_link.with_value(|l| l.as_ref().and_then(|l| l.scene.clone()));
            let id = match asked {
                Some(id) if list.iter().any(|s| s.summary.id == id) => id,
                Some(id) => {
                    a.link_problems.update(|p| {
                        p.push(format!("scene: the server has no scene “{id}”; opened {} instead", first.summary.id))
                    });
                    first.summary.id.clone()
                }
                None => first.summary.id.clone(),
            };
            select(id);
        }
    });

    let open_file = move |scene: Scene| {
        set_selected.set(Some(scene.id.clone()));
        open_scene(a, Arc::new(scene), None);
    };

    // Link problems known before any fetch.
    if !problems.is_empty() {
        a.link_problems.update(|p| p.append(&mut problems));
    }

    // Inference: whenever the inputs change, schedule a round (one in flight, latest wins).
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
        );
        let _ = inputs;
        a.last_change_ms.set_value(now_ms());
        generation.update_value(|g| *g += 1);
        if !running.get_value() {
            running.set_value(true);
            spawn_local(inference_loop(a, generation, running));
        }
    });

    // The URL always encodes the state.
    Effect::new(move |_| {
        let _span = crate::perf::span("st:effect:url");
        a.loaded.track();
        a.query.track();
        a.selected_models.track();
        a.layout.track();
        a.selected_agent.track();
        a.selected_future.track();
        a.step.track();
        a.view.track();
        a.show_truth.track();
        a.show_uncertainty.track();
        if a.scene_untracked().is_none() {
            return;
        }
        let fragment = a.share_state().to_fragment();
        if let Some(w) = web_sys::window()
            && let Ok(history) = w.history()
        {
            let _ = history.replace_state_with_url(&wasm_bindgen::JsValue::NULL, "", Some(&format!("#{fragment}")));
        }
    });

    // Keyboard: space play/pause, arrows step, F fit, ? help, Escape closes help.
    let handle = window_event_listener(leptos::ev::keydown, move |ev| {
        let target_is_input = ev
            .target()
            .and_then(|t| wasm_bindgen::JsCast::dyn_into::<web_sys::Element>(t).ok())
            .is_some_and(|e| matches!(e.tag_name().as_str(), "INPUT" | "SELECT" | "TEXTAREA"));
        if target_is_input {
            return;
        }
        let Some(scene) = a.scene_untracked() else {
            if ev.key() == "?" {
                a.show_help.update(|h| *h = !*h);
            }
            return;
        };
        let last = scene.timing.num_steps.saturating_sub(1);
        match ev.key().as_str() {
            " " => {
                ev.prevent_default();
                toggle_play(a, last);
            }
            "ArrowRight" => {
                ev.prevent_default();
                a.step.update(|s| *s = (*s + 1).min(last));
            }
            "ArrowLeft" => {
                ev.prevent_default();
                a.step.update(|s| *s = s.saturating_sub(1));
            }
            "f" | "F" => a.fit_request.update(|n| *n += 1),
            "?" => a.show_help.update(|h| *h = !*h),
            "Escape" => a.show_help.set(false),
            _ => {}
        }
    });
    on_cleanup(move || handle.remove());

    let side_by_side = move || a.layout.get() == Layout::SideBySide && a.selected_models.get().len() == 2;

    view! {
        <div class="layout">
            <aside class="sidebar">
                <h1>"Scene Transformer"</h1>
                <div class="muted">"Joint motion prediction, in the browser. Press ? for help."</div>
                <LinkMessages />
                <ModelPanel />
                <ScenePicker scene_list=scene_list selected=selected on_select=select on_open_file=open_file />
                <Legend />
            </aside>
            <main class="main">
                <div class="maps" class:side=side_by_side>
                    <div class="map">
                        <MapView map_id="map" model_index=move || if side_by_side() { Some(0) } else { None } />
                        {move || match a.loaded.get() {
                            Loaded::Loading(id) => view! { <div class="overlay">"Loading " {id} "…"</div> }.into_any(),
                            Loaded::Failed(e) => view! { <div class="overlay error" id="scene-error">{e}</div> }.into_any(),
                            _ => ().into_any(),
                        }}
                    </div>
                    <Show when=side_by_side>
                        <div class="map">
                            <MapView map_id="map-2" model_index=move || Some(1) />
                        </div>
                    </Show>
                </div>
                <Timeline />
            </main>
            <aside class="panel">
                <ShareBar />
                <AgentPanel />
                <FuturesPanel />
                <ComparePanel />
                <InfluencePanel />
                <PlotsPanel />
            </aside>
            <Help />
        </div>
    }
}

/// Play or pause; playing from the last step starts over.
pub fn toggle_play(a: Analysis, last: usize) {
    if !a.playing.get_untracked() && a.step.get_untracked() >= last {
        a.step.set(0);
    }
    a.playing.update(|p| *p = !*p);
}

/// Shows `scene`, restoring what `link` says about it (or starting fresh).
fn open_scene(a: Analysis, scene: Arc<Scene>, link: Option<ShareState>) {
    a.previous.set(None);
    a.round.set(Round::default());
    a.editing.set(false);
    a.playing.set(false);
    match link {
        Some(link) => {
            let horizon =
                a.selected_models.with_untracked(|m| m.first().cloned()).and_then(|m| a.model_item(&m)).map(|m| {
                    let prepared_steps = (scene.timing.current_step % m.config.time_stride.max(1)
                        ..scene.timing.num_steps)
                        .step_by(m.config.time_stride.max(1))
                        .count();
                    prepared_steps - scene.timing.current_step / m.config.time_stride.max(1) - 1
                });
            let (query, selected, mut problems) = link.resolve(&scene, horizon);
            let last = scene.timing.num_steps.saturating_sub(1);
            let step = match link.step {
                Some(s) if s <= last => s,
                Some(s) => {
                    problems.push(format!("step: {s} is past the scene's last step {last}; showing the current step"));
                    scene.timing.current_step
                }
                None => scene.timing.current_step,
            };
            a.link_problems.update(|p| p.append(&mut problems));
            a.query.set(query);
            a.selected_agent.set(selected);
            a.step.set(step);
            a.view.set(link.view.map(|v| ViewTransform {
                center_x: v.center_x,
                center_y: v.center_y,
                scale: v.scale.clamp(ViewTransform::MIN_SCALE, ViewTransform::MAX_SCALE),
                width: 0.0,
                height: 0.0,
            }));
            a.loaded.set(Loaded::Ready(scene));
            if link.view.is_none() {
                a.fit_request.update(|n| *n += 1);
            }
        }
        None => {
            a.query.set(Query::default());
            a.selected_agent.set(None);
            a.selected_future.set(None);
            a.step.set(scene.timing.current_step);
            a.view.set(None);
            a.loaded.set(Loaded::Ready(scene));
            a.fit_request.update(|n| *n += 1);
        }
    }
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

/// While a drag moves, the model reruns once the pointer has rested this long (and on release):
/// the drag itself stays smooth, and neither a CPU inference on the page's thread nor the redraw
/// of a round's futures lands on every move.
pub const DRAG_PAUSE_MS: f64 = 120.0;

fn now_ms() -> f64 {
    web_sys::window().and_then(|w| w.performance()).map_or(0.0, |p| p.now())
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

async fn run_round(a: Analysis) {
    let _span = crate::perf::span("st:round");
    let Some(scene) = a.scene_untracked() else { return };
    let Some(backend) = a.backend.get_untracked() else { return };
    let models = a.selected_models.get_untracked();
    let weights = a.weights.get_untracked();
    let ready: Vec<ModelListItem> = models
        .iter()
        .filter(|m| matches!(weights.get(*m), Some(WeightsState::Ready(_))))
        .filter_map(|m| a.model_item(m))
        .collect();
    if ready.is_empty() || ready.len() != models.len() {
        return;
    }
    let query = a.query.get_untracked();
    let agents = Analysis::shown_agents(&scene, &query, a.selected_agent.get_untracked());
    let service = a.service.get_value();
    a.busy.set(true);
    let mut predictions = Vec::new();
    for item in &ready {
        match service.predict(&item.id, item.loss, backend, &scene, &query, &agents).await {
            Ok(p) => predictions.push(p),
            Err(e) => {
                a.inference_error.set(Some(format!("{} on {}: {e}", item.id, backend.label())));
                a.busy.set(false);
                return;
            }
        }
    }
    a.inference_error.set(None);
    let old = a.round.get_untracked();
    // The influence view compares with the round before the last change of the query.
    if old.scene_id == scene.id && old.query != query && !old.predictions.is_empty() {
        a.previous.set(Some(old.clone()));
    } else if old.scene_id != scene.id {
        a.previous.set(None);
    }
    a.round.set(Round { generation: old.generation + 1, scene_id: scene.id.clone(), query, predictions });
    a.busy.set(false);
}

#[component]
fn LinkMessages() -> impl IntoView {
    let a = expect_context::<Analysis>();
    move || {
        let problems = a.link_problems.get();
        (!problems.is_empty()).then(|| {
            view! {
                <div class="link-error" id="link-error">
                    <strong>"This link could not be restored completely."</strong>
                    <ul>{problems.into_iter().map(|p| view! { <li>{p}</li> }).collect_view()}</ul>
                    <button on:click=move |_| a.link_problems.set(Vec::new())>"Dismiss"</button>
                </div>
            }
        })
    }
}

#[component]
fn ShareBar() -> impl IntoView {
    let a = expect_context::<Analysis>();
    let (copied, set_copied) = signal(None::<String>);
    let link = move || {
        let _span = crate::perf::span("st:render:share");
        a.loaded.track();
        a.query.track();
        a.selected_models.track();
        a.layout.track();
        a.selected_agent.track();
        a.selected_future.track();
        a.step.track();
        a.view.track();
        a.show_truth.track();
        a.show_uncertainty.track();
        link_with(&a.share_state().to_fragment())
    };
    let copy = move |_| {
        let text = link();
        let Some(w) = web_sys::window() else { return };
        let promise = w.navigator().clipboard().write_text(&text);
        spawn_local(async move {
            match wasm_bindgen_futures::JsFuture::from(promise).await {
                Ok(_) => set_copied.set(Some("Link copied.".into())),
                Err(_) => set_copied.set(Some("The browser refused the clipboard: copy the link from the box.".into())),
            }
        });
    };
    view! {
        <section>
            <h2>"Share"</h2>
            <div class="row">
                <input id="share-link" readonly prop:value=link on:focus=|ev| {
                    if let Some(t) = ev.target().and_then(|t| wasm_bindgen::JsCast::dyn_into::<web_sys::HtmlInputElement>(t).ok()) {
                        t.select();
                    }
                } />
                <button id="copy-link" on:click=copy>"Copy link"</button>
            </div>
            <div class="muted" id="copy-status">{move || copied.get()}</div>
        </section>
    }
}

#[component]
fn Help() -> impl IntoView {
    let a = expect_context::<Analysis>();
    view! {
        <Show when=move || a.show_help.get()>
            <div class="help" id="help" on:click=move |_| a.show_help.set(false)>
                <div class="help-box">
                    <h2>"Keys and gestures"</h2>
                    <dl>
                        <dt>"Space"</dt><dd>"play / pause"</dd>
                        <dt>"← →"</dt><dd>"one step back / forward"</dd>
                        <dt>"F"</dt><dd>"fit the scene"</dd>
                        <dt>"?"</dt><dd>"this help (Esc closes)"</dd>
                        <dt>"drag ★"</dt><dd>"move a goal: the goal-conditioned prediction reruns"</dd>
                        <dt>"click an agent"</dt><dd>"select it (its goal star appears; its mode cycles in the panel)"</dd>
                        <dt>"drag the map"</dt><dd>"pan; wheel zooms; double-click fits"</dd>
                    </dl>
                </div>
            </div>
        </Show>
    }
}

#[component]
fn Legend() -> impl IntoView {
    use crate::palette;
    use model::scene::AgentKind;
    let rows = AgentKind::ALL
        .iter()
        .map(|k| (palette::agent(*k), k.as_str()))
        .chain([
            (palette::AV, "AV (outlined)"),
            (palette::CONDITIONED, "conditioned (future shown)"),
            (palette::REMOVED, "removed (✕)"),
            (palette::OVERLAP, "overlapping futures (dashed)"),
            (palette::STAR, "goal star"),
        ])
        .map(|(color, label)| {
            view! {
                <span class="swatch" style=format!("background:{color}")></span>
                <span>{label}</span>
            }
        })
        .collect_view();
    view! {
        <div class="legend">{rows}</div>
        <div class="muted" style="margin-top:6px">
            "Futures: one colour per future index (the same colour is one joint future), opacity by score; dotted white: recorded future."
        </div>
    }
}
