//! WOMD `waymo.open_dataset.Scenario` protobufs in TFRecord files.
//!
//! The message structs below declare only the fields the scene format uses (field numbers from
//! `scenario.proto` and `map.proto`); prost skips the others (lidar and camera data, fields 12
//! and 13). Repeated scalars are read packed or unpacked.
//!
//! Mapping: tracks → agents (object type, per-step box centre, heading, velocity and validity as
//! given, invalid steps included; the box size of the current step, or of the nearest valid step
//! before it, else after it), `sdc_track_index` → AV, `tracks_to_predict` → agents to predict
//! (difficulties in `metadata.extra`), `objects_of_interest` → the interacting pair, every map
//! feature → one polyline (lanes by lane type, road lines by line type, road edges by edge type,
//! stop signs as their position, crosswalks, speed bumps and driveways as polygons), dynamic map
//! states → one [`TrafficSignal`] per controlled lane with its state at every step and its stop
//! point. Lane topology, speed limits and the lanes a stop sign controls have no place in the
//! scene format: they are counted in [`Notes`].

use super::tfrecord::{self, RecordError};
use super::{
    ImportError, ImportOptions, Location, Notes, Sink, file_name, file_safe_id, set_to_predict, split_from_path,
    validated,
};
use prost::Message;
use scene::SCENE_FORMAT_VERSION;
use scene::{
    Agent, AgentKind, Polyline, PolylineKind, RoadGraph, Scene, SceneMetadata, SceneSource, SignalState, Timing, Track,
    TrafficSignal,
};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

#[derive(Clone, PartialEq, Message)]
pub struct Scenario {
    #[prost(double, repeated, tag = "1")]
    pub timestamps_seconds: Vec<f64>,
    #[prost(message, repeated, tag = "2")]
    pub tracks: Vec<ScenarioTrack>,
    #[prost(int32, repeated, tag = "4")]
    pub objects_of_interest: Vec<i32>,
    #[prost(string, tag = "5")]
    pub scenario_id: String,
    #[prost(int32, optional, tag = "6")]
    pub sdc_track_index: Option<i32>,
    #[prost(message, repeated, tag = "7")]
    pub dynamic_map_states: Vec<DynamicMapState>,
    #[prost(message, repeated, tag = "8")]
    pub map_features: Vec<MapFeature>,
    #[prost(int32, optional, tag = "10")]
    pub current_time_index: Option<i32>,
    #[prost(message, repeated, tag = "11")]
    pub tracks_to_predict: Vec<RequiredPrediction>,
}

#[derive(Clone, PartialEq, Message)]
pub struct ScenarioTrack {
    #[prost(int32, tag = "1")]
    pub id: i32,
    #[prost(int32, tag = "2")]
    pub object_type: i32,
    #[prost(message, repeated, tag = "3")]
    pub states: Vec<ObjectState>,
}

#[derive(Clone, PartialEq, Message)]
pub struct ObjectState {
    #[prost(double, tag = "2")]
    pub center_x: f64,
    #[prost(double, tag = "3")]
    pub center_y: f64,
    #[prost(double, tag = "4")]
    pub center_z: f64,
    #[prost(float, tag = "5")]
    pub length: f32,
    #[prost(float, tag = "6")]
    pub width: f32,
    #[prost(float, tag = "7")]
    pub height: f32,
    #[prost(float, tag = "8")]
    pub heading: f32,
    #[prost(float, tag = "9")]
    pub velocity_x: f32,
    #[prost(float, tag = "10")]
    pub velocity_y: f32,
    #[prost(bool, tag = "11")]
    pub valid: bool,
}

#[derive(Clone, PartialEq, Message)]
pub struct RequiredPrediction {
    #[prost(int32, tag = "1")]
    pub track_index: i32,
    #[prost(int32, tag = "2")]
    pub difficulty: i32,
}

#[derive(Clone, PartialEq, Message)]
pub struct DynamicMapState {
    #[prost(message, repeated, tag = "1")]
    pub lane_states: Vec<TrafficSignalLaneState>,
}

#[derive(Clone, PartialEq, Message)]
pub struct TrafficSignalLaneState {
    #[prost(int64, tag = "1")]
    pub lane: i64,
    #[prost(int32, tag = "2")]
    pub state: i32,
    #[prost(message, optional, tag = "3")]
    pub stop_point: Option<MapPoint>,
}

#[derive(Clone, Copy, PartialEq, Message)]
pub struct MapPoint {
    #[prost(double, tag = "1")]
    pub x: f64,
    #[prost(double, tag = "2")]
    pub y: f64,
    #[prost(double, tag = "3")]
    pub z: f64,
}

#[derive(Clone, PartialEq, Message)]
pub struct MapFeature {
    #[prost(int64, tag = "1")]
    pub id: i64,
    #[prost(oneof = "FeatureData", tags = "3, 4, 5, 7, 8, 9, 10")]
    pub feature_data: Option<FeatureData>,
}

#[derive(Clone, PartialEq, prost::Oneof)]
pub enum FeatureData {
    #[prost(message, tag = "3")]
    Lane(LaneCenter),
    #[prost(message, tag = "4")]
    RoadLine(RoadLine),
    #[prost(message, tag = "5")]
    RoadEdge(RoadEdge),
    #[prost(message, tag = "7")]
    StopSign(StopSign),
    #[prost(message, tag = "8")]
    Crosswalk(Polygon),
    #[prost(message, tag = "9")]
    SpeedBump(Polygon),
    #[prost(message, tag = "10")]
    Driveway(Polygon),
}

/// `LaneCenter`. Neighbours and boundary segments are messages read only as bytes, to count them.
#[derive(Clone, PartialEq, Message)]
pub struct LaneCenter {
    #[prost(double, optional, tag = "1")]
    pub speed_limit_mph: Option<f64>,
    #[prost(int32, tag = "2")]
    pub r#type: i32,
    #[prost(bool, optional, tag = "3")]
    pub interpolating: Option<bool>,
    #[prost(message, repeated, tag = "8")]
    pub polyline: Vec<MapPoint>,
    #[prost(int64, repeated, tag = "9")]
    pub entry_lanes: Vec<i64>,
    #[prost(int64, repeated, tag = "10")]
    pub exit_lanes: Vec<i64>,
    #[prost(bytes = "vec", repeated, tag = "11")]
    pub left_neighbors: Vec<Vec<u8>>,
    #[prost(bytes = "vec", repeated, tag = "12")]
    pub right_neighbors: Vec<Vec<u8>>,
    #[prost(bytes = "vec", repeated, tag = "13")]
    pub left_boundaries: Vec<Vec<u8>>,
    #[prost(bytes = "vec", repeated, tag = "14")]
    pub right_boundaries: Vec<Vec<u8>>,
}

#[derive(Clone, PartialEq, Message)]
pub struct RoadLine {
    #[prost(int32, tag = "1")]
    pub r#type: i32,
    #[prost(message, repeated, tag = "2")]
    pub polyline: Vec<MapPoint>,
}

#[derive(Clone, PartialEq, Message)]
pub struct RoadEdge {
    #[prost(int32, tag = "1")]
    pub r#type: i32,
    #[prost(message, repeated, tag = "2")]
    pub polyline: Vec<MapPoint>,
}

#[derive(Clone, PartialEq, Message)]
pub struct StopSign {
    #[prost(int64, repeated, tag = "1")]
    pub lane: Vec<i64>,
    #[prost(message, optional, tag = "2")]
    pub position: Option<MapPoint>,
}

/// `Crosswalk`, `SpeedBump` and `Driveway`: a polygon at field 1.
#[derive(Clone, PartialEq, Message)]
pub struct Polygon {
    #[prost(message, repeated, tag = "1")]
    pub polygon: Vec<MapPoint>,
}

const SOURCE: &str = "womd";

/// Imports every record of a TFRecord file of `Scenario`s.
pub fn import(path: &Path, options: &ImportOptions, notes: &mut Notes, sink: &mut Sink<'_>) -> Result<(), ImportError> {
    let file = std::fs::File::open(path).map_err(|e| ImportError::io(path, e))?;
    import_from(std::io::BufReader::new(file), path, options, notes, sink)
}

/// Imports every record of a TFRecord stream of `Scenario`s read from `input`; `path` names it
/// in errors and metadata (the browser's importer reads a dropped file this way).
pub fn import_from(
    input: impl Read,
    path: &Path,
    options: &ImportOptions,
    notes: &mut Notes,
    sink: &mut Sink<'_>,
) -> Result<(), ImportError> {
    let split = options.split.clone().or_else(|| split_from_path(path));
    for_each_record_in(input, path, sink, |offset, data, sink| sink(scene_at(data, path, offset, split.clone(), notes)))
}

/// The scene of one record's data (a `Scenario` protobuf) at byte `offset` of `path`, validated.
pub fn scene_at(
    data: &[u8],
    path: &Path,
    offset: u64,
    split: Option<String>,
    notes: &mut Notes,
) -> Result<Scene, ImportError> {
    let scenario = Scenario::decode(data)
        .map_err(|e| ImportError::invalid(path, Location::Byte(offset), format!("not a Scenario protobuf: {e}")))?;
    let mut local = Notes::default();
    let scene = to_scene(&scenario, path, offset, split, &mut local)?;
    let scene = validated(scene, path, Location::Byte(offset))?;
    notes.merge(local);
    Ok(scene)
}

/// Only the id of a `Scenario` (field 5): decoding skips every other field without building it.
#[derive(Clone, PartialEq, Message)]
struct ScenarioId {
    #[prost(string, tag = "5")]
    scenario_id: String,
}

/// One record of a TFRecord file of `Scenario`s, as [`list_from`] finds it.
#[derive(Clone, Debug, PartialEq)]
pub struct Listed {
    /// Byte offset of the record's header: where [`scene_at_offset`] reads it again.
    pub offset: u64,
    /// The record's `scenario_id`.
    pub scenario_id: String,
    /// The id of the scene it imports as (as [`import_from`] names it).
    pub scene_id: String,
}

/// What [`Listing`] finds next in a TFRecord stream of `Scenario`s.
#[derive(Debug)]
pub enum ListItem {
    /// A record and its scenario.
    Scenario(Listed),
    /// A record that could not be listed (a corrupt record, a protobuf without an id); the
    /// listing goes on with the next record.
    Problem(ImportError),
    /// The rest of the stream cannot be read (a framing error, a read error); the listing ends.
    Fatal(ImportError),
}

/// The scenarios of a TFRecord stream, record by record, only their ids decoded and one record
/// in memory at a time ([`listing`]).
pub struct Listing<R> {
    reader: tfrecord::Reader<R>,
    path: std::path::PathBuf,
}

/// Lists the scenarios of the TFRecord stream `input`; `path` names it in errors.
pub fn listing<R: Read>(input: R, path: &Path) -> Listing<R> {
    Listing { reader: tfrecord::Reader::new(input), path: path.to_path_buf() }
}

impl<R> Listing<R> {
    /// The underlying reader (how far it has read, for progress).
    pub fn get_ref(&self) -> &R {
        self.reader.get_ref()
    }
}

impl<R: Read> Iterator for Listing<R> {
    type Item = ListItem;

    fn next(&mut self) -> Option<ListItem> {
        let (offset, record) = self.reader.next_record()?;
        let path = self.path.as_path();
        let at = Location::Byte(offset);
        Some(match record {
            Ok(data) => match ScenarioId::decode(data.as_slice()) {
                Ok(id) if !id.scenario_id.is_empty() => {
                    let scene_id = file_safe_id(&id.scenario_id);
                    ListItem::Scenario(Listed { offset, scenario_id: id.scenario_id, scene_id })
                }
                Ok(_) => ListItem::Problem(ImportError::invalid(path, at, "Scenario has no scenario_id")),
                Err(e) => ListItem::Problem(ImportError::invalid(path, at, format!("not a Scenario protobuf: {e}"))),
            },
            Err(e) if e.is_recoverable() => ListItem::Problem(record_error(path, offset, e)),
            Err(e) => ListItem::Fatal(record_error(path, offset, e)),
        })
    }
}

/// The scene of the record whose header starts at byte `offset` of `input` (positioned there),
/// as [`import_from`] would have made it.
pub fn scene_at_offset(
    input: impl Read,
    path: &Path,
    offset: u64,
    options: &ImportOptions,
    notes: &mut Notes,
) -> Result<Scene, ImportError> {
    let split = options.split.clone().or_else(|| split_from_path(path));
    let at = Location::Byte(offset);
    let mut reader = tfrecord::Reader::new(input);
    match reader.next_record() {
        Some((_, Ok(data))) => scene_at(&data, path, offset, split, notes),
        Some((_, Err(e))) => Err(record_error(path, offset, e)),
        None => Err(ImportError::invalid(path, at, "no record at this offset")),
    }
}

/// A TFRecord reading error of the record at `offset` as an import error naming file and offset:
/// a corrupt record ([`RecordError::is_recoverable`]; the next record can be read) or the
/// framing or reading failure that ends the file.
fn record_error(path: &Path, offset: u64, e: RecordError) -> ImportError {
    match e {
        RecordError::Io(e) => ImportError::io(path, e),
        e if e.is_recoverable() => ImportError::invalid(path, Location::Byte(offset), format!("TFRecord record: {e}")),
        e => ImportError::invalid(path, Location::Byte(offset), format!("TFRecord framing: {e}")),
    }
}

/// Streams the records of a TFRecord file to `each(offset, data, sink)`. A corrupt record goes
/// to the sink as an error; a framing error that ends the file is returned.
pub(super) fn for_each_record(
    path: &Path,
    sink: &mut Sink<'_>,
    each: impl FnMut(u64, &[u8], &mut Sink<'_>) -> Result<(), ImportError>,
) -> Result<(), ImportError> {
    let file = std::fs::File::open(path).map_err(|e| ImportError::io(path, e))?;
    for_each_record_in(std::io::BufReader::new(file), path, sink, each)
}

/// [`for_each_record`] over any reader; `path` names it in errors.
fn for_each_record_in(
    input: impl Read,
    path: &Path,
    sink: &mut Sink<'_>,
    mut each: impl FnMut(u64, &[u8], &mut Sink<'_>) -> Result<(), ImportError>,
) -> Result<(), ImportError> {
    let mut reader = tfrecord::Reader::new(input);
    while let Some((offset, record)) = reader.next_record() {
        match record {
            Ok(data) => each(offset, &data, sink)?,
            Err(e) if e.is_recoverable() => sink(Err(record_error(path, offset, e)))?,
            Err(e) => return Err(record_error(path, offset, e)),
        }
    }
    Ok(())
}

/// The agent kind of a WOMD object type (`Scenario.Track.object_type`, also `state/type` of the
/// tf.Example layout): 1 vehicle, 2 pedestrian, 3 cyclist, 4 other; 0 (unset) becomes other and is
/// counted.
pub fn agent_kind(code: i64, notes: &mut Notes) -> Result<AgentKind, String> {
    Ok(match code {
        1 => AgentKind::Vehicle,
        2 => AgentKind::Pedestrian,
        3 => AgentKind::Cyclist,
        4 => AgentKind::Other,
        0 => {
            notes.add("womd: tracks of object type unset (0), imported as kind other", 1);
            AgentKind::Other
        }
        _ => return Err(format!("object type {code} is not a WOMD object type (0 to 4)")),
    })
}

/// The polyline kind of a WOMD lane type (0 undefined, 1 freeway, 2 surface street, 3 bike lane).
fn lane_kind(code: i32) -> Option<PolylineKind> {
    Some(match code {
        0 => PolylineKind::LaneUndefined,
        1 => PolylineKind::LaneFreeway,
        2 => PolylineKind::LaneSurfaceStreet,
        3 => PolylineKind::LaneBike,
        _ => return None,
    })
}

/// The polyline kind of a WOMD road line type (0 unknown … 8 passing double yellow).
fn road_line_kind(code: i32) -> Option<PolylineKind> {
    use PolylineKind::*;
    Some(match code {
        0 => RoadLineUnknown,
        1 => RoadLineBrokenSingleWhite,
        2 => RoadLineSolidSingleWhite,
        3 => RoadLineSolidDoubleWhite,
        4 => RoadLineBrokenSingleYellow,
        5 => RoadLineBrokenDoubleYellow,
        6 => RoadLineSolidSingleYellow,
        7 => RoadLineSolidDoubleYellow,
        8 => RoadLinePassingDoubleYellow,
        _ => return None,
    })
}

/// The polyline kind of a WOMD road edge type (0 unknown, 1 boundary, 2 median).
fn road_edge_kind(code: i32) -> Option<PolylineKind> {
    Some(match code {
        0 => PolylineKind::RoadEdgeUnknown,
        1 => PolylineKind::RoadEdgeBoundary,
        2 => PolylineKind::RoadEdgeMedian,
        _ => return None,
    })
}

/// Copies the box centre, heading, velocity and validity of one step. Values of invalid steps are
/// kept as given; a non-finite one (which the scene format cannot hold) becomes 0 and is counted.
/// A non-finite value at a valid step is an error.
#[allow(clippy::too_many_arguments)]
pub(super) fn set_step(
    track: &mut Track,
    t: usize,
    valid: bool,
    xyz: [f64; 3],
    heading: f32,
    v: [f32; 2],
    notes: &mut Notes,
) -> Result<(), String> {
    let all_finite = xyz.iter().all(|x| x.is_finite()) && heading.is_finite() && v.iter().all(|x| x.is_finite());
    if !all_finite {
        if valid {
            return Err(format!("non-finite state at valid step {t}: {xyz:?}, heading {heading}, velocity {v:?}"));
        }
        notes.add(format!("{SOURCE}: non-finite values at invalid steps, stored as 0"), 1);
    }
    let f64z = |x: f64| if x.is_finite() { x } else { 0.0 };
    let f32z = |x: f32| if x.is_finite() { x } else { 0.0 };
    track.x[t] = f64z(xyz[0]);
    track.y[t] = f64z(xyz[1]);
    track.z[t] = f64z(xyz[2]);
    track.heading[t] = f32z(heading);
    track.vx[t] = f32z(v[0]);
    track.vy[t] = f32z(v[1]);
    track.valid[t] = valid;
    Ok(())
}

/// The box size of an agent from per-step sizes: the current step's if valid, else the nearest
/// valid step before it, else after it, else the current step's values. Agents whose valid
/// sizes differ by more than 1 cm are counted.
pub(super) fn agent_size(sizes: &[[f32; 3]], valid: &[bool], current: usize, notes: &mut Notes) -> [f32; 3] {
    let pick = (0..=current.min(sizes.len().saturating_sub(1)))
        .rev()
        .chain(current + 1..sizes.len())
        .find(|&t| valid[t])
        .unwrap_or(current.min(sizes.len().saturating_sub(1)));
    let size = sizes.get(pick).copied().unwrap_or([0.0; 3]);
    let varies = sizes
        .iter()
        .zip(valid)
        .filter(|(_, v)| **v)
        .any(|(s, _)| s.iter().zip(&size).any(|(a, b)| (a - b).abs() > 0.01));
    if varies {
        notes.add("womd: agents whose box size varies over steps (the size at the current step is kept)", 1);
    }
    size
}

fn points(points: &[MapPoint]) -> Vec<[f64; 3]> {
    points.iter().map(|p| [p.x, p.y, p.z]).collect()
}

fn to_scene(
    s: &Scenario,
    path: &Path,
    offset: u64,
    split: Option<String>,
    notes: &mut Notes,
) -> Result<Scene, ImportError> {
    let err = |message: String| ImportError::invalid(path, Location::Byte(offset), message);
    if s.scenario_id.is_empty() {
        return Err(err("Scenario has no scenario_id".into()));
    }
    let num_steps = s.timestamps_seconds.len();
    if num_steps < 2 {
        return Err(err(format!("Scenario {} has {num_steps} timestamps, needs at least 2", s.scenario_id)));
    }
    let ts = &s.timestamps_seconds;
    let dt = (ts[num_steps - 1] - ts[0]) / (num_steps - 1) as f64;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(err(format!("timestamps do not increase ({} to {})", ts[0], ts[num_steps - 1])));
    }
    let irregular = ts.windows(2).filter(|w| ((w[1] - w[0]) - dt).abs() > 1e-3).count();
    notes.add(format!("{SOURCE}: timestamp steps more than 1 ms off the scene's mean step"), irregular as u64);
    // The step to the millisecond (WOMD's 0.1 s; the recorded mean is kept in metadata.extra).
    let mean_step = dt;
    let dt = (dt * 1000.0).round() / 1000.0;
    if dt <= 0.0 {
        return Err(err(format!("mean timestamp step {mean_step} s is under a millisecond")));
    }
    let current_step = s.current_time_index.ok_or_else(|| err("Scenario has no current_time_index".into()))?;
    let current_step = usize::try_from(current_step)
        .ok()
        .filter(|&c| c < num_steps)
        .ok_or_else(|| err(format!("current_time_index {current_step} is out of range for {num_steps} steps")))?;

    let mut agents = Vec::with_capacity(s.tracks.len());
    for (i, tr) in s.tracks.iter().enumerate() {
        if tr.states.len() != num_steps {
            return Err(err(format!(
                "track {i} (id {}) has {} states for {num_steps} timestamps",
                tr.id,
                tr.states.len()
            )));
        }
        let kind =
            agent_kind(tr.object_type.into(), notes).map_err(|m| err(format!("track {i} (id {}): {m}", tr.id)))?;
        let mut track = Track::invalid(num_steps);
        for (t, st) in tr.states.iter().enumerate() {
            set_step(
                &mut track,
                t,
                st.valid,
                [st.center_x, st.center_y, st.center_z],
                st.heading,
                [st.velocity_x, st.velocity_y],
                notes,
            )
            .map_err(|m| err(format!("track {i} (id {}): {m}", tr.id)))?;
        }
        let sizes: Vec<_> = tr.states.iter().map(|st| [st.length, st.width, st.height]).collect();
        let [length, width, height] = agent_size(&sizes, &track.valid, current_step, notes);
        agents.push(Agent { id: tr.id.to_string(), kind, length, width, height, track });
    }

    let index_of = |what: &str, i: i32| {
        usize::try_from(i)
            .ok()
            .filter(|&i| i < agents.len())
            .ok_or_else(|| err(format!("{what} {i} is out of range for {} tracks", agents.len())))
    };
    let av = s.sdc_track_index.map(|i| index_of("sdc_track_index", i)).transpose()?;

    let mut metadata = SceneMetadata::new(SceneSource::Womd);
    metadata.split = split;
    metadata.extra.insert("file".into(), file_name(path));
    metadata.extra.insert("record_offset".into(), offset.to_string());
    metadata.extra.insert("mean_step_s".into(), mean_step.to_string());
    let id = file_safe_id(&s.scenario_id);
    if id != s.scenario_id {
        metadata.extra.insert("scenario_id".into(), s.scenario_id.clone());
        notes.add(format!("{SOURCE}: scenario ids changed to be file names (original in metadata.extra)"), 1);
    }

    let mut to_predict = Vec::with_capacity(s.tracks_to_predict.len());
    let mut difficulties = Vec::new();
    for rp in &s.tracks_to_predict {
        to_predict.push(index_of("tracks_to_predict track_index", rp.track_index)?);
        difficulties.push(rp.difficulty.to_string());
    }
    if !difficulties.is_empty() {
        metadata.extra.insert("tracks_to_predict_difficulty".into(), difficulties.join(","));
    }

    let mut interacting_pair = None;
    if !s.objects_of_interest.is_empty() {
        let mut pair = Vec::new();
        for &object in &s.objects_of_interest {
            let i = s
                .tracks
                .iter()
                .position(|t| t.id == object)
                .ok_or_else(|| err(format!("objects_of_interest names track id {object}, which is not a track")))?;
            pair.push(i);
        }
        if let [a, b] = pair[..] {
            interacting_pair = Some([a, b]);
        } else {
            let ids: Vec<_> = s.objects_of_interest.iter().map(|i| i.to_string()).collect();
            metadata.extra.insert("objects_of_interest".into(), ids.join(","));
            notes.add(
                format!("{SOURCE}: scenes whose objects_of_interest are not a pair (ids kept in metadata.extra)"),
                1,
            );
        }
    }

    let road_graph = road_graph(&s.map_features, notes).map_err(err)?;
    let signals = signals(&s.dynamic_map_states, num_steps, notes).map_err(err)?;

    let mut scene = Scene {
        version: SCENE_FORMAT_VERSION,
        id,
        timing: Timing { dt: dt as f32, num_steps, current_step },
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

fn road_graph(features: &[MapFeature], notes: &mut Notes) -> Result<RoadGraph, String> {
    let mut polylines = Vec::with_capacity(features.len());
    let mut lane_attrs = [0u64; 4];
    for f in features {
        let (kind, pts) = match &f.feature_data {
            None => {
                notes.add(format!("{SOURCE}: map features without data (not written)"), 1);
                continue;
            }
            Some(FeatureData::Lane(l)) => {
                lane_attrs[0] += u64::from(l.speed_limit_mph.is_some());
                lane_attrs[1] += u64::from(l.interpolating.is_some());
                lane_attrs[2] += (l.entry_lanes.len() + l.exit_lanes.len()) as u64;
                lane_attrs[3] += (l.left_neighbors.len()
                    + l.right_neighbors.len()
                    + l.left_boundaries.len()
                    + l.right_boundaries.len()) as u64;
                let kind =
                    lane_kind(l.r#type).ok_or(format!("map feature {}: lane type {} unknown", f.id, l.r#type))?;
                (kind, points(&l.polyline))
            }
            Some(FeatureData::RoadLine(l)) => {
                let kind = road_line_kind(l.r#type)
                    .ok_or(format!("map feature {}: road line type {} unknown", f.id, l.r#type))?;
                (kind, points(&l.polyline))
            }
            Some(FeatureData::RoadEdge(e)) => {
                let kind = road_edge_kind(e.r#type)
                    .ok_or(format!("map feature {}: road edge type {} unknown", f.id, e.r#type))?;
                (kind, points(&e.polyline))
            }
            Some(FeatureData::StopSign(s)) => {
                notes.add(
                    format!("{SOURCE}: stop sign → controlled lane links (no place in the scene format)"),
                    s.lane.len() as u64,
                );
                (PolylineKind::StopSign, s.position.iter().map(|p| [p.x, p.y, p.z]).collect())
            }
            Some(FeatureData::Crosswalk(p)) => (PolylineKind::Crosswalk, points(&p.polygon)),
            Some(FeatureData::SpeedBump(p)) => (PolylineKind::SpeedBump, points(&p.polygon)),
            Some(FeatureData::Driveway(p)) => (PolylineKind::Driveway, points(&p.polygon)),
        };
        if pts.is_empty() {
            notes.add(format!("{SOURCE}: map features without points (not written: a polyline needs one)"), 1);
            continue;
        }
        polylines.push(Polyline { id: f.id, kind, points: pts });
    }
    notes.add(format!("{SOURCE}: lane speed limits (no place in the scene format)"), lane_attrs[0]);
    notes.add(format!("{SOURCE}: lane interpolating flags (no place in the scene format)"), lane_attrs[1]);
    notes.add(format!("{SOURCE}: lane entry/exit links (no place in the scene format)"), lane_attrs[2]);
    notes.add(format!("{SOURCE}: lane neighbour and boundary links (no place in the scene format)"), lane_attrs[3]);
    Ok(RoadGraph { polylines })
}

/// One [`TrafficSignal`] per lane named in any step, in order of first appearance.
fn signals(states: &[DynamicMapState], num_steps: usize, notes: &mut Notes) -> Result<Vec<TrafficSignal>, String> {
    if !states.is_empty() && states.len() != num_steps {
        return Err(format!("{} dynamic map states for {num_steps} timestamps", states.len()));
    }
    let mut by_lane: BTreeMap<i64, usize> = BTreeMap::new();
    let mut signals: Vec<TrafficSignal> = Vec::new();
    let mut stop_known: Vec<bool> = Vec::new();
    for (t, step) in states.iter().enumerate() {
        for ls in &step.lane_states {
            let state = u8::try_from(ls.state)
                .ok()
                .and_then(SignalState::from_womd_code)
                .ok_or(format!("step {t}: lane {} has signal state {}, not 0 to 8", ls.lane, ls.state))?;
            let stop = ls.stop_point.map(|p| [p.x, p.y, p.z]);
            let k = *by_lane.entry(ls.lane).or_insert_with(|| {
                signals.push(TrafficSignal { lane_id: ls.lane, stop_point: [0.0; 3], states: vec![None; num_steps] });
                stop_known.push(false);
                signals.len() - 1
            });
            let signal = &mut signals[k];
            if signal.states[t].is_some() {
                notes.add(format!("{SOURCE}: a lane's second signal state in one step (the first is kept)"), 1);
                continue;
            }
            signal.states[t] = Some(state);
            match stop {
                None => notes.add(format!("{SOURCE}: signal lane states without a stop point"), 1),
                Some(p) if !stop_known[k] => {
                    signal.stop_point = p;
                    stop_known[k] = true;
                }
                Some(p) if p != signal.stop_point => {
                    notes.add(format!("{SOURCE}: signal stop points that move between steps (the first is kept)"), 1)
                }
                Some(_) => {}
            }
        }
    }
    Ok(signals)
}
