//! The user's query in mask space, and how it becomes the model's input: per-agent modes
//! (predict / condition / remove), goals and edited futures, turned into a [`TaskMask`] over the
//! scene as the model sees it ([`ModelConfig::prepare`]) by exactly the rules of
//! `model::input::masks` (MP, CMP, GCP with position-only goals, agents dropped as padding).
//!
//! Everything here is plain data: no DOM, no tensors, so the browser tests check it directly.

use model::config::ModelConfig;
use model::input::masks::TaskMask;
use scene::Scene;
use std::collections::BTreeMap;

/// What the model is told about one agent.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum AgentMode {
    /// Its future is hidden: the model predicts it.
    #[default]
    Predict,
    /// Its recorded (or edited) future is shown: conditional motion prediction.
    Condition,
    /// It is dropped from the scene (padding).
    Remove,
}

impl AgentMode {
    /// The next mode of the cycle predict → condition → remove → predict.
    pub fn next(self) -> AgentMode {
        match self {
            AgentMode::Predict => AgentMode::Condition,
            AgentMode::Condition => AgentMode::Remove,
            AgentMode::Remove => AgentMode::Predict,
        }
    }

    /// One letter for share links: `p`, `c`, `r`.
    pub fn code(self) -> char {
        match self {
            AgentMode::Predict => 'p',
            AgentMode::Condition => 'c',
            AgentMode::Remove => 'r',
        }
    }

    pub fn from_code(c: &str) -> Option<AgentMode> {
        match c {
            "p" => Some(AgentMode::Predict),
            "c" => Some(AgentMode::Condition),
            "r" => Some(AgentMode::Remove),
            _ => None,
        }
    }

    pub fn label(self) -> &'static str {
        match self {
            AgentMode::Predict => "predict",
            AgentMode::Condition => "condition",
            AgentMode::Remove => "remove",
        }
    }
}

/// The query, by scene agent index. Positions are world metres.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Query {
    /// Modes other than [`AgentMode::Predict`].
    pub modes: BTreeMap<usize, AgentMode>,
    /// Goal position of an agent at the last step of the model's horizon.
    pub goals: BTreeMap<usize, [f64; 2]>,
    /// An edited future: world x, y at each future step of the prepared scene (index 0 is the
    /// step after the current one). An edited agent is conditioned on this future.
    pub edited: BTreeMap<usize, Vec<[f64; 2]>>,
}

impl Query {
    pub fn mode(&self, agent: usize) -> AgentMode {
        if self.edited.contains_key(&agent) {
            return AgentMode::Condition;
        }
        self.modes.get(&agent).copied().unwrap_or_default()
    }

    /// Sets a mode; a goal or an edited future of the agent is dropped unless it stays
    /// consistent (a goal only for predicted agents, an edit only for conditioned ones).
    pub fn set_mode(&mut self, agent: usize, mode: AgentMode) {
        if mode == AgentMode::Predict {
            self.modes.remove(&agent);
        } else {
            self.modes.insert(agent, mode);
            self.goals.remove(&agent);
        }
        if mode != AgentMode::Condition {
            self.edited.remove(&agent);
        }
    }

    /// Sets a goal: the agent is predicted towards it.
    pub fn set_goal(&mut self, agent: usize, position: [f64; 2]) {
        self.modes.remove(&agent);
        self.edited.remove(&agent);
        self.goals.insert(agent, position);
    }

    /// Agents the user removed.
    pub fn removed(&self) -> Vec<usize> {
        self.modes.iter().filter(|(_, m)| **m == AgentMode::Remove).map(|(a, _)| *a).collect()
    }

    /// Agents whose future the model is shown (recorded or edited).
    pub fn conditioned(&self) -> Vec<usize> {
        let mut v: Vec<usize> =
            self.modes.iter().filter(|(_, m)| **m == AgentMode::Condition).map(|(a, _)| *a).collect();
        v.extend(self.edited.keys().copied());
        v.sort_unstable();
        v.dedup();
        v
    }

    pub fn is_empty(&self) -> bool {
        self.modes.is_empty() && self.goals.is_empty() && self.edited.is_empty()
    }
}

/// The model's input for `query` on `scene` (the original scene): the prepared scene (with
/// edited futures written into its tracks) and the task mask over it.
pub fn build(scene: &Scene, config: &ModelConfig, query: &Query) -> (Scene, TaskMask) {
    let mut prepared = config.prepare(scene);
    apply_edits(&mut prepared, &query.edited);
    let mask = mask_for(&prepared, query);
    (prepared, mask)
}

/// The task mask of `query` on a prepared scene ([`TaskMask::builder`]): MP; CMP rows for
/// conditioned agents; GCP goals (position only, at the last step, at the agent's current
/// height) for goals; dropped agents become padding. The kind is MP, CMP or GCP when only one of
/// them is used, else custom.
pub fn mask_for(prepared: &Scene, query: &Query) -> TaskMask {
    let mut builder = TaskMask::builder(prepared).condition(query.conditioned());
    for (&agent, &position) in &query.goals {
        builder = builder.goal_at_last_step(agent, position);
    }
    builder.drop_agents(query.removed()).build()
}

/// Writes edited futures into a prepared scene's tracks: positions as given, heading and velocity
/// from the displacement since the previous step, every edited step valid.
pub fn apply_edits(prepared: &mut Scene, edited: &BTreeMap<usize, Vec<[f64; 2]>>) {
    let c = prepared.timing.current_step;
    let dt = prepared.timing.dt as f64;
    let steps = prepared.timing.num_steps;
    for (&a, points) in edited {
        let Some(agent) = prepared.agents.get_mut(a) else { continue };
        let track = &mut agent.track;
        let z = track.z.get(c).copied().unwrap_or(0.0);
        for (k, p) in points.iter().enumerate() {
            let s = c + 1 + k;
            if s >= steps {
                break;
            }
            let (px, py) = (track.x[s - 1], track.y[s - 1]);
            let (dx, dy) = (p[0] - px, p[1] - py);
            let heading = if dx.hypot(dy) > 1e-3 { dy.atan2(dx) as f32 } else { track.heading[s - 1] };
            track.set(s, p[0], p[1], z, heading, (dx / dt) as f32, (dy / dt) as f32);
        }
    }
}

/// The future of a conditioned agent as the model is shown it and the map draws it, in world
/// coordinates from the current step: its edit, else its recorded valid steps.
pub fn conditioned_future(scene: &Scene, query: &Query, agent: usize) -> Vec<[f64; 2]> {
    let tr = &scene.agents[agent].track;
    let c = scene.timing.current_step;
    match query.edited.get(&agent) {
        Some(e) => std::iter::once([tr.x[c], tr.y[c]]).chain(e.iter().copied()).collect(),
        None => (c..tr.len()).filter(|&s| tr.valid[s]).map(|s| [tr.x[s], tr.y[s]]).collect(),
    }
}
