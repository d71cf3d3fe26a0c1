//! Turning a simulation into a [`Scene`]: the agents seen in the recorded steps with truthful
//! valid flags, the road graph and signals of the map, the choice of the AV, the interacting
//! pair and the agents to predict, and the checks a scene must pass before it is emitted
//! (no overlapping boxes, bounded accelerations and jerks, an interaction in the future).
//! A scene that fails is rejected with its reason; the generator then draws it again.

use super::Layout;
use super::geometry::V2;
use super::layout::LayoutMap;
use super::network::ZoneKind;
use super::rng::SceneRng;
use super::simulate::{InteractionKind, SimResult};
use super::stats;
use scene::{Agent, AgentKind, RoadGraph, SCENE_FORMAT_VERSION, SceneMetadata, SceneSource, Track, TrafficSignal};
use scene::{Scene, Timing};
use std::collections::BTreeMap;

/// Largest vehicle acceleration (from positions) a scene may show, m/s².
pub(crate) const MAX_ACCEL: f64 = 8.0;
/// Largest vehicle jerk (from positions) a scene may show, m/s³.
pub(crate) const MAX_JERK: f64 = 40.0;

/// Why a simulated scene was not emitted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum Rejection {
    /// Two agents' boxes overlap at some step.
    Collision,
    /// A vehicle accelerates or jerks beyond the bounds.
    Dynamics,
    /// Fewer or more agents than configured, or vehicles not the majority.
    AgentCount,
    /// No pair of agents interacts in the future (or none could be the AV).
    NoInteraction,
}

impl Rejection {
    pub fn as_str(self) -> &'static str {
        match self {
            Rejection::Collision => "collision",
            Rejection::Dynamics => "dynamics",
            Rejection::AgentCount => "agent-count",
            Rejection::NoInteraction => "no-interaction",
        }
    }
}

/// Identity of the scene being assembled.
#[derive(Clone, Debug)]
pub(crate) struct SceneInfo {
    pub id: String,
    pub seed: u64,
    pub split: &'static str,
    pub index: u64,
    pub layout: Layout,
    pub min_agents: usize,
    pub max_agents: usize,
    pub warmup_s: f64,
}

fn id_prefix(kind: AgentKind) -> &'static str {
    match kind {
        AgentKind::Vehicle => "vehicle",
        AgentKind::Pedestrian => "pedestrian",
        AgentKind::Cyclist => "cyclist",
        AgentKind::Other => "other",
    }
}

fn length(dx: f64, dy: f64) -> f64 {
    (dx * dx + dy * dy).sqrt()
}

fn speed_at(tr: &Track, t: usize) -> f64 {
    length(tr.vx[t] as f64, tr.vy[t] as f64)
}

fn displacement(tr: &Track, a: usize, b: usize) -> f64 {
    length(tr.x[b] - tr.x[a], tr.y[b] - tr.y[a])
}

/// Farthest the AV may be from the map's centre at the current step, metres.
const AV_RADIUS: f64 = 70.0;

/// Whether an agent can be the AV: a vehicle seen at every step, near the centre of the map
/// at the current step, that moves.
fn av_eligible(scene: &Scene, i: usize, centre: V2) -> bool {
    let a = &scene.agents[i];
    let tr = &a.track;
    let n = scene.timing.num_steps;
    let c = scene.timing.current_step;
    a.kind == AgentKind::Vehicle
        && tr.valid.iter().all(|v| *v)
        && length(tr.x[c] - centre.x, tr.y[c] - centre.y) <= AV_RADIUS
        && (speed_at(tr, c) >= 1.0 || displacement(tr, 0, n - 1) >= 5.0)
}

/// Builds the scene of a simulation and checks it.
pub(crate) fn assemble(
    map: &LayoutMap,
    sim: &SimResult,
    rng: &mut SceneRng,
    info: &SceneInfo,
) -> Result<Scene, Rejection> {
    let (scene, scene_index) = build(map, sim, info);
    let vehicles = scene.agents.iter().filter(|a| a.kind == AgentKind::Vehicle).count();
    if scene.agents.len() < info.min_agents
        || scene.agents.len() > info.max_agents
        || 2 * vehicles <= scene.agents.len()
    {
        return Err(Rejection::AgentCount);
    }
    if !stats::collisions(&scene).is_empty() {
        return Err(Rejection::Collision);
    }
    let (acc, jerk) = stats::vehicle_kinematics(&scene);
    if acc.iter().any(|&a| a > MAX_ACCEL) || jerk.iter().any(|&j| j > MAX_JERK) {
        return Err(Rejection::Dynamics);
    }
    select(map, scene, sim, &scene_index, rng)
}

/// The scene of a simulation, unchecked and without AV, pair or agents to predict; and the
/// scene index of each simulated agent (if it appears).
pub(crate) fn build(map: &LayoutMap, sim: &SimResult, info: &SceneInfo) -> (Scene, Vec<Option<usize>>) {
    let timing = Timing::WOMD;
    let steps = timing.num_steps;

    let mut order = Vec::new();
    let mut scene_index = vec![None; sim.agents.len()];
    for (i, t) in sim.tracks.iter().enumerate() {
        if t.iter().any(|p| p.is_some()) {
            scene_index[i] = Some(order.len());
            order.push(i);
        }
    }
    let agents: Vec<Agent> = order
        .iter()
        .map(|&i| {
            let a = &sim.agents[i];
            let mut track = Track::invalid(steps);
            for (k, p) in sim.tracks[i].iter().enumerate() {
                if let Some(p) = p {
                    track.set(k, p.x, p.y, 0.5 * a.body.height, p.heading as f32, p.vx as f32, p.vy as f32);
                }
            }
            Agent {
                id: format!("{}-{}", id_prefix(a.kind), a.uid),
                kind: a.kind,
                length: a.body.length as f32,
                width: a.body.width as f32,
                height: a.body.height as f32,
                track,
            }
        })
        .collect();

    let mut polylines = map.polylines.clone();
    if let Some(v) = map.variants.iter().find(|v| v.name == sim.variant) {
        polylines.extend(v.polylines.iter().cloned());
    }
    let signals = map
        .signal_lanes
        .iter()
        .zip(&sim.signal_states)
        .map(|(lane, states)| {
            let seg = &map.net.segs[lane.seg];
            let end = seg.path.end().p;
            TrafficSignal {
                lane_id: seg.id,
                stop_point: [end.x, end.y, 0.0],
                states: states.iter().map(|s| Some(*s)).collect(),
            }
        })
        .collect();

    let mut extra = BTreeMap::new();
    extra.insert("generator".to_string(), "scene-transformer-synthetic".to_string());
    extra.insert("generator_version".to_string(), super::GENERATOR_VERSION.to_string());
    extra.insert("seed".to_string(), info.seed.to_string());
    extra.insert("index".to_string(), info.index.to_string());
    extra.insert("layout".to_string(), info.layout.as_str().to_string());
    extra.insert("control".to_string(), sim.variant.to_string());
    extra.insert("demand".to_string(), format!("{:.3}", sim.demand));
    extra.insert("warmup_s".to_string(), format!("{:.1}", info.warmup_s));
    if let Some((cycle, protected)) = sim.signal_plan {
        extra.insert("signal_cycle_s".to_string(), format!("{cycle:.1}"));
        extra.insert("protected_left_ns".to_string(), protected[0].to_string());
        extra.insert("protected_left_ew".to_string(), protected[1].to_string());
    }
    let mut metadata = SceneMetadata::new(SceneSource::Synthetic);
    metadata.map_id = Some(info.layout.as_str().to_string());
    metadata.split = Some(info.split.to_string());
    metadata.extra = extra;

    let scene = Scene {
        version: SCENE_FORMAT_VERSION,
        id: info.id.clone(),
        timing,
        agents,
        av: None,
        to_predict: Vec::new(),
        interacting_pair: None,
        road_graph: RoadGraph { polylines },
        signals,
        metadata,
    };
    (scene, scene_index)
}

/// Most candidate pairs whose trajectories are examined per scene.
const MAX_CANDIDATES: usize = 60;

/// Steps between the two passages at the conflict point for a pair with crossing routes that the
/// simulation did not see interact.
const CLOSE_PASSAGE: usize = 30;

/// Chooses the interacting pair, the AV and the agents to predict.
///
/// Candidates are the pairs the simulation saw interact after the first half second (one gave
/// way to the other, entered a gap ahead of it, or merged next to it), most persistent first,
/// then pairs whose routes share a conflict zone, nearest to the map's centre first (these only
/// if both pass the conflict point after the current step, within 3 s). The first candidate whose
/// trajectories meet after the current step, with one giving way to the other (as
/// [`stats::pair_outcome`] defines it) and one of them fit to be the AV, is taken; failing
/// that, the first whose trajectories meet at all.
fn select(
    map: &LayoutMap,
    mut scene: Scene,
    sim: &SimResult,
    scene_index: &[Option<usize>],
    rng: &mut SceneRng,
) -> Result<Scene, Rejection> {
    let steps = scene.timing.num_steps;
    let cur = scene.timing.current_step;
    let n = scene.agents.len();
    let valid_now = |i: usize| scene.agents[i].track.valid[cur];
    let mut counts: BTreeMap<(usize, usize), usize> = BTreeMap::new();
    for e in &sim.events {
        if e.step + 5 < cur {
            continue;
        }
        if let (Some(y), Some(o)) = (scene_index[e.second], scene_index[e.first])
            && y != o
            && valid_now(y)
            && valid_now(o)
        {
            // A merge or a gap taken is one event; a yield one per step of waiting.
            *counts.entry((y, o)).or_default() += match e.kind {
                InteractionKind::Yield | InteractionKind::Gap => 1,
                InteractionKind::Merge => 10,
            };
        }
    }
    let vehicles =
        |y: usize, o: usize| [y, o].iter().filter(|&&i| scene.agents[i].kind != AgentKind::Pedestrian).count();
    let mut from_events: Vec<((usize, usize), usize)> = counts.into_iter().collect();
    from_events
        .sort_by(|a, b| vehicles(b.0.0, b.0.1).cmp(&vehicles(a.0.0, a.0.1)).then(b.1.cmp(&a.1)).then(a.0.cmp(&b.0)));
    let mut candidates: Vec<(usize, usize)> = from_events.iter().map(|c| c.0).collect();

    // Pairs whose routes cross or merge.
    let mut sim_of = vec![0; n];
    for (i, k) in scene_index.iter().enumerate() {
        if let Some(k) = k {
            sim_of[*k] = i;
        }
    }
    // For each agent: the segments on the other side of the conflict zones of its route.
    let conflicting: Vec<Vec<usize>> = (0..n)
        .map(|k| {
            let plan = &map.net.routes[sim.agents[sim_of[k]].route];
            plan.zones.iter().filter(|z| z.z.kind != ZoneKind::Diverge).map(|z| z.z.other).collect()
        })
        .collect();
    let segs = |k: usize| &map.net.routes[sim.agents[sim_of[k]].route].spec.segs;
    let from_centre = |k: usize| {
        let t = &scene.agents[k].track;
        length(t.x[cur] - map.centre.x, t.y[cur] - map.centre.y)
    };
    let mut crossing: Vec<(f64, usize, usize)> = Vec::new();
    for a in (0..n).filter(|&a| valid_now(a)) {
        for b in ((a + 1)..n).filter(|&b| valid_now(b)) {
            if conflicting[a].iter().any(|o| segs(b).contains(o)) && vehicles(a, b) > 0 {
                crossing.push((from_centre(a) + from_centre(b), a, b));
            }
        }
    }
    crossing.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)).then(x.2.cmp(&y.2)));
    for (_, a, b) in crossing {
        if !candidates.contains(&(a, b)) && !candidates.contains(&(b, a)) {
            candidates.push((a, b));
        }
    }
    candidates.truncate(MAX_CANDIDATES);

    // Pairs the simulation did not see interact must at least meet closely in time, after the
    // current step.
    let seen = from_events.len();
    let outcomes: Vec<Option<stats::PairOutcome>> = candidates
        .iter()
        .enumerate()
        .map(|(k, &(y, o))| {
            stats::pair_outcome(&scene, y, o).filter(|out| {
                out.second_step > cur
                    && !out.same_path
                    && (k < seen || (out.first_step > cur && out.second_step - out.first_step <= CLOSE_PASSAGE))
            })
        })
        .collect();
    let mut chosen = None;
    'passes: for require_yield in [true, false] {
        for (&(y, o), outcome) in candidates.iter().zip(&outcomes) {
            let Some(outcome) = outcome else { continue };
            if require_yield && !outcome.yielded {
                continue;
            }
            let eligible: Vec<usize> = [y, o].into_iter().filter(|&i| av_eligible(&scene, i, map.centre)).collect();
            if eligible.is_empty() {
                continue;
            }
            let av = if eligible.len() == 2 && rng.chance(0.5) { eligible[1] } else { eligible[0] };
            let other = if av == y { o } else { y };
            chosen = Some((av, other));
            break 'passes;
        }
    }
    let (av, other) = chosen.ok_or(Rejection::NoInteraction)?;

    // The agents to predict: the pair, then agents near the AV, moving ones first.
    let tr_av = &scene.agents[av].track;
    let here = (tr_av.x[cur], tr_av.y[cur]);
    let mut others: Vec<(bool, f64, usize)> = (0..scene.agents.len())
        .filter(|&i| i != av && i != other && scene.agents[i].track.valid[cur])
        .filter_map(|i| {
            let tr = &scene.agents[i].track;
            let d = length(tr.x[cur] - here.0, tr.y[cur] - here.1);
            let last = (cur..steps).rev().find(|&t| tr.valid[t]).unwrap_or(cur);
            let moving = displacement(tr, cur, last) >= 2.0;
            (d <= 60.0).then_some((!moving, d, i))
        })
        .collect();
    others.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut to_predict = vec![av, other];
    to_predict.extend(others.iter().map(|o| o.2).take(scene::MAX_PREDICTED_AGENTS - 2));

    scene.av = Some(av);
    scene.interacting_pair = Some([av, other]);
    scene.to_predict = to_predict;
    Ok(scene)
}
