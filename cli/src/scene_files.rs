//! Writing scene files and directories: `<id>.scene` (binary) or `<id>.json`, plus an
//! `index.json` listing the summaries of a directory (reading: `training::dataset`).

use scene::Scene;
use scene::SceneSummary;
use std::path::{Path, PathBuf};

use scene::{BINARY_FILE_EXTENSION, INDEX_FILE_NAME};
use training::checkpoint::write_atomically;

/// Encoding to write.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Encoding {
    Binary,
    Json,
}

/// Writes `scene` into `dir` atomically (temporary file, then rename) and returns its path.
pub fn write_scene(dir: &Path, scene: &Scene, encoding: Encoding) -> anyhow::Result<PathBuf> {
    let (bytes, ext) = match encoding {
        Encoding::Binary => (scene.to_binary(), BINARY_FILE_EXTENSION),
        Encoding::Json => (scene.to_json().into_bytes(), "json"),
    };
    let path = dir.join(format!("{}.{ext}", scene.id));
    write_atomically(&path, &bytes)?;
    Ok(path)
}

/// Writes the directory listing.
pub fn write_index(dir: &Path, summaries: &[SceneSummary]) -> anyhow::Result<()> {
    let json = serde_json::to_vec_pretty(&serde_json::json!({ "scenes": summaries }))?;
    Ok(write_atomically(&dir.join(INDEX_FILE_NAME), &json)?)
}
