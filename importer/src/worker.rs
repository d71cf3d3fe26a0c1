//! The worker's side: lists the files the page posts, a slice of records at a time (so that a
//! pick waits for at most one slice of a long listing), and imports the scenarios picked.

use crate::blob::BlobReader;
use crate::protocol::{Entry, FileKind, Reply, Request, decode, encode, kind_of};
use data::import::womd_scenario::{ListItem, Listing, listing, scene_at_offset};
use data::import::{ImportError, ImportOptions, Notes, av2, interaction};
use std::cell::RefCell;
use std::collections::HashMap;
use std::io::{BufReader, Read};
use std::path::PathBuf;
use std::rc::Rc;
use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;

/// Records listed per slice before the worker looks at its messages again.
const RECORDS_PER_SLICE: usize = 64;
/// Bytes read per slice at most (a slice also ends after this many bytes).
const BYTES_PER_SLICE: u64 = 32 << 20;
/// Read-ahead of the file reader.
const READ_AHEAD: usize = 1 << 20;

/// One file the page posted.
struct Opened {
    blob: web_sys::File,
    path: PathBuf,
    /// Where its listing stands (TFRecord); `None` once finished.
    listing: Option<Listing<BufReader<BlobReader>>>,
    /// The scenes of a file read whole (INTERACTION, AV2), encoded; picked by index.
    scenes: Vec<Vec<u8>>,
}

#[derive(Default)]
struct State {
    files: HashMap<u32, Opened>,
}

fn post(reply: &Reply) {
    let bytes = js_sys::Uint8Array::from(encode(reply).as_slice());
    let scope = js_sys::global();
    let transfer = js_sys::Array::of1(&bytes.buffer());
    if let Some(post) =
        js_sys::Reflect::get(&scope, &"postMessage".into()).ok().and_then(|p| p.dyn_into::<js_sys::Function>().ok())
    {
        let _ = post.call2(&scope, &bytes, &transfer);
    }
}

/// Runs `f` again after the worker has read its messages (a zero timeout).
fn later(f: impl FnOnce() + 'static) {
    let callback = Closure::once_into_js(f);
    let scope = js_sys::global();
    if let Some(set_timeout) =
        js_sys::Reflect::get(&scope, &"setTimeout".into()).ok().and_then(|p| p.dyn_into::<js_sys::Function>().ok())
    {
        let _ = set_timeout.call2(&scope, &callback, &JsValue::from(0));
    }
}

/// Lists one slice of file `id`, then schedules the next slice, until the listing ends.
fn list_slice(state: Rc<RefCell<State>>, id: u32) {
    let mut entries = Vec::new();
    let finished = {
        let mut s = state.borrow_mut();
        let Some(opened) = s.files.get_mut(&id) else { return };
        let Some(list) = opened.listing.as_mut() else { return };
        let start = list_position(list);
        let mut finished = None;
        while entries.len() < RECORDS_PER_SLICE && list_position(list) - start < BYTES_PER_SLICE {
            match list.next() {
                Some(ListItem::Scenario(l)) => entries.push(Entry {
                    label: format!("WOMD scenario at byte {}", l.offset),
                    offset: l.offset,
                    scenario_id: l.scenario_id,
                    scene_id: l.scene_id,
                }),
                Some(ListItem::Problem(e)) => post(&Reply::Problem { file: id, message: e.to_string() }),
                Some(ListItem::Fatal(e)) => {
                    finished = Some(Some(e.to_string()));
                    break;
                }
                None => {
                    finished = Some(None);
                    break;
                }
            }
        }
        if !entries.is_empty() {
            post(&Reply::Listed { file: id, entries: std::mem::take(&mut entries) });
        }
        if finished.is_some() {
            let bytes = list_position(list);
            opened.listing = None;
            finished.map(|fatal| (bytes, fatal))
        } else {
            None
        }
    };
    match finished {
        Some((bytes, fatal)) => post(&Reply::Finished { file: id, bytes, fatal }),
        None => later(move || list_slice(state, id)),
    }
}

/// Bytes the listing has taken from its file (the read-ahead included).
fn list_position(list: &Listing<BufReader<BlobReader>>) -> u64 {
    list.get_ref().get_ref().position()
}

fn handle(state: &Rc<RefCell<State>>, event: web_sys::MessageEvent) -> Result<(), String> {
    let data = event.data();
    let msg = js_sys::Reflect::get(&data, &"msg".into()).map_err(|_| "a message without msg")?;
    let msg = msg.dyn_into::<js_sys::Uint8Array>().map_err(|_| "msg is not a Uint8Array")?;
    match decode::<Request>(&msg.to_vec())? {
        Request::List { file } => {
            let blob = posted_file(&data, "file").ok_or("a List request without its File")?;
            let companion = posted_file(&data, "companion");
            let path = PathBuf::from(blob.name());
            let kind = match kind_of(&blob.name()) {
                Ok(kind) => kind,
                Err(why) => {
                    post(&Reply::Finished { file, bytes: 0, fatal: Some(why) });
                    return Ok(());
                }
            };
            if kind == FileKind::Womd {
                let reader = BlobReader::new(blob.clone().into(), 0)?;
                let list = listing(BufReader::with_capacity(READ_AHEAD, reader), &path);
                state.borrow_mut().files.insert(file, Opened { blob, path, listing: Some(list), scenes: Vec::new() });
                list_slice(state.clone(), file);
            } else {
                let (entries, scenes, fatal) = match read_whole(kind, &blob, companion.as_ref(), file) {
                    Ok((entries, scenes)) => (entries, scenes, None),
                    Err(why) => (Vec::new(), Vec::new(), Some(why)),
                };
                let bytes = blob.size() as u64 + companion.as_ref().map_or(0, |c| c.size() as u64);
                state.borrow_mut().files.insert(file, Opened { blob, path, listing: None, scenes });
                for batch in entries.chunks(RECORDS_PER_SLICE) {
                    post(&Reply::Listed { file, entries: batch.to_vec() });
                }
                post(&Reply::Finished { file, bytes, fatal });
            }
        }
        Request::Pick { file, offset } => {
            let stored = state.borrow().files.get(&file).and_then(|o| o.scenes.get(offset as usize).cloned());
            if let Some(bytes) = stored {
                post(&Reply::Scene { file, offset, bytes });
                return Ok(());
            }
            let (blob, path) = match state.borrow().files.get(&file) {
                Some(o) => (o.blob.clone(), o.path.clone()),
                None => return Err(format!("a pick in file {file}, which was never listed")),
            };
            let reader = BufReader::with_capacity(READ_AHEAD, BlobReader::new(blob.into(), offset)?);
            let mut notes = Notes::default();
            match scene_at_offset(reader, &path, offset, &ImportOptions::default(), &mut notes) {
                Ok(scene) => post(&Reply::Scene { file, offset, bytes: scene.to_binary() }),
                Err(e) => post(&Reply::PickFailed { file, offset, message: e.to_string() }),
            }
        }
    }
    Ok(())
}

fn posted_file(data: &JsValue, field: &str) -> Option<web_sys::File> {
    js_sys::Reflect::get(data, &field.into()).ok().and_then(|f| f.dyn_into::<web_sys::File>().ok())
}

/// The bytes of a whole file.
fn read_all(file: &web_sys::File) -> Result<Vec<u8>, String> {
    let mut bytes = Vec::with_capacity(file.size() as usize);
    BlobReader::new(file.clone().into(), 0)?.read_to_end(&mut bytes).map_err(|e| format!("{}: {e}", file.name()))?;
    Ok(bytes)
}

/// Imports a file read whole (an INTERACTION recording with its map, an AV2 scenario with its
/// map archive): its entries and encoded scenes; scenes that failed become problems posted now.
fn read_whole(
    kind: FileKind,
    main: &web_sys::File,
    companion: Option<&web_sys::File>,
    file: u32,
) -> Result<(Vec<Entry>, Vec<Vec<u8>>), String> {
    let companion = companion.ok_or_else(|| format!("{}: opened without the map it needs", main.name()))?;
    let (path, map_path) = (PathBuf::from(main.name()), PathBuf::from(companion.name()));
    let (bytes, map) = (read_all(main)?, read_all(companion)?);
    let options = ImportOptions::default();
    let mut notes = Notes::default();
    let mut scenes = Vec::new();
    match kind {
        FileKind::Interaction => {
            let location = map_path.file_stem().and_then(|s| s.to_str()).unwrap_or("map").to_string();
            let mut sink = |r: Result<scene::Scene, ImportError>| {
                match r {
                    Ok(scene) => scenes.push(scene),
                    Err(e) => post(&Reply::Problem { file, message: e.to_string() }),
                }
                Ok(())
            };
            interaction::import_from(&path, &bytes, &location, &map_path, &map, &options, &mut notes, &mut sink)
                .map_err(|e| e.to_string())?;
        }
        FileKind::Av2 => scenes
            .push(av2::import_from(&path, bytes, &map_path, &map, &options, &mut notes).map_err(|e| e.to_string())?),
        other => return Err(format!("{}: {other:?} files are read through their recording", main.name())),
    }
    let entries = scenes
        .iter()
        .enumerate()
        .map(|(i, scene)| {
            let label = match kind {
                FileKind::Interaction => format!(
                    "INTERACTION {} window from frame {}",
                    scene.metadata.split.as_deref().unwrap_or("?"),
                    scene.metadata.extra.get("first_frame").map_or("?", String::as_str)
                ),
                _ => "Argoverse 2 scenario".to_string(),
            };
            Entry { offset: i as u64, scenario_id: scene.id.clone(), scene_id: scene.id.clone(), label }
        })
        .collect();
    Ok((entries, scenes.iter().map(scene::Scene::to_binary).collect()))
}

/// The worker's side: answers the page's requests until the page closes it.
pub fn serve() {
    console_error_panic_hook::set_once();
    let state: Rc<RefCell<State>> = Rc::default();
    let on_message = Closure::<dyn FnMut(web_sys::MessageEvent)>::new(move |event: web_sys::MessageEvent| {
        if let Err(e) = handle(&state, event) {
            web_sys::console::error_1(&format!("importer worker: {e}").into());
        }
    });
    let scope = js_sys::global();
    let _ = js_sys::Reflect::set(&scope, &"onmessage".into(), on_message.as_ref());
    on_message.forget();
    post(&Reply::Ready);
}
