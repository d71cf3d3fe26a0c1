//! The page's side of the importer worker (`importer/`, a wasm module of its own that a first
//! visit never downloads): [`ImportClient::start`] starts it when the first dataset file is
//! opened; files go to it as `File`s (never read on the page), each with the map it needs
//! ([`pair_files`]); scenarios come back as they are
//! listed, and the one picked comes back as a binary scene.

use importer::protocol::{Reply, Request, encode};
use std::cell::RefCell;
use std::rc::Rc;
use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;

/// Where Trunk puts the importer worker's loader shim, relative to the page.
pub const IMPORTER_URL: &str = "./importer_loader.js";

pub use importer::protocol::{Entry, pair_files};

/// One dataset file opened on the page, as its listing stands.
#[derive(Clone, Debug, PartialEq)]
pub struct ImportedFile {
    /// The page's number for it (what the worker's replies name).
    pub id: u32,
    pub name: String,
    /// Its scenarios in file order, as listed so far.
    pub entries: Vec<Entry>,
    /// Records that could not be listed, in the importer's words (file, byte offset, why).
    pub problems: Vec<String>,
    /// `None` while listing; then `Ok(bytes read)` or `Err(why the rest could not be read)`.
    pub finished: Option<Result<u64, String>>,
}

/// The importer worker, from the page.
pub struct ImportClient {
    worker: web_sys::Worker,
    /// Messages posted before the worker said it reads them (a message that arrives before its
    /// module has set `onmessage` is lost), sent on its [`Reply::Ready`].
    queue: Rc<RefCell<Option<Vec<JsValue>>>>,
    _on_message: Closure<dyn FnMut(web_sys::MessageEvent)>,
    _on_error: Closure<dyn FnMut(web_sys::Event)>,
}

impl ImportClient {
    /// Starts the worker; `on_reply` gets each reply, `on_error` a failure of the worker itself.
    pub fn start(
        mut on_reply: impl FnMut(Reply) + 'static,
        mut on_error: impl FnMut(String) + 'static,
    ) -> Result<ImportClient, String> {
        let worker = web_sys::Worker::new(IMPORTER_URL)
            .map_err(|e| format!("cannot start the importer ({IMPORTER_URL}): {e:?}"))?;
        let queue: Rc<RefCell<Option<Vec<JsValue>>>> = Rc::new(RefCell::new(Some(Vec::new())));
        let (flush, target) = (queue.clone(), worker.clone());
        let on_message = Closure::<dyn FnMut(web_sys::MessageEvent)>::new(move |ev: web_sys::MessageEvent| {
            let bytes = ev.data().dyn_into::<js_sys::Uint8Array>().map(|a| a.to_vec());
            match bytes
                .map_err(|_| "not a Uint8Array".to_string())
                .and_then(|b| importer::protocol::decode::<Reply>(&b))
            {
                Ok(Reply::Ready) => {
                    for message in flush.borrow_mut().take().unwrap_or_default() {
                        let _ = target.post_message(&message);
                    }
                }
                Ok(reply) => on_reply(reply),
                Err(e) => web_sys::console::error_1(&format!("importer reply: {e}").into()),
            }
        });
        let on_error = Closure::<dyn FnMut(web_sys::Event)>::new(move |ev: web_sys::Event| {
            let why = ev
                .dyn_ref::<web_sys::ErrorEvent>()
                .map(|e| e.message())
                .filter(|m| !m.is_empty())
                .unwrap_or_else(|| "the importer's script did not load".into());
            on_error(format!("the importer failed: {why}"));
        });
        worker.set_onmessage(Some(on_message.as_ref().unchecked_ref()));
        worker.set_onerror(Some(on_error.as_ref().unchecked_ref()));
        Ok(ImportClient { worker, queue, _on_message: on_message, _on_error: on_error })
    }

    fn send(
        &self,
        request: &Request,
        file: Option<&web_sys::File>,
        companion: Option<&web_sys::File>,
    ) -> Result<(), String> {
        let message = js_sys::Object::new();
        let bytes = js_sys::Uint8Array::from(encode(request).as_slice());
        let _ = js_sys::Reflect::set(&message, &"msg".into(), &bytes);
        if let Some(f) = file {
            let _ = js_sys::Reflect::set(&message, &"file".into(), f);
        }
        if let Some(f) = companion {
            let _ = js_sys::Reflect::set(&message, &"companion".into(), f);
        }
        if let Some(waiting) = self.queue.borrow_mut().as_mut() {
            waiting.push(message.into());
            return Ok(());
        }
        self.worker.post_message(&message).map_err(|e| format!("cannot reach the importer: {e:?}"))
    }

    /// Lists `file` (with the map it needs, if any) under the page's number `id`.
    pub fn list(&self, id: u32, file: &web_sys::File, companion: Option<&web_sys::File>) -> Result<(), String> {
        self.send(&Request::List { file: id }, Some(file), companion)
    }

    /// Imports the scenario at `offset` of file `id`.
    pub fn pick(&self, id: u32, offset: u64) -> Result<(), String> {
        self.send(&Request::Pick { file: id, offset }, None, None)
    }
}
