//! What comes from the server or the user's disk: the scene and model listings, a scene, the
//! weights of the selected models, and the state a share link restores on them.

use super::{Analysis, Loaded, Round, WeightsState};
use crate::api;
use crate::query::Query;
use crate::share::ShareState;
use crate::view::ViewTransform;
use leptos::prelude::*;
use leptos::task::spawn_local;
use model::nn::loss::LossFormulation;
use scene::Scene;
use scene::listing::SceneListItem;
use std::sync::Arc;

impl Analysis {
    /// Lists the server's scenes into [`Analysis::scenes`].
    pub fn load_scenes(&self) {
        let a = *self;
        spawn_local(async move {
            let list = api::list_scenes().await;
            a.scenes.set(Some(list));
        });
    }

    /// Fetches and shows the scene of `item` (by its content-addressed URL); a late answer for a
    /// scene no longer selected is dropped. The link's state is applied to the scene it names
    /// once that scene arrives.
    pub fn select_scene(&self, item: SceneListItem) {
        let a = *self;
        if a.stored.with_untracked(|s| s.as_ref().is_some_and(|s| s.report.scene != item.summary.id)) {
            a.stored.set(None);
        }
        let id = item.summary.id.clone();
        a.selected_scene.set(Some(id.clone()));
        a.scene_file.set(None);
        a.loaded.set(Loaded::Loading(id.clone()));
        spawn_local(async move {
            let result = api::fetch_scene(&item).await;
            if a.selected_scene.get_untracked().as_deref() != Some(id.as_str()) {
                return;
            }
            match result {
                Ok(scene) => a.open_scene(Arc::new(scene), a.pending_link.try_update_value(|l| l.take()).flatten()),
                Err(e) => a.loaded.set(Loaded::Failed(e)),
            }
        });
    }

    /// Once the scene list has arrived (and nothing is selected yet): opens the link's scene,
    /// or the first one (saying so when the link names a scene the server does not have).
    pub fn open_linked_scene(&self) {
        if let Some(Ok(list)) = self.scenes.get()
            && self.selected_scene.get_untracked().is_none()
            && let Some(first) = list.first()
        {
            let asked = self.pending_link.with_value(|l| l.as_ref().and_then(|l| l.scene.clone()));
            let file = self.pending_link.with_value(|l| l.as_ref().and_then(|l| l.file.clone()));
            let item = match asked {
                Some(id) => match list.iter().find(|s| s.summary.id == id) {
                    Some(item) => item.clone(),
                    None if let Some(file) = file => {
                        // A scene of the link's dataset file: the page asks for the file, and
                        // shows a server scene meanwhile (with the link's models).
                        let link = self.pending_link.try_update_value(|l| l.take()).flatten().unwrap_or_default();
                        let models = ShareState { models: link.models.clone(), ..ShareState::new() };
                        self.pending_link.set_value(Some(models));
                        self.link_problems.update(|p| {
                            p.push(format!(
                                "scene: “{id}” is a scene of your file {file}; open that file to restore this link (showing {} until then)",
                                first.summary.id
                            ))
                        });
                        self.await_file(file, id, link);
                        first.clone()
                    }
                    None => {
                        self.link_problems.update(|p| {
                            p.push(format!(
                                "scene: the server has no scene “{id}”; opened {} instead",
                                first.summary.id
                            ))
                        });
                        first.clone()
                    }
                },
                None => first.clone(),
            };
            self.select_scene(item);
        }
    }

    /// A link navigated to in the open page — pasted into the address bar, or reached by Back or
    /// Forward: its state restored in place, with the same messages for what it cannot restore
    /// as on a fresh load. The page's own state is left alone.
    pub fn restore_link(&self, fragment: &str) {
        let (link, mut problems) = ShareState::parse(fragment);
        if self.scene_untracked().is_some() && link == self.share_state() {
            return;
        }
        // What the URL now says is no new exploration step: do not push it again.
        self.history_key.set_value(Some(super::history_key(&link)));
        if let Some(Ok(models)) = self.models.get_untracked() {
            let (known, unknown): (Vec<String>, Vec<String>) =
                link.models.iter().cloned().partition(|m| models.iter().any(|x| &x.card.id == m));
            if !unknown.is_empty() {
                problems.push(format!("models: the server has no model {}; left out", unknown.join(", ")));
            }
            if !known.is_empty() && known != self.selected_models.get_untracked() {
                self.selected_models.set(known);
            }
        }
        self.layout.set(link.layout);
        self.show_truth.set(link.show_truth);
        self.show_uncertainty.set(link.show_uncertainty);
        self.show_rerun.set(link.show_rerun);
        self.selected_future.set(link.selected_future);
        let current = self.scene_untracked();
        let wanted = link.scene.clone().or_else(|| current.as_ref().map(|s| s.id.clone()));
        match (wanted, current) {
            (Some(id), Some(scene)) if scene.id == id => {
                self.link_problems.set(problems);
                self.open_scene(scene, Some(link));
            }
            (Some(id), current) => {
                let item = self.scenes.with_untracked(|l| {
                    l.as_ref().and_then(|l| l.as_ref().ok()?.iter().find(|s| s.summary.id == id).cloned())
                });
                match item {
                    Some(item) => {
                        self.link_problems.set(problems);
                        self.pending_link.set_value(Some(link));
                        self.select_scene(item);
                    }
                    None => {
                        let kept = current.map_or_else(|| "nothing".to_string(), |s| s.id.clone());
                        match link.file.clone() {
                            // A scene of a dataset file: ask for the file (or find the scene in one
                            // already opened).
                            Some(file) => {
                                problems.push(format!(
                                    "scene: “{id}” is a scene of your file {file}; open that file to restore this link (showing {kept} until then)"
                                ));
                                self.link_problems.set(problems);
                                self.await_file(file, id, link);
                            }
                            None => {
                                problems.push(format!("scene: the server has no scene “{id}”; kept {kept}"));
                                self.link_problems.set(problems);
                            }
                        }
                    }
                }
            }
            (None, _) => self.link_problems.set(problems),
        }
    }

    /// Shows a scene the user opened from disk.
    pub fn open_file(&self, scene: Scene) {
        self.stored.set(None);
        self.scene_file.set(None);
        self.selected_scene.set(Some(scene.id.clone()));
        self.open_scene(Arc::new(scene), None);
    }

    /// Shows `scene`, restoring what `link` says about it (or starting fresh).
    pub(super) fn open_scene(&self, scene: Arc<Scene>, link: Option<ShareState>) {
        self.previous.set(None);
        self.round.set(Round::default());
        self.editing.set(false);
        self.playing.set(false);
        let Some(link) = link else {
            self.query.set(Query::default());
            self.selected_agent.set(None);
            self.selected_future.set(None);
            self.step.set(scene.timing.current_step);
            self.view.set(None);
            self.loaded.set(Loaded::Ready(scene));
            self.fit_request.update(|n| *n += 1);
            return;
        };
        let horizon = untrack(|| self.first_model_stride(&scene)).map(|s| s.num_future_steps(scene.timing.num_steps));
        let (query, selected, mut problems) = link.resolve(&scene, horizon);
        let last = scene.timing.num_steps.saturating_sub(1);
        let step = match link.step {
            Some(s) if s <= last => s,
            Some(s) => {
                problems.push(format!("step: {s} is past the scene's last step {last}; showing the current step"));
                scene.timing.current_step
            }
            None => scene.timing.current_step,
        };
        self.link_problems.update(|p| p.append(&mut problems));
        self.query.set(query);
        self.selected_agent.set(selected);
        self.step.set(step);
        self.view.set(link.view.map(|v| ViewTransform {
            center_x: v.center_x,
            center_y: v.center_y,
            scale: v.scale.clamp(ViewTransform::MIN_SCALE, ViewTransform::MAX_SCALE),
            width: 0.0,
            height: 0.0,
        }));
        self.loaded.set(Loaded::Ready(scene));
        if link.view.is_none() {
            self.fit_request.update(|n| *n += 1);
        }
    }

    /// Lists the server's models and selects the link's (saying which it does not have), else
    /// the first joint model, else the first.
    pub fn load_models(&self) {
        let a = *self;
        spawn_local(async move {
            let list = api::list_models().await;
            if let Ok(models) = &list {
                let asked = a.pending_link.with_value(|l| l.as_ref().map(|l| l.models.clone()).unwrap_or_default());
                let (known, unknown): (Vec<String>, Vec<String>) =
                    asked.into_iter().partition(|m| models.iter().any(|x| &x.card.id == m));
                if !unknown.is_empty() {
                    a.link_problems.update(|p| {
                        p.push(format!("models: the server has no model {}; left out", unknown.join(", ")))
                    });
                }
                let wanted = if known.is_empty() {
                    let joint = models.iter().find(|m| m.card.loss == LossFormulation::Joint);
                    joint.or(models.first()).map(|m| vec![m.card.id.clone()]).unwrap_or_default()
                } else {
                    known
                };
                a.selected_models.set(wanted);
            }
            a.models.set(Some(list));
        });
    }

    /// Fetches the weights of every selected model not fetched yet (from the browser's cache
    /// when it has them), reporting the download's progress, and hands them to the service.
    pub fn fetch_selected_weights(&self) {
        let a = *self;
        let wanted = a.selected_models.get();
        for id in wanted {
            if a.weights.with_untracked(|w| w.contains_key(&id)) {
                continue;
            }
            let Some(item) = a.model_item(&id) else { continue };
            a.weights.update(|w| {
                w.insert(id.clone(), WeightsState::Downloading { bytes: 0, total: item.size_bytes });
            });
            spawn_local(async move {
                let id = item.card.id.clone();
                let set = |state: WeightsState| {
                    a.weights.update(|w| {
                        w.insert(id.clone(), state);
                    })
                };
                let progress = |bytes: usize, total: usize| set(WeightsState::Downloading { bytes, total });
                match api::fetch_weights(&item.weights_url, item.size_bytes, progress).await {
                    Ok((bytes, source)) => match model::artifact::weights::read_header(&bytes) {
                        Ok(_) => {
                            a.service.get_value().add_weights(&id, bytes);
                            set(WeightsState::Ready(source));
                        }
                        Err(e) => set(WeightsState::Failed(format!("{id}: {e}"))),
                    },
                    Err(e) => set(WeightsState::Failed(e)),
                }
            });
        }
    }
}
