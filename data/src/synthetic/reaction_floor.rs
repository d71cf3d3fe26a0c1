//! The reaction floor: how close to the true reaction a predictor can come that knows the
//! simulator, the past and the intervened agent's two futures, but not who is driving the others.
//!
//! `eval --counterfactuals` scores a model's predicted change of every other agent (its future
//! under the counterfactual minus its future under the factual, the intervened agent shown in
//! both) against the re-run's true change (`reaction_error_m`, beside `no_reaction_error_m`, the
//! error of predicting no change). Part of the true change follows from what a model is shown
//! (where everybody is, the intervened agent's two futures); part from what no scene shows:
//! every driver's hidden parameters (desired speed, headway, gap acceptance, courtesy, reaction
//! time: `driver.rs`). This module measures that part. For each pair it re-runs the factual
//! scene `K` times with every other agent's parameters drawn anew from its kind's prior at the
//! current step ([`counterfactual_other_drivers`]: the same past, other drivers behind it), the
//! intervened agent imposed on its recorded factual future and then on its counterfactual one
//! (`Intervention::Path`, as CMP shows them), and predicts each agent's change by the mean of the
//! `K` draws' changes: the prediction of a model that knew the simulator but not the drivers. Its
//! error against the true change is the floor that a learned model's `reaction_error_m` is
//! compared with, scored on the same agents and steps as `eval` scores (the other agents to
//! predict whose true future moves by more than [`REACTION_THRESHOLD_M`], at the future steps of
//! the model's time stride valid in both scenes).
//!
//! An estimate, not a bound. Draws from the prior ignore what the past says of a driver (a car
//! cruising at 15 m/s does not want 9), which raises the floor; the agents keep their routes
//! (where an agent will turn is hidden too), which lowers it — unless `routes` draws them anew too
//! ([`counterfactual_other_drivers_and_routes`]: uniformly among the routes each can still take
//! from where it is, which ignores what the past says of where it goes, so that floor errs the
//! other way); the mean is not the best point
//! under a distance (the geometric median is), which raises it a little. The replay — the same
//! two imposed futures without new drivers — checks that imposing the futures reproduces the
//! re-run (`replay_error_m`, about 0 when it does).

use super::counterfactual::{
    CounterfactualError, Intervention, REACTION_THRESHOLD_M, counterfactual, counterfactual_other_drivers,
    counterfactual_other_drivers_and_routes,
};
use scene::{Scene, Stride};
use serde::Serialize;
use std::collections::BTreeMap;

/// Why a pair has no floor.
#[derive(Debug, thiserror::Error)]
pub enum FloorError {
    #[error("{scene}: not a counterfactual re-run of {factual} (its metadata names {of:?})")]
    NotItsRerun { scene: String, factual: String, of: Option<String> },
    #[error("{scene}: the intervened agent {agent:?} is not in both scenes")]
    MissingAgent { scene: String, agent: Option<String> },
    #[error(
        "{scene}: the intervened agent {agent} is not seen at every future step (step {step}), so its future cannot be imposed"
    )]
    IncompleteFuture { scene: String, agent: String, step: usize },
    #[error(transparent)]
    Rerun(#[from] CounterfactualError),
}

/// Sums over the scored agent-steps of one set of pairs.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct FloorSums {
    pub pairs: usize,
    pub reacting_agents: usize,
    pub steps: usize,
    /// Σ |true change|: the error of predicting no change.
    pub no_reaction: f64,
    /// Σ |mean change of the draws − true change|.
    pub floor: f64,
    /// Σ |replay's change − true change|.
    pub replay: f64,
    /// Σ over draws, mean per draw, of |that draw's change − true change|: one sampled driver.
    pub one_draw: f64,
}

impl FloorSums {
    fn add(&mut self, other: &FloorSums) {
        self.pairs += other.pairs;
        self.reacting_agents += other.reacting_agents;
        self.steps += other.steps;
        self.no_reaction += other.no_reaction;
        self.floor += other.floor;
        self.replay += other.replay;
        self.one_draw += other.one_draw;
    }

    /// The means per scored agent-step, metres (`None` with nothing scored).
    pub fn report(&self) -> FloorMetrics {
        let mean = |sum: f64| (self.steps > 0).then(|| sum / self.steps as f64);
        FloorMetrics {
            pairs: self.pairs,
            reacting_agents: self.reacting_agents,
            no_reaction_error_m: mean(self.no_reaction),
            floor_error_m: mean(self.floor),
            floor_ratio: (self.no_reaction > 0.0).then(|| self.floor / self.no_reaction),
            one_draw_error_m: mean(self.one_draw),
            replay_error_m: mean(self.replay),
        }
    }
}

/// The floor of a set of pairs, as `eval` reports a model's reaction.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FloorMetrics {
    pub pairs: usize,
    pub reacting_agents: usize,
    /// Mean |true change|: `eval`'s `no_reaction_error_m` on the same agents and steps.
    pub no_reaction_error_m: Option<f64>,
    /// Mean error of the draws' mean change: the floor, against `eval`'s `reaction_error_m`.
    pub floor_error_m: Option<f64>,
    /// `floor_error_m / no_reaction_error_m`, against a model's reaction error over not reacting.
    pub floor_ratio: Option<f64>,
    /// Mean error of one draw's change (a predictor that guesses one set of drivers).
    pub one_draw_error_m: Option<f64>,
    /// Mean error of the replay without new drivers: how well imposing the futures reproduces
    /// the re-run (about 0).
    pub replay_error_m: Option<f64>,
}

/// The floor of a set of pairs, in all and per intervention.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FloorReport {
    pub draws: u32,
    /// The other agents' routes were drawn anew too (`pair_floor`'s `routes`).
    pub routes_redrawn: bool,
    pub all: FloorMetrics,
    pub by_intervention: BTreeMap<String, FloorMetrics>,
    /// Pairs without a floor, with the reason (an intervened agent that leaves the map before
    /// the last step cannot have its future imposed).
    pub skipped: Vec<String>,
}

/// Adds up the floors of pairs, per intervention.
#[derive(Debug, Clone, Default)]
pub struct FloorAccumulator {
    all: FloorSums,
    by_intervention: BTreeMap<String, FloorSums>,
    skipped: Vec<String>,
}

impl FloorAccumulator {
    /// Adds one pair's sums under its intervention's name.
    pub fn add(&mut self, intervention: &str, sums: &FloorSums) {
        self.all.add(sums);
        self.by_intervention.entry(intervention.to_string()).or_default().add(sums);
    }

    /// Records a pair that has no floor, and why.
    pub fn skip(&mut self, why: String) {
        self.skipped.push(why);
    }

    pub fn finish(self, draws: u32, routes_redrawn: bool) -> FloorReport {
        FloorReport {
            draws,
            routes_redrawn,
            all: self.all.report(),
            by_intervention: self.by_intervention.iter().map(|(k, v)| (k.clone(), v.report())).collect(),
            skipped: self.skipped,
        }
    }
}

fn future_path(scene: &Scene, agent: usize) -> Result<Vec<[f64; 2]>, FloorError> {
    let t = &scene.agents[agent].track;
    (scene.timing.current_step + 1..scene.timing.num_steps)
        .map(|k| {
            if t.valid.get(k).copied().unwrap_or(false) {
                Ok([t.x[k], t.y[k]])
            } else {
                Err(FloorError::IncompleteFuture {
                    scene: scene.id.clone(),
                    agent: scene.agents[agent].id.clone(),
                    step: k,
                })
            }
        })
        .collect()
}

/// Position of the agent with `id` at every step of `scene` (`None` where absent or not valid).
fn positions(scene: &Scene, id: &str) -> Vec<Option<[f64; 2]>> {
    let n = scene.timing.num_steps;
    match scene.agents.iter().find(|a| a.id == id) {
        Some(a) => (0..n)
            .map(|k| a.track.valid.get(k).copied().unwrap_or(false).then(|| [a.track.x[k], a.track.y[k]]))
            .collect(),
        None => vec![None; n],
    }
}

/// The change (second minus first) of agent `id` at every step where both scenes see it.
fn change(first: &Scene, second: &Scene, id: &str) -> Vec<Option<[f64; 2]>> {
    positions(first, id)
        .into_iter()
        .zip(positions(second, id))
        .map(|(a, b)| Some([b?[0] - a?[0], b?[1] - a?[1]]))
        .collect()
}

/// A scored step and the true change there.
type ScoredStep = (usize, [f64; 2]);

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// The floor of one pair (`counterfactual` a re-run of `factual`) with `draws` new sets of
/// drivers (module docs), scored at every `stride`-th future step — the steps a model of that
/// time stride predicts and `eval` scores (its scenes are subsampled: `Scene::subsample`).
pub fn pair_floor(
    factual: &Scene,
    counterfactual_scene: &Scene,
    draws: u32,
    stride: usize,
    routes: bool,
) -> Result<FloorSums, FloorError> {
    let extra = &counterfactual_scene.metadata.extra;
    let of = extra.get("counterfactual_of");
    if of != Some(&factual.id) {
        return Err(FloorError::NotItsRerun {
            scene: counterfactual_scene.id.clone(),
            factual: factual.id.clone(),
            of: of.cloned(),
        });
    }
    let agent_id = extra.get("intervened_agent");
    let find = |s: &Scene| agent_id.and_then(|id| s.agents.iter().position(|a| &a.id == id));
    let (Some(f_agent), Some(c_agent)) = (find(factual), find(counterfactual_scene)) else {
        return Err(FloorError::MissingAgent { scene: counterfactual_scene.id.clone(), agent: agent_id.cloned() });
    };
    let shown = (
        Intervention::Path(future_path(factual, f_agent)?),
        Intervention::Path(future_path(counterfactual_scene, c_agent)?),
    );
    // The reacting agents and their true change at each scored step, from the recorded pair.
    let kept: Vec<usize> = Stride::new(stride.max(1), &factual.timing).future_steps(factual.timing.num_steps).collect();
    let reacting: Vec<(String, Vec<ScoredStep>)> = scored(factual, counterfactual_scene, c_agent)
        .into_iter()
        .filter_map(|id| {
            let truth = change(factual, counterfactual_scene, &id);
            let steps: Vec<ScoredStep> = kept.iter().filter_map(|&k| truth[k].map(|t| (k, t))).collect();
            let shift = steps.iter().map(|&(_, t)| dist(t, [0.0, 0.0])).fold(0.0, f64::max);
            (shift > REACTION_THRESHOLD_M).then_some((id, steps))
        })
        .collect();
    let mut sums = FloorSums { pairs: 1, reacting_agents: reacting.len(), ..FloorSums::default() };
    if reacting.is_empty() {
        return Ok(sums);
    }
    // Each reacting agent's change at every step in the two re-runs of one set of drivers.
    let rerun = |draw: Option<u32>| -> Result<Vec<Vec<Option<[f64; 2]>>>, FloorError> {
        let run = |shown: &Intervention| match draw {
            None => counterfactual(factual, f_agent, shown),
            Some(k) if routes => counterfactual_other_drivers_and_routes(factual, f_agent, shown, k),
            Some(k) => counterfactual_other_drivers(factual, f_agent, shown, k),
        };
        let (f, c) = (run(&shown.0)?.scene, run(&shown.1)?.scene);
        Ok(reacting.iter().map(|(id, _)| change(&f, &c, id)).collect())
    };
    let replay = rerun(None)?;
    let drawn = (0..draws).map(|k| rerun(Some(k))).collect::<Result<Vec<_>, _>>()?;
    for (a, (_, steps)) in reacting.iter().enumerate() {
        for &(k, t) in steps {
            // A draw in which the agent is not seen at this step in both re-runs (it left the map
            // earlier, or arrived later) says nothing here; with no draw at all, no change.
            let seen: Vec<[f64; 2]> = drawn.iter().filter_map(|d| d[a][k]).collect();
            let n = seen.len().max(1) as f64;
            let mean = [seen.iter().map(|p| p[0]).sum::<f64>() / n, seen.iter().map(|p| p[1]).sum::<f64>() / n];
            sums.steps += 1;
            sums.no_reaction += dist(t, [0.0, 0.0]);
            sums.floor += dist(t, mean);
            sums.replay += dist(t, replay[a][k].unwrap_or([0.0, 0.0]));
            sums.one_draw +=
                if seen.is_empty() { dist(t, [0.0, 0.0]) } else { seen.iter().map(|&p| dist(t, p)).sum::<f64>() / n };
        }
    }
    Ok(sums)
}

/// The agents `eval` scores in a pair: the counterfactual's agents to predict but the
/// intervened one, by id.
fn scored(factual: &Scene, counterfactual_scene: &Scene, intervened: usize) -> Vec<String> {
    counterfactual_scene
        .to_predict
        .iter()
        .filter(|&&a| a != intervened)
        .map(|&a| counterfactual_scene.agents[a].id.clone())
        .filter(|id| factual.agents.iter().any(|b| &b.id == id))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{GeneratorConfig, Split, generate};

    fn pair(index: u64) -> Option<(Scene, Scene)> {
        let scene = generate(&GeneratorConfig::default(), 5, Split::Test, index);
        let av = scene.av?;
        let cf = counterfactual(&scene, av, &Intervention::Stop).ok()?;
        Some((scene, cf.scene))
    }

    #[test]
    fn new_drivers_keep_the_past_and_change_the_future() {
        let (scene, _) = (0..8).find_map(pair).expect("a scene whose AV can stop");
        let av = scene.av.unwrap();
        let own = Intervention::Path(future_path(&scene, av).unwrap());
        let a = counterfactual_other_drivers(&scene, av, &own, 0).unwrap().scene;
        let again = counterfactual_other_drivers(&scene, av, &own, 0).unwrap().scene;
        assert_eq!(a.agents, again.agents, "the same draw gives the same drivers");
        let b = counterfactual_other_drivers(&scene, av, &own, 1).unwrap().scene;
        let c = scene.timing.current_step;
        let moved = |s: &Scene| {
            scene
                .agents
                .iter()
                .filter(|x| x.track.valid[c])
                .filter_map(|x| {
                    let y = s.agents.iter().find(|y| y.id == x.id)?;
                    (c + 1..scene.timing.num_steps)
                        .filter(|&k| x.track.valid[k] && y.track.valid[k])
                        .map(|k| (x.track.x[k] - y.track.x[k]).hypot(x.track.y[k] - y.track.y[k]))
                        .reduce(f64::max)
                })
                .fold(0.0, f64::max)
        };
        assert!(moved(&a) > 0.5 && moved(&b) > 0.5, "new drivers left every future as it was");
        assert!(moved(&a) != moved(&b), "two draws gave the same drivers");
    }

    #[test]
    fn new_routes_send_someone_elsewhere_with_the_same_drivers() {
        // The same draw's parameters with and without new routes (routes are drawn after the
        // parameters, from the same stream): where they differ, a route did it.
        let farthest = |scene: &Scene, a: &Scene, b: &Scene| {
            let last = scene.timing.num_steps - 1;
            scene
                .agents
                .iter()
                .filter_map(|x| {
                    let (p, q) = (a.agents.iter().find(|y| y.id == x.id)?, b.agents.iter().find(|y| y.id == x.id)?);
                    (p.track.valid[last] && q.track.valid[last])
                        .then(|| (p.track.x[last] - q.track.x[last]).hypot(p.track.y[last] - q.track.y[last]))
                })
                .fold(0.0, f64::max)
        };
        let mut largest = 0.0f64;
        for (scene, _) in (0..8).filter_map(pair) {
            let av = scene.av.unwrap();
            let own = Intervention::Path(future_path(&scene, av).unwrap());
            for draw in 0..2 {
                let drivers = counterfactual_other_drivers(&scene, av, &own, draw).unwrap().scene;
                let routes = counterfactual_other_drivers_and_routes(&scene, av, &own, draw).unwrap().scene;
                let again = counterfactual_other_drivers_and_routes(&scene, av, &own, draw).unwrap().scene;
                assert_eq!(routes.agents, again.agents, "the same draw gives the same routes");
                assert!(routes.id.ends_with(&format!("-draw-routes-{draw}")), "{}", routes.id);
                largest = largest.max(farthest(&scene, &drivers, &routes));
            }
        }
        assert!(largest > 10.0, "new routes sent nobody more than {largest:.1} m elsewhere");
    }

    #[test]
    fn the_floor_of_a_pair_is_scored_like_eval_and_the_replay_reproduces_it() {
        let (scene, cf) = (0..8)
            .find_map(|i| pair(i).filter(|(s, c)| pair_floor(s, c, 0, 5, false).is_ok_and(|f| f.reacting_agents > 0)))
            .expect("a pair where somebody reacts");
        let zero = pair_floor(&scene, &cf, 0, 5, false).unwrap();
        // Without draws the prediction is no change: the floor is the no-reaction error.
        assert!((zero.floor - zero.no_reaction).abs() < 1e-9);
        assert!(zero.replay < 0.1 * zero.no_reaction, "replay {} against {}", zero.replay, zero.no_reaction);
        let four = pair_floor(&scene, &cf, 4, 5, false).unwrap();
        assert_eq!((four.reacting_agents, four.steps), (zero.reacting_agents, zero.steps));
        assert!(four.floor < four.no_reaction, "knowing the simulator predicts some of the reaction");
        // The mean is never farther than the average draw (the distance is convex).
        assert!(four.floor <= four.one_draw + 1e-9);
    }

    #[test]
    fn a_scene_that_is_not_the_rerun_of_the_other_is_refused() {
        let (scene, cf) = (0..8).find_map(pair).unwrap();
        let other = generate(&GeneratorConfig::default(), 5, Split::Test, 99);
        let err = pair_floor(&other, &cf, 1, 5, false).unwrap_err().to_string();
        assert!(err.contains("not a counterfactual re-run of"), "{err}");
        assert!(pair_floor(&cf, &scene, 1, 5, false).is_err());
    }
}
