//! Reading an INTERACTION track CSV into rows, and the agent kind of a row's agent type.

use super::SOURCE;
use crate::import::{ImportError, Location, Notes};
use scene::AgentKind;
use std::path::Path;

/// One row of a track file.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackRow {
    pub line: u64,
    pub track_id: u64,
    pub frame_id: i64,
    pub timestamp_ms: i64,
    pub agent_type: String,
    pub x: f64,
    pub y: f64,
    pub vx: f64,
    pub vy: f64,
    /// Heading; absent in pedestrian files.
    pub psi_rad: Option<f64>,
    pub length: Option<f64>,
    pub width: Option<f64>,
}

/// Parses a track CSV. A malformed row goes to `bad` (which may stop the parse) and is left out;
/// a missing column is an error for the whole file.
pub fn parse_tracks(
    bytes: &[u8],
    path: &Path,
    bad: &mut dyn FnMut(ImportError) -> Result<(), ImportError>,
) -> Result<Vec<TrackRow>, ImportError> {
    let mut reader = csv::ReaderBuilder::new().flexible(true).from_reader(bytes);
    let headers = reader
        .headers()
        .map_err(|e| ImportError::invalid(path, Location::Line(1), format!("cannot read the header: {e}")))?
        .clone();
    let col = |name: &str| headers.iter().position(|h| h.trim() == name);
    let need = |name: &str| {
        col(name)
            .ok_or_else(|| ImportError::invalid(path, Location::Line(1), format!("no column {name:?} in the header")))
    };
    let [track_id, frame_id, timestamp_ms, agent_type, x, y, vx, vy] =
        ["track_id", "frame_id", "timestamp_ms", "agent_type", "x", "y", "vx", "vy"].map(need);
    let (track_id, frame_id, timestamp_ms, agent_type) = (track_id?, frame_id?, timestamp_ms?, agent_type?);
    let (x, y, vx, vy) = (x?, y?, vx?, vy?);
    let (psi, length, width) = (col("psi_rad"), col("length"), col("width"));
    let mut rows = Vec::new();
    let mut record = csv::StringRecord::new();
    loop {
        let line = reader.position().line() + 1;
        match reader.read_record(&mut record) {
            Ok(false) => break,
            Ok(true) => {}
            Err(e) => {
                bad(ImportError::invalid(path, Location::Line(line), format!("bad CSV: {e}")))?;
                continue;
            }
        }
        let line = record.position().map_or(line, |p| p.line());
        let row = (|| -> Result<TrackRow, String> {
            let field = |i: usize, name: &str| record.get(i).map(str::trim).ok_or(format!("no {name} field"));
            let num = |i: usize, name: &str| -> Result<f64, String> {
                let v = field(i, name)?;
                v.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or(format!("{name} {v:?} is not a finite number"))
            };
            let int = |i: usize, name: &str| -> Result<i64, String> {
                let v = field(i, name)?;
                v.parse::<i64>().map_err(|_| format!("{name} {v:?} is not an integer"))
            };
            let opt = |i: Option<usize>, name: &str| i.map(|i| num(i, name)).transpose();
            Ok(TrackRow {
                line,
                track_id: u64::try_from(int(track_id, "track_id")?).map_err(|_| "track_id is negative".to_string())?,
                frame_id: int(frame_id, "frame_id")?,
                timestamp_ms: int(timestamp_ms, "timestamp_ms")?,
                agent_type: field(agent_type, "agent_type")?.to_string(),
                x: num(x, "x")?,
                y: num(y, "y")?,
                vx: num(vx, "vx")?,
                vy: num(vy, "vy")?,
                psi_rad: opt(psi, "psi_rad")?,
                length: opt(length, "length")?,
                width: opt(width, "width")?,
            })
        })();
        match row {
            Ok(r) => rows.push(r),
            Err(m) => bad(ImportError::invalid(path, Location::Line(line), m))?,
        }
    }
    Ok(rows)
}

pub(super) fn agent_kind(agent_type: &str, notes: &mut Notes) -> AgentKind {
    match agent_type {
        "car" => AgentKind::Vehicle,
        "bicycle" => AgentKind::Cyclist,
        "pedestrian" => AgentKind::Pedestrian,
        "truck" | "bus" => {
            notes.add(format!("{SOURCE}: tracks of agent type {agent_type} (imported as kind vehicle)"), 1);
            AgentKind::Vehicle
        }
        "pedestrian/bicycle" => {
            notes.add(format!("{SOURCE}: tracks of agent type pedestrian/bicycle (imported as kind pedestrian)"), 1);
            AgentKind::Pedestrian
        }
        other => {
            notes.add(format!("{SOURCE}: tracks of agent type {other:?} (imported as kind other)"), 1);
            AgentKind::Other
        }
    }
}
