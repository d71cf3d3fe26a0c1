//! Importers of real datasets into [`scene::Scene`]s: the Waymo Open Motion Dataset as `Scenario`
//! protobufs ([`womd_scenario`]) and as fixed-size `tf.Example`s ([`womd_example`]), both in
//! TFRecord files ([`tfrecord`]); Argoverse 2 scenario parquet files with their map JSON
//! ([`av2`]); INTERACTION recordings with lanelet2 maps ([`interaction`]); ETH/UCY pedestrian
//! text files ([`eth_ucy`]).
//!
//! Every importer streams scenes to a sink: a bad record or window is handed over as an
//! [`ImportError`] naming the file and the byte offset or line (the caller skips it or stops),
//! while an error returned by [`import_file`] itself means the rest of the file could not be
//! read. Whatever the scene format cannot hold is never dropped without a word: it is counted in
//! [`Notes`] with the reason, or kept in `metadata.extra` where a string can carry it.

pub mod av2;
pub mod eth_ucy;
pub mod interaction;
pub mod tfrecord;
pub mod womd_example;
pub mod womd_scenario;

use scene::MAX_PREDICTED_AGENTS;
use scene::Scene;
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// Where in a file a problem is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Location {
    /// The file as a whole.
    File,
    /// A byte offset (binary formats: the start of a TFRecord record, …).
    Byte(u64),
    /// A 1-based line (text formats).
    Line(u64),
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::File => Ok(()),
            Location::Byte(offset) => write!(f, " at byte {offset}"),
            Location::Line(line) => write!(f, " line {line}"),
        }
    }
}

/// A problem with an input, naming the file and where in it.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    #[error("{}: {source}", file.display())]
    Io {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}{location}: {message}", file.display())]
    Invalid { file: PathBuf, location: Location, message: String },
}

impl ImportError {
    pub fn invalid(file: &Path, location: Location, message: impl Into<String>) -> Self {
        ImportError::Invalid { file: file.to_path_buf(), location, message: message.into() }
    }

    pub fn io(file: &Path, source: std::io::Error) -> Self {
        ImportError::Io { file: file.to_path_buf(), source }
    }

    /// The file the problem is in.
    pub fn file(&self) -> &Path {
        match self {
            ImportError::Io { file, .. } | ImportError::Invalid { file, .. } => file,
        }
    }

    /// Where in the file, if known.
    pub fn location(&self) -> Location {
        match self {
            ImportError::Io { .. } => Location::File,
            ImportError::Invalid { location, .. } => *location,
        }
    }
}

/// What an import could not represent, or represented with a loss, counted by reason. Every key
/// is a sentence that says what and why; the count is how many items it concerned.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Notes {
    pub counts: BTreeMap<String, u64>,
}

impl Notes {
    pub fn add(&mut self, what: impl Into<String>, count: u64) {
        if count > 0 {
            *self.counts.entry(what.into()).or_insert(0) += count;
        }
    }

    pub fn get(&self, what: &str) -> u64 {
        self.counts.get(what).copied().unwrap_or(0)
    }

    pub fn is_empty(&self) -> bool {
        self.counts.is_empty()
    }

    pub fn merge(&mut self, other: Notes) {
        for (k, v) in other.counts {
            self.add(k, v);
        }
    }
}

impl fmt::Display for Notes {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (what, count) in &self.counts {
            writeln!(f, "{count:>9}  {what}")?;
        }
        Ok(())
    }
}

/// The formats [`import_file`] reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Format {
    /// WOMD `Scenario` protobufs in TFRecord files.
    Womd,
    /// WOMD fixed-size `tf.Example`s in TFRecord files.
    WomdExample,
    /// Argoverse 2 motion forecasting: `scenario_<id>.parquet` + `log_map_archive_<id>.json`.
    Av2,
    /// INTERACTION recordings (`vehicle_tracks_*.csv`) with lanelet2 maps (`maps/<location>.osm`).
    Interaction,
    /// ETH/UCY pedestrian text files in `<held-out>/{train,val,test}/` folders.
    EthUcy,
}

impl Format {
    pub const ALL: [Format; 5] = [Format::Womd, Format::WomdExample, Format::Av2, Format::Interaction, Format::EthUcy];

    pub fn as_str(self) -> &'static str {
        match self {
            Format::Womd => "womd",
            Format::WomdExample => "womd-example",
            Format::Av2 => "av2",
            Format::Interaction => "interaction",
            Format::EthUcy => "eth-ucy",
        }
    }

    /// Whether a file found below an input directory is one this format reads.
    fn accepts(self, path: &Path) -> bool {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        match self {
            Format::Womd | Format::WomdExample => name.contains(".tfrecord"),
            Format::Av2 => name.starts_with("scenario_") && name.ends_with(".parquet"),
            Format::Interaction => name.ends_with(".csv"),
            Format::EthUcy => name.ends_with(".txt"),
        }
    }
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Format {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Format::ALL.into_iter().find(|f| f.as_str() == s).ok_or_else(|| {
            let names: Vec<_> = Format::ALL.iter().map(|f| f.as_str()).collect();
            format!("unknown format {s:?}; one of {}", names.join(", "))
        })
    }
}

/// Options of an import.
#[derive(Clone, Debug, PartialEq)]
pub struct ImportOptions {
    /// Split written into `metadata.split` for WOMD and AV2 (INTERACTION splits by time, ETH/UCY
    /// by folder). Without it, a split named in the file's path (`training`, `validation`, `val`,
    /// `testing`, `test`, `train`) is used, else none.
    pub split: Option<String>,
    /// INTERACTION windows.
    pub window: interaction::WindowOptions,
    /// Folder of the lanelet2 maps for INTERACTION (default: `maps/` beside the `tracks/` folder
    /// of the recording).
    pub maps_dir: Option<PathBuf>,
}

impl Default for ImportOptions {
    fn default() -> Self {
        ImportOptions { split: None, window: interaction::WindowOptions::INTERACTION, maps_dir: None }
    }
}

/// Receives each scene (or the error that replaced it). Returning an error stops the import.
pub type Sink<'a> = dyn FnMut(Result<Scene, ImportError>) -> Result<(), ImportError> + 'a;

/// The files of `inputs` that `format` reads: files as given, directories searched recursively,
/// sorted by path. An input that does not exist is an error.
pub fn input_files(format: Format, inputs: &[PathBuf]) -> Result<Vec<PathBuf>, ImportError> {
    let mut files = Vec::new();
    for input in inputs {
        let meta = std::fs::metadata(input).map_err(|e| ImportError::io(input, e))?;
        if meta.is_dir() {
            let mut found = Vec::new();
            walk(input, format, &mut found)?;
            found.sort();
            files.extend(found);
        } else {
            files.push(input.clone());
        }
    }
    Ok(files)
}

fn walk(dir: &Path, format: Format, out: &mut Vec<PathBuf>) -> Result<(), ImportError> {
    for entry in std::fs::read_dir(dir).map_err(|e| ImportError::io(dir, e))? {
        let path = entry.map_err(|e| ImportError::io(dir, e))?.path();
        if path.is_dir() {
            walk(&path, format, out)?;
        } else if format.accepts(&path) {
            out.push(path);
        }
    }
    Ok(())
}

/// Imports one input file of `format`, handing every scene (or the error that replaced it) to
/// `sink`. An error returned here means the file, or the rest of it, could not be read.
pub fn import_file(
    format: Format,
    path: &Path,
    options: &ImportOptions,
    notes: &mut Notes,
    sink: &mut Sink<'_>,
) -> Result<(), ImportError> {
    match format {
        Format::Womd => womd_scenario::import(path, options, notes, sink),
        Format::WomdExample => womd_example::import(path, options, notes, sink),
        Format::Av2 => av2::import(path, options, notes, sink),
        Format::Interaction => interaction::import(path, options, notes, sink),
        Format::EthUcy => eth_ucy::import(path, notes, sink),
    }
}

/// The split named in a path, if any (WOMD's `training`/`validation`/`testing` file names, AV2's
/// `train`/`val`/`test` folders).
fn split_from_path(path: &Path) -> Option<String> {
    for part in path.iter().rev().filter_map(|p| p.to_str()) {
        let lower = part.to_ascii_lowercase();
        for (needle, split) in [
            ("training", "train"),
            ("validation", "val"),
            ("testing", "test"),
            ("train", "train"),
            ("val", "val"),
            ("test", "test"),
        ] {
            if lower == needle || lower.starts_with(&format!("{needle}.")) || lower.starts_with(&format!("{needle}_")) {
                return Some(split.to_string());
            }
        }
    }
    None
}

/// A scene id usable as a file name: characters other than ASCII letters, digits, `-`, `_` and
/// `.` become `_`.
fn file_safe_id(id: &str) -> String {
    id.chars().map(|c| if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') { c } else { '_' }).collect()
}

/// Sets `scene.to_predict` to the candidates in order, at most [`MAX_PREDICTED_AGENTS`]; the ids
/// of any beyond the limit go to `metadata.extra["to_predict_overflow"]` and are counted.
fn set_to_predict(scene: &mut Scene, candidates: &[usize], source: &str, notes: &mut Notes) {
    let keep = candidates.len().min(MAX_PREDICTED_AGENTS);
    scene.to_predict = candidates[..keep].to_vec();
    if candidates.len() > keep {
        let ids: Vec<_> = candidates[keep..].iter().map(|&i| scene.agents[i].id.as_str()).collect();
        scene.metadata.extra.insert("to_predict_overflow".into(), ids.join(","));
        notes.add(
            format!(
                "{source}: agents to predict beyond the scene format's {MAX_PREDICTED_AGENTS} \
                 (ids kept in metadata.extra[\"to_predict_overflow\"])"
            ),
            (candidates.len() - keep) as u64,
        );
        notes.add(format!("{source}: scenes with more than {MAX_PREDICTED_AGENTS} agents to predict"), 1);
    }
}

/// Validates a finished scene; a failure becomes an error at `location` of `file`.
fn validated(scene: Scene, file: &Path, location: Location) -> Result<Scene, ImportError> {
    match scene.validate() {
        Ok(()) => Ok(scene),
        Err(errors) => {
            Err(ImportError::invalid(file, location, format!("scene {:?} does not validate: {errors}", scene.id)))
        }
    }
}

/// The file name of a path, for metadata.
fn file_name(path: &Path) -> String {
    path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_are_read_from_womd_and_av2_paths() {
        assert_eq!(split_from_path(Path::new("/d/training.tfrecord-00000-of-01000")).as_deref(), Some("train"));
        assert_eq!(split_from_path(Path::new("/d/validation_interactive.tfrecord-1")).as_deref(), Some("val"));
        assert_eq!(split_from_path(Path::new("/av2/val/0a1e/scenario_0a1e.parquet")).as_deref(), Some("val"));
        assert_eq!(split_from_path(Path::new("/data/womd/motion_data_one_scenario.tfrecord")), None);
    }

    #[test]
    fn formats_round_trip_through_their_names() {
        for f in Format::ALL {
            assert_eq!(f.as_str().parse::<Format>(), Ok(f));
        }
        assert!("csv".parse::<Format>().unwrap_err().contains("womd-example"));
    }

    #[test]
    fn ids_become_file_names() {
        assert_eq!(file_safe_id("a/b c:d-e_f.g"), "a_b_c_d-e_f.g");
    }
}
