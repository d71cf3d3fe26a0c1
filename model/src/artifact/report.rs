//! Evaluation reports: what `scene-transformer eval --report DIR` writes so that a researcher can
//! browse a model's results without running it again (`server --reports DIR`, the app's report
//! panel).
//!
//! A report directory holds
//! - `index.json` ([`ReportIndex`]): the model (id, loss, configuration), the task, the horizon
//!   the scenes are sorted by, and one [`ReportEntry`] per evaluated scene, **worst first**;
//! - `futures/<scene>.json` ([`SceneReport`]): the scene's metrics alone, the query the task
//!   asked in the app's terms, and the futures as the model gave them ([`Futures`]);
//! - `scenes/<scene>.scene`: the evaluated scene itself (binary encoding), so the report opens
//!   without the scene directory it came from.
//!
//! The futures are in the scene frame of the model's features (`futures.frame` converts them to
//! world coordinates: [`SceneFrame::to_world`]), exactly as the app's own inference produces them,
//! so the app draws a stored prediction through the same code as a live one.

use crate::config::ModelConfig;
use crate::input::frame::SceneFrame;
use crate::nn::loss::LossFormulation;
use crate::output::forecast::Forecast;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Version of the report format.
pub const REPORT_VERSION: u32 = 1;
/// The index file of a report directory.
pub const INDEX_FILE: &str = "index.json";
/// Folder of the per-scene reports.
pub const FUTURES_DIR: &str = "futures";
/// Folder of the evaluated scenes.
pub const SCENES_DIR: &str = "scenes";

/// One model's evaluation, scene by scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReportIndex {
    pub version: u32,
    /// Model id (its card's, else the weights file's stem).
    pub model: String,
    pub loss: LossFormulation,
    pub config: ModelConfig,
    /// The evaluation task (`eval --task`: `mp`, `mp-av`, `gcp-av`, `mp-others`, `cmp-others`).
    pub task: String,
    /// The horizon of [`ReportEntry::min_ade`] and of the order (the longest evaluated), e.g. `8s`.
    pub horizon: String,
    /// The command that wrote the report.
    pub command: String,
    /// Every evaluated scene, worst first ([`ReportIndex::sort_worst_first`]).
    pub scenes: Vec<ReportEntry>,
}

/// One evaluated scene in the index.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReportEntry {
    /// Scene id.
    pub scene: String,
    /// The [`SceneReport`], relative to the report directory.
    pub futures: String,
    /// The scene file, relative to the report directory.
    pub scene_file: String,
    /// Agents scored.
    pub agents: usize,
    /// minADE / minFDE / miss rate of the scored agents at [`ReportIndex::horizon`] (`None`: no
    /// scored agent reaches it), and constant velocity's minADE on the same agents.
    pub min_ade: Option<f64>,
    pub min_fde: Option<f64>,
    pub miss_rate: Option<f64>,
    pub cv_min_ade: Option<f64>,
}

impl ReportIndex {
    /// Orders the scenes by minADE, largest first; scenes without a figure last, then by id.
    pub fn sort_worst_first(&mut self) {
        self.scenes.sort_by(|a, b| {
            let key = |e: &ReportEntry| e.min_ade.filter(|v| v.is_finite());
            match (key(a), key(b)) {
                (Some(x), Some(y)) => y.total_cmp(&x).then_with(|| a.scene.cmp(&b.scene)),
                (Some(_), None) => std::cmp::Ordering::Less,
                (None, Some(_)) => std::cmp::Ordering::Greater,
                (None, None) => a.scene.cmp(&b.scene),
            }
        });
    }

    /// The entry of scene `id`.
    pub fn entry(&self, id: &str) -> Option<&ReportEntry> {
        self.scenes.iter().find(|e| e.scene == id)
    }
}

/// The futures of one scene as a model gave them: what the app draws.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Futures {
    /// The scene frame of every position.
    pub frame: SceneFrame,
    /// Scene agent indices of the model's agent slots (the agents it kept).
    pub slots: Vec<usize>,
    /// Scene-level futures with the joint scores.
    pub joint: Forecast,
    /// Per-agent futures with the marginal scores.
    pub marginal: Forecast,
}

/// One evaluated scene: metrics, query and futures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneReport {
    pub version: u32,
    pub scene: String,
    pub model: String,
    pub task: String,
    /// The scene's own figures, keyed `metric@horizon` (`cv_` for constant velocity), as
    /// `eval --json` keys the whole set's.
    pub metrics: BTreeMap<String, f64>,
    /// Scene agent indices scored.
    pub scored: Vec<usize>,
    /// The task's query in the app's terms, by agent id: agents whose future is shown (CMP) …
    pub conditioned: Vec<String>,
    /// … and goals (GCP), world x, y.
    pub goals: BTreeMap<String, [f64; 2]>,
    pub futures: Futures,
}

/// The file name a scene id is stored under (`.json` / `.scene` added): ids keep their
/// letters, digits, `-`, `_` and `.`; anything else becomes `_` (a report names its files in the
/// index, so two ids that map to one name get the second a numeric suffix from the writer).
pub fn file_stem(id: &str) -> String {
    let stem: String =
        id.chars().map(|c| if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') { c } else { '_' }).collect();
    match stem.trim_start_matches('.') {
        "" => "scene".to_string(),
        s => s.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(scene: &str, min_ade: Option<f64>) -> ReportEntry {
        ReportEntry {
            scene: scene.into(),
            futures: format!("futures/{scene}.json"),
            scene_file: format!("scenes/{scene}.scene"),
            agents: 1,
            min_ade,
            min_fde: None,
            miss_rate: None,
            cv_min_ade: None,
        }
    }

    #[test]
    fn scenes_sort_worst_first_and_those_without_a_figure_last() {
        let mut index = ReportIndex {
            version: REPORT_VERSION,
            model: "joint".into(),
            loss: LossFormulation::Joint,
            config: ModelConfig::small(),
            task: "mp".into(),
            horizon: "8s".into(),
            command: String::new(),
            scenes: vec![
                entry("b", Some(1.0)),
                entry("n", None),
                entry("a", Some(3.0)),
                entry("c", Some(1.0)),
                entry("x", Some(f64::NAN)),
            ],
        };
        index.sort_worst_first();
        let order: Vec<&str> = index.scenes.iter().map(|e| e.scene.as_str()).collect();
        assert_eq!(order, ["a", "b", "c", "n", "x"]);
        let json = serde_json::to_string(&index).expect("json");
        assert_eq!(serde_json::from_str::<ReportIndex>(&json.replace("NaN", "null")).expect("parse").scenes.len(), 5);
    }

    #[test]
    fn file_stems_are_safe() {
        assert_eq!(
            file_stem("DR_USA_Roundabout_FT-vehicle_tracks_000-val-1"),
            "DR_USA_Roundabout_FT-vehicle_tracks_000-val-1"
        );
        assert_eq!(file_stem("../../etc/passwd"), "_.._etc_passwd");
        assert_eq!(file_stem("a/b c"), "a_b_c");
        assert_eq!(file_stem(""), "scene");
    }
}
