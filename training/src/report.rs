//! `eval --report DIR`: one [`SceneReport`] per evaluated scene (its metrics alone, the task's
//! query, the futures), the scene itself, and the index sorted worst first
//! ([`model::artifact::report`] has the format). The server serves such a directory
//! (`--reports DIR`) and the app lists and opens its scenes without running the model.

use crate::evaluate::{EvalOptions, EvalTask, ScoredView, score};
use crate::trainer::headline_metrics;
use model::ModelConfig;
use model::artifact::report::{
    FUTURES_DIR, Futures, INDEX_FILE, REPORT_VERSION, ReportEntry, ReportIndex, SCENES_DIR, SceneReport, file_stem,
};
use model::nn::loss::LossFormulation;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Why a report could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path} holds files that are not a report's ({found}); choose an empty directory or an earlier report")]
    NotAReport { path: PathBuf, found: String },
    #[error("{0}")]
    Index(#[from] crate::checkpoint::CheckpointError),
}

/// Writes a report directory scene by scene ([`ReportWriter::add`] is an `evaluate_views_into`
/// sink), then its index ([`ReportWriter::finish`]).
pub struct ReportWriter {
    dir: PathBuf,
    model: String,
    task: EvalTask,
    formulation: LossFormulation,
    config: ModelConfig,
    options: EvalOptions,
    entries: Vec<ReportEntry>,
    stems: BTreeSet<String>,
    horizon: Option<String>,
    /// The first error: later scenes are skipped and `finish` returns it.
    error: Option<ReportError>,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io { path: path.to_path_buf(), source }
}

impl ReportWriter {
    /// A writer into `dir` (created; an earlier report there is replaced, any other content is
    /// refused) for model `model`'s predictions of `task`.
    pub fn create(
        dir: &Path,
        model: &str,
        task: EvalTask,
        formulation: LossFormulation,
        config: &ModelConfig,
        options: &EvalOptions,
    ) -> Result<ReportWriter, ReportError> {
        if dir.exists() {
            let names: Vec<String> = std::fs::read_dir(dir)
                .map_err(io(dir))?
                .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
                .collect();
            let foreign: Vec<&String> =
                names.iter().filter(|n| ![INDEX_FILE, FUTURES_DIR, SCENES_DIR].contains(&n.as_str())).collect();
            if !foreign.is_empty() {
                let found = foreign.iter().take(3).map(|s| s.as_str()).collect::<Vec<_>>().join(", ");
                return Err(ReportError::NotAReport { path: dir.to_path_buf(), found });
            }
            for sub in [FUTURES_DIR, SCENES_DIR] {
                let path = dir.join(sub);
                if path.exists() {
                    std::fs::remove_dir_all(&path).map_err(io(&path))?;
                }
            }
        }
        for sub in [FUTURES_DIR, SCENES_DIR] {
            let path = dir.join(sub);
            std::fs::create_dir_all(&path).map_err(io(&path))?;
        }
        Ok(ReportWriter {
            dir: dir.to_path_buf(),
            model: model.to_string(),
            task,
            formulation,
            config: config.clone(),
            options: EvalOptions { task, ..options.clone() },
            entries: Vec::new(),
            stems: BTreeSet::new(),
            horizon: None,
            error: None,
        })
    }

    /// Writes one scored prediction of the writer's task (other views are ignored).
    pub fn add(&mut self, view: ScoredView<'_>) {
        if view.task != self.task || self.error.is_some() {
            return;
        }
        if let Err(e) = self.write(view) {
            self.error = Some(e);
        }
    }

    fn write(&mut self, view: ScoredView<'_>) -> Result<(), ReportError> {
        let ScoredView { original, prepared, prediction, .. } = view;
        let report = score(
            self.formulation,
            self.config.num_futures,
            std::slice::from_ref(prepared),
            std::slice::from_ref(prediction),
            &self.options,
        );
        let metrics = headline_metrics(&report);
        let horizon = report.model.marginal.iter().map(|r| r.horizon.clone()).next_back();
        if self.horizon.is_none() {
            self.horizon = horizon;
        }
        let h = self.horizon.clone().unwrap_or_default();
        let pick = |name: &str| metrics.get(&format!("{name}@{h}")).copied();
        let (min_ade, min_fde, miss_rate, cv_min_ade) = (pick("minADE"), pick("minFDE"), pick("MR"), pick("cv_minADE"));
        let mut stem = file_stem(&original.id);
        if self.stems.contains(&stem) {
            stem = (2..).map(|n| format!("{stem}-{n}")).find(|s| !self.stems.contains(s)).expect("a free name");
        }
        self.stems.insert(stem.clone());
        let futures_name = format!("{FUTURES_DIR}/{stem}.json");
        let scene_name = format!("{SCENES_DIR}/{stem}.{}", scene::BINARY_FILE_EXTENSION);
        let av = prepared.agent_of_interest();
        let av_id = prepared.agents.get(av).map(|a| a.id.clone());
        let (conditioned, goals) = match (self.task, av_id) {
            (EvalTask::CmpOthers, Some(id)) => (vec![id], BTreeMap::new()),
            (EvalTask::GcpAv, Some(id)) => {
                let mask = self.task.mask(prepared);
                let goal = mask.goals.iter().find(|g| g.agent == av).map(|g| [g.position[0], g.position[1]]);
                (Vec::new(), goal.map(|g| BTreeMap::from([(id, g)])).unwrap_or_default())
            }
            _ => (Vec::new(), BTreeMap::new()),
        };
        let scored = prediction.truths.iter().map(|t| t.agent).collect();
        let scene_report = SceneReport {
            version: REPORT_VERSION,
            scene: original.id.clone(),
            model: self.model.clone(),
            task: self.task.name().to_string(),
            metrics,
            scored,
            conditioned,
            goals,
            futures: Futures {
                frame: prediction.features.frame,
                slots: prediction.features.agent_indices.clone(),
                joint: prediction.joint.clone(),
                marginal: prediction.marginal.clone(),
            },
        };
        let bytes = original.to_binary();
        let scene_path = self.dir.join(&scene_name);
        std::fs::write(&scene_path, bytes).map_err(io(&scene_path))?;
        let json = serde_json::to_vec(&scene_report).expect("a scene report serialises");
        let futures_path = self.dir.join(&futures_name);
        std::fs::write(&futures_path, json).map_err(io(&futures_path))?;
        self.entries.push(ReportEntry {
            scene: original.id.clone(),
            futures: futures_name,
            scene_file: scene_name,
            agents: prediction.truths.len(),
            min_ade,
            min_fde,
            miss_rate,
            cv_min_ade,
        });
        Ok(())
    }

    /// Writes the index (scenes worst first), naming `command` as what wrote it.
    pub fn finish(self, command: &str) -> Result<ReportIndex, ReportError> {
        if let Some(e) = self.error {
            return Err(e);
        }
        let mut index = ReportIndex {
            version: REPORT_VERSION,
            model: self.model,
            loss: self.formulation,
            config: self.config,
            task: self.task.name().to_string(),
            horizon: self.horizon.unwrap_or_default(),
            command: command.to_string(),
            scenes: self.entries,
        };
        index.sort_worst_first();
        let path = self.dir.join(INDEX_FILE);
        let json = serde_json::to_vec_pretty(&index).expect("an index serialises");
        crate::checkpoint::write_atomically(&path, &json)?;
        Ok(index)
    }
}
