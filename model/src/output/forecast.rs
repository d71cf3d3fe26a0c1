//! [`Forecast`]: the model's futures for the evaluated agents of one scene, on the host, in plain
//! arrays the metrics, the CLI and the app all read; [`AgentTruth`]: the matching ground truth.
//! Also the conversions the paper evaluates with: joint-as-marginal, marginal-as-joint (the top
//! `k` agent-future combinations by product of probabilities) and the trajectory aggregation of
//! its Appendix (futures whose final points are within 3.2 m merged, probabilities summed).
//!
//! Everything is in one frame (the scene frame of [`crate::input::features`] when it comes from the
//! model); every metric is invariant to the choice, since all are distances and headings
//! relative to the ground truth.

use crate::input::features::SceneFeatures;
use crate::input::frame::SceneFrame;
use crate::nn::loss::MIN_SCALE;
use scene::{AgentKind, Scene};

/// Radius within which the Appendix merges futures by their final point (metres).
pub const AGGREGATION_RADIUS: f32 = 3.2;

/// The futures of one agent.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AgentForecast {
    /// Index of the agent in the scene.
    pub agent: usize,
    /// `[futures][steps]`: x, y, z of each future step (step 0 is the step after the current one).
    pub positions: Vec<Vec<[f32; 3]>>,
    /// `[futures][steps]`: heading.
    pub headings: Vec<Vec<f32>>,
    /// `[futures][steps]`: Laplace scales of x and y along the predicted heading (metres).
    pub scales: Vec<Vec<[f32; 2]>>,
    /// `[futures]`: marginal probability of each future for this agent (sums to 1).
    pub probabilities: Vec<f32>,
}

impl AgentForecast {
    /// One future, certain (probability 1, unit scales): a deterministic predictor's (constant
    /// velocity, a hand-made prediction in a test).
    pub fn certain(agent: usize, positions: Vec<[f32; 3]>, headings: Vec<f32>) -> AgentForecast {
        let steps = positions.len();
        AgentForecast {
            agent,
            positions: vec![positions],
            headings: vec![headings],
            scales: vec![vec![[1.0, 1.0]; steps]],
            probabilities: vec![1.0],
        }
    }
}

/// The futures of the evaluated agents of one scene.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Forecast {
    pub agents: Vec<AgentForecast>,
    /// `[futures]`: joint probabilities, when future `k` of every agent forms one coherent scene
    /// future (joint model, or marginal-as-joint); `None` for independent per-agent futures.
    pub joint: Option<Vec<f32>>,
}

/// The ground truth of one evaluated agent over the future steps.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentTruth {
    pub agent: usize,
    pub kind: AgentKind,
    /// Length, width, height of the box.
    pub size: [f32; 3],
    /// `[steps]`: x, y, z (step 0 is the step after the current one).
    pub positions: Vec<[f32; 3]>,
    /// `[steps]`: heading.
    pub headings: Vec<f32>,
    /// `[steps]`: speed (m/s).
    pub speeds: Vec<f32>,
    /// `[steps]`: the ground truth exists.
    pub valid: Vec<bool>,
    /// Speed at the current step (scales the miss thresholds); 0 when the current step is invalid.
    pub current_speed: f32,
    /// The state at the current step: position, heading, speed; `None` when that step is invalid.
    /// The start of the trajectory-type classification (Waymo's `ClassifyTrack` starts there).
    pub current: Option<([f32; 3], f32, f32)>,
}

/// Speed of step `s` of agent `a`.
fn speed(scene: &Scene, a: usize, s: usize) -> f32 {
    let t = &scene.agents[a].track;
    t.vx[s].hypot(t.vy[s])
}

impl AgentTruth {
    /// The ground truth of agent `a` of `scene` after the current step, in `frame`.
    pub fn from_scene(scene: &Scene, a: usize, frame: &SceneFrame) -> AgentTruth {
        let agent = &scene.agents[a];
        let track = &agent.track;
        let c = scene.timing.current_step;
        let steps = c + 1..scene.timing.num_steps;
        let pos = |s: usize| frame.to_frame([track.x[s], track.y[s], track.z[s]]);
        let current_valid = track.valid.get(c).copied().unwrap_or(false);
        AgentTruth {
            agent: a,
            kind: agent.kind,
            size: [agent.length, agent.width, agent.height],
            positions: steps.clone().map(pos).collect(),
            headings: steps.clone().map(|s| frame.heading_to_frame(track.heading[s])).collect(),
            speeds: steps.clone().map(|s| speed(scene, a, s)).collect(),
            valid: steps.map(|s| track.valid[s]).collect(),
            current_speed: if current_valid { speed(scene, a, c) } else { 0.0 },
            current: current_valid.then(|| (pos(c), frame.heading_to_frame(track.heading[c]), speed(scene, a, c))),
        }
    }
}

fn softplus(x: f32) -> f32 {
    if x > 20.0 { x } else { x.exp().ln_1p() }
}

fn softmax(logits: &[f32]) -> Vec<f32> {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let exp: Vec<f32> = logits.iter().map(|&l| (l - max).exp()).collect();
    let sum: f32 = exp.iter().sum();
    exp.into_iter().map(|e| e / sum).collect()
}

/// The model's output for one scene of a batch, read back to the host.
#[derive(Debug, Clone, Copy)]
pub struct HostOutput<'a> {
    /// `[batch, futures, agents, time, 7]`, row-major.
    pub trajectories: &'a [f32],
    /// `[batch, futures, agents, time, 7]`.
    pub dims: [usize; 5],
    /// `[batch, futures]` joint logits.
    pub joint_logits: &'a [f32],
    /// `[batch, futures, agents]` marginal logits.
    pub marginal_logits: &'a [f32],
}

impl Forecast {
    /// The forecast of scene `b` of a batch for the scene agents `agents` (those not among the
    /// scene's agent slots are skipped). With `joint`, the futures carry the joint scores;
    /// otherwise each agent's marginal scores.
    pub fn from_output(
        out: HostOutput<'_>,
        b: usize,
        features: &SceneFeatures,
        current_step: usize,
        agents: &[usize],
        joint: bool,
    ) -> Forecast {
        let [_, nf, na, nt, nc] = out.dims;
        let at = |f: usize, a: usize, t: usize, c: usize| out.trajectories[(((b * nf + f) * na + a) * nt + t) * nc + c];
        let joint_probabilities = softmax(&out.joint_logits[b * nf..(b + 1) * nf]);
        let agents = agents
            .iter()
            .filter_map(|&agent| {
                let slot = features.agent_indices.iter().position(|&i| i == agent)?;
                let steps = current_step + 1..nt;
                let scale = |raw: f32| softplus(raw) + MIN_SCALE as f32;
                let marginal: Vec<f32> = (0..nf).map(|f| out.marginal_logits[(b * nf + f) * na + slot]).collect();
                Some(AgentForecast {
                    agent,
                    positions: (0..nf)
                        .map(|f| {
                            steps.clone().map(|t| [at(f, slot, t, 0), at(f, slot, t, 1), at(f, slot, t, 2)]).collect()
                        })
                        .collect(),
                    headings: (0..nf).map(|f| steps.clone().map(|t| at(f, slot, t, 6)).collect()).collect(),
                    scales: (0..nf)
                        .map(|f| steps.clone().map(|t| [scale(at(f, slot, t, 3)), scale(at(f, slot, t, 4))]).collect())
                        .collect(),
                    probabilities: if joint { joint_probabilities.clone() } else { softmax(&marginal) },
                })
            })
            .collect();
        Forecast { agents, joint: joint.then_some(joint_probabilities) }
    }

    /// One certain future per agent ([`AgentForecast::certain`]), as one joint future of
    /// probability 1.
    pub fn certain(agents: Vec<AgentForecast>) -> Forecast {
        Forecast { agents, joint: Some(vec![1.0]) }
    }

    /// Number of futures `F`.
    pub fn num_futures(&self) -> usize {
        self.joint.as_ref().map_or_else(|| self.agents.first().map_or(0, |a| a.probabilities.len()), Vec::len)
    }

    /// Joint-as-marginal: each agent's futures scored by the joint probabilities.
    pub fn joint_as_marginal(&self) -> Forecast {
        let mut out = self.clone();
        if let Some(joint) = &self.joint {
            for a in &mut out.agents {
                a.probabilities = joint.clone();
            }
        }
        out.joint = None;
        out
    }

    /// Marginal-as-joint: the `k` combinations of one future per agent with the largest product of
    /// marginal probabilities (for two agents with 6 futures: the top 6 of the 36 pairs), as `k`
    /// joint futures whose probabilities are the products renormalised. Found by a beam over agents,
    /// exact for the top `k` (each prefix of a top-`k` combination is a top-`k` prefix).
    pub fn marginal_as_joint(&self, k: usize) -> Forecast {
        let mut beam: Vec<(f64, Vec<usize>)> = vec![(1.0, Vec::new())];
        for a in &self.agents {
            let mut next: Vec<(f64, Vec<usize>)> = beam
                .iter()
                .flat_map(|(p, combo)| {
                    a.probabilities.iter().enumerate().map(move |(f, &q)| {
                        let mut c = combo.clone();
                        c.push(f);
                        (p * q as f64, c)
                    })
                })
                .collect();
            next.sort_by(|x, y| y.0.total_cmp(&x.0).then_with(|| x.1.cmp(&y.1)));
            next.truncate(k);
            beam = next;
        }
        let total: f64 = beam.iter().map(|(p, _)| p).sum();
        let joint: Vec<f32> =
            beam.iter().map(|(p, _)| if total > 0.0 { (p / total) as f32 } else { 1.0 / beam.len() as f32 }).collect();
        let agents = self
            .agents
            .iter()
            .enumerate()
            .map(|(i, a)| {
                let pick = |f: &Vec<usize>| f[i];
                AgentForecast {
                    agent: a.agent,
                    positions: beam.iter().map(|(_, c)| a.positions[pick(c)].clone()).collect(),
                    headings: beam.iter().map(|(_, c)| a.headings[pick(c)].clone()).collect(),
                    scales: beam.iter().map(|(_, c)| a.scales[pick(c)].clone()).collect(),
                    probabilities: joint.clone(),
                }
            })
            .collect();
        Forecast { agents, joint: Some(joint) }
    }

    /// The Appendix's aggregation: in descending probability, a future whose final point lies
    /// within `radius` of a kept future's final point (for joint futures: for every agent) is merged
    /// into it, adding its probability. Futures keep their order of probability.
    pub fn aggregate(&self, radius: f32) -> Forecast {
        let final_point = |a: &AgentForecast, f: usize| a.positions[f].last().copied().unwrap_or([0.0; 3]);
        let close = |a: &AgentForecast, f: usize, g: usize| {
            let (p, q) = (final_point(a, f), final_point(a, g));
            (p[0] - q[0]).hypot(p[1] - q[1]) <= radius
        };
        let merge = |order: &[usize], probs: &[f32], same: &dyn Fn(usize, usize) -> bool| {
            let mut kept: Vec<(usize, f32)> = Vec::new();
            for &f in order {
                match kept.iter_mut().find(|(g, _)| same(f, *g)) {
                    Some((_, p)) => *p += probs[f],
                    None => kept.push((f, probs[f])),
                }
            }
            kept
        };
        let by_probability = |probs: &[f32]| {
            let mut order: Vec<usize> = (0..probs.len()).collect();
            order.sort_by(|&x, &y| probs[y].total_cmp(&probs[x]).then(x.cmp(&y)));
            order
        };
        let select = |a: &AgentForecast, kept: &[(usize, f32)]| AgentForecast {
            agent: a.agent,
            positions: kept.iter().map(|&(f, _)| a.positions[f].clone()).collect(),
            headings: kept.iter().map(|&(f, _)| a.headings[f].clone()).collect(),
            scales: kept.iter().map(|&(f, _)| a.scales[f].clone()).collect(),
            probabilities: kept.iter().map(|&(_, p)| p).collect(),
        };
        match &self.joint {
            Some(joint) => {
                let same = |f: usize, g: usize| self.agents.iter().all(|a| close(a, f, g));
                let kept = merge(&by_probability(joint), joint, &same);
                Forecast {
                    agents: self.agents.iter().map(|a| select(a, &kept)).collect(),
                    joint: Some(kept.iter().map(|&(_, p)| p).collect()),
                }
            }
            None => Forecast {
                agents: self
                    .agents
                    .iter()
                    .map(|a| {
                        let kept = merge(&by_probability(&a.probabilities), &a.probabilities, &|f, g| close(a, f, g));
                        select(a, &kept)
                    })
                    .collect(),
                joint: None,
            },
        }
    }

    /// The index of the most likely future of every agent: the joint argmax for joint futures,
    /// each agent's own argmax otherwise.
    pub fn best_futures(&self) -> Vec<usize> {
        let argmax =
            |p: &[f32]| p.iter().enumerate().max_by(|x, y| x.1.total_cmp(y.1).then(y.0.cmp(&x.0))).map_or(0, |m| m.0);
        match &self.joint {
            Some(joint) => vec![argmax(joint); self.agents.len()],
            None => self.agents.iter().map(|a| argmax(&a.probabilities)).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn agent(finals: &[[f32; 2]], probs: &[f32]) -> AgentForecast {
        AgentForecast {
            agent: 0,
            positions: finals.iter().map(|p| vec![[0.0, 0.0, 0.0], [p[0], p[1], 0.0]]).collect(),
            headings: vec![vec![0.0; 2]; finals.len()],
            scales: vec![vec![[1.0; 2]; 2]; finals.len()],
            probabilities: probs.to_vec(),
        }
    }

    #[test]
    fn marginal_as_joint_takes_the_top_products() {
        let a = agent(&[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]], &[0.5, 0.3, 0.2]);
        let b = agent(&[[0.0, 5.0], [1.0, 5.0], [2.0, 5.0]], &[0.6, 0.1, 0.3]);
        let f = Forecast { agents: vec![a, b], joint: None }.marginal_as_joint(3);
        // Products: (0,0) .30, (0,2) .15, (1,0) .18, (2,0) .12, (1,2) .09 …
        let finals: Vec<(f32, f32)> =
            (0..3).map(|k| (f.agents[0].positions[k][1][0], f.agents[1].positions[k][1][0])).collect();
        assert_eq!(finals, vec![(0.0, 0.0), (1.0, 0.0), (0.0, 2.0)]);
        let total = 0.30 + 0.18 + 0.15;
        let joint = f.joint.expect("joint");
        for (p, want) in joint.iter().zip([0.30 / total, 0.18 / total, 0.15 / total]) {
            assert!((p - want).abs() < 1e-6, "{p} vs {want}");
        }
    }

    #[test]
    fn aggregation_merges_within_the_radius_and_sums() {
        // Final points 0, 3.2 (merged: exactly at the radius), 3.3 m from the first (kept).
        let a = agent(&[[0.0, 0.0], [3.2, 0.0], [0.0, 3.3]], &[0.5, 0.2, 0.3]);
        let f = Forecast { agents: vec![a], joint: None }.aggregate(AGGREGATION_RADIUS);
        assert_eq!(f.agents[0].probabilities, vec![0.7, 0.3]);
        assert_eq!(f.agents[0].positions[1][1], [0.0, 3.3, 0.0]);
    }

    #[test]
    fn joint_aggregation_needs_every_agent_close() {
        let a = agent(&[[0.0, 0.0], [1.0, 0.0]], &[0.6, 0.4]);
        let b = agent(&[[0.0, 0.0], [9.0, 0.0]], &[0.6, 0.4]);
        let f = Forecast { agents: vec![a, b], joint: Some(vec![0.6, 0.4]) }.aggregate(AGGREGATION_RADIUS);
        assert_eq!(f.joint, Some(vec![0.6, 0.4]));
    }

    #[test]
    fn joint_as_marginal_copies_the_joint_scores() {
        let a = agent(&[[0.0, 0.0], [1.0, 0.0]], &[0.9, 0.1]);
        let f = Forecast { agents: vec![a], joint: Some(vec![0.25, 0.75]) }.joint_as_marginal();
        assert_eq!(f.agents[0].probabilities, vec![0.25, 0.75]);
        assert_eq!(f.joint, None);
        assert_eq!(f.best_futures(), vec![1]);
    }
}
