//! [`ReportStore`]: an evaluation report (`scene-transformer eval --report DIR`) the server serves
//! with `--reports DIR`, so that the app lists a model's scenes worst first and opens one with its
//! stored futures, without running the model ([`model::artifact::report`] has the format).
//!
//! The index is read and checked once at start-up; its scenes (`DIR/scenes`) join the served
//! scenes; each scene's report (`DIR/futures/*.json`) is read from disk when asked for, by the
//! file name the index gives (never a path from the request) below the report directory.

use crate::source::Rejected;
use axum::body::Bytes;
use model::artifact::report::{INDEX_FILE, REPORT_VERSION, ReportIndex, SCENES_DIR};
use std::collections::BTreeMap;
use std::path::{Component, Path, PathBuf};

/// The served report, if any.
#[derive(Debug, Default)]
pub struct ReportStore {
    served: Option<Served>,
    rejected: Vec<Rejected>,
}

#[derive(Debug)]
struct Served {
    /// The index as served (entries whose files are missing left out).
    index: Bytes,
    /// Scene id → its report file.
    futures: BTreeMap<String, PathBuf>,
    scenes_dir: PathBuf,
}

/// Why `--reports DIR` cannot be served.
#[derive(Debug, thiserror::Error)]
#[error("--reports {path}: {reason}")]
pub struct ReportLoadError {
    pub path: String,
    pub reason: String,
}

/// `relative` (a name from the index) below `dir`, refusing absolute paths and `..`.
fn below(dir: &Path, relative: &str) -> Option<PathBuf> {
    let path = Path::new(relative);
    path.components().all(|c| matches!(c, Component::Normal(_))).then(|| dir.join(path))
}

impl ReportStore {
    /// The report in `dir` (none without one). A missing or unreadable index, or one of another
    /// version, is an error; entries whose files are missing are rejected and left out.
    pub fn load(dir: Option<&Path>) -> Result<ReportStore, ReportLoadError> {
        let Some(dir) = dir else { return Ok(ReportStore::default()) };
        let fail = |reason: String| ReportLoadError { path: dir.display().to_string(), reason };
        let index_path = dir.join(INDEX_FILE);
        let text = std::fs::read_to_string(&index_path)
            .map_err(|e| fail(format!("cannot read {INDEX_FILE} ({e}); write a report with `eval --report DIR`")))?;
        let mut index: ReportIndex =
            serde_json::from_str(&text).map_err(|e| fail(format!("{INDEX_FILE} is not a report index: {e}")))?;
        if index.version != REPORT_VERSION {
            return Err(fail(format!("report version {} (this server reads {REPORT_VERSION})", index.version)));
        }
        let mut store = ReportStore::default();
        let mut futures = BTreeMap::new();
        index.scenes.retain(|entry| {
            let files = [&entry.futures, &entry.scene_file].map(|f| (f, below(dir, f)));
            for (name, path) in &files {
                match path {
                    Some(p) if p.is_file() => {}
                    Some(_) => {
                        store.reject(dir.join(name.as_str()), format!("scene {}: the file is missing", entry.scene));
                        return false;
                    }
                    None => {
                        store.reject(
                            dir.join(INDEX_FILE),
                            format!("scene {}: {name:?} is not below the report", entry.scene),
                        );
                        return false;
                    }
                }
            }
            futures.insert(entry.scene.clone(), files[0].1.clone().expect("checked"));
            true
        });
        index.sort_worst_first();
        let index = Bytes::from(serde_json::to_vec(&index).expect("an index serialises"));
        store.served = Some(Served { index, futures, scenes_dir: dir.join(SCENES_DIR) });
        Ok(store)
    }

    fn reject(&mut self, path: PathBuf, reason: String) {
        tracing::warn!(path = %path.display(), %reason, "report entry rejected");
        self.rejected.push(Rejected { path: path.display().to_string(), reason });
    }

    /// The folder of the report's scenes, to serve beside the others.
    pub fn scenes_dir(&self) -> Option<&Path> {
        self.served.as_ref().map(|s| s.scenes_dir.as_path())
    }

    /// The index JSON, `None` without a report.
    pub fn index(&self) -> Option<Bytes> {
        self.served.as_ref().map(|s| s.index.clone())
    }

    /// The report file of scene `id`; `None` without a report or for a scene it does not have.
    pub fn futures_path(&self, id: &str) -> Option<&Path> {
        self.served.as_ref()?.futures.get(id).map(|p| p.as_path())
    }

    /// Scenes in the report.
    pub fn len(&self) -> usize {
        self.served.as_ref().map_or(0, |s| s.futures.len())
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn rejected(&self) -> &[Rejected] {
        &self.rejected
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_from_the_index_stay_below_the_report() {
        let dir = Path::new("/r");
        assert_eq!(below(dir, "futures/a.json"), Some(PathBuf::from("/r/futures/a.json")));
        assert_eq!(below(dir, "../etc/passwd"), None);
        assert_eq!(below(dir, "/etc/passwd"), None);
        assert_eq!(below(dir, "futures/../../x"), None);
    }

    #[test]
    fn no_report_is_no_error_and_a_missing_index_is_named() {
        assert!(ReportStore::load(None).expect("none").index().is_none());
        let dir = std::env::temp_dir().join(format!("st-no-report-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let err = ReportStore::load(Some(&dir)).expect_err("no index").to_string();
        assert!(err.contains("cannot read index.json") && err.contains("eval --report"), "{err}");
        std::fs::write(dir.join(INDEX_FILE), "{}").expect("write");
        let err = ReportStore::load(Some(&dir)).expect_err("bad index").to_string();
        assert!(err.contains("is not a report index"), "{err}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
