//! Scene → model tensors. Everything is scene-centric: positions, headings and velocities are
//! centred and rotated on the agent of interest (the AV, else the first predicted agent, else
//! the first agent) at the current step. Agent-steps get sinusoidal embeddings of x, y, z
//! (timescales 4–256) and time (6–80, in steps), a one-hot kind, heading (sin, cos), size,
//! velocity and the hidden indicator; a hidden or padded agent-step has every input zeroed except
//! its time embedding and the indicator, so the model cannot tell missing data from a query.
//! Static polylines longer than [`MAX_POLYLINE_POINTS`] are split; every point gets x, y, z
//! embeddings and a one-hot polyline kind. Drivable-area outlines are left out: WOMD, the paper's
//! data, has none, and where a source has them (lanelet outlines, Argoverse 2's areas) they
//! repeat the lanes' geometry as closed outlines; they serve the off-road metric
//! ([`crate::output::offroad`]) and the drawing. Every traffic signal gets one feature per step.
//!
//! Padding (absent input) is distinct from the task's hidden mask. An agent with no visible step
//! after masking (and no goal) is padded; so is a signal with no visible state.

use crate::input::anchors::lane_graph::LaneGraph;
use crate::input::anchors::{AnchorConfig, AnchorState, future_anchors};
use crate::input::frame::{SceneFrame, reference_step, scene_frame, world_position};
use crate::input::masks::TaskMask;
use scene::{AgentKind, PolylineKind, Scene, SignalState};

/// Agent-step feature values besides the four sinusoidal embeddings: one-hot kind, heading
/// (sin, cos), length/width/height, velocity (x, y) and the hidden indicator.
pub const AGENT_EXTRA_FEATURES: usize = AgentKind::ALL.len() + 2 + 3 + 2 + 1;
/// Dynamic road-graph feature values besides the four embeddings: one-hot state and the hidden
/// indicator.
pub const DYNAMIC_EXTRA_FEATURES: usize = SignalState::ALL.len() + 1;
/// Static road-graph point feature values besides the three embeddings: one-hot polyline kind.
pub const STATIC_EXTRA_FEATURES: usize = PolylineKind::ALL.len();

/// Polylines longer than this are split into pieces of at most this many points.
pub const MAX_POLYLINE_POINTS: usize = 20;
/// Position embedding timescales (metres).
pub const POSITION_TIMESCALES: (f32, f32) = (4.0, 256.0);
/// Time embedding timescales (steps).
pub const TIME_TIMESCALES: (f32, f32) = (6.0, 80.0);

/// Why a scene cannot be turned into features.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FeatureError {
    /// The scene has no agent at all.
    #[error("the scene has no agent: the model needs at least one agent to centre on and predict")]
    NoAgents,
    /// The scene's time axis is empty.
    #[error("the scene has no time step")]
    NoSteps,
    /// The task mask was built for another number of agents or steps.
    #[error("the task mask has {mask_agents} agents × {mask_steps} steps, the scene {agents} × {steps}")]
    MaskMismatch {
        /// Agents in the mask.
        mask_agents: usize,
        /// Steps in the mask.
        mask_steps: usize,
        /// Agents in the scene.
        agents: usize,
        /// Steps in the scene.
        steps: usize,
    },
    /// Scenes of one batch must share their number of steps.
    #[error("cannot batch scenes with {0} and {1} time steps")]
    StepsDiffer(usize, usize),
    /// Scenes of one batch must share their number of futures' anchors.
    #[error("cannot batch scenes with anchors for {0} and {1} futures")]
    FuturesDiffer(usize, usize),
    /// An empty batch.
    #[error("cannot build a batch of no scene")]
    EmptyBatch,
    /// Scene features were built with another embedding width than the batch asks for.
    #[error("scene features do not have the sizes of embedding width {0}")]
    EmbeddingMismatch(usize),
}

/// Feature sizes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeatureConfig {
    /// Width of each sinusoidal embedding (the model's `embedding_dim`).
    pub embedding_dim: usize,
    /// Keep at most this many agents (the AV and predicted agents always, then the nearest).
    pub max_agents: Option<usize>,
    /// Extra rotation of the scene frame (radians), the training augmentation of the paper
    /// (uniform in [−π/2, π/2] after centring); 0 at inference.
    pub rotation: f64,
    /// How the anchors are built.
    pub anchors: AnchorConfig,
}

impl FeatureConfig {
    /// All agents, no rotation.
    pub fn new(embedding_dim: usize) -> Self {
        FeatureConfig { embedding_dim, max_agents: None, rotation: 0.0, anchors: AnchorConfig::straight() }
    }

    /// Keeps at most `max_agents` agents.
    pub fn with_max_agents(self, max_agents: Option<usize>) -> Self {
        FeatureConfig { max_agents, ..self }
    }

    /// Builds the anchors as `anchors` says.
    pub fn with_anchors(self, anchors: AnchorConfig) -> Self {
        FeatureConfig { anchors, ..self }
    }

    /// Rotates the scene frame by `rotation` radians.
    pub fn with_rotation(self, rotation: f64) -> Self {
        FeatureConfig { rotation, ..self }
    }
}

/// The features of one scene, host side; all rows are flattened row-major (serde: the app
/// sends them to its inference worker).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SceneFeatures {
    /// Scene agent index of every agent slot.
    pub agent_indices: Vec<usize>,
    /// Number of steps `T`.
    pub num_steps: usize,
    /// The frame everything is expressed in.
    pub frame: SceneFrame,
    /// `[agents, T, agent_input_dim]`.
    pub agents: Vec<f32>,
    /// `[agents]`: the agent has a visible step or a goal.
    pub agent_present: Vec<bool>,
    /// `[agents, T]`: the task hid the step (or it is padded).
    pub hidden: Vec<bool>,
    /// `[agents, T, 4]`: ground-truth x, y, z, heading in the frame.
    pub ground_truth: Vec<f32>,
    /// `[agents, T]`: the ground truth exists.
    pub ground_truth_valid: Vec<bool>,
    /// `[agents]`: the agent is one the scene asks to predict.
    pub predicted: Vec<bool>,
    /// `[agents]`: each slot's agent kind (what a per-kind loss weight reads).
    pub kinds: Vec<AgentKind>,
    /// Futures `F` of [`Self::anchors`].
    pub num_futures: usize,
    /// `[F, agents, T, 4]`: each future's anchor of each agent, x, y, z and heading in the frame,
    /// built from the agent's visible steps (a goal counts as visible) and, with
    /// [`AnchorConfig::follow_lanes`], the static road graph ([`crate::input::anchors`]). What an
    /// anchored decoder adds to its outputs; its position offsets are longitudinal and lateral
    /// in the anchor heading's frame.
    pub anchors: Vec<f32>,
    /// `[agents, T]`: seconds from the step to the agent's nearest visible step (0 at a visible
    /// step and for an agent with none); an anchored decoder scales its position offsets by it:
    /// a visible step's predicted position is its input, one unit of output is a metre per
    /// second away from the nearest observation.
    pub anchor_gap: Vec<f32>,
    /// Number of static polyline pieces `G_S`.
    pub num_polylines: usize,
    /// `[G_S, MAX_POLYLINE_POINTS, static_input_dim]`.
    pub static_points: Vec<f32>,
    /// `[G_S, MAX_POLYLINE_POINTS]`.
    pub static_point_mask: Vec<bool>,
    /// Number of signals `G_D`.
    pub num_signals: usize,
    /// `[G_D, T, dynamic_input_dim]`.
    pub dynamic: Vec<f32>,
    /// `[G_D]`: the signal has a visible state.
    pub dynamic_present: Vec<bool>,
}

/// Sinusoidal embedding of `value` into `out` (`sin` half then `cos` half, geometric timescales
/// from `min` to `max`; an odd last slot stays 0).
pub fn sinusoidal_embedding(value: f32, (min, max): (f32, f32), out: &mut [f32]) {
    let half = out.len() / 2;
    let log_inc = if half > 1 { (max / min).ln() / (half - 1) as f32 } else { 0.0 };
    for i in 0..half {
        let inv = (-(i as f32) * log_inc).exp() / min;
        let (s, c) = (value * inv).sin_cos();
        out[i] = s;
        out[half + i] = c;
    }
}

/// The agents kept: all of them, or with `max_agents`, the AV and predicted agents first, then
/// the others nearest to the frame origin where they were last seen, in scene order; agents not
/// seen up to the current step come last (where they will be is the hidden future).
pub fn select_agents(scene: &Scene, frame: &SceneFrame, max_agents: Option<usize>) -> Vec<usize> {
    let n = scene.agents.len();
    let Some(max) = max_agents.filter(|&m| m < n) else { return (0..n).collect() };
    let mut keep: Vec<usize> =
        scene.av.into_iter().chain(scene.to_predict.iter().copied()).filter(|&a| a < n).collect();
    keep.sort_unstable();
    keep.dedup();
    let distance = |a: usize| {
        reference_step(scene, a)
            .and_then(|s| world_position(scene, a, s))
            .map(|p| frame.to_frame(p))
            .map_or(f32::INFINITY, |p| p[0].hypot(p[1]))
    };
    let mut others: Vec<(f32, usize)> = (0..n).filter(|a| !keep.contains(a)).map(|a| (distance(a), a)).collect();
    others.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
    let room = max.saturating_sub(keep.len());
    keep.extend(others.into_iter().take(room).map(|(_, a)| a));
    keep.sort_unstable();
    keep
}

/// Builds the features of one scene under a task mask.
pub fn scene_features(scene: &Scene, mask: &TaskMask, config: &FeatureConfig) -> Result<SceneFeatures, FeatureError> {
    let t_len = scene.timing.num_steps;
    if scene.agents.is_empty() {
        return Err(FeatureError::NoAgents);
    }
    if t_len == 0 {
        return Err(FeatureError::NoSteps);
    }
    if mask.hidden.len() != scene.agents.len() || mask.num_steps != t_len {
        return Err(FeatureError::MaskMismatch {
            mask_agents: mask.hidden.len(),
            mask_steps: mask.num_steps,
            agents: scene.agents.len(),
            steps: t_len,
        });
    }
    let e = config.embedding_dim;
    let mut frame = scene_frame(scene);
    frame.heading += config.rotation;
    let agent_indices = select_agents(scene, &frame, config.max_agents);
    let fa = 4 * e + AGENT_EXTRA_FEATURES;
    let n = agent_indices.len();
    let mut agents = vec![0.0f32; n * t_len * fa];
    let mut agent_present = vec![false; n];
    let mut hidden = vec![true; n * t_len];
    let mut ground_truth = vec![0.0f32; n * t_len * 4];
    let mut ground_truth_valid = vec![false; n * t_len];
    let mut predicted = vec![false; n];
    // Per slot: every visible step (a goal included, with zero velocity), in time order.
    let mut visible_states: Vec<Vec<AnchorState>> = vec![Vec::new(); n];
    let mut seen = |slot: usize, s: usize, q: [f32; 3], v: [f32; 2], heading: Option<f32>| {
        let v = if v[0].is_finite() && v[1].is_finite() { v } else { [0.0; 2] };
        let heading = heading.filter(|h| h.is_finite());
        visible_states[slot].push(AnchorState { step: s, position: q, velocity: v, heading });
    };
    for (slot, &a) in agent_indices.iter().enumerate() {
        let agent = &scene.agents[a];
        let track = &agent.track;
        predicted[slot] = scene.to_predict.contains(&a);
        for s in 0..t_len {
            let row = &mut agents[(slot * t_len + s) * fa..(slot * t_len + s + 1) * fa];
            sinusoidal_embedding(s as f32, TIME_TIMESCALES, &mut row[3 * e..4 * e]);
            let valid = track.valid.get(s).copied().unwrap_or(false);
            let position = world_position(scene, a, s).filter(|_| valid);
            let heading = track.heading.get(s).copied().filter(|_| valid);
            if let (Some(p), Some(h)) = (position, heading) {
                let q = frame.to_frame(p);
                let g = &mut ground_truth[(slot * t_len + s) * 4..(slot * t_len + s + 1) * 4];
                g.copy_from_slice(&[q[0], q[1], q[2], frame.heading_to_frame(h)]);
                ground_truth_valid[slot * t_len + s] = true;
            }
            let extra = 4 * e;
            if let Some(goal) = mask.goal(a, s) {
                let q = frame.to_frame(goal.position);
                for (k, v) in q.iter().enumerate() {
                    sinusoidal_embedding(*v, POSITION_TIMESCALES, &mut row[k * e..(k + 1) * e]);
                }
                if let Some(h) = goal.heading {
                    let (sin, cos) = frame.heading_to_frame(h).sin_cos();
                    row[extra + AgentKind::ALL.len()] = sin;
                    row[extra + AgentKind::ALL.len() + 1] = cos;
                }
                hidden[slot * t_len + s] = false;
                agent_present[slot] = true;
                seen(slot, s, q, [0.0; 2], goal.heading.map(|h| frame.heading_to_frame(h)));
                continue;
            }
            let visible = !mask.is_hidden(a, s);
            let (Some(p), Some(h), true) = (position, heading, visible) else {
                row[fa - 1] = 1.0;
                continue;
            };
            let q = frame.to_frame(p);
            for (k, v) in q.iter().enumerate() {
                sinusoidal_embedding(*v, POSITION_TIMESCALES, &mut row[k * e..(k + 1) * e]);
            }
            row[extra + agent.kind.index()] = 1.0;
            let o = extra + AgentKind::ALL.len();
            let (sin, cos) = frame.heading_to_frame(h).sin_cos();
            let vel = frame.rotate([track.vx.get(s).copied().unwrap_or(0.0), track.vy.get(s).copied().unwrap_or(0.0)]);
            let values = [sin, cos, agent.length, agent.width, agent.height, vel[0], vel[1]];
            for (k, v) in values.iter().enumerate() {
                row[o + k] = if v.is_finite() { *v } else { 0.0 };
            }
            hidden[slot * t_len + s] = false;
            agent_present[slot] = true;
            seen(slot, s, q, vel, Some(frame.heading_to_frame(h)));
        }
    }
    let dt = scene.timing.dt;
    let lanes = config.anchors.follow_lanes.then(|| LaneGraph::new(&scene.road_graph, &frame));
    let f = config.anchors.num_futures.max(1);
    let mut anchors = vec![0.0f32; f * n * t_len * 4];
    let mut anchor_gap = vec![0.0f32; n * t_len];
    for (slot, states) in visible_states.iter().enumerate() {
        let kind = scene.agents[agent_indices[slot]].kind;
        let (futures, gaps) = future_anchors(states, kind, lanes.as_ref(), t_len, dt, &config.anchors);
        anchor_gap[slot * t_len..(slot + 1) * t_len].copy_from_slice(&gaps);
        for (k, future) in futures.chunks_exact(t_len).enumerate() {
            let at = (k * n + slot) * t_len * 4;
            anchors[at..at + t_len * 4].copy_from_slice(future.as_flattened());
        }
    }

    // Static road graph: polylines split into pieces of at most MAX_POLYLINE_POINTS points.
    let fs = 3 * e + STATIC_EXTRA_FEATURES;
    let p_len = MAX_POLYLINE_POINTS;
    let pieces: Vec<(PolylineKind, &[[f64; 3]])> = scene
        .road_graph
        .polylines
        .iter()
        .filter(|pl| pl.kind != PolylineKind::DrivableArea)
        .flat_map(|pl| pl.points.chunks(p_len).map(move |c| (pl.kind, c)))
        .collect();
    let mut static_points = vec![0.0f32; pieces.len() * p_len * fs];
    let mut static_point_mask = vec![false; pieces.len() * p_len];
    for (g, (kind, points)) in pieces.iter().enumerate() {
        for (i, p) in points.iter().enumerate() {
            let row = &mut static_points[(g * p_len + i) * fs..(g * p_len + i + 1) * fs];
            let q = frame.to_frame(*p);
            for (k, v) in q.iter().enumerate() {
                sinusoidal_embedding(*v, POSITION_TIMESCALES, &mut row[k * e..(k + 1) * e]);
            }
            row[3 * e + kind.index()] = 1.0;
            static_point_mask[g * p_len + i] = true;
        }
    }

    // Dynamic road graph: one feature per signal per step.
    let fd = 4 * e + DYNAMIC_EXTRA_FEATURES;
    let gd = scene.signals.len();
    let mut dynamic = vec![0.0f32; gd * t_len * fd];
    let mut dynamic_present = vec![false; gd];
    for (g, signal) in scene.signals.iter().enumerate() {
        let q = frame.to_frame(signal.stop_point);
        for s in 0..t_len {
            let row = &mut dynamic[(g * t_len + s) * fd..(g * t_len + s + 1) * fd];
            sinusoidal_embedding(s as f32, TIME_TIMESCALES, &mut row[3 * e..4 * e]);
            let state = signal.states.get(s).copied().flatten().filter(|_| !mask.is_signal_hidden(g, s));
            let Some(state) = state else {
                row[fd - 1] = 1.0;
                continue;
            };
            for (k, v) in q.iter().enumerate() {
                sinusoidal_embedding(*v, POSITION_TIMESCALES, &mut row[k * e..(k + 1) * e]);
            }
            let index = SignalState::ALL.iter().position(|x| *x == state).unwrap_or(0);
            row[4 * e + index] = 1.0;
            dynamic_present[g] = true;
        }
    }

    let kinds = agent_indices.iter().map(|&i| scene.agents[i].kind).collect();
    Ok(SceneFeatures {
        agent_indices,
        num_steps: t_len,
        frame,
        agents,
        agent_present,
        hidden,
        ground_truth,
        ground_truth_valid,
        predicted,
        kinds,
        num_futures: f,
        anchors,
        anchor_gap,
        num_polylines: pieces.len(),
        static_points,
        static_point_mask,
        num_signals: gd,
        dynamic,
        dynamic_present,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use scene::{Agent, Polyline, RoadGraph, SCENE_FORMAT_VERSION, SceneMetadata, SceneSource, Timing, Track};

    fn scene() -> Scene {
        let timing = Timing { dt: 0.1, num_steps: 4, current_step: 1 };
        let agent = |x: f64, heading: f32| {
            let mut track = Track::invalid(4);
            for t in 0..4 {
                track.set(t, x + t as f64, 100.0, 1.0, heading, 10.0, 0.0);
            }
            Agent { id: format!("{x}"), kind: AgentKind::Cyclist, length: 2.0, width: 1.0, height: 1.5, track }
        };
        Scene {
            version: SCENE_FORMAT_VERSION,
            id: "f".into(),
            timing,
            agents: vec![agent(50.0, std::f32::consts::FRAC_PI_2), agent(20.0, 0.0), agent(-80.0, 0.0)],
            av: Some(0),
            to_predict: vec![1],
            interacting_pair: None,
            road_graph: RoadGraph {
                polylines: vec![Polyline { id: 1, kind: PolylineKind::StopLine, points: vec![[51.0, 100.0, 1.0]; 45] }],
            },
            signals: Vec::new(),
            metadata: SceneMetadata::new(SceneSource::Synthetic),
        }
    }

    #[test]
    fn embedding_is_sin_then_cos() {
        let mut out = [0.0f32; 4];
        sinusoidal_embedding(2.0, (4.0, 256.0), &mut out);
        let expected = [(0.5f32).sin(), (2.0f32 / 256.0).sin(), (0.5f32).cos(), (2.0f32 / 256.0).cos()];
        for (a, b) in out.iter().zip(expected) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
    }

    #[test]
    fn centred_and_rotated_on_the_av_at_the_current_step() {
        let s = scene();
        let frame = scene_frame(&s);
        assert_eq!(frame.origin, [51.0, 100.0, 1.0]);
        // The AV heads along +y, so the world +x direction is the frame's −y.
        let p = frame.to_frame([52.0, 100.0, 1.0]);
        assert!(p[0].abs() < 1e-6 && (p[1] + 1.0).abs() < 1e-6, "{p:?}");
        let v = frame.rotate([10.0, 0.0]);
        assert!(v[0].abs() < 1e-5 && (v[1] + 10.0).abs() < 1e-5, "{v:?}");
    }

    #[test]
    fn hidden_steps_keep_only_time_and_indicator_and_polylines_are_split() {
        let s = scene();
        let mask = TaskMask::motion_prediction(&s);
        let e = 8;
        let f = scene_features(&s, &mask, &FeatureConfig::new(e));
        let f = f.expect("features");
        let fa = 4 * e + AGENT_EXTRA_FEATURES;
        assert_eq!(f.agents.len(), 3 * 4 * fa);
        let row = |a: usize, t: usize| &f.agents[(a * 4 + t) * fa..(a * 4 + t + 1) * fa];
        let hidden = row(1, 3);
        assert_eq!(hidden[fa - 1], 1.0);
        assert!(hidden[..3 * e].iter().chain(&hidden[4 * e..fa - 1]).all(|v| *v == 0.0));
        let mut time = [0.0f32; 8];
        sinusoidal_embedding(3.0, TIME_TIMESCALES, &mut time);
        assert_eq!(&hidden[3 * e..4 * e], &time);
        let visible = row(1, 1);
        assert_eq!(visible[fa - 1], 0.0);
        assert_eq!(visible[4 * e + AgentKind::Cyclist.index()], 1.0);
        assert_eq!(f.num_polylines, 3, "45 points split into 20 + 20 + 5");
        assert_eq!(f.static_point_mask.iter().filter(|v| **v).count(), 45);
        assert_eq!(f.predicted, vec![false, true, false]);
    }

    #[test]
    fn a_goal_step_carries_only_position_and_heading() {
        let s = scene();
        let goal = crate::input::masks::Goal { agent: 1, step: 3, position: [51.0, 104.0, 1.0], heading: None };
        let mask = TaskMask::with_goals(&s, vec![goal]);
        let e = 8;
        let f = scene_features(&s, &mask, &FeatureConfig::new(e)).expect("features");
        let fa = 4 * e + AGENT_EXTRA_FEATURES;
        let row = &f.agents[(4 + 3) * fa..(4 + 4) * fa];
        let mut x = [0.0f32; 8];
        // 4 m ahead of the AV along +y is the frame's +x.
        sinusoidal_embedding(4.0, POSITION_TIMESCALES, &mut x);
        for (a, b) in row[..e].iter().zip(x) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
        assert!(row[4 * e..].iter().all(|v| *v == 0.0), "kind, heading, size, velocity and indicator are 0");
        assert!(!f.hidden[4 + 3] && f.hidden[4 + 2]);
    }

    #[test]
    fn nearest_agents_are_kept_with_the_av_and_predicted() {
        let mut s = scene();
        s.to_predict = vec![2];
        let frame = scene_frame(&s);
        assert_eq!(select_agents(&s, &frame, Some(2)), vec![0, 2]);
        s.to_predict = vec![];
        assert_eq!(select_agents(&s, &frame, Some(2)), vec![0, 1]);
        assert_eq!(select_agents(&s, &frame, None), vec![0, 1, 2]);
    }

    #[test]
    fn lane_anchors_follow_the_scene_lanes_in_its_frame() {
        use crate::input::anchors::AnchorConfig;
        // A vehicle eastwards at 10 m/s (1 s steps, seen at 0 and 1) 20 m before a junction
        // where its lane goes straight on or turns right.
        let timing = Timing { dt: 1.0, num_steps: 5, current_step: 1 };
        let mut track = Track::invalid(5);
        for t in 0..5 {
            track.set(t, 100.0 + 10.0 * t as f64, 50.0, 0.0, 0.0, 10.0, 0.0);
        }
        let vehicle = Agent { id: "v".into(), kind: AgentKind::Vehicle, length: 4.5, width: 2.0, height: 1.5, track };
        let lane = |id: i64, points: Vec<[f64; 3]>| Polyline { id, kind: PolylineKind::LaneSurfaceStreet, points };
        let bend = (0..=16)
            .map(|k| {
                let a = std::f64::consts::FRAC_PI_2 * k as f64 / 16.0;
                [130.0 + 10.0 * a.sin(), 40.0 + 10.0 * a.cos(), 0.0]
            })
            .collect();
        let mut s = scene();
        s.timing = timing;
        s.agents = vec![vehicle];
        s.to_predict = vec![0];
        s.road_graph.polylines = vec![
            lane(1, vec![[80.0, 50.0, 0.0], [130.0, 50.0, 0.0]]),
            lane(2, vec![[130.0, 50.0, 0.0], [200.0, 50.0, 0.0]]),
            lane(3, bend),
        ];
        let mask = TaskMask::motion_prediction(&s);
        let speeds = AnchorConfig { num_futures: 2, follow_lanes: true, ..AnchorConfig::straight() };
        let lanes = scene_features(&s, &mask, &FeatureConfig::new(4).with_anchors(speeds)).expect("features");
        let straight = FeatureConfig::new(4).with_anchors(AnchorConfig { follow_lanes: false, ..speeds });
        let straight = scene_features(&s, &mask, &straight).expect("features");
        assert_eq!((lanes.num_futures, lanes.anchors.len()), (2, 2 * 5 * 4));
        let at =
            |f: &SceneFeatures, k: usize, step: usize| f.anchors[(k * 5 + step) * 4..(k * 5 + step) * 4 + 4].to_vec();
        // 3 s after the current step, 30 m on: straight on 10 m past the junction, or 10 m
        // round the bend (in the frame centred on the vehicle at step 1, x east).
        let (on, turn) = (at(&lanes, 0, 4), at(&lanes, 1, 4));
        assert!((on[0] - 30.0).abs() < 1e-3 && on[1].abs() < 1e-3, "{on:?}");
        assert!(turn[1] < -4.0 && turn[3] < -0.9, "the second future turns right: {turn:?}");
        // Straight anchors are the same for both futures; the visible steps are shared.
        assert_eq!(at(&straight, 0, 4), at(&straight, 1, 4));
        assert_eq!(at(&lanes, 1, 1), at(&straight, 1, 1));
        assert_eq!(lanes.anchor_gap, vec![0.0, 0.0, 1.0, 2.0, 3.0]);
    }

    #[test]
    fn a_scene_without_agents_is_an_error() {
        let mut s = scene();
        let mask = TaskMask::motion_prediction(&s);
        s.agents.clear();
        let err = scene_features(&s, &mask, &FeatureConfig::new(4));
        assert_eq!(err, Err(FeatureError::NoAgents));
    }
}
