//! The evaluation report the server serves (`server --reports DIR`, written by `eval --report`):
//! its scenes listed worst first, and a scene opened with the futures the report stored — the
//! task's query restored (CMP: the AV's future shown; GCP: its goal), nothing run. Changing the
//! query afterwards runs the selected models as usual; going back to the report's query shows the
//! stored futures again.

use super::Analysis;
use crate::api;
use crate::inference::{ModelPrediction, from_report};
use crate::query::{AgentMode, Query};
use crate::share::ShareState;
use leptos::prelude::*;
use leptos::task::spawn_local;
use model::artifact::report::{ReportIndex, SceneReport};
use scene::Scene;
use std::sync::Arc;

/// The served report.
#[derive(Clone, Debug, PartialEq)]
pub enum ReportState {
    Loading,
    /// The server serves none.
    None,
    Ready(Arc<ReportIndex>),
    Failed(String),
}

/// A report scene being looked at.
#[derive(Clone, Debug, PartialEq)]
pub struct StoredScene {
    pub index: Arc<ReportIndex>,
    pub report: Arc<SceneReport>,
}

impl StoredScene {
    /// The report's query as a link's state (agents by id), for the scene it names.
    pub fn link(&self, models: Vec<String>) -> ShareState {
        ShareState {
            scene: Some(self.report.scene.clone()),
            models,
            modes: self.report.conditioned.iter().map(|id| (id.clone(), AgentMode::Condition)).collect(),
            goals: self.report.goals.clone(),
            ..ShareState::new()
        }
    }

    /// The report's query on `scene` (as the link restores it).
    pub fn query(&self, scene: &Scene) -> Query {
        self.link(Vec::new()).resolve(scene, None).0
    }

    /// The stored futures as the round's prediction, when `scene` and `query` are the report's.
    pub fn prediction(&self, scene: &Scene, query: &Query) -> Option<ModelPrediction> {
        if scene.id != self.report.scene || *query != self.query(scene) {
            return None;
        }
        let name = format!("report: {}", self.index.model);
        Some(from_report(&name, self.index.loss, &self.index.config, scene, self.report.futures.clone()))
    }
}

impl Analysis {
    /// Reads the served report's index into [`Analysis::report`].
    pub fn load_report(&self) {
        let a = *self;
        spawn_local(async move {
            let state = match api::fetch_report_index().await {
                Ok(Some(index)) => ReportState::Ready(Arc::new(index)),
                Ok(None) => ReportState::None,
                Err(e) => ReportState::Failed(e),
            };
            a.report.set(state);
        });
    }

    /// Opens report scene `id` with its stored futures and the task's query.
    pub fn open_report_scene(&self, id: String) {
        let a = *self;
        let ReportState::Ready(index) = a.report.get_untracked() else { return };
        a.selected_scene.set(Some(id.clone()));
        a.loaded.set(super::Loaded::Loading(id.clone()));
        spawn_local(async move {
            let fetched = async {
                let report = api::fetch_scene_report(&id).await?;
                let scene = api::fetch_scene_by_id(&id).await?;
                Ok::<_, String>((report, scene))
            };
            let result = fetched.await;
            if a.selected_scene.get_untracked().as_deref() != Some(id.as_str()) {
                return;
            }
            match result {
                Ok((report, scene)) => {
                    let stored = StoredScene { index, report: Arc::new(report) };
                    let link = stored.link(a.selected_models.get_untracked());
                    a.stored.set(Some(stored));
                    a.open_scene(Arc::new(scene), Some(link));
                }
                Err(e) => a.loaded.set(super::Loaded::Failed(e)),
            }
        });
    }
}
