//! ETH/UCY pedestrian files: lines of `frame_id ped_id x y` (tab-separated, every column a
//! float, metres), frame ids stepping by 10 = 0.4 s, in `<held-out scene>/{train,val,test}/`.
//!
//! Windows follow the standard protocol (the Social-GAN `TrajectoryDataset` loop that the published
//! figures use): 8 observed + 12 future steps over the file's sorted distinct frame ids, a window
//! starting at every frame, kept where more than one pedestrian is present at all 20 frames.
//! Each kept window is a scene: every pedestrian seen in it (valid where seen), the fully present
//! ones as the agents to predict (beyond 8 in `metadata.extra["to_predict_overflow"]`). The
//! split is the folder (`train`, `val`, `test`), the held-out scene its parent. There is no road
//! graph, no heading, velocity, height or box size in the source: height and box size are 0
//! (`metadata.extra["not_in_source"]`); velocity and heading are derived from the positions
//! ([`derive_motion`], `metadata.extra["derived_from_positions"]`), causally, so that a step's
//! velocity never reveals a later position.

use super::{ImportError, Location, Notes, Sink, file_name, file_safe_id, set_to_predict, validated};
use scene::SCENE_FORMAT_VERSION;
use scene::{Agent, AgentKind, RoadGraph, Scene, SceneMetadata, SceneSource, Timing, Track};
use std::collections::BTreeMap;
use std::path::Path;

/// Observed steps of the standard protocol, the current one included.
pub const OBSERVED_STEPS: usize = 8;
/// Predicted steps of the standard protocol.
pub const FUTURE_STEPS: usize = 12;
/// Seconds per step.
pub const DT: f32 = 0.4;
/// Frame ids per step.
pub const FRAME_STEP: f64 = 10.0;
/// A window is a sample of the protocol when more than this many pedestrians are fully present.
pub const MIN_PEDESTRIANS: usize = 1;

const SOURCE: &str = "eth-ucy";

/// Below this speed (m/s) a pedestrian's heading is carried over instead of taken from its
/// velocity.
pub const HEADING_MIN_SPEED: f32 = 0.1;

/// Fills velocity and heading from positions: at a valid step whose previous step is valid, the
/// backward difference over `dt` and its direction (the heading carried over below
/// [`HEADING_MIN_SPEED`]); at a step without a valid previous one, zero velocity and the
/// heading carried over (0 at the start). Only earlier positions are used: a step's velocity
/// never tells the model where the agent goes next.
pub fn derive_motion(track: &mut Track, dt: f32) {
    let mut heading = 0.0f32;
    for t in 0..track.len() {
        if !track.valid[t] {
            continue;
        }
        let (vx, vy) = if t > 0 && track.valid[t - 1] {
            (((track.x[t] - track.x[t - 1]) / dt as f64) as f32, ((track.y[t] - track.y[t - 1]) / dt as f64) as f32)
        } else {
            (0.0, 0.0)
        };
        if vx.hypot(vy) >= HEADING_MIN_SPEED {
            heading = vy.atan2(vx);
        }
        track.vx[t] = vx;
        track.vy[t] = vy;
        track.heading[t] = heading;
    }
}

/// One row of a file.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row {
    pub line: u64,
    pub frame: f64,
    pub ped: f64,
    pub x: f64,
    pub y: f64,
}

/// Parses the rows of a file's text. A malformed line goes to `bad` (which may stop the parse by
/// returning an error) and is left out.
pub fn parse(
    text: &str,
    path: &Path,
    bad: &mut dyn FnMut(ImportError) -> Result<(), ImportError>,
) -> Result<Vec<Row>, ImportError> {
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line_no = i as u64 + 1;
        if line.trim().is_empty() {
            continue;
        }
        match parse_line(line) {
            Ok([frame, ped, x, y]) => rows.push(Row { line: line_no, frame, ped, x, y }),
            Err(message) => bad(ImportError::invalid(path, Location::Line(line_no), message))?,
        }
    }
    Ok(rows)
}

fn parse_line(line: &str) -> Result<[f64; 4], String> {
    let fields: Vec<&str> = line.split_whitespace().collect();
    if fields.len() != 4 {
        return Err(format!("expected 4 columns (frame_id ped_id x y), found {}", fields.len()));
    }
    let mut out = [0.0; 4];
    for (k, (v, name)) in fields.iter().zip(["frame_id", "ped_id", "x", "y"]).enumerate() {
        let parsed: f64 = v.parse().map_err(|_| format!("{name} {v:?} is not a number"))?;
        if !parsed.is_finite() {
            return Err(format!("{name} {v:?} is not finite"));
        }
        out[k] = parsed;
    }
    Ok(out)
}

/// An agent id from a pedestrian id: integral values without a fraction (`"12"`), others as written.
fn ped_id(ped: f64) -> String {
    if ped.fract() == 0.0 && ped.abs() < 1e15 { format!("{}", ped as i64) } else { format!("{ped}") }
}

/// Imports one file.
pub fn import(path: &Path, notes: &mut Notes, sink: &mut Sink<'_>) -> Result<(), ImportError> {
    let text = std::fs::read_to_string(path).map_err(|e| ImportError::io(path, e))?;
    let rows = parse(&text, path, &mut |e| sink(Err(e)))?;
    let split = path.parent().and_then(|p| p.file_name()).map(|n| n.to_string_lossy().into_owned());
    let held_out = path.parent().and_then(|p| p.parent()).and_then(|p| p.file_name()).map(|n| n.to_string_lossy());
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let location = ["_train", "_val", "_test"].iter().find_map(|s| stem.strip_suffix(s)).unwrap_or(&stem).to_string();
    let prefix = match &held_out {
        Some(h) => format!("{h}-{}-{stem}", split.as_deref().unwrap_or("")),
        None => stem.clone(),
    };

    // Distinct frames in order, and the rows of each.
    let mut by_frame: BTreeMap<FrameKey, Vec<usize>> = BTreeMap::new();
    for (i, r) in rows.iter().enumerate() {
        by_frame.entry(FrameKey(r.frame)).or_default().push(i);
    }
    let frames: Vec<(f64, Vec<usize>)> = by_frame.into_iter().map(|(k, v)| (k.0, v)).collect();
    let seq_len = OBSERVED_STEPS + FUTURE_STEPS;
    let mut too_few = 0u64;
    for start in 0..frames.len().saturating_sub(seq_len - 1) {
        let window = &frames[start..start + seq_len];
        // Pedestrians of the window, sorted by id, with their rows per step.
        let mut peds: BTreeMap<FrameKey, Vec<Option<usize>>> = BTreeMap::new();
        let mut duplicates = 0u64;
        for (t, (_, rows_at)) in window.iter().enumerate() {
            for &i in rows_at {
                let steps = peds.entry(FrameKey(rows[i].ped)).or_insert_with(|| vec![None; seq_len]);
                if steps[t].is_some() {
                    duplicates += 1;
                } else {
                    steps[t] = Some(i);
                }
            }
        }
        let full: Vec<usize> =
            peds.values().enumerate().filter(|(_, s)| s.iter().all(Option::is_some)).map(|(k, _)| k).collect();
        if full.len() <= MIN_PEDESTRIANS {
            too_few += 1;
            continue;
        }
        notes.add(format!("{SOURCE}: duplicate rows (same frame and pedestrian; the first is kept)"), duplicates);
        let agents: Vec<Agent> = peds
            .iter()
            .map(|(ped, steps)| {
                let mut track = Track::invalid(seq_len);
                for (t, row) in steps.iter().enumerate() {
                    if let Some(&i) = row.as_ref() {
                        track.set(t, rows[i].x, rows[i].y, 0.0, 0.0, 0.0, 0.0);
                    }
                }
                derive_motion(&mut track, DT);
                Agent { id: ped_id(ped.0), kind: AgentKind::Pedestrian, length: 0.0, width: 0.0, height: 0.0, track }
            })
            .collect();
        let first_frame = window[0].0;
        let first_line = rows[window[0].1[0]].line;
        let mut metadata = SceneMetadata::new(SceneSource::EthUcy);
        metadata.split = split.clone();
        metadata.map_id = Some(location.clone());
        metadata.extra.insert("file".into(), file_name(path));
        if let Some(h) = &held_out {
            metadata.extra.insert("held_out".into(), h.to_string());
        }
        metadata.extra.insert("first_frame".into(), ped_id(first_frame));
        metadata.extra.insert("not_in_source".into(), "z,length,width,height".into());
        metadata.extra.insert("derived_from_positions".into(), "vx,vy,heading".into());
        if window.windows(2).any(|w| w[1].0 - w[0].0 != FRAME_STEP) {
            let ids: Vec<_> = window.iter().map(|(f, _)| ped_id(*f)).collect();
            metadata.extra.insert("frame_ids".into(), ids.join(","));
            notes.add(
                format!("{SOURCE}: windows spanning a frame gap (steps not 0.4 s apart; frame ids in metadata.extra)"),
                1,
            );
        }
        let mut scene = Scene {
            version: SCENE_FORMAT_VERSION,
            id: file_safe_id(&format!("{prefix}-{}", ped_id(first_frame))),
            timing: Timing { dt: DT, num_steps: seq_len, current_step: OBSERVED_STEPS - 1 },
            agents,
            av: None,
            to_predict: Vec::new(),
            interacting_pair: None,
            road_graph: RoadGraph::default(),
            signals: Vec::new(),
            metadata,
        };
        set_to_predict(&mut scene, &full, SOURCE, notes);
        sink(validated(scene, path, Location::Line(first_line)))?;
    }
    notes.add(
        format!(
            "{SOURCE}: windows with at most {MIN_PEDESTRIANS} pedestrian present at all {seq_len} frames \
             (not a sample of the standard protocol)"
        ),
        too_few,
    );
    Ok(())
}

/// An `f64` key ordered by `total_cmp` (every value is finite).
#[derive(Clone, Copy, Debug)]
struct FrameKey(f64);

impl PartialEq for FrameKey {
    fn eq(&self, other: &Self) -> bool {
        self.0.total_cmp(&other.0).is_eq()
    }
}
impl Eq for FrameKey {}
impl PartialOrd for FrameKey {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for FrameKey {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn motion_is_derived_from_earlier_positions_only() {
        let mut track = Track::invalid(5);
        // Walks 0.4 m east per 0.4 s step, then 0.8 m north; step 3 is missing.
        track.set(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        track.set(1, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0);
        track.set(2, 0.4, 0.8, 0.0, 0.0, 0.0, 0.0);
        track.set(4, 0.4, 0.8, 0.0, 0.0, 0.0, 0.0);
        derive_motion(&mut track, 0.4);
        let close = |a: f32, b: f32| (a - b).abs() < 1e-5;
        assert!(close(track.vx[0], 0.0) && close(track.vy[0], 0.0) && close(track.heading[0], 0.0), "no earlier step");
        assert!(close(track.vx[1], 1.0) && close(track.vy[1], 0.0) && close(track.heading[1], 0.0));
        assert!(close(track.vx[2], 0.0) && close(track.vy[2], 2.0));
        assert!(close(track.heading[2], std::f32::consts::FRAC_PI_2));
        // After a gap: no velocity (the step before is missing), the heading carried over.
        assert!(close(track.vx[4], 0.0) && close(track.vy[4], 0.0));
        assert!(close(track.heading[4], std::f32::consts::FRAC_PI_2));
        // Changing a later position changes nothing earlier.
        let mut later = track.clone();
        later.x[4] = 50.0;
        derive_motion(&mut later, 0.4);
        assert_eq!(
            (later.vx[..3].to_vec(), later.heading[..3].to_vec()),
            (track.vx[..3].to_vec(), track.heading[..3].to_vec())
        );
    }

    #[test]
    fn malformed_lines_are_reported_with_their_number() {
        let mut errors = Vec::new();
        let rows = parse("0\t1\t2.5\t3\n\n10\t1\tx\t3\n20\t1\t2\n", Path::new("f.txt"), &mut |e| {
            errors.push(e.to_string());
            Ok(())
        })
        .unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!(
            errors,
            [
                "f.txt line 3: x \"x\" is not a number",
                "f.txt line 4: expected 4 columns (frame_id ped_id x y), found 3"
            ]
        );
    }

    #[test]
    fn pedestrian_ids_print_without_a_fraction() {
        assert_eq!(ped_id(12.0), "12");
        assert_eq!(ped_id(1.5), "1.5");
    }
}
