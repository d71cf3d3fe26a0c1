//! The inference service: loads weights onto a burn device (WebGPU through burn-wgpu when the
//! browser gives an adapter, else burn-flex on the CPU) and answers a [`Query`] on a scene with the
//! model's futures, their scores, the overlap and the metrics against the ground truth.
//!
//! On the CPU the forward pass runs in the inference worker ([`crate::worker`]) when the service
//! was made [`InferenceService::with_worker`] and the worker started; otherwise (the browser tests,
//! a worker that failed) on the page's thread, where it blocks the page for its duration. On
//! WebGPU the kernels run in the GPU process and the read-back is awaited. Features and the
//! forecast are computed on the page either way. Every step is [`model::predict`]'s (features,
//! [`model::predict::forward_async`], [`Prediction::from_output`]): the app has no pipeline of its
//! own. [`crate::scheduler`] throttles runs so at most one is in flight and only the latest query
//! waits.

use crate::perf::{now_ms, span};
use crate::query::{Query, build};
use crate::worker::{WorkerClient, WorkerState, timed_forward};
use burn::tensor::Device;
use model::SceneTransformer;
use model::artifact::report::Futures;
use model::config::ModelConfig;
use model::input::frame::SceneFrame;
use model::nn::loss::LossFormulation;
use model::output::forecast::{AgentTruth, Forecast};
use model::output::metrics::{Horizon, MissCriterion, agent_metrics, scene_metrics};
use model::output::overlap::inter_prediction_overlaps;
use model::predict::Prediction;
use scene::{Scene, Stride};
use std::cell::RefCell;
use std::collections::HashMap;
use std::rc::Rc;
use wasm_bindgen::JsCast;
use wasm_bindgen_futures::JsFuture;

/// Where the model runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Backend {
    /// burn-wgpu on WebGPU.
    WebGpu,
    /// burn's flex backend on the CPU (in the inference worker when it runs).
    Cpu,
}

impl Backend {
    pub fn label(self) -> &'static str {
        match self {
            Backend::WebGpu => "WebGPU",
            Backend::Cpu => "CPU",
        }
    }
}

/// Whether WebGPU could be started.
#[derive(Clone, Debug, PartialEq)]
pub enum GpuStatus {
    NotTried,
    Ready,
    Unavailable(String),
}

/// Where one forward pass runs.
enum Runner {
    Worker(WorkerClient),
    /// On the page's thread, with the model loaded on the backend's device.
    Here(Rc<Loaded>),
}

/// A model loaded on one device.
struct Loaded {
    config: ModelConfig,
    model: SceneTransformer,
}

#[derive(Default)]
struct Inner {
    gpu: Option<Device>,
    gpu_status: Option<GpuStatus>,
    cpu: Option<Device>,
    weights: HashMap<String, Rc<Vec<u8>>>,
    loaded: HashMap<(String, Backend), Rc<Loaded>>,
    worker: Option<WorkerClient>,
    /// Why the worker is not used, once it failed to start.
    worker_failed: Option<String>,
}

/// The service; clones share the same devices and models.
#[derive(Clone, Default)]
pub struct InferenceService {
    inner: Rc<RefCell<Inner>>,
}

/// One model's answer to one query, in the scene frame of its features.
#[derive(Clone, Debug)]
pub struct ModelPrediction {
    pub model: String,
    pub loss: LossFormulation,
    pub backend: Backend,
    /// Query → futures on the host: features, forward, read-back, forecast (ms).
    pub ms: f64,
    /// Where the forward pass ran: in the inference worker, or on the page's thread.
    pub in_worker: bool,
    /// The forward pass and read-back alone, where they ran (ms).
    pub forward_ms: f64,
    /// How the model's steps line up with the scene's.
    pub stride: Stride,
    /// The scene frame of the futures ([`SceneFrame::to_world`] converts them).
    pub frame: SceneFrame,
    /// The futures as this model scores them: joint futures for a joint model, per-agent
    /// marginal futures for a marginal model.
    pub forecast: Forecast,
    /// The same futures as joint scene futures (marginal-as-joint for a marginal model).
    pub as_joint: Forecast,
    /// The futures with each agent's own marginal scores (either model has both heads).
    pub marginal: Forecast,
    pub truths: Vec<AgentTruth>,
    /// Per agent of `forecast`: its box overlaps another's on the most likely futures.
    pub overlaps: Vec<bool>,
    pub metrics: PredictionMetrics,
    /// Scene agent indices the model kept (its agent slots).
    pub slots: Vec<usize>,
    /// Read from an evaluation report (`eval --report`), not computed here.
    pub stored: bool,
}

/// Metrics of one prediction against the recorded future of the predicted agents, over the
/// model's whole horizon (distance in metres).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PredictionMetrics {
    /// Mean over agents of the per-agent minimum over futures.
    pub min_ade: Option<f32>,
    pub min_fde: Option<f32>,
    /// Minimum over joint futures of the mean over agents.
    pub min_sade: Option<f32>,
    /// Share of agents whose most likely future overlaps another's.
    pub overlap_rate: Option<f32>,
}

/// Why a prediction failed, in words.
pub type InferenceError = String;

/// Lets the browser handle pending input and paint before a blocking step.
pub async fn yield_now() {
    let promise = js_sys::Promise::new(&mut |resolve, _| {
        if let Some(w) = web_sys::window() {
            let _ = w.set_timeout_with_callback_and_timeout_and_arguments_0(&resolve, 0);
        }
    });
    let _ = JsFuture::from(promise).await;
}

/// Whether `navigator.gpu` gives an adapter; the reason in words when it does not.
pub async fn probe_webgpu() -> Result<(), String> {
    let navigator = web_sys::window().ok_or("no window")?.navigator();
    let gpu = js_sys::Reflect::get(&navigator, &"gpu".into()).map_err(|_| "navigator is not an object")?;
    if gpu.is_undefined() || gpu.is_null() {
        return Err("this browser has no WebGPU (navigator.gpu is missing)".into());
    }
    let request = js_sys::Reflect::get(&gpu, &"requestAdapter".into())
        .ok()
        .and_then(|f| f.dyn_into::<js_sys::Function>().ok())
        .ok_or("navigator.gpu.requestAdapter is not a function")?;
    let promise = request.call0(&gpu).map_err(|e| format!("requestAdapter threw: {e:?}"))?;
    let adapter =
        JsFuture::from(js_sys::Promise::from(promise)).await.map_err(|e| format!("requestAdapter failed: {e:?}"))?;
    if adapter.is_null() || adapter.is_undefined() {
        return Err("WebGPU gave no adapter (navigator.gpu.requestAdapter() returned null)".into());
    }
    Ok(())
}

thread_local! {
    /// The page's one WebGPU device: burn-wgpu registers one per page and refuses a second.
    static WEBGPU: RefCell<Option<Result<Device, String>>> = const { RefCell::new(None) };
}

/// The page's WebGPU device, started on first use (later calls give the first answer).
pub async fn webgpu_device() -> Result<Device, String> {
    if let Some(answer) = WEBGPU.with(|g| g.borrow().clone()) {
        return answer;
    }
    let answer = match probe_webgpu().await {
        Err(reason) => Err(reason),
        Ok(()) => Device::wgpu_options().init_async().await.map_err(|e| format!("burn-wgpu could not start: {e:?}")),
    };
    WEBGPU.with(|g| *g.borrow_mut() = Some(answer.clone()));
    answer
}

impl InferenceService {
    /// A service that runs everything on the page's thread.
    pub fn new() -> InferenceService {
        InferenceService::default()
    }

    /// A service whose CPU forward passes run in the inference worker whose script is at `url`
    /// (it runs the page's own module: [`crate::worker`]); where it cannot start, on the page's
    /// thread.
    pub fn with_worker(url: &str) -> InferenceService {
        let service = InferenceService::default();
        match WorkerClient::start(url) {
            Ok(w) => service.inner.borrow_mut().worker = Some(w),
            Err(e) => service.inner.borrow_mut().worker_failed = Some(e),
        }
        service
    }

    /// Where CPU forward passes run: `Ok(true)` in the worker, `Ok(false)` on the page by design,
    /// `Err(why)` on the page because the worker failed.
    pub fn cpu_in_worker(&self) -> Result<bool, String> {
        let inner = self.inner.borrow();
        if let Some(why) = &inner.worker_failed {
            return Err(why.clone());
        }
        match inner.worker.as_ref().map(WorkerClient::state) {
            None => Ok(false),
            Some(WorkerState::Failed(why)) => Err(why),
            Some(_) => Ok(true),
        }
    }

    /// Starts WebGPU once (later calls return the first answer).
    pub async fn init_webgpu(&self) -> GpuStatus {
        if let Some(status) = self.inner.borrow().gpu_status.clone() {
            return status;
        }
        let status = match webgpu_device().await {
            Ok(device) => {
                self.inner.borrow_mut().gpu = Some(device);
                GpuStatus::Ready
            }
            Err(reason) => GpuStatus::Unavailable(reason),
        };
        self.inner.borrow_mut().gpu_status = Some(status.clone());
        status
    }

    pub fn gpu_status(&self) -> GpuStatus {
        self.inner.borrow().gpu_status.clone().unwrap_or(GpuStatus::NotTried)
    }

    fn device(&self, backend: Backend) -> Result<Device, InferenceError> {
        let mut inner = self.inner.borrow_mut();
        match backend {
            Backend::WebGpu => inner.gpu.clone().ok_or_else(|| "WebGPU is not available".to_string()),
            Backend::Cpu => {
                let d = inner.cpu.get_or_insert_with(Device::flex).clone();
                Ok(d)
            }
        }
    }

    /// Registers the bytes of a weights file under `model` (checked when first loaded).
    pub fn add_weights(&self, model: &str, bytes: Vec<u8>) {
        let mut inner = self.inner.borrow_mut();
        inner.weights.insert(model.to_string(), Rc::new(bytes));
        inner.loaded.retain(|(m, _), _| m != model);
        if let Some(w) = &inner.worker {
            w.forget(model);
        }
    }

    pub fn has_weights(&self, model: &str) -> bool {
        self.inner.borrow().weights.contains_key(model)
    }

    /// The configuration in a model's weights header.
    pub fn config(&self, model: &str) -> Option<ModelConfig> {
        let bytes = self.inner.borrow().weights.get(model).cloned()?;
        model::artifact::weights::read_header(&bytes).ok().map(|h| h.config)
    }

    /// The configuration in `model`'s weights header, or why it cannot be read.
    fn header_config(&self, model: &str) -> Result<ModelConfig, InferenceError> {
        let bytes =
            self.inner.borrow().weights.get(model).cloned().ok_or_else(|| format!("weights of {model} not loaded"))?;
        model::artifact::weights::read_header(&bytes).map(|h| h.config).map_err(|e| format!("weights of {model}: {e}"))
    }

    fn loaded(&self, model: &str, backend: Backend) -> Result<Rc<Loaded>, InferenceError> {
        if let Some(l) = self.inner.borrow().loaded.get(&(model.to_string(), backend)) {
            return Ok(l.clone());
        }
        let bytes =
            self.inner.borrow().weights.get(model).cloned().ok_or_else(|| format!("weights of {model} not loaded"))?;
        let device = self.device(backend)?;
        let (config, net) =
            model::artifact::weights::from_bytes(&bytes, &device).map_err(|e| format!("weights of {model}: {e}"))?;
        let loaded = Rc::new(Loaded { config, model: net });
        self.inner.borrow_mut().loaded.insert((model.to_string(), backend), loaded.clone());
        Ok(loaded)
    }

    /// Runs `model` on `query` over `scene` (the original scene) on `backend`, for the agents
    /// `agents` (scene indices; those the model dropped or the query removed are left out).
    pub async fn predict(
        &self,
        model: &str,
        loss: LossFormulation,
        backend: Backend,
        scene: &Scene,
        query: &Query,
        agents: &[usize],
    ) -> Result<ModelPrediction, InferenceError> {
        // A forward pass on the page blocks it: let it handle input and paint first. One in the
        // worker does not: it starts at once, while the page redraws.
        if !(backend == Backend::Cpu && self.cpu_in_worker() == Ok(true)) {
            yield_now().await;
        }
        let start = now_ms();
        // In the worker the page needs the configuration only (the worker loads the weights).
        let runner = match backend {
            Backend::Cpu => self.usable_worker().await.map(Runner::Worker),
            Backend::WebGpu => None,
        };
        let runner = match runner {
            Some(r) => r,
            None => Runner::Here(self.loaded(model, backend)?),
        };
        let config = match &runner {
            Runner::Worker(_) => self.header_config(model)?,
            Runner::Here(l) => l.config.clone(),
        };
        let features_span = span("st:predict:features");
        let (prepared, mask) = build(scene, &config, query);
        let features = model::predict::features(&config, &prepared, &mask).map_err(|e| e.to_string())?;
        drop(features_span);
        let forward_span = span("st:predict:forward");
        let in_worker = matches!(runner, Runner::Worker(_));
        let (raw, forward_ms) = match runner {
            Runner::Worker(w) => {
                let bytes = self.inner.borrow().weights.get(model).cloned().ok_or("weights not loaded")?;
                w.forward(model, &bytes, &features).await?
            }
            Runner::Here(l) => timed_forward(&l.config, &l.model, &features, &self.device(backend)?).await?,
        };
        drop(forward_span);
        let _assemble_span = span("st:predict:assemble");
        let removed = query.removed();
        let shown: Vec<usize> = agents.iter().copied().filter(|a| !removed.contains(a)).collect();
        let Prediction { features, joint, marginal } =
            Prediction::from_output(&raw, 0, features, prepared.timing.current_step, &shown);
        let futures = Futures { frame: features.frame, slots: features.agent_indices, joint, marginal };
        let prediction = assemble(model, loss, backend, &config, &prepared, scene, futures);
        Ok(ModelPrediction { ms: now_ms() - start, in_worker, forward_ms, ..prediction })
    }

    /// The worker, once it has started; `None` (and the reason kept) when it failed.
    async fn usable_worker(&self) -> Option<WorkerClient> {
        let worker = self.inner.borrow().worker.clone()?;
        match worker.ready().await {
            WorkerState::Failed(why) => {
                let mut inner = self.inner.borrow_mut();
                inner.worker = None;
                inner.worker_failed = Some(why);
                None
            }
            _ => Some(worker),
        }
    }
}

/// The stored futures of an evaluation report's scene as a prediction of model `model` (the
/// report's model, named so), drawn like a live one: nothing is run.
pub fn from_report(
    model: &str,
    loss: LossFormulation,
    config: &ModelConfig,
    scene: &Scene,
    futures: Futures,
) -> ModelPrediction {
    let prepared = config.prepare(scene);
    let prediction = assemble(model, loss, Backend::Cpu, config, &prepared, scene, futures);
    ModelPrediction { stored: true, ..prediction }
}

/// The forecast, overlap and metrics of one model output. Ground truth comes from the original
/// scene (prepared the same way), not from an edited future.
fn assemble(
    model: &str,
    loss: LossFormulation,
    backend: Backend,
    config: &ModelConfig,
    prepared: &Scene,
    original: &Scene,
    futures: Futures,
) -> ModelPrediction {
    let Futures { frame, slots, joint, marginal } = futures;
    let (forecast, as_joint) = if loss == LossFormulation::Joint {
        (joint.clone(), joint)
    } else {
        let as_joint = marginal.marginal_as_joint(marginal.num_futures());
        (marginal.clone(), as_joint)
    };
    let truth_scene = config.prepare(original);
    let truths: Vec<AgentTruth> =
        forecast.agents.iter().map(|a| AgentTruth::from_scene(&truth_scene, a.agent, &frame)).collect();
    let overlaps = inter_prediction_overlaps(&forecast, &truths);
    let metrics = metrics(&forecast, &as_joint, &truths, prepared, &overlaps);
    ModelPrediction {
        model: model.to_string(),
        loss,
        backend,
        ms: 0.0,
        in_worker: false,
        forward_ms: 0.0,
        stride: config.input.stride(original),
        frame,
        forecast,
        as_joint,
        marginal,
        truths,
        overlaps,
        metrics,
        slots,
        stored: false,
    }
}

fn metrics(
    forecast: &Forecast,
    as_joint: &Forecast,
    truths: &[AgentTruth],
    prepared: &Scene,
    overlaps: &[bool],
) -> PredictionMetrics {
    let future_steps = prepared.timing.num_steps - prepared.timing.current_step - 1;
    if future_steps == 0 {
        return PredictionMetrics::default();
    }
    let horizon = Horizon { seconds: future_steps as f32 * prepared.timing.dt, steps: future_steps };
    let criterion = MissCriterion::Waymo;
    let per_agent: Vec<_> = forecast
        .agents
        .iter()
        .filter_map(|a| truths.iter().find(|t| t.agent == a.agent).map(|t| agent_metrics(a, t, horizon, criterion)))
        .collect();
    let mean = |v: Vec<f32>| (!v.is_empty()).then(|| v.iter().sum::<f32>() / v.len() as f32);
    PredictionMetrics {
        min_ade: mean(per_agent.iter().filter_map(|m| m.min_ade()).collect()),
        min_fde: mean(per_agent.iter().filter_map(|m| m.min_fde()).collect()),
        min_sade: scene_metrics(as_joint, truths, horizon, criterion).map(|m| m.min_sade),
        overlap_rate: (!overlaps.is_empty())
            .then(|| overlaps.iter().filter(|o| **o).count() as f32 / overlaps.len() as f32),
    }
}
