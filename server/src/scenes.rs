//! [`SceneStore`]: every scene the server serves, decoded and validated once at start-up: the
//! defaults embedded in the binary (`static/scenes`) and every `--scenes DIR` (a generator's or
//! an importer's output: `.scene`/`.json` files beside an `index.json`, which is not a scene).

use crate::source::sha256_hex;
pub use crate::source::{Origin, Rejected};
use axum::body::Bytes;
use include_dir::{Dir, include_dir};
use scene::SceneSummary;
use scene::{Scene, SceneSource};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The default scenes, embedded at build time.
static DEFAULT_SCENES: Dir<'_> = include_dir!("$CARGO_MANIFEST_DIR/../static/scenes");

/// One served scene: its listing entry and both encodings' inputs.
#[derive(Debug)]
pub struct SceneEntry {
    pub summary: SceneSummary,
    pub origin: Origin,
    pub scene: Scene,
    /// The binary encoding, served as is.
    pub binary: Bytes,
    /// SHA-256 of [`Self::binary`], hex: the strong `ETag` of the binary body and the scene's
    /// version (`?v=`). The JSON body is a function of the same content, tagged `<hash>.json`.
    pub sha256: String,
}

/// Which scenes a listing shows.
#[derive(Clone, Debug, Default)]
pub struct SceneFilter {
    /// Only scenes from one of these sources (all when empty).
    pub sources: Vec<SceneSource>,
    /// Only scenes with at least this many agents.
    pub min_agents: Option<usize>,
}

impl SceneFilter {
    pub fn matches(&self, summary: &SceneSummary) -> bool {
        (self.sources.is_empty() || self.sources.contains(&summary.source))
            && self.min_agents.is_none_or(|m| summary.num_agents >= m)
    }
}

/// All served scenes by id, plus what was rejected while loading.
#[derive(Debug, Default)]
pub struct SceneStore {
    scenes: BTreeMap<String, Arc<SceneEntry>>,
    rejected: Vec<Rejected>,
}

impl SceneStore {
    /// The embedded defaults plus every scene file (`.scene` binary or `.json`) in `dirs`.
    /// A missing directory or a bad file is listed in [`SceneStore::rejected`], never fatal here.
    pub fn load(dirs: &[PathBuf]) -> SceneStore {
        let mut store = SceneStore::default();
        let mut embedded: Vec<_> = DEFAULT_SCENES.files().collect();
        embedded.sort_by_key(|f| f.path());
        for file in embedded {
            if is_scene_file(file.path()) {
                store.add(format!("embedded:{}", file.path().display()), file.contents(), Origin::Embedded, false);
            }
        }
        for dir in dirs {
            store.load_dir(dir);
        }
        store
    }

    /// Adds the scenes of `dir` (a report's) beside those already served: a scene served already
    /// with the very same content is not added twice; one with the same id and other content is
    /// rejected.
    pub fn load_dir_beside(&mut self, dir: &Path) {
        self.load_files(dir, true);
    }

    fn load_dir(&mut self, dir: &Path) {
        self.load_files(dir, false);
    }

    /// Every scene file of `dir`; with `beside`, one already served with the same content is
    /// skipped instead of rejected as a duplicate.
    fn load_files(&mut self, dir: &Path, beside: bool) {
        let entries = match std::fs::read_dir(dir) {
            Ok(entries) => entries,
            Err(e) => {
                self.reject(dir.display().to_string(), format!("cannot read scene directory: {e}"));
                return;
            }
        };
        let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
        paths.sort();
        let scene_files: Vec<PathBuf> = paths.into_iter().filter(|p| is_scene_file(p) && p.is_file()).collect();
        if scene_files.is_empty() {
            self.reject(dir.display().to_string(), "scene directory has no .scene or .json scene files".into());
        }
        for path in scene_files {
            match std::fs::read(&path) {
                Ok(bytes) => self.add(path.display().to_string(), &bytes, Origin::Directory(dir.to_path_buf()), beside),
                Err(e) => self.reject(path.display().to_string(), format!("cannot read: {e}")),
            }
        }
    }

    fn add(&mut self, path: String, bytes: &[u8], origin: Origin, beside: bool) {
        let scene = match Scene::from_bytes(bytes) {
            Ok(scene) => scene,
            Err(e) => return self.reject(path, e.to_string()),
        };
        if let Some(served) = self.scenes.get(&scene.id) {
            if beside && served.scene == scene {
                return;
            }
            return self.reject(path, format!("duplicate scene id {:?}", scene.id));
        }
        let binary = if bytes.starts_with(&scene::BINARY_MAGIC) { bytes.to_vec() } else { scene.to_binary() };
        let sha256 = sha256_hex(&binary);
        let entry = SceneEntry { summary: scene.summary(), origin, scene, binary: Bytes::from(binary), sha256 };
        self.scenes.insert(entry.summary.id.clone(), Arc::new(entry));
    }

    fn reject(&mut self, path: String, reason: String) {
        tracing::warn!(%path, %reason, "scene rejected");
        self.rejected.push(Rejected { path, reason });
    }

    pub fn get(&self, id: &str) -> Option<Arc<SceneEntry>> {
        self.scenes.get(id).cloned()
    }

    /// Served scenes in id order.
    pub fn iter(&self) -> impl Iterator<Item = &Arc<SceneEntry>> {
        self.scenes.values()
    }

    /// Served scenes that pass `filter`, in id order.
    pub fn filtered<'a>(&'a self, filter: &'a SceneFilter) -> impl Iterator<Item = &'a Arc<SceneEntry>> + 'a {
        self.scenes.values().filter(|e| filter.matches(&e.summary))
    }

    pub fn len(&self) -> usize {
        self.scenes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.scenes.is_empty()
    }

    pub fn rejected(&self) -> &[Rejected] {
        &self.rejected
    }
}

fn is_scene_file(path: &Path) -> bool {
    path.file_name().and_then(|n| n.to_str()).is_some_and(scene::is_scene_file_name)
}
