//! CMP's gain split by whether the simulator makes an agent depend on the AV.
//!
//! Conditioning on the AV's future (CMP) can only help with an agent through what that future
//! says about it. In a synthetic scene that is measurable: re-run the scene once per behavioural
//! intervention on the AV ([`data::synthetic::counterfactual::dependence`]); an agent some re-run
//! moves by more than 2 m *depends on the AV*, every other agent's future is the same whatever
//! the AV does. [`DependenceScorer`] scores the CMP and MP views of the other agents on the two
//! groups apart (`eval` prints it beside CMP against MP on everyone). On the dependent agents
//! CMP can gain through the AV's effect on them (a follower braking behind it); on the others
//! only through what the AV's future reveals about them (the AV slowing behind a leader says the
//! leader slowed), never through an effect.
//!
//! Real scenes (no simulator to re-run) and synthetic scenes that cannot be re-run (another
//! generator version) are left out of the split and counted with the reason.

use crate::evaluate::{EvalOptions, EvalReport, EvalTask, ScoredView, Scorer, horizons_for};
use data::synthetic::counterfactual::{CounterfactualError, dependence};
use model::nn::loss::LossFormulation;
use model::output::metrics::POOLED;
use scene::{AgentKind, Scene};
use serde::Serialize;
use std::collections::{BTreeSet, HashMap};

/// The AV-dependent agents (ids) of every scene that could be re-run, and why the others could
/// not.
#[derive(Debug, Clone, Default)]
pub struct Dependences {
    dependent: HashMap<String, BTreeSet<String>>,
    /// `(scene id, reason)` of the scenes left out.
    pub left_out: Vec<(String, String)>,
}

impl Dependences {
    /// Re-runs every scene of `scenes` under the AV's behavioural interventions (seven
    /// simulations a synthetic scene; a real scene is left out at once).
    pub fn measure<'a>(scenes: impl IntoIterator<Item = &'a Scene>) -> Self {
        let mut out = Dependences::default();
        for scene in scenes {
            let Some(av) = scene.av else {
                out.left_out.push((scene.id.clone(), "no AV".into()));
                continue;
            };
            match dependence(scene, av) {
                Ok(d) => {
                    out.dependent.insert(scene.id.clone(), d.dependent);
                }
                Err(CounterfactualError::NotSynthetic(_)) => {
                    out.left_out.push((scene.id.clone(), "not synthetic: no simulator to re-run".into()))
                }
                Err(e) => out.left_out.push((scene.id.clone(), e.to_string())),
            }
        }
        out
    }

    /// Scenes with a measured dependence.
    pub fn scenes(&self) -> usize {
        self.dependent.len()
    }

    /// The AV-dependent agent ids of scene `id`; `None` when it was left out.
    pub fn of(&self, id: &str) -> Option<&BTreeSet<String>> {
        self.dependent.get(id)
    }
}

/// One group of agents (all of them, or one kind): how many, and their minADE at the longest
/// horizon under CMP, under MP and for constant velocity (the same under both: it never reads
/// the AV's future).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroupRow {
    /// `all`, or the agent kind.
    pub kind: String,
    pub agents: usize,
    pub cmp_min_ade: Option<f64>,
    pub mp_min_ade: Option<f64>,
    /// `cmp / mp − 1`: negative when showing the AV's future helps.
    pub cmp_change: Option<f64>,
    pub cv_min_ade: Option<f64>,
}

impl GroupRow {
    /// The `kind` rows of a group's CMP and MP reports at their longest horizon; `None` when
    /// the group has no such agents.
    fn of(cmp: &EvalReport, mp: &EvalReport, kind: &str) -> Option<GroupRow> {
        let h = mp.model.marginal.iter().map(|row| row.horizon.clone()).next_back()?;
        let m = mp.model.marginal_row(&h, kind)?;
        let cmp_min_ade = cmp.model.marginal_row(&h, kind).and_then(|row| row.min_ade);
        Some(GroupRow {
            kind: kind.to_string(),
            agents: m.agents,
            cmp_min_ade,
            mp_min_ade: m.min_ade,
            cmp_change: cmp_min_ade.zip(m.min_ade).map(|(c, m)| c / m - 1.0),
            cv_min_ade: mp.constant_velocity.marginal_row(&h, kind).and_then(|row| row.min_ade),
        })
    }

    fn empty(kind: &str) -> GroupRow {
        GroupRow {
            kind: kind.into(),
            agents: 0,
            cmp_min_ade: None,
            mp_min_ade: None,
            cmp_change: None,
            cv_min_ade: None,
        }
    }
}

/// CMP against MP on the AV-dependent and on the other agents.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DependenceReport {
    /// Scenes split.
    pub scenes: usize,
    pub dependent: GroupRow,
    pub independent: GroupRow,
    /// The same by agent kind (kinds with agents in the group).
    pub dependent_by_kind: Vec<GroupRow>,
    pub independent_by_kind: Vec<GroupRow>,
    /// Scenes not split (real, or not re-runnable), with the first reason.
    pub scenes_left_out: usize,
    pub first_left_out: Option<(String, String)>,
}

/// Scores the [`EvalTask::CmpOthers`] and [`EvalTask::MpOthers`] views of
/// [`crate::evaluate::evaluate_views_into`] on the AV-dependent and the other agents apart.
pub struct DependenceScorer {
    dependences: Dependences,
    formulation: LossFormulation,
    num_futures: usize,
    options: EvalOptions,
    /// `[cmp dependent, mp dependent, cmp independent, mp independent]`, made at the first view
    /// (the horizons are the first prepared scene's).
    scorers: Option<[Scorer; 4]>,
    /// Scenes split (counted on their MP view: one a scene).
    scenes: usize,
}

impl DependenceScorer {
    pub fn new(
        dependences: Dependences,
        formulation: LossFormulation,
        num_futures: usize,
        options: &EvalOptions,
    ) -> Self {
        DependenceScorer { dependences, formulation, num_futures, options: options.clone(), scorers: None, scenes: 0 }
    }

    /// Adds one scored view; views of other tasks and scenes without a dependence are skipped.
    pub fn add(&mut self, view: &ScoredView<'_>) {
        let task_offset = match view.task {
            EvalTask::CmpOthers => 0,
            EvalTask::MpOthers => 1,
            _ => return,
        };
        let Some(dependent) = self.dependences.of(&view.original.id) else { return };
        if view.task == EvalTask::MpOthers {
            self.scenes += 1;
        }
        let scorers = self.scorers.get_or_insert_with(|| {
            let horizons = horizons_for(&self.options, view.prepared);
            std::array::from_fn(|k| {
                let task = if k % 2 == 0 { EvalTask::CmpOthers } else { EvalTask::MpOthers };
                Scorer::new(
                    self.formulation,
                    self.num_futures,
                    horizons.clone(),
                    &EvalOptions { task, ..self.options.clone() },
                )
            })
        });
        let agents = &view.prepared.agents;
        let is_dependent = |a: usize| agents.get(a).is_some_and(|agent| dependent.contains(&agent.id));
        scorers[task_offset].add(view.prepared, &view.prediction.restricted(is_dependent));
        scorers[2 + task_offset].add(view.prepared, &view.prediction.restricted(|a| !is_dependent(a)));
    }

    /// The report: each group's CMP and MP minADE at the longest horizon.
    pub fn finish(self) -> DependenceReport {
        let reports = self.scorers.map(|s| s.map(Scorer::finish));
        let group = |k: usize| match &reports {
            Some(r) => (
                GroupRow::of(&r[k], &r[k + 1], POOLED).unwrap_or_else(|| GroupRow::empty(POOLED)),
                AgentKind::ALL
                    .iter()
                    .filter_map(|kind| GroupRow::of(&r[k], &r[k + 1], kind.as_str()))
                    .filter(|row| row.agents > 0)
                    .collect(),
            ),
            None => (GroupRow::empty(POOLED), Vec::new()),
        };
        let ((dependent, dependent_by_kind), (independent, independent_by_kind)) = (group(0), group(2));
        DependenceReport {
            scenes: self.scenes,
            dependent,
            independent,
            dependent_by_kind,
            independent_by_kind,
            scenes_left_out: self.dependences.left_out.len(),
            first_left_out: self.dependences.left_out.first().cloned(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluate::Prediction;
    use data::synthetic::{GeneratorConfig, Split, generate};
    use model::input::features::{FeatureConfig, scene_features};
    use model::input::masks::TaskMask;
    use model::output::forecast::{AgentForecast, AgentTruth};

    /// One future per other agent to predict: its truth, moved by `offset(agent)` metres along x
    /// at every step (its ADE is that offset).
    fn predict(scene: &Scene, offset: &dyn Fn(usize) -> f32) -> Prediction {
        let av = scene.av.unwrap();
        let mask = TaskMask::motion_prediction(scene);
        let features = scene_features(scene, &mask, &FeatureConfig::new(8)).expect("features");
        let scored: Vec<usize> = scene.to_predict.iter().copied().filter(|&a| a != av).collect();
        let truths: Vec<AgentTruth> =
            scored.iter().map(|&a| AgentTruth::from_scene(scene, a, &features.frame)).collect();
        let agents: Vec<AgentForecast> = truths
            .iter()
            .map(|t| {
                let d = offset(t.agent);
                let moved = t.positions.iter().map(|p| [p[0] + d, p[1], p[2]]).collect();
                AgentForecast::certain(t.agent, moved, t.headings.clone())
            })
            .collect();
        Prediction::certain(scene.id.clone(), features, agents, truths)
    }

    #[test]
    fn cmp_and_mp_are_scored_on_the_dependent_and_the_other_agents_apart() {
        let mut scenes: Vec<Scene> = (0..6).map(|i| generate(&GeneratorConfig::default(), 9, Split::Test, i)).collect();
        let mut real = scenes[0].clone();
        real.id = "a-real-scene".into();
        real.metadata.extra.remove("generator");
        scenes.push(real);
        let dependences = Dependences::measure(&scenes);
        assert_eq!(dependences.scenes(), 6);
        assert_eq!(
            dependences.left_out,
            vec![("a-real-scene".to_string(), "not synthetic: no simulator to re-run".to_string())]
        );
        let options = EvalOptions::default();
        let mut scorer = DependenceScorer::new(dependences.clone(), LossFormulation::Joint, 1, &options);
        let (mut dependent, mut others) = (0, 0);
        for scene in &scenes {
            let ids = dependences.of(&scene.id);
            let is_dependent = |a: usize| ids.is_some_and(|ids| ids.contains(&scene.agents[a].id));
            // MP misses everyone by 1 m; CMP gets the dependent agents exactly, the others 3 m off.
            let mp = predict(scene, &|_| 1.0);
            let cmp = predict(scene, &|a| if is_dependent(a) { 0.0 } else { 3.0 });
            if ids.is_some() {
                dependent += mp.truths.iter().filter(|t| is_dependent(t.agent)).count();
                others += mp.truths.iter().filter(|t| !is_dependent(t.agent)).count();
            }
            for (task, prediction) in [(EvalTask::MpOthers, &mp), (EvalTask::CmpOthers, &cmp), (EvalTask::Mp, &cmp)] {
                scorer.add(&ScoredView { task, original: scene, prepared: scene, prediction });
            }
        }
        assert!(dependent > 0 && others > 0, "both groups have agents: {dependent}, {others}");
        let report = scorer.finish();
        assert_eq!(report.scenes, 6);
        assert_eq!((report.dependent.agents, report.independent.agents), (dependent, others));
        let close = |v: Option<f64>, want: f64| assert!((v.unwrap() - want).abs() < 1e-5, "{v:?} against {want}");
        close(report.dependent.cmp_min_ade, 0.0);
        close(report.dependent.mp_min_ade, 1.0);
        close(report.dependent.cmp_change, -1.0);
        close(report.independent.cmp_min_ade, 3.0);
        close(report.independent.mp_min_ade, 1.0);
        assert_eq!(report.scenes_left_out, 1);
        for (all, kinds) in
            [(&report.dependent, &report.dependent_by_kind), (&report.independent, &report.independent_by_kind)]
        {
            assert_eq!(kinds.iter().map(|k| k.agents).sum::<usize>(), all.agents, "{kinds:?}");
            assert!(
                kinds
                    .iter()
                    .all(|k| k.kind != POOLED && (k.cmp_change.unwrap() - all.cmp_change.unwrap()).abs() < 1e-5),
                "{kinds:?}"
            );
        }
    }
}
