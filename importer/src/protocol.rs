//! The messages between the page and the importer worker: postcard bytes in a `Uint8Array`
//! (the `msg` field of the posted object; a [`Request::List`] also carries the `File` itself in
//! its `file` field, since a `File` is not plain data).

use serde::{Deserialize, Serialize};

/// A message to the worker.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Request {
    /// List the scenarios of the `File` posted with this message; the page numbers its files.
    List { file: u32 },
    /// Import the scenario whose record starts at byte `offset` of file `file` (listed before).
    Pick { file: u32, offset: u64 },
}

/// One scenario of a file, as listed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    /// Byte offset of its record: what [`Request::Pick`] names.
    pub offset: u64,
    /// The id in the file (WOMD `scenario_id`).
    pub scenario_id: String,
    /// The id of the scene it imports as.
    pub scene_id: String,
}

/// A message from the worker.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Reply {
    /// The worker runs and reads messages.
    Ready,
    /// More scenarios of `file`, in file order (sent in batches while it is read).
    Listed { file: u32, entries: Vec<Entry> },
    /// A record of `file` that could not be listed, in the importer's words (file, byte offset,
    /// what is wrong); the listing goes on.
    Problem { file: u32, message: String },
    /// The listing of `file` ended: after `bytes` bytes, with `fatal` the reason when the rest of
    /// the file could not be read.
    Finished { file: u32, bytes: u64, fatal: Option<String> },
    /// The scene picked, encoded (`Scene::to_binary`).
    Scene { file: u32, offset: u64, bytes: Vec<u8> },
    /// The scenario picked could not be imported, in the importer's words.
    PickFailed { file: u32, offset: u64, message: String },
}

/// How a file's name says which importer reads it, or why none does.
pub fn format_of(name: &str) -> Result<&'static str, String> {
    if name.contains(".tfrecord") {
        Ok("womd")
    } else {
        Err(format!(
            "{name}: not a file the page can import (a WOMD Scenario TFRecord file, named *.tfrecord*; \
             Argoverse 2 and INTERACTION files still need `scene-transformer import`)"
        ))
    }
}

pub fn encode<T: Serialize>(value: &T) -> Vec<u8> {
    postcard::to_allocvec(value).expect("postcard encodes plain data")
}

pub fn decode<T: for<'de> Deserialize<'de>>(bytes: &[u8]) -> Result<T, String> {
    postcard::from_bytes(bytes).map_err(|e| format!("undecodable importer message: {e}"))
}
