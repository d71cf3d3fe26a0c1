//! The inference worker: the CPU forward pass off the page's thread, so that a drag or a
//! redraw never waits for it.
//!
//! The worker runs the page's own wasm module, so the model's code is downloaded and compiled
//! once: [`WorkerClient::start`] starts `inference_worker.js` (a module worker) and sends it the
//! URL of the page's wasm-bindgen JavaScript and [`wasm_bindgen::module`], the page's compiled
//! `WebAssembly.Module`; the script instantiates it, which runs the app's `main`, and `main` calls
//! [`serve`] where [`in_worker`] holds. The page talks to it through a [`WorkerClient`]. After
//! that one start message, both directions carry postcard bytes in a transferred `Uint8Array`:
//!
//! * page → worker: [`Request::Load`] (a model's weights file, once per model) and
//!   [`Request::Forward`] (the host-side [`SceneFeatures`] of one query);
//! * worker → page: [`Reply::Ready`] once started, [`Reply::Output`] per forward pass: the
//!   [`RawOutput`] of [`model::predict::forward_async`] with the time it took, or the error in
//!   words.
//!
//! Features and the forecast stay on the page (they are cheap and the page needs them for the
//! view); the worker only turns features into outputs. WebGPU stays on the page too: its kernels
//! already run in the GPU process and its read-back is awaited, never blocking. Both run the same
//! [`model::predict`] pipeline.

use crate::inference::InferenceError;
use burn::tensor::Device;
use model::SceneTransformer;
use model::config::ModelConfig;
use model::input::features::SceneFeatures;
use model::predict::{RawOutput, forward_async};
use serde::{Deserialize, Serialize};
use std::cell::{Cell, RefCell};
use std::collections::{HashMap, HashSet};
use std::rc::Rc;
use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;

/// How long the page waits for the worker to report that it runs (it instantiates the page's
/// module, already compiled, so it is quick; the margin is for a loaded machine).
pub const START_TIMEOUT_MS: u32 = 30_000;

/// The worker's script (`app/inference_worker.js`, copied by Trunk), relative to the page.
pub const WORKER_URL: &str = "./inference_worker.js";

/// Whether this code runs in a worker rather than on a page (a worker has no `window`).
pub fn in_worker() -> bool {
    web_sys::window().is_none()
}

/// The absolute URL of the page's wasm-bindgen JavaScript: Trunk's `<link rel="modulepreload">`
/// for the app's module, resolved against the page's address.
fn page_module_url() -> Result<String, String> {
    let window = web_sys::window().ok_or("no window")?;
    let document = window.document().ok_or("no document")?;
    let link = document
        .query_selector(r#"link[rel="modulepreload"][href$=".js"]"#)
        .ok()
        .flatten()
        .ok_or("the page names no module to share (no <link rel=\"modulepreload\"> from Trunk)")?;
    let href = link.get_attribute("href").ok_or("the module's <link> has no href")?;
    let base = window.location().href().map_err(|e| format!("{e:?}"))?;
    web_sys::Url::new_with_base(&href, &base).map(|u| u.href()).map_err(|e| format!("bad module URL {href:?}: {e:?}"))
}

/// `new Worker(url, { type: "module" })` (web-sys's `WorkerOptions` would need another feature,
/// which rebuilds the whole wasm dependency tree).
fn module_worker(url: &str) -> Result<web_sys::Worker, String> {
    let constructor = js_sys::Reflect::get(&js_sys::global(), &"Worker".into())
        .ok()
        .and_then(|c| c.dyn_into::<js_sys::Function>().ok())
        .ok_or("this browser has no Worker")?;
    let options = js_sys::Object::new();
    let _ = js_sys::Reflect::set(&options, &"type".into(), &"module".into());
    let worker = js_sys::Reflect::construct(&constructor, &js_sys::Array::of2(&url.into(), &options))
        .map_err(|e| format!("new Worker({url}) failed: {e:?}"))?;
    worker.dyn_into::<web_sys::Worker>().map_err(|_| "new Worker returned no Worker".into())
}

/// Whether the page should use the worker: yes, unless its address has `?worker=off` (the CPU
/// forward pass then runs on the page's thread, for comparison; `bench_app --page-thread`).
pub fn wanted() -> bool {
    let search = web_sys::window().and_then(|w| w.location().search().ok()).unwrap_or_default();
    !search.trim_start_matches('?').split('&').any(|kv| kv == "worker=off")
}

/// A message to the worker.
#[derive(Serialize, Deserialize)]
pub enum Request {
    /// A weights file (`model::artifact::weights`) under its model id.
    Load { model: String, weights: Vec<u8> },
    /// One forward pass of `model` on `features` (batch of one).
    Forward { id: u64, model: String, features: Box<SceneFeatures> },
}

/// A message from the worker.
#[derive(Serialize, Deserialize)]
pub enum Reply {
    /// The worker runs and reads messages.
    Ready,
    /// The answer to [`Request::Forward`] `id`: the outputs and the time of the forward pass and
    /// read-back inside the worker (ms).
    Output { id: u64, result: Result<(RawOutput, f64), String> },
}

fn now_ms() -> f64 {
    js_sys::Reflect::get(&js_sys::global(), &"performance".into())
        .ok()
        .and_then(|p| p.dyn_into::<web_sys::Performance>().ok())
        .map_or(0.0, |p| p.now())
}

/// One forward pass of `model` on `features` (a batch of one) on `device`, timed: the app's
/// one forward pass ([`model::predict::forward_async`]), in the worker and on the page alike.
pub async fn timed_forward(
    config: &ModelConfig,
    model: &SceneTransformer,
    features: &SceneFeatures,
    device: &Device,
) -> Result<(RawOutput, f64), String> {
    let start = now_ms();
    let raw = forward_async(model, config, std::slice::from_ref(features), device).await.map_err(|e| e.to_string())?;
    Ok((raw, now_ms() - start))
}

fn to_bytes<T: Serialize>(value: &T) -> js_sys::Uint8Array {
    let bytes = postcard::to_allocvec(value).expect("postcard encodes plain data");
    js_sys::Uint8Array::from(bytes.as_slice())
}

fn from_bytes<T: for<'de> Deserialize<'de>>(data: &JsValue) -> Result<T, String> {
    let array = data.dyn_ref::<js_sys::Uint8Array>().ok_or("the message is not a Uint8Array")?;
    postcard::from_bytes(&array.to_vec()).map_err(|e| format!("undecodable message: {e}"))
}

/// Posts `bytes`, transferring its buffer.
fn post(target: &JsValue, bytes: &js_sys::Uint8Array) -> Result<(), JsValue> {
    let transfer = js_sys::Array::of1(&bytes.buffer());
    let post = js_sys::Reflect::get(target, &"postMessage".into())?.dyn_into::<js_sys::Function>()?;
    post.call2(target, bytes, &transfer).map(|_| ())
}

/// The worker's side: loads models and answers forward passes until the page closes it.
pub fn serve() {
    console_error_panic_hook::set_once();
    let scope: JsValue = js_sys::global().into();
    let device = Device::flex();
    // Each model sent, or why its weights did not load (told to the forward passes that need it).
    type Models = HashMap<String, Result<Rc<(ModelConfig, SceneTransformer)>, String>>;
    let models: Rc<RefCell<Models>> = Rc::default();
    let reply_to = scope.clone();
    let on_message =
        Closure::<dyn FnMut(web_sys::MessageEvent)>::new(move |ev: web_sys::MessageEvent| {
            match from_bytes::<Request>(&ev.data()) {
                Ok(Request::Load { model, weights }) => {
                    let loaded = model::artifact::weights::from_bytes(&weights, &device)
                        .map(Rc::new)
                        .map_err(|e| format!("weights of {model}: {e}"));
                    models.borrow_mut().insert(model, loaded);
                }
                Ok(Request::Forward { id, model, features }) => {
                    let loaded = models.borrow().get(&model).cloned();
                    let (device, reply_to) = (device.clone(), reply_to.clone());
                    wasm_bindgen_futures::spawn_local(async move {
                        let result = match loaded {
                            Some(Ok(m)) => timed_forward(&m.0, &m.1, &features, &device).await,
                            Some(Err(why)) => Err(why),
                            None => Err(format!("the worker was sent no weights for {model}")),
                        };
                        let _ = post(&reply_to, &to_bytes(&Reply::Output { id, result }));
                    });
                }
                Err(e) => web_sys::console::error_1(&format!("inference worker: {e}").into()),
            }
        });
    let _ = js_sys::Reflect::set(&scope, &"onmessage".into(), on_message.as_ref());
    on_message.forget();
    let _ = post(&scope, &to_bytes(&Reply::Ready));
}

/// Where the worker stands, seen from the page.
#[derive(Clone, Debug, PartialEq)]
pub enum WorkerState {
    Starting,
    Ready,
    /// It could not start or it crashed: the page runs the CPU itself.
    Failed(String),
}

#[derive(Default)]
struct Shared {
    state: Option<WorkerState>,
    /// `resolve` of the promise each pending forward pass awaits, by request id.
    pending: HashMap<u64, js_sys::Function>,
    /// `resolve` of the promises waiting for the worker to start.
    waiting_ready: Vec<js_sys::Function>,
}

/// The worker's `onmessage` and `onerror` callbacks, kept alive as long as the client.
type Handlers = (Closure<dyn FnMut(web_sys::MessageEvent)>, Closure<dyn FnMut(web_sys::Event)>);

/// The page's handle on the worker; clones share it.
#[derive(Clone)]
pub struct WorkerClient {
    worker: web_sys::Worker,
    shared: Rc<RefCell<Shared>>,
    next_id: Rc<Cell<u64>>,
    loaded: Rc<RefCell<HashSet<String>>>,
    _handlers: Rc<Handlers>,
}

impl WorkerClient {
    /// Starts the worker script at `url` ([`WORKER_URL`]) and hands it the page's own module.
    pub fn start(url: &str) -> Result<WorkerClient, String> {
        let glue = page_module_url()?;
        let worker = module_worker(url)?;
        let shared = Rc::new(RefCell::new(Shared { state: Some(WorkerState::Starting), ..Shared::default() }));
        let on_message = {
            let shared = shared.clone();
            Closure::<dyn FnMut(web_sys::MessageEvent)>::new(move |ev: web_sys::MessageEvent| {
                let data = ev.data();
                let mut s = shared.borrow_mut();
                match from_bytes::<Reply>(&data) {
                    Ok(Reply::Ready) => {
                        s.state = Some(WorkerState::Ready);
                        for resolve in s.waiting_ready.drain(..) {
                            let _ = resolve.call0(&JsValue::NULL);
                        }
                    }
                    Ok(Reply::Output { id, .. }) => {
                        if let Some(resolve) = s.pending.remove(&id) {
                            let _ = resolve.call1(&JsValue::NULL, &data);
                        }
                    }
                    Err(e) => web_sys::console::error_1(&format!("inference worker reply: {e}").into()),
                }
            })
        };
        let on_error = {
            let shared = shared.clone();
            Closure::<dyn FnMut(web_sys::Event)>::new(move |ev: web_sys::Event| {
                let why = ev
                    .dyn_ref::<web_sys::ErrorEvent>()
                    .map(|e| e.message())
                    .filter(|m| !m.is_empty())
                    .unwrap_or_else(|| "the worker script did not load".into());
                let s = &mut *shared.borrow_mut();
                s.state = Some(WorkerState::Failed(why));
                // Everyone waiting learns it now (a forward pass in flight is lost with the worker).
                let waiting: Vec<js_sys::Function> =
                    s.waiting_ready.drain(..).chain(std::mem::take(&mut s.pending).into_values()).collect();
                for resolve in waiting {
                    let _ = resolve.call0(&JsValue::NULL);
                }
            })
        };
        worker.set_onmessage(Some(on_message.as_ref().unchecked_ref()));
        worker.set_onerror(Some(on_error.as_ref().unchecked_ref()));
        let start = js_sys::Object::new();
        let _ = js_sys::Reflect::set(&start, &"glue".into(), &glue.into());
        let _ = js_sys::Reflect::set(&start, &"module".into(), &wasm_bindgen::module());
        worker.post_message(&start).map_err(|e| format!("cannot send the module to the worker: {e:?}"))?;
        Ok(WorkerClient {
            worker,
            shared,
            next_id: Rc::new(Cell::new(0)),
            loaded: Rc::default(),
            _handlers: Rc::new((on_message, on_error)),
        })
    }

    pub fn state(&self) -> WorkerState {
        self.shared.borrow().state.clone().unwrap_or(WorkerState::Starting)
    }

    /// Waits until the worker has started or failed, at most [`START_TIMEOUT_MS`] from this
    /// wait: a worker whose wasm fails to instantiate rejects a promise inside the worker, which
    /// fires no `error` event on the page, so silence counts as a failure.
    pub async fn ready(&self) -> WorkerState {
        if self.state() == WorkerState::Starting {
            let shared = self.shared.clone();
            let promise = js_sys::Promise::new(&mut |resolve, _| {
                if let Some(w) = web_sys::window() {
                    let _ = w.set_timeout_with_callback_and_timeout_and_arguments_0(&resolve, START_TIMEOUT_MS as i32);
                }
                shared.borrow_mut().waiting_ready.push(resolve);
            });
            let _ = wasm_bindgen_futures::JsFuture::from(promise).await;
            let mut s = self.shared.borrow_mut();
            if s.state == Some(WorkerState::Starting) {
                s.state = Some(WorkerState::Failed(format!("it did not start within {} s", START_TIMEOUT_MS / 1000)));
            }
        }
        self.state()
    }

    fn send(&self, request: &Request) -> Result<(), InferenceError> {
        post(self.worker.as_ref(), &to_bytes(request)).map_err(|e| format!("postMessage to the worker: {e:?}"))
    }

    /// Runs `model` (whose weights file is `weights`) on `features` in the worker: its outputs
    /// and the time the worker took (ms).
    pub async fn forward(
        &self,
        model: &str,
        weights: &[u8],
        features: &SceneFeatures,
    ) -> Result<(RawOutput, f64), InferenceError> {
        if let WorkerState::Failed(why) = self.ready().await {
            return Err(format!("the inference worker failed: {why}"));
        }
        if !self.loaded.borrow().contains(model) {
            self.send(&Request::Load { model: model.to_string(), weights: weights.to_vec() })?;
            self.loaded.borrow_mut().insert(model.to_string());
        }
        let id = self.next_id.get();
        self.next_id.set(id + 1);
        let shared = self.shared.clone();
        let promise = js_sys::Promise::new(&mut |resolve, _| {
            shared.borrow_mut().pending.insert(id, resolve);
        });
        self.send(&Request::Forward { id, model: model.to_string(), features: Box::new(features.clone()) })?;
        let data = wasm_bindgen_futures::JsFuture::from(promise).await.map_err(|e| format!("{e:?}"))?;
        if data.is_null() || data.is_undefined() {
            return Err(format!("the inference worker failed: {:?}", self.state()));
        }
        match from_bytes::<Reply>(&data)? {
            Reply::Output { result, .. } => result,
            Reply::Ready => Err("the worker answered a forward pass with Ready".into()),
        }
    }

    /// Forgets the models sent so far (new weights under the same id are sent again).
    pub fn forget(&self, model: &str) {
        self.loaded.borrow_mut().remove(model);
    }
}
