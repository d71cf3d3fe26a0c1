//! WOMD fixed-size `tf.Example` records (the layout the paper trained on) in TFRecord files.
//!
//! A `tensorflow.Example` is a map from feature name to a bytes, float or int64 list. The layout:
//! 128 agent slots × (10 past + 1 current + 80 future) steps in `state/{past,current,future}/*`
//! (agent-major), `state/{id,type,is_sdc,tracks_to_predict,objects_of_interest}` per slot,
//! 20,000 road graph samples in `roadgraph_samples/{xyz,dir,type,id,valid}`, and 16 traffic
//! light slots per step in `traffic_light_state/{past,current,future}/{state,x,y,z,id,valid}`
//! (step-major).
//!
//! Mapping: slots with a track (id ≠ -1 or any valid step) → agents, as for the `Scenario` layout
//! (`is_sdc` → the AV, `tracks_to_predict` → agents to predict, the two `objects_of_interest` →
//! the interacting pair); valid road graph samples regrouped into polylines by id, in sample
//! order, with the kind of their type (the `Scenario` enums with offsets: lanes 0–3, road lines
//! 5–13, road edges 14–16, stop sign 17, crosswalk 18, speed bump 19, driveway 20); traffic light
//! slots → one signal per lane id with its state per step and its stop point. The sample
//! directions (`roadgraph_samples/dir`) follow from the points and are not kept.

use super::womd_scenario::{agent_kind, agent_size, for_each_record, set_step};
use super::{
    ImportError, ImportOptions, Location, Notes, Sink, file_name, file_safe_id, set_to_predict, split_from_path,
    validated,
};
use prost::Message;
use scene::{
    Agent, Polyline, PolylineKind, RoadGraph, SCENE_FORMAT_VERSION, Scene, SceneMetadata, SceneSource, SignalState,
    Timing, Track, TrafficSignal,
};
use std::collections::HashMap;
use std::path::Path;

/// `tensorflow.Example`.
#[derive(Clone, PartialEq, Message)]
pub struct Example {
    #[prost(message, optional, tag = "1")]
    pub features: Option<Features>,
}

/// `tensorflow.Features`: a map from feature name to feature.
#[derive(Clone, PartialEq, Message)]
pub struct Features {
    #[prost(map = "string, message", tag = "1")]
    pub feature: HashMap<String, Feature>,
}

/// `tensorflow.Feature`: one of a bytes, float or int64 list.
#[derive(Clone, PartialEq, Message)]
pub struct Feature {
    #[prost(oneof = "Kind", tags = "1, 2, 3")]
    pub kind: Option<Kind>,
}

#[derive(Clone, PartialEq, prost::Oneof)]
pub enum Kind {
    #[prost(message, tag = "1")]
    BytesList(BytesList),
    #[prost(message, tag = "2")]
    FloatList(FloatList),
    #[prost(message, tag = "3")]
    Int64List(Int64List),
}

#[derive(Clone, PartialEq, Message)]
pub struct BytesList {
    #[prost(bytes = "vec", repeated, tag = "1")]
    pub value: Vec<Vec<u8>>,
}

#[derive(Clone, PartialEq, Message)]
pub struct FloatList {
    #[prost(float, repeated, tag = "1")]
    pub value: Vec<f32>,
}

#[derive(Clone, PartialEq, Message)]
pub struct Int64List {
    #[prost(int64, repeated, tag = "1")]
    pub value: Vec<i64>,
}

const SOURCE: &str = "womd";
/// Past steps (before the current one).
pub const PAST: usize = 10;
/// Future steps.
pub const FUTURE: usize = 80;

/// Imports every record of a TFRecord file of WOMD `tf.Example`s.
pub fn import(path: &Path, options: &ImportOptions, notes: &mut Notes, sink: &mut Sink<'_>) -> Result<(), ImportError> {
    let split = options.split.clone().or_else(|| split_from_path(path));
    for_each_record(path, sink, |offset, data, sink| {
        let at = Location::Byte(offset);
        let scene = Example::decode(data)
            .map_err(|e| ImportError::invalid(path, at, format!("not a tf.Example protobuf: {e}")))
            .and_then(|ex| {
                let mut local = Notes::default();
                let features = ex.features.unwrap_or_default().feature;
                let mut scene =
                    to_scene(&Keys(&features), &mut local).map_err(|m| ImportError::invalid(path, at, m))?;
                scene.metadata.split = split.clone();
                scene.metadata.extra.insert("file".into(), file_name(path));
                scene.metadata.extra.insert("record_offset".into(), offset.to_string());
                let scene = validated(scene, path, at)?;
                notes.merge(local);
                Ok(scene)
            });
        sink(scene)
    })
}

/// Typed access to the features of one example.
pub struct Keys<'a>(pub &'a HashMap<String, Feature>);

impl Keys<'_> {
    fn get(&self, key: &str) -> Result<&Kind, String> {
        self.0.get(key).and_then(|f| f.kind.as_ref()).ok_or(format!("no feature {key:?}"))
    }

    pub fn floats(&self, key: &str, len: usize) -> Result<&[f32], String> {
        match self.get(key)? {
            Kind::FloatList(l) if l.value.len() == len => Ok(&l.value),
            Kind::FloatList(l) => Err(format!("feature {key:?} has {} values, expected {len}", l.value.len())),
            _ => Err(format!("feature {key:?} is not a float list")),
        }
    }

    pub fn ints(&self, key: &str, len: usize) -> Result<&[i64], String> {
        match self.get(key)? {
            Kind::Int64List(l) if l.value.len() == len => Ok(&l.value),
            Kind::Int64List(l) => Err(format!("feature {key:?} has {} values, expected {len}", l.value.len())),
            _ => Err(format!("feature {key:?} is not an int64 list")),
        }
    }

    /// Ints stored as an int64 or a float list (`state/type` is a float list in WOMD).
    pub fn numbers(&self, key: &str, len: usize) -> Result<Vec<f64>, String> {
        match self.get(key)? {
            Kind::FloatList(_) => Ok(self.floats(key, len)?.iter().map(|&v| f64::from(v)).collect()),
            Kind::Int64List(_) => Ok(self.ints(key, len)?.iter().map(|&v| v as f64).collect()),
            Kind::BytesList(_) => Err(format!("feature {key:?} is a bytes list, expected numbers")),
        }
    }

    pub fn string(&self, key: &str) -> Result<String, String> {
        match self.get(key)? {
            Kind::BytesList(l) if l.value.len() == 1 => {
                String::from_utf8(l.value[0].clone()).map_err(|_| format!("feature {key:?} is not UTF-8"))
            }
            _ => Err(format!("feature {key:?} is not one string")),
        }
    }

    /// The number of values of a list feature.
    pub fn len(&self, key: &str) -> Result<usize, String> {
        Ok(match self.get(key)? {
            Kind::BytesList(l) => l.value.len(),
            Kind::FloatList(l) => l.value.len(),
            Kind::Int64List(l) => l.value.len(),
        })
    }

    /// `prefix/{past,current,future}/name` joined per slot into `slots × 91` values (agent-major
    /// when `agent_major`, else step-major: `91 × slots`), as f64.
    fn steps(&self, prefix: &str, name: &str, slots: usize, agent_major: bool) -> Result<Vec<f64>, String> {
        let parts = [("past", PAST), ("current", 1), ("future", FUTURE)];
        let mut lists = Vec::with_capacity(3);
        for (part, n) in parts {
            lists.push((self.numbers(&format!("{prefix}/{part}/{name}"), slots * n)?, n));
        }
        let total = PAST + 1 + FUTURE;
        let mut out = vec![0.0; slots * total];
        let mut t0 = 0;
        for (values, n) in lists {
            for t in 0..n {
                for s in 0..slots {
                    let v = if agent_major { values[s * n + t] } else { values[t * slots + s] };
                    out[if agent_major { s * total + t0 + t } else { (t0 + t) * slots + s }] = v;
                }
            }
            t0 += n;
        }
        Ok(out)
    }
}

/// The polyline kind of a `roadgraph_samples/type`.
fn sample_kind(code: i64) -> Option<PolylineKind> {
    use PolylineKind::*;
    Some(match code {
        0 => LaneUndefined,
        1 => LaneFreeway,
        2 => LaneSurfaceStreet,
        3 => LaneBike,
        5 => RoadLineUnknown,
        6 => RoadLineBrokenSingleWhite,
        7 => RoadLineSolidSingleWhite,
        8 => RoadLineSolidDoubleWhite,
        9 => RoadLineBrokenSingleYellow,
        10 => RoadLineBrokenDoubleYellow,
        11 => RoadLineSolidSingleYellow,
        12 => RoadLineSolidDoubleYellow,
        13 => RoadLinePassingDoubleYellow,
        14 => RoadEdgeUnknown,
        15 => RoadEdgeBoundary,
        16 => RoadEdgeMedian,
        17 => StopSign,
        18 => Crosswalk,
        19 => SpeedBump,
        20 => Driveway,
        _ => return None,
    })
}

/// Builds the scene of one example's features.
pub fn to_scene(k: &Keys<'_>, notes: &mut Notes) -> Result<Scene, String> {
    let slots = k.len("state/id")?;
    let num_steps = PAST + 1 + FUTURE;
    let current = PAST;
    let ids = k.numbers("state/id", slots)?;
    let types = k.numbers("state/type", slots)?;
    let is_sdc = k.numbers("state/is_sdc", slots)?;
    let predict = k.numbers("state/tracks_to_predict", slots)?;
    let interest = if k.0.contains_key("state/objects_of_interest") {
        k.numbers("state/objects_of_interest", slots)?
    } else {
        vec![0.0; slots]
    };
    let col = |name: &str| k.steps("state", name, slots, true);
    let [x, y, z, yaw, vx, vy, valid, length, width, height] =
        ["x", "y", "z", "bbox_yaw", "velocity_x", "velocity_y", "valid", "length", "width", "height"].map(col);
    let (x, y, z, yaw, vx, vy, valid) = (x?, y?, z?, yaw?, vx?, vy?, valid?);
    let (length, width, height) = (length?, width?, height?);

    let mut agents = Vec::new();
    let (mut av, mut to_predict, mut pair) = (None, Vec::new(), Vec::new());
    let mut padding = 0u64;
    for s in 0..slots {
        let row = s * num_steps..(s + 1) * num_steps;
        let any_valid = valid[row.clone()].iter().any(|&v| v != 0.0);
        if ids[s] == -1.0 && !any_valid {
            padding += 1;
            continue;
        }
        if ids[s].fract() != 0.0 || !ids[s].is_finite() {
            return Err(format!("state/id of slot {s} is {}, not an integer", ids[s]));
        }
        let kind = agent_kind(types[s] as i64, notes).map_err(|m| format!("slot {s}: {m}"))?;
        let mut track = Track::invalid(num_steps);
        for t in 0..num_steps {
            let i = s * num_steps + t;
            set_step(
                &mut track,
                t,
                valid[i] != 0.0,
                [x[i], y[i], z[i]],
                yaw[i] as f32,
                [vx[i] as f32, vy[i] as f32],
                notes,
            )
            .map_err(|m| format!("slot {s} (id {}): {m}", ids[s]))?;
        }
        let sizes: Vec<[f32; 3]> = row.clone().map(|i| [length[i] as f32, width[i] as f32, height[i] as f32]).collect();
        let [l, w, h] = agent_size(&sizes, &track.valid, current, notes);
        let index = agents.len();
        if is_sdc[s] != 0.0 {
            if av.is_some() {
                return Err(format!("slot {s} is a second state/is_sdc"));
            }
            av = Some(index);
        }
        if predict[s] > 0.0 {
            to_predict.push(index);
        }
        if interest[s] > 0.0 {
            pair.push(index);
        }
        agents.push(Agent { id: (ids[s] as i64).to_string(), kind, length: l, width: w, height: h, track });
    }
    notes.add(format!("{SOURCE}: empty agent slots of the fixed-size layout (padding, no track)"), padding);

    let id = k.string("scenario/id")?;
    let mut metadata = SceneMetadata::new(SceneSource::Womd);
    let safe = file_safe_id(&id);
    if safe != id {
        metadata.extra.insert("scenario_id".into(), id.clone());
        notes.add(format!("{SOURCE}: scenario ids changed to be file names (original in metadata.extra)"), 1);
    }
    if safe.is_empty() {
        return Err("scenario/id is empty".into());
    }
    let interacting_pair = match pair[..] {
        [] => None,
        [a, b] => Some([a, b]),
        _ => {
            let ids: Vec<_> = pair.iter().map(|&i| agents[i].id.clone()).collect();
            metadata.extra.insert("objects_of_interest".into(), ids.join(","));
            notes.add(
                format!("{SOURCE}: scenes whose objects_of_interest are not a pair (ids kept in metadata.extra)"),
                1,
            );
            None
        }
    };

    // The step from the per-step timestamps of the traffic light layout (one per step).
    let mut stamps = Vec::with_capacity(num_steps);
    for (part, n) in [("past", PAST), ("current", 1), ("future", FUTURE)] {
        stamps.extend(k.ints(&format!("traffic_light_state/{part}/timestamp_micros"), n)?.iter().copied());
    }
    let mean_step = (stamps[num_steps - 1] - stamps[0]) as f64 / (num_steps - 1) as f64 * 1e-6;
    let dt = (mean_step * 1000.0).round() / 1000.0;
    if dt.is_nan() || dt <= 0.0 {
        return Err(format!("timestamps do not increase ({} to {} µs)", stamps[0], stamps[num_steps - 1]));
    }
    metadata.extra.insert("mean_step_s".into(), mean_step.to_string());

    let road_graph = road_graph(k, notes)?;
    let signals = signals(k, num_steps, notes)?;
    let mut scene = Scene {
        version: SCENE_FORMAT_VERSION,
        id: safe,
        timing: Timing { dt: dt as f32, num_steps, current_step: current },
        agents,
        av,
        to_predict: Vec::new(),
        interacting_pair,
        road_graph,
        signals,
        metadata,
    };
    set_to_predict(&mut scene, &to_predict, SOURCE, notes);
    Ok(scene)
}

fn road_graph(k: &Keys<'_>, notes: &mut Notes) -> Result<RoadGraph, String> {
    let n = k.len("roadgraph_samples/id")?;
    let xyz = k.floats("roadgraph_samples/xyz", n * 3)?;
    let ty = k.ints("roadgraph_samples/type", n)?;
    let ids = k.ints("roadgraph_samples/id", n)?;
    let valid = k.ints("roadgraph_samples/valid", n)?;
    let mut polylines: Vec<Polyline> = Vec::new();
    let mut index: HashMap<i64, usize> = HashMap::new();
    let mut last_id = None;
    for i in (0..n).filter(|&i| valid[i] != 0) {
        let kind = sample_kind(ty[i]).ok_or(format!("roadgraph sample {i}: type {} unknown", ty[i]))?;
        let point = [f64::from(xyz[3 * i]), f64::from(xyz[3 * i + 1]), f64::from(xyz[3 * i + 2])];
        match index.get(&ids[i]) {
            Some(&p) => {
                if polylines[p].kind != kind {
                    return Err(format!("roadgraph sample {i}: id {} has types of two kinds", ids[i]));
                }
                if last_id != Some(ids[i]) {
                    notes.add(
                        format!(
                            "{SOURCE}: roadgraph samples of an id after other ids' samples (appended to its polyline)"
                        ),
                        1,
                    );
                }
                polylines[p].points.push(point);
            }
            None => {
                index.insert(ids[i], polylines.len());
                polylines.push(Polyline { id: ids[i], kind, points: vec![point] });
            }
        }
        last_id = Some(ids[i]);
    }
    Ok(RoadGraph { polylines })
}

fn signals(k: &Keys<'_>, num_steps: usize, notes: &mut Notes) -> Result<Vec<TrafficSignal>, String> {
    let slots = k.len("traffic_light_state/current/id")?;
    let col = |name: &str| k.steps("traffic_light_state", name, slots, false);
    let [ids, states, x, y, z, valid] = ["id", "state", "x", "y", "z", "valid"].map(col);
    let (ids, states, x, y, z, valid) = (ids?, states?, x?, y?, z?, valid?);
    let mut signals: Vec<TrafficSignal> = Vec::new();
    let mut by_lane: HashMap<i64, usize> = HashMap::new();
    for t in 0..num_steps {
        for s in 0..slots {
            let i = t * slots + s;
            if valid[i] == 0.0 {
                continue;
            }
            let lane = ids[i] as i64;
            let state = u8::try_from(states[i] as i64)
                .ok()
                .and_then(SignalState::from_womd_code)
                .ok_or(format!("step {t}, light slot {s}: state {} is not 0 to 8", states[i]))?;
            let stop = [x[i], y[i], z[i]];
            let g = *by_lane.entry(lane).or_insert_with(|| {
                signals.push(TrafficSignal { lane_id: lane, stop_point: stop, states: vec![None; num_steps] });
                signals.len() - 1
            });
            let signal = &mut signals[g];
            if signal.states[t].is_some() {
                notes.add(format!("{SOURCE}: a lane's second signal state in one step (the first is kept)"), 1);
                continue;
            }
            if signal.stop_point != stop {
                notes.add(format!("{SOURCE}: signal stop points that move between steps (the first is kept)"), 1);
            }
            signal.states[t] = Some(state);
        }
    }
    Ok(signals)
}
