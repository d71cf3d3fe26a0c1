//! JSON and the compact binary encoding of a [`Scene`].
//!
//! Binary layout: `b"STSC"`, the format version (`u32` LE), then a raw-deflate stream of a
//! postcard-encoded, columnar copy of the scene. Columns of floats are stored with each value
//! XOR-ed with the one before (smooth tracks share their high bits) and byte-shuffled (all first
//! bytes, then all second bytes, …), so that deflate finds long runs. Lossless: every bit of every
//! value comes back.

use super::{
    Agent, AgentKind, Polyline, PolylineKind, RoadGraph, SCENE_FORMAT_VERSION, Scene, SceneMetadata, SignalState,
    Timing, Track, TrafficSignal, ValidationErrors,
};
use serde::{Deserialize, Serialize};

/// First bytes of every binary scene.
pub const BINARY_MAGIC: [u8; 4] = *b"STSC";

/// Largest decompressed payload accepted (a guard against deflate bombs): 256 MiB.
pub const MAX_DECODED_BYTES: usize = 256 << 20;

/// Why bytes could not be turned into a scene.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    #[error("not a binary scene: expected the magic bytes \"STSC\" at offset 0")]
    BadMagic,
    #[error("binary scene is truncated: {0}")]
    Truncated(&'static str),
    #[error("unsupported scene format version {found} (this build reads {supported})")]
    UnsupportedVersion { found: u32, supported: u32 },
    #[error("binary scene payload is corrupt: {0}")]
    Corrupt(String),
    #[error("scene JSON is malformed: {0}")]
    Json(#[from] serde_json::Error),
    #[error(transparent)]
    Invalid(#[from] ValidationErrors),
}

impl Scene {
    /// Pretty JSON, for people.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a scene always serialises to JSON")
    }

    /// Parses and validates a JSON scene.
    pub fn from_json(text: &str) -> Result<Scene, DecodeError> {
        let scene = json_unvalidated(text)?;
        scene.validate()?;
        Ok(scene)
    }

    /// The compact binary encoding.
    pub fn to_binary(&self) -> Vec<u8> {
        let wire = Wire::from_scene(self);
        let payload = postcard::to_stdvec(&wire).expect("a scene always serialises to postcard");
        let compressed = miniz_oxide::deflate::compress_to_vec(&payload, 9);
        let mut out = Vec::with_capacity(compressed.len() + 8);
        out.extend_from_slice(&BINARY_MAGIC);
        out.extend_from_slice(&self.version.to_le_bytes());
        out.extend_from_slice(&compressed);
        out
    }

    /// Decodes and validates a binary scene. Never panics on any input.
    pub fn from_binary(bytes: &[u8]) -> Result<Scene, DecodeError> {
        let scene = Scene::from_binary_unvalidated(bytes)?;
        scene.validate()?;
        Ok(scene)
    }

    /// Decodes a binary scene without [`Scene::validate`], for tools that report every problem
    /// of a broken scene (`inspect`). Structural corruption is still an error.
    pub fn from_binary_unvalidated(bytes: &[u8]) -> Result<Scene, DecodeError> {
        if bytes.len() < 4 {
            return Err(DecodeError::Truncated("shorter than the magic bytes"));
        }
        if bytes[..4] != BINARY_MAGIC {
            return Err(DecodeError::BadMagic);
        }
        let version = bytes
            .get(4..8)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .ok_or(DecodeError::Truncated("no format version after the magic bytes"))?;
        if version != SCENE_FORMAT_VERSION {
            return Err(DecodeError::UnsupportedVersion { found: version, supported: SCENE_FORMAT_VERSION });
        }
        let payload = miniz_oxide::inflate::decompress_to_vec_with_limit(&bytes[8..], MAX_DECODED_BYTES)
            .map_err(|e| DecodeError::Corrupt(format!("deflate stream: {e}")))?;
        let wire: Wire = postcard::from_bytes(&payload).map_err(|e| DecodeError::Corrupt(format!("postcard: {e}")))?;
        wire.into_scene(version)
    }

    /// Decodes and validates either encoding: binary when the bytes start with
    /// [`BINARY_MAGIC`], else JSON.
    pub fn from_bytes(bytes: &[u8]) -> Result<Scene, DecodeError> {
        let scene = Scene::from_bytes_unvalidated(bytes)?;
        scene.validate()?;
        Ok(scene)
    }

    /// [`Scene::from_bytes`] without [`Scene::validate`].
    pub fn from_bytes_unvalidated(bytes: &[u8]) -> Result<Scene, DecodeError> {
        if bytes.starts_with(&BINARY_MAGIC) {
            Scene::from_binary_unvalidated(bytes)
        } else {
            let text = std::str::from_utf8(bytes)
                .map_err(|e| DecodeError::Corrupt(format!("neither a binary scene nor UTF-8 JSON: {e}")))?;
            json_unvalidated(text)
        }
    }
}

fn json_unvalidated(text: &str) -> Result<Scene, DecodeError> {
    let scene: Scene = serde_json::from_str(text)?;
    if scene.version != SCENE_FORMAT_VERSION {
        return Err(DecodeError::UnsupportedVersion { found: scene.version, supported: SCENE_FORMAT_VERSION });
    }
    Ok(scene)
}

/// Columnar wire form of a scene. Float columns are XOR-delta coded and byte-shuffled.
#[derive(Serialize, Deserialize)]
struct Wire {
    id: String,
    timing: Timing,
    av: Option<usize>,
    to_predict: Vec<usize>,
    interacting_pair: Option<[usize; 2]>,
    metadata: SceneMetadata,
    agents: Vec<WireAgent>,
    /// Per-agent step counts, so that ragged tracks survive the round trip (validation rejects them).
    track_lens: Vec<[u32; 7]>,
    x: Vec<u8>,
    y: Vec<u8>,
    z: Vec<u8>,
    heading: Vec<u8>,
    vx: Vec<u8>,
    vy: Vec<u8>,
    valid: Vec<u8>,
    polylines: Vec<WirePolyline>,
    point_x: Vec<u8>,
    point_y: Vec<u8>,
    point_z: Vec<u8>,
    signals: Vec<WireSignal>,
    /// Signal states, `u8::MAX` for none, else the WOMD code.
    signal_states: Vec<u8>,
}

#[derive(Serialize, Deserialize)]
struct WireAgent {
    id: String,
    kind: AgentKind,
    length: f32,
    width: f32,
    height: f32,
}

#[derive(Serialize, Deserialize)]
struct WirePolyline {
    id: i64,
    kind: PolylineKind,
    num_points: u32,
}

#[derive(Serialize, Deserialize)]
struct WireSignal {
    lane_id: i64,
    stop_point: [f64; 3],
    num_states: u32,
}

const NO_STATE: u8 = u8::MAX;

impl Wire {
    fn from_scene(s: &Scene) -> Wire {
        let tracks = || s.agents.iter().map(|a| &a.track);
        let points = || s.road_graph.polylines.iter().flat_map(|p| p.points.iter());
        Wire {
            id: s.id.clone(),
            timing: s.timing,
            av: s.av,
            to_predict: s.to_predict.clone(),
            interacting_pair: s.interacting_pair,
            metadata: s.metadata.clone(),
            agents: s
                .agents
                .iter()
                .map(|a| WireAgent {
                    id: a.id.clone(),
                    kind: a.kind,
                    length: a.length,
                    width: a.width,
                    height: a.height,
                })
                .collect(),
            track_lens: tracks()
                .map(|t| {
                    [t.x.len(), t.y.len(), t.z.len(), t.heading.len(), t.vx.len(), t.vy.len(), t.valid.len()]
                        .map(|n| n as u32)
                })
                .collect(),
            x: pack_f64(tracks().flat_map(|t| t.x.iter().copied())),
            y: pack_f64(tracks().flat_map(|t| t.y.iter().copied())),
            z: pack_f64(tracks().flat_map(|t| t.z.iter().copied())),
            heading: pack_f32(tracks().flat_map(|t| t.heading.iter().copied())),
            vx: pack_f32(tracks().flat_map(|t| t.vx.iter().copied())),
            vy: pack_f32(tracks().flat_map(|t| t.vy.iter().copied())),
            valid: pack_bits(tracks().flat_map(|t| t.valid.iter().copied())),
            polylines: s
                .road_graph
                .polylines
                .iter()
                .map(|p| WirePolyline { id: p.id, kind: p.kind, num_points: p.points.len() as u32 })
                .collect(),
            point_x: pack_f64(points().map(|p| p[0])),
            point_y: pack_f64(points().map(|p| p[1])),
            point_z: pack_f64(points().map(|p| p[2])),
            signals: s
                .signals
                .iter()
                .map(|g| WireSignal { lane_id: g.lane_id, stop_point: g.stop_point, num_states: g.states.len() as u32 })
                .collect(),
            signal_states: s
                .signals
                .iter()
                .flat_map(|g| g.states.iter().map(|st| st.map_or(NO_STATE, SignalState::womd_code)))
                .collect(),
        }
    }

    fn into_scene(self, version: u32) -> Result<Scene, DecodeError> {
        if self.track_lens.len() != self.agents.len() {
            return Err(corrupt("track length table does not match the agent count"));
        }
        let column_total = |k: usize| -> Result<usize, DecodeError> {
            self.track_lens.iter().try_fold(0usize, |acc, l| {
                acc.checked_add(l[k] as usize).ok_or_else(|| corrupt("track lengths overflow"))
            })
        };
        let mut x = Columns::new(unpack_f64(&self.x, column_total(0)?, "x")?);
        let mut y = Columns::new(unpack_f64(&self.y, column_total(1)?, "y")?);
        let mut z = Columns::new(unpack_f64(&self.z, column_total(2)?, "z")?);
        let mut heading = Columns::new(unpack_f32(&self.heading, column_total(3)?, "heading")?);
        let mut vx = Columns::new(unpack_f32(&self.vx, column_total(4)?, "vx")?);
        let mut vy = Columns::new(unpack_f32(&self.vy, column_total(5)?, "vy")?);
        let mut valid = Columns::new(unpack_bits(&self.valid, column_total(6)?)?);
        let agents = self
            .agents
            .into_iter()
            .zip(&self.track_lens)
            .map(|(a, l)| Agent {
                id: a.id,
                kind: a.kind,
                length: a.length,
                width: a.width,
                height: a.height,
                track: Track {
                    x: x.take(l[0]),
                    y: y.take(l[1]),
                    z: z.take(l[2]),
                    heading: heading.take(l[3]),
                    vx: vx.take(l[4]),
                    vy: vy.take(l[5]),
                    valid: valid.take(l[6]),
                },
            })
            .collect();

        let num_points = self.polylines.iter().try_fold(0usize, |acc, p| {
            acc.checked_add(p.num_points as usize).ok_or_else(|| corrupt("polyline point counts overflow"))
        })?;
        let px = unpack_f64(&self.point_x, num_points, "point_x")?;
        let py = unpack_f64(&self.point_y, num_points, "point_y")?;
        let pz = unpack_f64(&self.point_z, num_points, "point_z")?;
        let mut start = 0;
        let polylines = self
            .polylines
            .into_iter()
            .map(|p| {
                let end = start + p.num_points as usize;
                let points = (start..end).map(|i| [px[i], py[i], pz[i]]).collect();
                start = end;
                Polyline { id: p.id, kind: p.kind, points }
            })
            .collect();

        let num_states = self.signals.iter().map(|g| g.num_states as usize).sum::<usize>();
        if num_states != self.signal_states.len() {
            return Err(corrupt("signal state column has the wrong length"));
        }
        let mut states = self.signal_states.iter();
        let mut signals = Vec::with_capacity(self.signals.len());
        for g in self.signals {
            let mut per_step = Vec::with_capacity(g.num_states as usize);
            for &code in states.by_ref().take(g.num_states as usize) {
                per_step.push(if code == NO_STATE {
                    None
                } else {
                    Some(
                        SignalState::from_womd_code(code)
                            .ok_or_else(|| corrupt(format!("signal state code {code} is not a WOMD lane state")))?,
                    )
                });
            }
            signals.push(TrafficSignal { lane_id: g.lane_id, stop_point: g.stop_point, states: per_step });
        }

        Ok(Scene {
            version,
            id: self.id,
            timing: self.timing,
            agents,
            av: self.av,
            to_predict: self.to_predict,
            interacting_pair: self.interacting_pair,
            road_graph: RoadGraph { polylines },
            signals,
            metadata: self.metadata,
        })
    }
}

fn corrupt(msg: impl Into<String>) -> DecodeError {
    DecodeError::Corrupt(msg.into())
}

/// Hands out consecutive slices of one decoded column.
struct Columns<T> {
    values: std::vec::IntoIter<T>,
}

impl<T> Columns<T> {
    fn new(values: Vec<T>) -> Self {
        Columns { values: values.into_iter() }
    }

    fn take(&mut self, n: u32) -> Vec<T> {
        self.values.by_ref().take(n as usize).collect()
    }
}

/// XOR-delta then byte-shuffle `N`-byte words.
fn pack_words<const N: usize>(words: impl Iterator<Item = [u8; N]>) -> Vec<u8> {
    let mut prev = [0u8; N];
    let deltas: Vec<[u8; N]> = words
        .map(|w| {
            let mut d = [0u8; N];
            for i in 0..N {
                d[i] = w[i] ^ prev[i];
            }
            prev = w;
            d
        })
        .collect();
    let mut out = vec![0u8; deltas.len() * N];
    for (j, d) in deltas.iter().enumerate() {
        for (i, b) in d.iter().enumerate() {
            out[i * deltas.len() + j] = *b;
        }
    }
    out
}

fn unpack_words<const N: usize>(bytes: &[u8], count: usize, column: &str) -> Result<Vec<[u8; N]>, DecodeError> {
    if Some(bytes.len()) != count.checked_mul(N) {
        return Err(corrupt(format!(
            "column {column} holds {} bytes, expected {count} values of {N} bytes",
            bytes.len()
        )));
    }
    let mut prev = [0u8; N];
    Ok((0..count)
        .map(|j| {
            let mut w = [0u8; N];
            for i in 0..N {
                w[i] = bytes[i * count + j] ^ prev[i];
            }
            prev = w;
            w
        })
        .collect())
}

fn pack_f64(values: impl Iterator<Item = f64>) -> Vec<u8> {
    pack_words(values.map(f64::to_le_bytes))
}

fn pack_f32(values: impl Iterator<Item = f32>) -> Vec<u8> {
    pack_words(values.map(f32::to_le_bytes))
}

fn unpack_f64(bytes: &[u8], count: usize, column: &str) -> Result<Vec<f64>, DecodeError> {
    Ok(unpack_words::<8>(bytes, count, column)?.into_iter().map(f64::from_le_bytes).collect())
}

fn unpack_f32(bytes: &[u8], count: usize, column: &str) -> Result<Vec<f32>, DecodeError> {
    Ok(unpack_words::<4>(bytes, count, column)?.into_iter().map(f32::from_le_bytes).collect())
}

fn pack_bits(values: impl Iterator<Item = bool>) -> Vec<u8> {
    let mut out = Vec::new();
    for (i, v) in values.enumerate() {
        if i % 8 == 0 {
            out.push(0);
        }
        if v {
            *out.last_mut().expect("pushed above") |= 1 << (i % 8);
        }
    }
    out
}

fn unpack_bits(bytes: &[u8], count: usize) -> Result<Vec<bool>, DecodeError> {
    if bytes.len() != count.div_ceil(8) {
        return Err(corrupt(format!(
            "valid column holds {} bytes, expected {} for {count} flags",
            bytes.len(),
            count.div_ceil(8)
        )));
    }
    Ok((0..count).map(|i| bytes[i / 8] & (1 << (i % 8)) != 0).collect())
}
