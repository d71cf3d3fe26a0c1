//! Task masks (Figure `fig:model-architecture-diagram`, left): which agent-steps are hidden from
//! the model. Motion prediction (MP) shows every agent up to the current step; conditional motion
//! prediction (CMP) also shows the chosen agents' whole futures; goal-conditioned prediction (GCP)
//! also shows the chosen agents at their final step only, as a goal that carries a position and,
//! when given, a heading. Future traffic-signal states are hidden in all three. Any per-(agent,
//! step) mask can be given with [`TaskMask::custom`].

use rand::Rng;
use scene::Scene;

/// A goal given to the model: the agent is shown at `step` with only this position (scene world
/// coordinates) and, when given, heading.
#[derive(Debug, Clone, PartialEq)]
pub struct Goal {
    /// Index of the agent in the scene.
    pub agent: usize,
    /// The time step of the goal.
    pub step: usize,
    /// World position `[x, y, z]`.
    pub position: [f64; 3],
    /// World heading in radians, if the goal has one.
    pub heading: Option<f32>,
}

/// Which task a [`TaskMask`] was built for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TaskKind {
    /// Motion prediction.
    MotionPrediction,
    /// Conditional motion prediction.
    ConditionalMotionPrediction,
    /// Goal-conditioned prediction.
    GoalConditionedPrediction,
    /// A caller-given mask.
    Custom,
}

/// Hidden flags per (agent, step) and per (signal, step), plus goals.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskMask {
    /// The task.
    pub kind: TaskKind,
    /// Number of steps of every row.
    pub num_steps: usize,
    /// `hidden[agent][step]`: true hides the agent-step (whatever its validity).
    pub hidden: Vec<Vec<bool>>,
    /// `signal_hidden[signal][step]`: true hides the signal state at that step.
    pub signal_hidden: Vec<Vec<bool>>,
    /// Goal steps (shown even though `hidden` is set there).
    pub goals: Vec<Goal>,
}

impl TaskMask {
    /// MP: every agent and signal visible up to and including the current step.
    pub fn motion_prediction(scene: &Scene) -> Self {
        let t = scene.timing.num_steps;
        let c = scene.timing.current_step;
        let row = |_| (0..t).map(|s| s > c).collect::<Vec<bool>>();
        TaskMask {
            kind: TaskKind::MotionPrediction,
            num_steps: t,
            hidden: (0..scene.agents.len()).map(row).collect(),
            signal_hidden: (0..scene.signals.len()).map(row).collect(),
            goals: Vec::new(),
        }
    }

    /// CMP: MP with the chosen agents fully visible. Indices out of range are ignored.
    pub fn conditional(scene: &Scene, agents: &[usize]) -> Self {
        let mut mask = Self::motion_prediction(scene);
        mask.kind = TaskKind::ConditionalMotionPrediction;
        for &a in agents {
            if let Some(row) = mask.hidden.get_mut(a) {
                row.iter_mut().for_each(|h| *h = false);
            }
        }
        mask
    }

    /// GCP: MP with a goal for each chosen agent taken from its last valid future step (position
    /// and heading). Agents without a valid future step get no goal.
    pub fn goal_conditioned(scene: &Scene, agents: &[usize]) -> Self {
        let mut mask = Self::motion_prediction(scene);
        mask.kind = TaskKind::GoalConditionedPrediction;
        let c = scene.timing.current_step;
        for &a in agents {
            let Some(agent) = scene.agents.get(a) else { continue };
            let track = &agent.track;
            let last = track.valid_steps().filter(|&s| s > c && s < mask.num_steps).last();
            if let Some(step) = last {
                let position = [track.x[step], track.y[step], track.z[step]];
                mask.goals.push(Goal { agent: a, step, position, heading: track.heading.get(step).copied() });
            }
        }
        mask
    }

    /// GCP with an arbitrary goal per agent instead of the ground truth.
    pub fn with_goals(scene: &Scene, goals: Vec<Goal>) -> Self {
        let mut mask = Self::motion_prediction(scene);
        mask.kind = TaskKind::GoalConditionedPrediction;
        mask.goals = goals;
        mask
    }

    /// Any per-(agent, step) mask; signals are hidden after the current step as in MP.
    pub fn custom(scene: &Scene, hidden: Vec<Vec<bool>>) -> Self {
        let mut mask = Self::motion_prediction(scene);
        mask.kind = TaskKind::Custom;
        mask.hidden = hidden;
        mask
    }

    /// Whether agent `a` is hidden at `step` (out-of-range entries are hidden).
    pub fn is_hidden(&self, a: usize, step: usize) -> bool {
        self.hidden.get(a).and_then(|r| r.get(step)).copied().unwrap_or(true)
    }

    /// Whether signal `g` is hidden at `step` (out-of-range entries are hidden).
    pub fn is_signal_hidden(&self, g: usize, step: usize) -> bool {
        self.signal_hidden.get(g).and_then(|r| r.get(step)).copied().unwrap_or(true)
    }

    /// Hides every step of `agents` and drops their goals: they become padding (the agent
    /// dropout of training, or an agent a user removed from the scene).
    pub fn drop_agents(&mut self, agents: &[usize]) {
        for &a in agents {
            if let Some(row) = self.hidden.get_mut(a) {
                row.iter_mut().for_each(|h| *h = true);
            }
        }
        self.goals.retain(|g| !agents.contains(&g.agent));
    }

    /// The goal of agent `a` at `step`, if any.
    pub fn goal(&self, a: usize, step: usize) -> Option<&Goal> {
        self.goals.iter().find(|g| g.agent == a && g.step == step)
    }
}

/// A task mask put together from its parts, as an interactive query gives them: agents
/// conditioned on (CMP rows), goals (GCP), agents dropped (padding). [`TaskMask::builder`]; the
/// kind is MP, CMP or GCP where only one of them is used, else custom. Agent indices out of
/// range are ignored.
#[derive(Debug, Clone)]
pub struct TaskMaskBuilder<'a> {
    scene: &'a Scene,
    conditioned: Vec<usize>,
    goals: Vec<Goal>,
    dropped: Vec<usize>,
}

impl TaskMask {
    /// A builder over `scene`, starting from MP.
    pub fn builder(scene: &Scene) -> TaskMaskBuilder<'_> {
        TaskMaskBuilder { scene, conditioned: Vec::new(), goals: Vec::new(), dropped: Vec::new() }
    }
}

impl TaskMaskBuilder<'_> {
    /// Shows the whole recorded future of `agents` (CMP).
    pub fn condition(mut self, agents: impl IntoIterator<Item = usize>) -> Self {
        let n = self.scene.agents.len();
        self.conditioned.extend(agents.into_iter().filter(|&a| a < n));
        self
    }

    /// Adds a goal (GCP).
    pub fn goal(mut self, goal: Goal) -> Self {
        if goal.agent < self.scene.agents.len() {
            self.goals.push(goal);
        }
        self
    }

    /// A position-only goal for `agent` at the scene's last step, at the agent's height at its
    /// last valid step up to the current one (0 without one): what a dragged goal star means.
    pub fn goal_at_last_step(self, agent: usize, position: [f64; 2]) -> Self {
        let Some(track) = self.scene.agents.get(agent).map(|a| &a.track) else { return self };
        let c = self.scene.timing.current_step;
        let z = (0..=c.min(track.len().saturating_sub(1))).rev().find(|&s| track.valid[s]).map_or(0.0, |s| track.z[s]);
        let step = self.scene.timing.num_steps.saturating_sub(1);
        self.goal(Goal { agent, step, position: [position[0], position[1], z], heading: None })
    }

    /// Drops `agents` from the scene: every step hidden, no goal (padding).
    pub fn drop_agents(mut self, agents: impl IntoIterator<Item = usize>) -> Self {
        let n = self.scene.agents.len();
        self.dropped.extend(agents.into_iter().filter(|&a| a < n));
        self
    }

    /// The mask.
    pub fn build(self) -> TaskMask {
        let mut mask = TaskMask::motion_prediction(self.scene);
        for &a in &self.conditioned {
            mask.hidden[a].iter_mut().for_each(|h| *h = false);
        }
        mask.goals = self.goals;
        mask.kind = match (self.conditioned.is_empty(), mask.goals.is_empty()) {
            (true, true) => TaskKind::MotionPrediction,
            (false, true) => TaskKind::ConditionalMotionPrediction,
            (true, false) => TaskKind::GoalConditionedPrediction,
            (false, false) => TaskKind::Custom,
        };
        if !self.dropped.is_empty() {
            mask.drop_agents(&self.dropped);
        }
        mask
    }
}

/// Draws MP, CMP or GCP with probability 1/3 each (CMP and GCP condition on the AV, else the
/// first predicted agent). A GCP goal keeps its heading with probability 1/2, so the model also
/// learns goals that carry a position only, as a user dragging a goal gives them.
/// Deterministic given the RNG.
pub fn sample_task_mask<R: Rng + ?Sized>(scene: &Scene, rng: &mut R) -> TaskMask {
    let agent = scene.agent_of_interest();
    match rng.random_range(0..3u32) {
        0 => TaskMask::motion_prediction(scene),
        1 => TaskMask::conditional(scene, &[agent]),
        _ => {
            let mut mask = TaskMask::goal_conditioned(scene, &[agent]);
            let keep_heading = rng.random_bool(0.5);
            for goal in &mut mask.goals {
                goal.heading = goal.heading.filter(|_| keep_heading);
            }
            mask
        }
    }
}

/// The agents the training's agent dropout removes: each agent that is neither the AV nor one to
/// predict, independently with probability `rate`.
pub fn sample_agent_dropout<R: Rng + ?Sized>(scene: &Scene, rate: f64, rng: &mut R) -> Vec<usize> {
    (0..scene.agents.len())
        .filter(|&a| scene.av != Some(a) && !scene.to_predict.contains(&a))
        .filter(|_| rng.random_bool(rate.clamp(0.0, 1.0)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use scene::{Agent, AgentKind, RoadGraph, SCENE_FORMAT_VERSION, SceneMetadata, SceneSource, Timing, Track};

    fn scene() -> Scene {
        let mut track = Track::invalid(5);
        for t in 0..5 {
            track.set(t, t as f64, 0.0, 0.0, 0.25, 1.0, 0.0);
        }
        let agent = |id: &str| Agent {
            id: id.into(),
            kind: AgentKind::Vehicle,
            length: 4.0,
            width: 2.0,
            height: 1.5,
            track: track.clone(),
        };
        Scene {
            version: SCENE_FORMAT_VERSION,
            id: "m".into(),
            timing: Timing { dt: 0.1, num_steps: 5, current_step: 1 },
            agents: vec![agent("av"), agent("other")],
            av: Some(0),
            to_predict: vec![1],
            interacting_pair: None,
            road_graph: RoadGraph::default(),
            signals: vec![scene::TrafficSignal { lane_id: 1, stop_point: [0.0; 3], states: vec![None; 5] }],
            metadata: SceneMetadata::new(SceneSource::Synthetic),
        }
    }

    #[test]
    fn mp_cmp_and_gcp() {
        let s = scene();
        let mp = TaskMask::motion_prediction(&s);
        assert_eq!(mp.hidden[1], vec![false, false, true, true, true]);
        assert_eq!(mp.signal_hidden[0], vec![false, false, true, true, true]);
        let cmp = TaskMask::conditional(&s, &[0]);
        assert_eq!(cmp.hidden[0], vec![false; 5]);
        assert_eq!(cmp.hidden[1], mp.hidden[1]);
        let gcp = TaskMask::goal_conditioned(&s, &[0]);
        assert_eq!(gcp.hidden, mp.hidden);
        assert_eq!(gcp.goals, vec![Goal { agent: 0, step: 4, position: [4.0, 0.0, 0.0], heading: Some(0.25) }]);
        assert!(gcp.goal(0, 4).is_some() && gcp.goal(0, 3).is_none());
        let mut dropped = gcp.clone();
        dropped.drop_agents(&[0]);
        assert_eq!(dropped.hidden[0], vec![true; 5]);
        assert!(dropped.goals.is_empty());
    }

    #[test]
    fn agent_dropout_spares_the_av_and_predicted_agents() {
        let mut s = scene();
        s.agents.push(s.agents[1].clone());
        s.agents[2].id = "third".into();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        assert_eq!(sample_agent_dropout(&s, 1.0, &mut rng), vec![2]);
        assert!(sample_agent_dropout(&s, 0.0, &mut rng).is_empty());
    }

    #[test]
    fn sampler_is_deterministic_and_draws_every_task() {
        let s = scene();
        let draw = |seed: u64| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            (0..300).map(|_| sample_task_mask(&s, &mut rng).kind).collect::<Vec<_>>()
        };
        let kinds = draw(7);
        assert_eq!(kinds, draw(7));
        for kind in
            [TaskKind::MotionPrediction, TaskKind::ConditionalMotionPrediction, TaskKind::GoalConditionedPrediction]
        {
            let n = kinds.iter().filter(|k| **k == kind).count();
            assert!((70..=130).contains(&n), "{kind:?} drawn {n} times of 300");
        }
    }
}
