//! Reading and writing scene files and directories: `<id>.scene` (binary) or `<id>.json`, plus an
//! `index.json` listing the summaries of a directory.

use anyhow::Context;
use model::Scene;
use model::scene::SceneSummary;
use std::path::{Path, PathBuf};

use model::scene::{BINARY_FILE_EXTENSION, INDEX_FILE_NAME, is_scene_file_name};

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
    write_atomically(&dir.join(INDEX_FILE_NAME), &json)
}

fn write_atomically(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot move {} to {}", tmp.display(), path.display()))
}

/// The scene files of a directory, sorted by name.
pub fn scene_files_in(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).with_context(|| format!("cannot read directory {}", dir.display()))? {
        let path = entry?.path();
        if path.is_file() && path.file_name().and_then(|n| n.to_str()).is_some_and(is_scene_file_name) {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}
