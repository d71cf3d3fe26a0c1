//! Argoverse 2 motion forecasting scenarios: `scenario_<id>.parquet` (one row per observed track
//! step) and `log_map_archive_<id>.json` beside it.
//!
//! Mapping: the sparse rows become per-step arrays over `num_timestamps` steps (110 at 10 Hz:
//! 50 observed, 60 future; current step 49), valid where a row exists; the track `"AV"` is the
//! AV; the focal track (category 3) then the scored tracks (category 2) are the agents to predict.
//! AV2 object types with no scene kind of their own (bus, motorcyclist, static, …) keep their
//! name in `metadata.extra["object_type"]`, and every track's category is in
//! `metadata.extra["object_category"]` (both comma lists in agent order). AV2 has no box size and
//! no z for tracks: they are 0 (`metadata.extra["not_in_source"]`). The map: lane centre lines by
//! lane type (`VEHICLE` as surface street, `BIKE`, `BUS`), lane boundaries as road lines by mark
//! type (a boundary two lanes share is written once; `NONE`, no painted line, is not a road line),
//! pedestrian crossings as crosswalk polygons, drivable areas as drivable-area polygons.

use super::{
    ImportError, ImportOptions, Location, Notes, Sink, file_name, file_safe_id, set_to_predict, split_from_path,
    validated,
};
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::record::Field;
use scene::{
    Agent, AgentKind, Polyline, PolylineKind, RoadGraph, SCENE_FORMAT_VERSION, Scene, SceneMetadata, SceneSource,
    Timing, Track,
};
use serde::Deserialize;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};

const SOURCE: &str = "av2";

/// Observed steps of an AV2 scenario (the current one included).
pub const OBSERVED_STEPS: usize = 50;

/// One row of the scenario parquet file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TrackRow {
    pub observed: bool,
    pub track_id: String,
    pub object_type: String,
    pub object_category: i64,
    pub timestep: i64,
    pub position_x: f64,
    pub position_y: f64,
    pub heading: f64,
    pub velocity_x: f64,
    pub velocity_y: f64,
    pub scenario_id: String,
    /// Nanoseconds (written as float64 by the dataset's tools).
    pub start_timestamp: f64,
    pub end_timestamp: f64,
    pub num_timestamps: i64,
    pub focal_track_id: String,
    pub city: String,
    /// Optional columns.
    pub map_id: Option<u64>,
    pub slice_id: Option<String>,
}

/// The map archive JSON.
#[derive(Clone, Debug, Deserialize)]
pub struct MapArchive {
    pub lane_segments: BTreeMap<String, LaneSegment>,
    #[serde(default)]
    pub drivable_areas: BTreeMap<String, DrivableArea>,
    #[serde(default)]
    pub pedestrian_crossings: BTreeMap<String, PedestrianCrossing>,
}

#[derive(Clone, Copy, Debug, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    #[serde(default)]
    pub z: f64,
}

#[derive(Clone, Debug, Deserialize)]
pub struct LaneSegment {
    pub id: i64,
    pub centerline: Vec<Point>,
    pub left_lane_boundary: Vec<Point>,
    pub right_lane_boundary: Vec<Point>,
    pub lane_type: String,
    pub left_lane_mark_type: String,
    pub right_lane_mark_type: String,
    #[serde(default)]
    pub is_intersection: bool,
    #[serde(default)]
    pub left_neighbor_id: Option<i64>,
    #[serde(default)]
    pub right_neighbor_id: Option<i64>,
    #[serde(default)]
    pub predecessors: Vec<i64>,
    #[serde(default)]
    pub successors: Vec<i64>,
}

#[derive(Clone, Debug, Deserialize)]
pub struct DrivableArea {
    pub id: i64,
    pub area_boundary: Vec<Point>,
}

#[derive(Clone, Debug, Deserialize)]
pub struct PedestrianCrossing {
    pub id: i64,
    pub edge1: Vec<Point>,
    pub edge2: Vec<Point>,
}

/// Reads every row of a scenario parquet file.
pub fn read_rows(path: &Path) -> Result<Vec<TrackRow>, ImportError> {
    let file = std::fs::File::open(path).map_err(|e| ImportError::io(path, e))?;
    rows_of(file, path)
}

/// Reads every row of a scenario parquet file's bytes (named `path`).
pub fn read_rows_from(bytes: Vec<u8>, path: &Path) -> Result<Vec<TrackRow>, ImportError> {
    rows_of(bytes::Bytes::from(bytes), path)
}

fn rows_of<R: parquet::file::reader::ChunkReader + 'static>(
    input: R,
    path: &Path,
) -> Result<Vec<TrackRow>, ImportError> {
    let bad = |m: String| ImportError::invalid(path, Location::File, m);
    let reader = SerializedFileReader::new(input).map_err(|e| bad(format!("not a readable parquet file: {e}")))?;
    let mut rows = Vec::with_capacity(reader.metadata().file_metadata().num_rows().max(0) as usize);
    let iter = reader.get_row_iter(None).map_err(|e| bad(format!("cannot read rows: {e}")))?;
    for (n, row) in iter.enumerate() {
        let row = row.map_err(|e| bad(format!("row {n}: {e}")))?;
        let mut r = TrackRow::default();
        let mut seen = 0u32;
        for (name, field) in row.get_column_iter() {
            let col = |e: String| bad(format!("row {n}, column {name}: {e}"));
            let k = match name.as_str() {
                "observed" => as_bool(field).map(|v| r.observed = v),
                "track_id" => as_str(field).map(|v| r.track_id = v),
                "object_type" => as_str(field).map(|v| r.object_type = v),
                "object_category" => as_i64(field).map(|v| r.object_category = v),
                "timestep" => as_i64(field).map(|v| r.timestep = v),
                "position_x" => as_f64(field).map(|v| r.position_x = v),
                "position_y" => as_f64(field).map(|v| r.position_y = v),
                "heading" => as_f64(field).map(|v| r.heading = v),
                "velocity_x" => as_f64(field).map(|v| r.velocity_x = v),
                "velocity_y" => as_f64(field).map(|v| r.velocity_y = v),
                "scenario_id" => as_str(field).map(|v| r.scenario_id = v),
                "start_timestamp" => as_f64(field).map(|v| r.start_timestamp = v),
                "end_timestamp" => as_f64(field).map(|v| r.end_timestamp = v),
                "num_timestamps" => as_i64(field).map(|v| r.num_timestamps = v),
                "focal_track_id" => as_str(field).map(|v| r.focal_track_id = v),
                "city" => as_str(field).map(|v| r.city = v),
                "map_id" => {
                    r.map_id = Some(as_u64(field).map_err(col)?);
                    continue;
                }
                "slice_id" => {
                    r.slice_id = Some(as_str(field).map_err(col)?);
                    continue;
                }
                _ => continue,
            };
            k.map_err(col)?;
            seen += 1;
        }
        if seen < 16 {
            return Err(bad(format!(
                "row {n} has {seen} of the 16 columns this importer needs (observed, track_id, object_type, \
                 object_category, timestep, position_x, position_y, heading, velocity_x, velocity_y, scenario_id, \
                 start_timestamp, end_timestamp, num_timestamps, focal_track_id, city)"
            )));
        }
        rows.push(r);
    }
    Ok(rows)
}

fn as_f64(f: &Field) -> Result<f64, String> {
    match f {
        Field::Double(v) => Ok(*v),
        Field::Float(v) => Ok(f64::from(*v)),
        other => Err(format!("expected a float, found {other}")),
    }
}

fn as_i64(f: &Field) -> Result<i64, String> {
    match f {
        Field::Long(v) => Ok(*v),
        Field::Int(v) => Ok(i64::from(*v)),
        Field::Short(v) => Ok(i64::from(*v)),
        Field::Byte(v) => Ok(i64::from(*v)),
        Field::UInt(v) => Ok(i64::from(*v)),
        other => Err(format!("expected an integer, found {other}")),
    }
}

fn as_u64(f: &Field) -> Result<u64, String> {
    match f {
        Field::ULong(v) => Ok(*v),
        Field::UInt(v) => Ok(u64::from(*v)),
        other => {
            as_i64(other).and_then(|v| u64::try_from(v).map_err(|_| format!("expected an unsigned integer, found {v}")))
        }
    }
}

fn as_str(f: &Field) -> Result<String, String> {
    match f {
        Field::Str(s) => Ok(s.clone()),
        other => Err(format!("expected a string, found {other}")),
    }
}

fn as_bool(f: &Field) -> Result<bool, String> {
    match f {
        Field::Bool(b) => Ok(*b),
        other => Err(format!("expected a boolean, found {other}")),
    }
}

/// Reads a map archive.
pub fn read_map(path: &Path) -> Result<MapArchive, ImportError> {
    let text = std::fs::read(path).map_err(|e| ImportError::io(path, e))?;
    map_from(&text, path)
}

/// Parses a map archive's bytes (named `path`).
pub fn map_from(text: &[u8], path: &Path) -> Result<MapArchive, ImportError> {
    serde_json::from_slice(text).map_err(|e| {
        ImportError::invalid(path, Location::Line(e.line() as u64), format!("not an AV2 map archive: {e}"))
    })
}

/// The map archive beside a scenario file: `log_map_archive_<id>.json`, or the only
/// `log_map_archive_*.json` of the folder.
fn map_path(scenario: &Path) -> Result<PathBuf, ImportError> {
    let dir = scenario.parent().unwrap_or(Path::new("."));
    let name = file_name(scenario);
    if let Some(id) = name.strip_prefix("scenario_").and_then(|n| n.strip_suffix(".parquet")) {
        let exact = dir.join(format!("log_map_archive_{id}.json"));
        if exact.is_file() {
            return Ok(exact);
        }
    }
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| ImportError::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let n = file_name(p);
            n.starts_with("log_map_archive_") && n.ends_with(".json")
        })
        .collect();
    match found.len() {
        1 => Ok(found.remove(0)),
        n => Err(ImportError::invalid(
            scenario,
            Location::File,
            format!("needs its map archive log_map_archive_<id>.json beside it; found {n} candidates"),
        )),
    }
}

/// The scene kind of an AV2 object type, and whether the kind loses the type's name.
fn agent_kind(object_type: &str) -> Result<(AgentKind, bool), String> {
    Ok(match object_type {
        "vehicle" => (AgentKind::Vehicle, false),
        "pedestrian" => (AgentKind::Pedestrian, false),
        "cyclist" => (AgentKind::Cyclist, false),
        "bus" => (AgentKind::Vehicle, true),
        "motorcyclist" => (AgentKind::Cyclist, true),
        "riderless_bicycle" | "static" | "background" | "construction" | "unknown" => (AgentKind::Other, true),
        other => return Err(format!("unknown AV2 object type {other:?}")),
    })
}

/// The road line kind of an AV2 lane mark type; `None` for `NONE` (no painted line). Mark types
/// without a WOMD line type of their own map to the nearest one and say so (`true`).
fn mark_kind(mark: &str) -> Result<Option<(PolylineKind, bool)>, String> {
    use PolylineKind::*;
    Ok(Some(match mark {
        "NONE" => return Ok(None),
        "DASHED_WHITE" => (RoadLineBrokenSingleWhite, false),
        "DASHED_YELLOW" => (RoadLineBrokenSingleYellow, false),
        "SOLID_WHITE" => (RoadLineSolidSingleWhite, false),
        "SOLID_YELLOW" => (RoadLineSolidSingleYellow, false),
        "DOUBLE_SOLID_WHITE" => (RoadLineSolidDoubleWhite, false),
        "DOUBLE_SOLID_YELLOW" => (RoadLineSolidDoubleYellow, false),
        "DOUBLE_DASH_YELLOW" => (RoadLineBrokenDoubleYellow, false),
        "DASH_SOLID_YELLOW" | "SOLID_DASH_YELLOW" => (RoadLinePassingDoubleYellow, false),
        "UNKNOWN" => (RoadLineUnknown, false),
        "DOUBLE_DASH_WHITE" | "DASH_SOLID_WHITE" | "SOLID_DASH_WHITE" | "SOLID_BLUE" => (RoadLineUnknown, true),
        other => return Err(format!("unknown AV2 lane mark type {other:?}")),
    }))
}

fn lane_kind(lane_type: &str) -> Result<PolylineKind, String> {
    Ok(match lane_type {
        "VEHICLE" => PolylineKind::LaneSurfaceStreet,
        "BIKE" => PolylineKind::LaneBike,
        "BUS" => PolylineKind::LaneBus,
        other => return Err(format!("unknown AV2 lane type {other:?}")),
    })
}

fn pts(points: &[Point]) -> Vec<[f64; 3]> {
    points.iter().map(|p| [p.x, p.y, p.z]).collect()
}

/// Imports one scenario (its parquet file, with the map archive beside it).
pub fn import(path: &Path, options: &ImportOptions, notes: &mut Notes, sink: &mut Sink<'_>) -> Result<(), ImportError> {
    let map_file = map_path(path)?;
    let scene = read_rows(path).and_then(|rows| scene_of(&rows, path, read_map(&map_file)?, options, notes));
    sink(scene)
}

/// Imports one scenario from its files' bytes: the parquet file `parquet` (named `path`) and its
/// map archive `map` (named `map_file`) — what the browser's importer reads from dropped files.
pub fn import_from(
    path: &Path,
    parquet: Vec<u8>,
    map_file: &Path,
    map: &[u8],
    options: &ImportOptions,
    notes: &mut Notes,
) -> Result<Scene, ImportError> {
    let rows = read_rows_from(parquet, path)?;
    scene_of(&rows, path, map_from(map, map_file)?, options, notes)
}

fn scene_of(
    rows: &[TrackRow],
    path: &Path,
    map: MapArchive,
    options: &ImportOptions,
    notes: &mut Notes,
) -> Result<Scene, ImportError> {
    {
        let mut local = Notes::default();
        let split = options.split.clone().or_else(|| split_from_path(path));
        let scene =
            to_scene(rows, &map, split, &mut local).map_err(|m| ImportError::invalid(path, Location::File, m))?;
        let scene = validated(scene, path, Location::File)?;
        notes.merge(local);
        Ok(scene)
    }
}

/// Builds the scene of a scenario's rows and map.
pub fn to_scene(
    rows: &[TrackRow],
    map: &MapArchive,
    split: Option<String>,
    notes: &mut Notes,
) -> Result<Scene, String> {
    let first = rows.first().ok_or("the scenario has no rows")?;
    let num_steps = usize::try_from(first.num_timestamps)
        .ok()
        .filter(|&n| n > OBSERVED_STEPS)
        .ok_or(format!("num_timestamps {} is not more than {OBSERVED_STEPS}", first.num_timestamps))?;
    for (n, r) in rows.iter().enumerate() {
        if (&r.scenario_id, r.num_timestamps, r.start_timestamp.to_bits(), r.end_timestamp.to_bits())
            != (
                &first.scenario_id,
                first.num_timestamps,
                first.start_timestamp.to_bits(),
                first.end_timestamp.to_bits(),
            )
            || (&r.focal_track_id, &r.city, r.map_id, &r.slice_id)
                != (&first.focal_track_id, &first.city, first.map_id, &first.slice_id)
        {
            return Err(format!("row {n}: the per-scenario columns differ from row 0's"));
        }
    }
    let span_ns = first.end_timestamp - first.start_timestamp;
    if span_ns.is_nan() || span_ns <= 0.0 {
        return Err(format!(
            "end_timestamp {} is not after start_timestamp {}",
            first.end_timestamp, first.start_timestamp
        ));
    }
    let mean_step = span_ns / (num_steps - 1) as f64 * 1e-9;
    let dt = (mean_step * 1000.0).round() / 1000.0;

    let mut order: Vec<&str> = Vec::new();
    let mut tracks: HashMap<&str, (Track, &TrackRow)> = HashMap::new();
    let mut observed_mismatch = 0u64;
    for (n, r) in rows.iter().enumerate() {
        let t = usize::try_from(r.timestep)
            .ok()
            .filter(|&t| t < num_steps)
            .ok_or(format!("row {n}: timestep {} out of range for {num_steps} steps", r.timestep))?;
        let values = [r.position_x, r.position_y, r.heading, r.velocity_x, r.velocity_y];
        if values.iter().any(|v| !v.is_finite()) {
            return Err(format!("row {n} (track {}, step {t}): non-finite state {values:?}", r.track_id));
        }
        let (track, first_row) = tracks.entry(&r.track_id).or_insert_with(|| {
            order.push(&r.track_id);
            (Track::invalid(num_steps), r)
        });
        if (first_row.object_type.as_str(), first_row.object_category) != (r.object_type.as_str(), r.object_category) {
            return Err(format!("row {n}: track {} changes object type or category", r.track_id));
        }
        if track.valid[t] {
            return Err(format!("row {n}: track {} has a second row for step {t}", r.track_id));
        }
        track.set(t, r.position_x, r.position_y, 0.0, r.heading as f32, r.velocity_x as f32, r.velocity_y as f32);
        observed_mismatch += u64::from(r.observed != (t < OBSERVED_STEPS));
    }
    notes.add(
        format!(
            "{SOURCE}: rows whose `observed` flag disagrees with their step (before or after step {OBSERVED_STEPS})"
        ),
        observed_mismatch,
    );

    let mut agents = Vec::with_capacity(order.len());
    let mut types = Vec::with_capacity(order.len());
    let mut categories = Vec::with_capacity(order.len());
    let mut focal = Vec::new();
    let mut scored = Vec::new();
    for (i, id) in order.iter().enumerate() {
        let (track, r) = tracks.remove(id).expect("every ordered id has a track");
        let (kind, lossy) = agent_kind(&r.object_type).map_err(|m| format!("track {id}: {m}"))?;
        if lossy {
            notes.add(
                format!("{SOURCE}: tracks of object type {} imported as kind {}", r.object_type, kind.as_str()),
                1,
            );
        }
        match r.object_category {
            3 => focal.push(i),
            2 => scored.push(i),
            0 | 1 => {}
            c => return Err(format!("track {id}: object_category {c} is not 0 to 3")),
        }
        types.push(r.object_type.clone());
        categories.push(r.object_category.to_string());
        agents.push(Agent { id: id.to_string(), kind, length: 0.0, width: 0.0, height: 0.0, track });
    }
    match focal[..] {
        [f] if agents[f].id == first.focal_track_id => {}
        _ => {
            return Err(format!(
                "focal_track_id {:?} is not the one track of category 3 ({} such tracks)",
                first.focal_track_id,
                focal.len()
            ));
        }
    }
    let av = agents.iter().position(|a| a.id == "AV");
    if av.is_none() {
        notes.add(format!("{SOURCE}: scenarios without an AV track"), 1);
    }

    let mut metadata = SceneMetadata::new(SceneSource::Argoverse2);
    metadata.split = split;
    metadata.city = Some(first.city.clone());
    metadata.map_id = first.map_id.map(|m| m.to_string());
    if let Some(slice) = &first.slice_id {
        metadata.extra.insert("slice_id".into(), slice.clone());
    }
    metadata.extra.insert("scenario_id".into(), first.scenario_id.clone());
    metadata.extra.insert("focal_track_id".into(), first.focal_track_id.clone());
    metadata.extra.insert("start_timestamp_ns".into(), first.start_timestamp.to_string());
    metadata.extra.insert("end_timestamp_ns".into(), first.end_timestamp.to_string());
    metadata.extra.insert("mean_step_s".into(), mean_step.to_string());
    metadata.extra.insert("object_type".into(), types.join(","));
    metadata.extra.insert("object_category".into(), categories.join(","));
    metadata.extra.insert("not_in_source".into(), "z,length,width,height".into());

    let (road_graph, derived_from) = road_graph(map, notes)?;
    metadata.extra.insert("derived_polyline_ids_from".into(), derived_from.to_string());

    let mut scene = Scene {
        version: SCENE_FORMAT_VERSION,
        id: file_safe_id(&first.scenario_id),
        timing: Timing { dt: dt as f32, num_steps, current_step: OBSERVED_STEPS - 1 },
        agents,
        av,
        to_predict: Vec::new(),
        interacting_pair: None,
        road_graph,
        signals: Vec::new(),
        metadata,
    };
    let candidates: Vec<usize> = focal.iter().chain(&scored).copied().collect();
    set_to_predict(&mut scene, &candidates, SOURCE, notes);
    Ok(scene)
}

/// The road graph of a map archive, and the first id given to derived polylines (lane
/// boundaries have no id in AV2: they are numbered from one past the largest map id).
fn road_graph(map: &MapArchive, notes: &mut Notes) -> Result<(RoadGraph, i64), String> {
    let mut lanes: Vec<&LaneSegment> = map.lane_segments.values().collect();
    lanes.sort_by_key(|l| l.id);
    let max_id = lanes
        .iter()
        .map(|l| l.id)
        .chain(map.drivable_areas.values().map(|d| d.id))
        .chain(map.pedestrian_crossings.values().map(|c| c.id))
        .max()
        .unwrap_or(0);
    let derived_from = max_id.checked_add(1).ok_or("map id overflows")?;
    let mut next_id = derived_from;
    let mut polylines = Vec::new();
    let mut boundaries: HashSet<(PolylineKind, Vec<[u64; 3]>)> = HashSet::new();
    let mut topology = 0u64;
    for lane in &lanes {
        let kind = lane_kind(&lane.lane_type).map_err(|m| format!("lane segment {}: {m}", lane.id))?;
        if lane.centerline.is_empty() {
            return Err(format!("lane segment {} has no centre line points", lane.id));
        }
        polylines.push(Polyline { id: lane.id, kind, points: pts(&lane.centerline) });
        topology += (lane.predecessors.len() + lane.successors.len()) as u64
            + u64::from(lane.left_neighbor_id.is_some())
            + u64::from(lane.right_neighbor_id.is_some());
        notes.add(
            format!("{SOURCE}: lane segments flagged is_intersection (no place in the scene format)"),
            u64::from(lane.is_intersection),
        );
        for (mark, boundary) in [
            (&lane.left_lane_mark_type, &lane.left_lane_boundary),
            (&lane.right_lane_mark_type, &lane.right_lane_boundary),
        ] {
            let Some((kind, lossy)) = mark_kind(mark).map_err(|m| format!("lane segment {}: {m}", lane.id))? else {
                notes.add(format!("{SOURCE}: lane boundaries of mark type NONE (no painted line: not a road line)"), 1);
                continue;
            };
            if boundary.is_empty() {
                notes.add(format!("{SOURCE}: lane boundaries without points (not written)"), 1);
                continue;
            }
            let points = pts(boundary);
            let key: Vec<[u64; 3]> = points.iter().map(|p| p.map(f64::to_bits)).collect();
            let reversed: Vec<[u64; 3]> = key.iter().rev().copied().collect();
            if boundaries.contains(&(kind, reversed)) || !boundaries.insert((kind, key)) {
                notes.add(format!("{SOURCE}: lane boundaries shared by two lane segments (written once)"), 1);
                continue;
            }
            if lossy {
                notes.add(
                    format!("{SOURCE}: lane mark type {mark} (no WOMD line type: written as road-line-unknown)"),
                    1,
                );
            }
            polylines.push(Polyline { id: next_id, kind, points });
            next_id += 1;
        }
    }
    notes.add(
        format!("{SOURCE}: lane predecessor, successor and neighbour links (no place in the scene format)"),
        topology,
    );
    let mut crossings: Vec<&PedestrianCrossing> = map.pedestrian_crossings.values().collect();
    crossings.sort_by_key(|c| c.id);
    for c in crossings {
        // The AV2 API's polygon: edge1's two ends, then edge2's in reverse.
        let [a, b] = c.edge1[..] else {
            return Err(format!("pedestrian crossing {}: edge1 has {} points, not 2", c.id, c.edge1.len()));
        };
        let [d, e] = c.edge2[..] else {
            return Err(format!("pedestrian crossing {}: edge2 has {} points, not 2", c.id, c.edge2.len()));
        };
        polylines.push(Polyline { id: c.id, kind: PolylineKind::Crosswalk, points: pts(&[a, b, e, d]) });
    }
    let mut areas: Vec<&DrivableArea> = map.drivable_areas.values().collect();
    areas.sort_by_key(|a| a.id);
    for a in areas {
        if a.area_boundary.is_empty() {
            return Err(format!("drivable area {} has no boundary points", a.id));
        }
        polylines.push(Polyline { id: a.id, kind: PolylineKind::DrivableArea, points: pts(&a.area_boundary) });
    }
    Ok((RoadGraph { polylines }, derived_from))
}
