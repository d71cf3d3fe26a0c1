//! The app's state and what the user can do with it. [`Analysis`] is a bundle of `Copy` signal
//! handles shared by context; its methods are the intents (open a scene, move a goal, end a drag,
//! toggle a model…), as Leptos' todomvc example puts its logic on `Todos`. Components read
//! signals and call these methods; they hold no logic of their own.
//!
//! Split by subject: [`loading`] (scenes, models, weights, share links), [`editing`] (goal stars
//! and waypoints), [`influence`] (how the last change moved the other agents), [`rerun`] (the
//! simulator's answer to the current edit), [`report`] (the served evaluation report: its scenes
//! worst first, opened with their stored futures), [`imports`] (the researcher's own dataset
//! files, listed and imported by the importer worker).

mod editing;
pub mod imports;
mod influence;
mod loading;
pub mod report;
pub mod rerun;

pub use influence::influence_between;

use crate::api::{ApiError, WeightsSource};
use crate::inference::{Backend, GpuStatus, InferenceService, ModelPrediction};
use crate::query::Query;
use crate::scheduler::Warmup;
use crate::share::{Layout, ShareState, SharedView};
use crate::view::ViewTransform;
use leptos::prelude::*;
use model::artifact::listing::ModelListing;
use scene::listing::SceneListItem;
use scene::{Scene, Stride};
use std::collections::BTreeMap;
use std::sync::Arc;

/// What makes one exploration step of a link: the scene, the models and the query (not the view,
/// the time step or the selection).
pub fn history_key(state: &ShareState) -> String {
    let step = ShareState {
        scene: state.scene.clone(),
        models: state.models.clone(),
        modes: state.modes.clone(),
        goals: state.goals.clone(),
        edited: state.edited.clone(),
        ..ShareState::new()
    };
    step.to_fragment()
}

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
    /// The server's scenes (`None` while listing).
    pub scenes: RwSignal<Option<Result<Vec<SceneListItem>, ApiError>>>,
    /// Id of the scene chosen last (a late answer for another one is dropped).
    pub selected_scene: RwSignal<Option<String>>,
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
    /// Show the simulator's re-run of the current edit (synthetic scenes).
    pub show_rerun: RwSignal<bool>,
    pub rerun: RwSignal<rerun::RerunState>,
    /// The prediction the re-run's reaction error is measured from (cached).
    pub rerun_base: StoredValue<Option<rerun::BaseRound>, LocalStorage>,
    /// `performance.now()` when the last drag was released.
    pub released_ms: StoredValue<f64>,
    /// The exploration step the browser's history entry holds ([`history_key`]): a new one is
    /// pushed when it changes (Back and Forward step through them), otherwise the entry is
    /// replaced.
    pub history_key: StoredValue<Option<String>>,
    pub layout: RwSignal<Layout>,
    pub models: RwSignal<Option<Result<Vec<ModelListing>, String>>>,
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
    /// The link the page was opened with, until its scene (and its models) are restored.
    pub pending_link: StoredValue<Option<ShareState>>,
    pub show_help: RwSignal<bool>,
    /// A goal or waypoint drag is in progress.
    pub dragging: RwSignal<bool>,
    /// `performance.now()` of the last change of the query.
    pub last_change_ms: StoredValue<f64>,
    pub service: StoredValue<InferenceService, LocalStorage>,
    /// Resolves the inference loop's wait for a drag to rest (set while it waits).
    pub wake_inference: StoredValue<Option<js_sys::Function>, LocalStorage>,
    /// The evaluation report the server serves.
    pub report: RwSignal<report::ReportState>,
    /// The report scene opened last: its stored futures stand for the round while the query is
    /// the report's (a change of the query runs the selected models as usual).
    pub stored: RwSignal<Option<report::StoredScene>>,
    /// The dataset files opened on the page and their scenarios.
    pub imports: RwSignal<imports::ImportState>,
    /// The importer worker, once the first dataset file was opened.
    pub importer: StoredValue<Option<crate::imports::ImportClient>, LocalStorage>,
    /// The dataset file the shown scene was imported from (share links name it).
    pub scene_file: RwSignal<Option<String>>,
    /// A link whose scene is in a dataset file the page does not have yet.
    pub awaited_link: StoredValue<Option<imports::AwaitedLink>>,
    /// What the page asks for: (file name, scene id) of [`Analysis::awaited_link`].
    pub awaiting_file: RwSignal<Option<(String, String)>>,
}

impl Analysis {
    /// The state of a page opened with the link `initial` (its scene, models and query are
    /// restored once they arrive: [`Analysis::open_linked_scene`], [`Analysis::load_models`]).
    pub fn new(initial: &ShareState) -> Analysis {
        Analysis {
            scenes: RwSignal::new(None),
            selected_scene: RwSignal::new(None),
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
            show_rerun: RwSignal::new(initial.show_rerun),
            rerun: RwSignal::new(rerun::RerunState::Off),
            rerun_base: StoredValue::new_local(None),
            released_ms: StoredValue::new(0.0),
            history_key: StoredValue::new(None),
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
            pending_link: StoredValue::new(Some(initial.clone())),
            show_help: RwSignal::new(false),
            dragging: RwSignal::new(false),
            last_change_ms: StoredValue::new(0.0),
            report: RwSignal::new(report::ReportState::Loading),
            stored: RwSignal::new(None),
            imports: RwSignal::new(imports::ImportState::default()),
            importer: StoredValue::new_local(None),
            scene_file: RwSignal::new(None),
            awaited_link: StoredValue::new(None),
            awaiting_file: RwSignal::new(None),
            service: StoredValue::new_local(if crate::worker::wanted() {
                InferenceService::with_worker(crate::worker::WORKER_URL)
            } else {
                InferenceService::new()
            }),
            wake_inference: StoredValue::new_local(None),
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

    /// The listing of a served model.
    pub fn model_item(&self, id: &str) -> Option<ModelListing> {
        self.models
            .with_untracked(|m| m.as_ref().and_then(|m| m.as_ref().ok()?.iter().find(|x| x.card.id == id).cloned()))
    }

    /// How the first selected model's steps line up with `scene`'s (`None` without a model).
    pub fn first_model_stride(&self, scene: &Scene) -> Option<Stride> {
        let item = self.selected_models.with(|m| m.first().cloned()).and_then(|m| self.model_item(&m))?;
        Some(Stride::new(item.card.time_stride(), &scene.timing))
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

    /// Subscribes to everything a share link encodes.
    pub fn track_share_state(&self) {
        self.loaded.track();
        self.query.track();
        self.selected_models.track();
        self.layout.track();
        self.selected_agent.track();
        self.selected_future.track();
        self.step.track();
        self.view.track();
        self.show_truth.track();
        self.show_uncertainty.track();
        self.show_rerun.track();
        // A drag ends: its result becomes a history entry.
        self.dragging.track();
    }

    /// The share state of everything now.
    pub fn share_state(&self) -> ShareState {
        let mut s = ShareState::new();
        if let Some(scene) = self.scene_untracked() {
            s.scene = Some(scene.id.clone());
            s.file = self.scene_file.get_untracked();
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
        s.show_rerun = self.show_rerun.get_untracked();
        s
    }

    /// Writes the share state into the page's URL once a scene is shown: a new history entry for
    /// a new exploration step, else in place.
    pub fn write_url(&self) {
        if self.scene_untracked().is_none() {
            return;
        }
        let state = self.share_state();
        let fragment = state.to_fragment();
        let key = history_key(&state);
        // A new exploration step (another scene, models or query) once no drag is moving it
        // gets its own history entry; everything else (view, step, selection, a drag in
        // progress) replaces the current one.
        let push =
            !self.dragging.get_untracked() && self.history_key.with_value(|k| k.as_ref().is_some_and(|k| *k != key));
        if !self.dragging.get_untracked() {
            self.history_key.set_value(Some(key));
        }
        if let Some(w) = web_sys::window()
            && let Ok(history) = w.history()
        {
            let url = format!("#{fragment}");
            let _ = if push {
                history.push_state_with_url(&wasm_bindgen::JsValue::NULL, "", Some(&url))
            } else {
                history.replace_state_with_url(&wasm_bindgen::JsValue::NULL, "", Some(&url))
            };
        }
    }

    /// Play or pause; playing from the last step starts over.
    pub fn toggle_play(&self, last: usize) {
        if !self.playing.get_untracked() && self.step.get_untracked() >= last {
            self.step.set(0);
        }
        self.playing.update(|p| *p = !*p);
    }

    /// A key pressed on the page (outside a text field): space plays or pauses, the arrows step,
    /// F fits, ? toggles the help, Escape closes it. Returns whether the key was used for that
    /// (so the browser should not scroll).
    pub fn key(&self, key: &str) -> bool {
        let Some(scene) = self.scene_untracked() else {
            if key == "?" {
                self.show_help.update(|h| *h = !*h);
            }
            return false;
        };
        let last = scene.timing.num_steps.saturating_sub(1);
        match key {
            " " => {
                self.toggle_play(last);
                return true;
            }
            "ArrowRight" => {
                self.step.update(|s| *s = (*s + 1).min(last));
                return true;
            }
            "ArrowLeft" => {
                self.step.update(|s| *s = s.saturating_sub(1));
                return true;
            }
            "f" | "F" => self.fit_request.update(|n| *n += 1),
            "?" => self.show_help.update(|h| *h = !*h),
            "Escape" => self.show_help.set(false),
            _ => {}
        }
        false
    }

    /// A pointer drag starts on the map: `moves_query` when it moves a goal or a waypoint (the
    /// inference loop then waits for the pointer to rest).
    pub fn begin_drag(&self, moves_query: bool) {
        self.dragging.set(moves_query);
    }

    /// A goal or waypoint drag ended: the inference loop stops waiting for the pointer to rest
    /// and runs the released query at once.
    pub fn end_drag(&self) {
        self.released_ms.set_value(crate::perf::now_ms());
        self.dragging.set(false);
        if let Some(wake) = self.wake_inference.try_update_value(Option::take).flatten() {
            let _ = wake.call0(&wasm_bindgen::JsValue::NULL);
        }
    }

    /// A click on an agent on the map selects it; editing stops when the selection changes.
    pub fn click_agent(&self, agent: usize) {
        if self.selected_agent.get_untracked() != Some(agent) {
            self.editing.set(false);
        }
        self.selected_agent.set(Some(agent));
    }

    /// Ticks or unticks a model: at least one stays, at most two run (the oldest makes room).
    pub fn toggle_model(&self, id: String) {
        self.selected_models.update(|m| {
            if let Some(i) = m.iter().position(|x| *x == id) {
                if m.len() > 1 {
                    m.remove(i);
                }
            } else {
                m.push(id);
                if m.len() > 2 {
                    m.remove(0);
                }
            }
        });
    }

    /// The user picks the backend (`"webgpu"` or the CPU); WebGPU only when it started. The
    /// warm-up no longer switches it.
    pub fn choose_backend(&self, value: &str) {
        self.backend_chosen.set_value(true);
        let gpu = value == "webgpu" && self.gpu.get_untracked() == GpuStatus::Ready;
        self.backend.set(Some(if gpu { Backend::WebGpu } else { Backend::Cpu }));
    }

    /// The agent's next mode: predict → condition → remove → predict.
    pub fn cycle_mode(&self, agent: usize) {
        self.query.update(|q| {
            let next = q.mode(agent).next();
            q.set_mode(agent, next);
        });
    }

    pub fn clear_goal(&self, agent: usize) {
        self.query.update(|q| {
            q.goals.remove(&agent);
        });
    }

    /// Back to plain motion prediction, editing off.
    pub fn reset_query(&self) {
        self.query.set(Query::default());
        self.editing.set(false);
    }

    /// Selects future `k`, or unselects it when it is selected.
    pub fn toggle_future(&self, k: usize) {
        self.selected_future.update(|s| *s = if *s == Some(k) { None } else { Some(k) });
    }
}
