//! INTERACTION recordings (`tracks/<location>/vehicle_tracks_*.csv`) with their lanelet2 maps
//! (`maps/<location>.osm`).
//!
//! **Projection.** Map nodes are latitude/longitude around (0, 0); the dataset's tools project
//! them with lanelet2's `UtmProjector` at origin (0, 0): UTM zone 31 (central meridian 3° E,
//! scale 0.9996, WGS84), northern hemisphere, minus the origin's own UTM coordinates — which is
//! how the track coordinates were made. [`project`] does the same with the Krüger series.
//!
//! **Scenes.** A recording is cut into windows of `observed + future` frames every `stride`
//! frames ([`WindowOptions`]): the first 80 % of the recording's frames give the `train`
//! windows, the last 20 % the `val` windows, and no window crosses the boundary, so no
//! validation scene overlaps a training scene in time. Each window is a scene of every track
//! seen in it (valid where seen); the tracks seen at all its steps are the agents to predict.
//! There is no AV, no z and no height (`metadata.extra["not_in_source"]`).
//!
//! **Map.** Each lanelet gives a centre line (the mean of its two boundaries resampled at equal
//! arc-length fractions) of the lane kind of its subtype; crosswalk lanelets give a crosswalk
//! polygon. Painted lines become road lines by subtype and colour (white unless tagged), curbs,
//! road borders, guard rails, walls and fences road-edge boundaries, stop lines stop lines,
//! pedestrian markings crosswalk polylines (the edge lines as drawn), stop signs (`usR1-1`,
//! `de206`) stop signs. Regulatory elements (right of way, all-way stops, speed limits, …) are
//! kept as text in `metadata.extra["lanelet2.regulatory_elements"]`; what has no place at all is
//! counted in [`Notes`].
//!
//! The parts: `window` (cutting a recording into windows and parts), `projection` (lat/lon to
//! the dataset's map coordinates), `osm` (lanelet2 OSM XML), `road_graph` (lanelets and ways
//! to polylines), `tracks` (the track CSV); this file assembles the scenes of one recording.

mod osm;
mod projection;
mod road_graph;
mod tracks;
mod window;

pub use osm::{Lanelet, LaneletMap, Member, Osm, Relation, Tags, Way, lanelet_map, parse_osm, read_map};
pub use projection::{project, utm_zone31};
pub use road_graph::{centre_line, road_graph};
pub use tracks::{TrackRow, parse_tracks};
pub use window::{DT, TRAIN_FRACTION, WindowOptions, split_parts};

use super::{ImportError, ImportOptions, Location, Notes, Sink, file_name, file_safe_id, set_to_predict, validated};
use scene::{Agent, SCENE_FORMAT_VERSION, Scene, SceneMetadata, SceneSource, Timing, Track};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use tracks::agent_kind;

const SOURCE: &str = "interaction";

/// The map of a recording: `options.maps_dir/<location>.osm`, else `maps/<location>.osm` beside
/// the `tracks/` folder (`<root>/tracks/<location>/<file>.csv`).
fn map_path(csv: &Path, options: &ImportOptions) -> Result<(String, PathBuf), ImportError> {
    let location_dir = csv.parent().unwrap_or(Path::new("."));
    let location = file_name(location_dir);
    let maps = match &options.maps_dir {
        Some(d) => d.clone(),
        None => location_dir.parent().and_then(Path::parent).unwrap_or(Path::new(".")).join("maps"),
    };
    let map = maps.join(format!("{location}.osm"));
    if !map.is_file() {
        return Err(ImportError::invalid(
            csv,
            Location::File,
            format!("its map {} is missing (give the maps folder with --maps)", map.display()),
        ));
    }
    Ok((location, map))
}

/// Imports one recording: every window of both parts.
pub fn import(path: &Path, options: &ImportOptions, notes: &mut Notes, sink: &mut Sink<'_>) -> Result<(), ImportError> {
    check_windows(path, options)?;
    let (location, map_file) = map_path(path, options)?;
    let osm = std::fs::read(&map_file).map_err(|e| ImportError::io(&map_file, e))?;
    let csv = std::fs::read(path).map_err(|e| ImportError::io(path, e))?;
    import_from(path, &csv, &location, &map_file, &osm, options, notes, sink)
}

fn check_windows(path: &Path, options: &ImportOptions) -> Result<(), ImportError> {
    let w = options.window;
    if w.observed == 0 || w.stride == 0 {
        return Err(ImportError::invalid(
            path,
            Location::File,
            "windows need at least one observed frame and a stride of at least 1",
        ));
    }
    Ok(())
}

/// Imports one recording from its bytes: the track CSV `csv` (named `path`) of `location`, with
/// the lanelet2 map `osm` (named `map_file`) — what the browser's importer reads from two dropped
/// files (`import` finds the map beside the recording).
#[allow(clippy::too_many_arguments)]
pub fn import_from(
    path: &Path,
    csv: &[u8],
    location: &str,
    map_file: &Path,
    osm: &[u8],
    options: &ImportOptions,
    notes: &mut Notes,
    sink: &mut Sink<'_>,
) -> Result<(), ImportError> {
    check_windows(path, options)?;
    let w = options.window;
    let location = location.to_string();
    let map = lanelet_map(parse_osm(osm, map_file)?, map_file)?;
    let (road_graph, rules) = road_graph(&map, notes).map_err(|m| ImportError::invalid(map_file, Location::File, m))?;
    let rows = parse_tracks(csv, path, &mut |e| sink(Err(e)))?;
    if rows.is_empty() {
        return Err(ImportError::invalid(path, Location::File, "no track rows"));
    }

    // Rows by track, then frame.
    let mut tracks: BTreeMap<u64, BTreeMap<i64, &TrackRow>> = BTreeMap::new();
    let mut duplicates = 0u64;
    let mut off_clock = 0u64;
    let clock = rows[0].timestamp_ms - rows[0].frame_id * 100;
    for r in &rows {
        off_clock += u64::from(r.timestamp_ms - r.frame_id * 100 != clock);
        if tracks.entry(r.track_id).or_default().insert(r.frame_id, r).is_some() {
            duplicates += 1;
        }
    }
    notes.add(format!("{SOURCE}: duplicate rows (same track and frame; the last is kept)"), duplicates);
    notes.add(format!("{SOURCE}: rows whose timestamp_ms is not 100 ms per frame from the first row's"), off_clock);
    let mut kinds = HashMap::new();
    for (id, frames) in &tracks {
        let first = frames.values().next().expect("a track has a row");
        kinds.insert(*id, agent_kind(&first.agent_type, notes));
    }
    let first = rows.iter().map(|r| r.frame_id).min().expect("rows");
    let last = rows.iter().map(|r| r.frame_id).max().expect("rows");
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let n = w.len();
    let mut empty = 0u64;
    for ((part_first, part_last), split) in split_parts(first, last).into_iter().zip(["train", "val"]) {
        let frames = usize::try_from(part_last - part_first + 1).unwrap_or(0);
        for offset in w.starts(frames) {
            let start = part_first + offset as i64;
            let mut agents = Vec::new();
            let mut full = Vec::new();
            for (id, by_frame) in &tracks {
                let seen: Vec<&TrackRow> = by_frame.range(start..start + n as i64).map(|(_, r)| *r).collect();
                let Some(first_row) = seen.first() else { continue };
                let mut track = Track::invalid(n);
                for r in &seen {
                    let t = (r.frame_id - start) as usize;
                    track.set(t, r.x, r.y, 0.0, r.psi_rad.unwrap_or(0.0) as f32, r.vx as f32, r.vy as f32);
                }
                if seen.len() == n {
                    full.push(agents.len());
                }
                agents.push(Agent {
                    id: id.to_string(),
                    kind: kinds[id],
                    length: first_row.length.unwrap_or(0.0) as f32,
                    width: first_row.width.unwrap_or(0.0) as f32,
                    height: 0.0,
                    track,
                });
            }
            if agents.is_empty() {
                empty += 1;
                continue;
            }
            let mut metadata = SceneMetadata::new(SceneSource::Interaction);
            metadata.split = Some(split.into());
            metadata.map_id = Some(location.clone());
            metadata.extra.insert("file".into(), file_name(path));
            metadata.extra.insert("first_frame".into(), start.to_string());
            metadata.extra.insert("window".into(), format!("{}+{} every {}", w.observed, w.future, w.stride));
            let missing = if rows[0].psi_rad.is_some() { "z,height" } else { "z,height,heading,length,width" };
            metadata.extra.insert("not_in_source".into(), missing.into());
            if !rules.is_empty() {
                metadata.extra.insert("lanelet2.regulatory_elements".into(), rules.clone());
            }
            let mut scene = Scene {
                version: SCENE_FORMAT_VERSION,
                id: file_safe_id(&format!("{location}-{stem}-{split}-{start}")),
                timing: Timing { dt: DT, num_steps: n, current_step: w.observed - 1 },
                agents,
                av: None,
                to_predict: Vec::new(),
                interacting_pair: None,
                road_graph: road_graph.clone(),
                signals: Vec::new(),
                metadata,
            };
            set_to_predict(&mut scene, &full, SOURCE, notes);
            let line = rows.iter().find(|r| r.frame_id == start).map_or(Location::File, |r| Location::Line(r.line));
            sink(validated(scene, path, line))?;
        }
    }
    notes.add(format!("{SOURCE}: windows in which no track is seen (no scene)"), empty);
    Ok(())
}
