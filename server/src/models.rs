//! [`ModelStore`]: every trained model the server serves, read and checked once at start-up: the
//! defaults embedded in the binary (`static/models`) and every `--models DIR`.
//!
//! A model is a weights file `<id>.stw` and its card `<id>.card.json`. Both are checked before
//! the model is served: the weights header (magic, version, lengths, CRC-32, without building
//! tensors), the card's JSON, and that both describe the same model (id, configuration,
//! precision, parameter count). Anything else is listed in [`ModelStore::rejected`] with the
//! reason; other files in the directories (a README) are ignored.

use crate::source::sha256_hex;
pub use crate::source::{Origin, Rejected};
use axum::body::Bytes;
use include_dir::{Dir, include_dir};
use model::artifact::model_card::{CARD_FILE_SUFFIX, ModelCard};
use model::artifact::weights::{self, WeightsHeader};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The default models, embedded at build time.
static DEFAULT_MODELS: Dir<'_> = include_dir!("$CARGO_MANIFEST_DIR/../static/models");

/// Largest weights file served (they are held in memory).
pub const MAX_WEIGHTS_BYTES: u64 = 1 << 30;
/// Largest model card read.
pub const MAX_CARD_BYTES: u64 = 1 << 20;

/// One served model.
#[derive(Debug)]
pub struct ModelEntry {
    pub card: ModelCard,
    pub header: WeightsHeader,
    /// The weights file, served as is.
    pub weights: Bytes,
    /// SHA-256 of [`Self::weights`], hex: the strong `ETag` and the version (`?v=`).
    pub sha256: String,
    pub origin: Origin,
}

impl ModelEntry {
    pub fn id(&self) -> &str {
        &self.card.id
    }
}

/// All served models by id, plus what was rejected while loading.
#[derive(Debug, Default)]
pub struct ModelStore {
    models: BTreeMap<String, Arc<ModelEntry>>,
    rejected: Vec<Rejected>,
}

/// A file of a model, embedded or on disk.
enum FileRef {
    Embedded(&'static [u8]),
    Disk(PathBuf),
}

impl FileRef {
    fn read(&self, limit: u64) -> Result<Bytes, String> {
        match self {
            FileRef::Embedded(bytes) => Ok(Bytes::from_static(bytes)),
            FileRef::Disk(path) => {
                let len = std::fs::metadata(path).map_err(|e| format!("cannot read: {e}"))?.len();
                if len > limit {
                    return Err(format!("{len} bytes, over the limit of {limit}"));
                }
                std::fs::read(path).map(Bytes::from).map_err(|e| format!("cannot read: {e}"))
            }
        }
    }
}

/// The two files of one model id, as found in one directory.
#[derive(Default)]
struct Pair {
    weights: Option<(String, FileRef)>,
    card: Option<(String, FileRef)>,
}

/// `marginal.stw` → (`marginal`, weights); `marginal.card.json` → (`marginal`, card).
fn classify(name: &str) -> Option<(&str, bool)> {
    if let Some(stem) = name.strip_suffix(CARD_FILE_SUFFIX) {
        return Some((stem, false));
    }
    name.strip_suffix(weights::FILE_EXTENSION).and_then(|s| s.strip_suffix('.')).map(|stem| (stem, true))
}

/// Model ids appear in URLs: ASCII letters, digits, `.`, `_`, `-`, not starting with a dot.
fn valid_id(id: &str) -> bool {
    !id.is_empty()
        && id.len() <= 128
        && !id.starts_with('.')
        && id.bytes().all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'))
}

impl ModelStore {
    /// A store with no models (for tests and embedders that serve none).
    pub fn empty() -> ModelStore {
        ModelStore::default()
    }

    /// The embedded defaults plus every model in `dirs`. A missing directory or a bad file is
    /// listed in [`ModelStore::rejected`], never fatal here.
    pub fn load(dirs: &[PathBuf]) -> ModelStore {
        ModelStore::load_with(dirs, true)
    }

    /// Every model in `dirs`, and the embedded defaults only when `defaults` (without them, a
    /// directory may serve the default ids: the release bundle's f16 copies of the defaults).
    pub fn load_with(dirs: &[PathBuf], defaults: bool) -> ModelStore {
        let mut store = ModelStore::default();
        if defaults {
            store.add_embedded();
        }
        for dir in dirs {
            store.load_dir(dir);
        }
        store
    }

    fn add_embedded(&mut self) {
        let mut pairs: BTreeMap<String, Pair> = BTreeMap::new();
        for file in DEFAULT_MODELS.files() {
            let Some(name) = file.path().file_name().and_then(|n| n.to_str()) else { continue };
            if let Some((stem, is_weights)) = classify(name) {
                let entry = (format!("embedded:{}", file.path().display()), FileRef::Embedded(file.contents()));
                let pair = pairs.entry(stem.to_string()).or_default();
                if is_weights { pair.weights = Some(entry) } else { pair.card = Some(entry) }
            }
        }
        self.add_pairs(pairs, &Origin::Embedded);
    }

    fn load_dir(&mut self, dir: &Path) {
        let entries = match std::fs::read_dir(dir) {
            Ok(entries) => entries,
            Err(e) => return self.reject(dir.display().to_string(), format!("cannot read model directory: {e}")),
        };
        let mut pairs: BTreeMap<String, Pair> = BTreeMap::new();
        for path in entries.filter_map(|e| e.ok().map(|e| e.path())) {
            let Some(name) = path.file_name().and_then(|n| n.to_str()) else { continue };
            if let Some((stem, is_weights)) = classify(name) {
                let entry = (path.display().to_string(), FileRef::Disk(path.clone()));
                let pair = pairs.entry(stem.to_string()).or_default();
                if is_weights { pair.weights = Some(entry) } else { pair.card = Some(entry) }
            }
        }
        if pairs.is_empty() {
            self.reject(dir.display().to_string(), "model directory has no .stw or .card.json files".into());
        }
        self.add_pairs(pairs, &Origin::Directory(dir.to_path_buf()));
    }

    fn add_pairs(&mut self, pairs: BTreeMap<String, Pair>, origin: &Origin) {
        for (id, pair) in pairs {
            match pair {
                Pair { weights: Some((weights_path, _)), card: Some(_) } if self.models.contains_key(&id) => {
                    self.reject(weights_path, format!("duplicate model id {id:?}: an earlier source serves it"))
                }
                Pair { weights: Some((weights_path, weights)), card: Some((card_path, card)) } => {
                    match check(&id, &weights, &card) {
                        Ok((card, header, weights, sha256)) => {
                            let entry = ModelEntry { card, header, weights, sha256, origin: origin.clone() };
                            self.models.insert(id, Arc::new(entry));
                        }
                        Err(Problem::Weights(reason)) => self.reject(weights_path, reason),
                        Err(Problem::Card(reason)) => self.reject(card_path, reason),
                    }
                }
                Pair { weights: Some((path, _)), card: None } => {
                    self.reject(path, format!("weights without a model card: {id}{CARD_FILE_SUFFIX} is missing"))
                }
                Pair { weights: None, card: Some((path, _)) } => self
                    .reject(path, format!("model card without weights: {id}.{} is missing", weights::FILE_EXTENSION)),
                Pair { weights: None, card: None } => {}
            }
        }
    }

    fn reject(&mut self, path: String, reason: String) {
        tracing::warn!(%path, %reason, "model rejected");
        self.rejected.push(Rejected { path, reason });
    }

    pub fn get(&self, id: &str) -> Option<Arc<ModelEntry>> {
        self.models.get(id).cloned()
    }

    /// Served models in id order.
    pub fn iter(&self) -> impl Iterator<Item = &Arc<ModelEntry>> {
        self.models.values()
    }

    pub fn len(&self) -> usize {
        self.models.len()
    }

    pub fn is_empty(&self) -> bool {
        self.models.is_empty()
    }

    pub fn rejected(&self) -> &[Rejected] {
        &self.rejected
    }
}

/// Which of the two files a problem is in.
enum Problem {
    Weights(String),
    Card(String),
}

type Checked = (ModelCard, WeightsHeader, Bytes, String);

fn check(id: &str, weights: &FileRef, card: &FileRef) -> Result<Checked, Problem> {
    if !valid_id(id) {
        return Err(Problem::Weights(format!(
            "model id {id:?} is not usable in a URL: use ASCII letters, digits, '.', '_' and '-'"
        )));
    }
    let bytes = weights.read(MAX_WEIGHTS_BYTES).map_err(Problem::Weights)?;
    let header = weights::read_header(&bytes).map_err(|e| Problem::Weights(e.to_string()))?;
    let card_bytes = card.read(MAX_CARD_BYTES).map_err(Problem::Card)?;
    let text = std::str::from_utf8(&card_bytes).map_err(|e| Problem::Card(format!("model card is not UTF-8: {e}")))?;
    let card = ModelCard::from_json(text).map_err(|e| Problem::Card(format!("model card is not valid: {e}")))?;
    if card.id != id {
        return Err(Problem::Card(format!("model card id {:?} differs from its file name's {id:?}", card.id)));
    }
    if card.config != header.config {
        return Err(Problem::Card(format!(
            "model card configuration differs from the weights header's: {}",
            config_difference(&card.config, &header.config)
        )));
    }
    if card.precision != header.precision {
        return Err(Problem::Card(format!(
            "model card says precision {:?}, the weights are stored as {:?}",
            card.precision, header.precision
        )));
    }
    if card.parameters != header.parameters {
        return Err(Problem::Card(format!(
            "model card says {} parameters, the weights header {}",
            card.parameters, header.parameters
        )));
    }
    let sha256 = sha256_hex(&bytes);
    Ok((card, header, bytes, sha256))
}

/// The configuration fields in which `card` and `weights` differ, `name (card X, weights Y)`.
fn config_difference(card: &model::ModelConfig, weights: &model::ModelConfig) -> String {
    let (Ok(serde_json::Value::Object(a)), Ok(serde_json::Value::Object(b))) =
        (serde_json::to_value(card), serde_json::to_value(weights))
    else {
        return "they differ".into();
    };
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    let null = serde_json::Value::Null;
    let diffs: Vec<String> = keys
        .into_iter()
        .filter_map(|k| {
            let (x, y) = (a.get(k).unwrap_or(&null), b.get(k).unwrap_or(&null));
            (x != y).then(|| format!("{k} (card {x}, weights {y})"))
        })
        .collect();
    if diffs.is_empty() { "they differ".into() } else { diffs.join(", ") }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_names_pair_by_stem() {
        assert_eq!(classify("joint.stw"), Some(("joint", true)));
        assert_eq!(classify("joint.card.json"), Some(("joint", false)));
        assert_eq!(classify("README.md"), None);
        assert_eq!(classify("jointstw"), None);
        assert_eq!(classify("index.json"), None);
    }

    #[test]
    fn ids_must_be_url_safe() {
        for ok in ["joint", "marginal-v2", "small_1.0"] {
            assert!(valid_id(ok), "{ok}");
        }
        for bad in ["", ".hidden", "a b", "a/b", "a%2f", "ü"] {
            assert!(!valid_id(bad), "{bad}");
        }
    }

    #[test]
    fn config_differences_are_named() {
        let a = model::ModelConfig::new(16, 2, 8);
        let b = model::ModelConfig::new(32, 2, 8);
        let d = config_difference(&a, &b);
        assert!(d.contains("d_model (card 16, weights 32)"), "{d}");
    }
}
