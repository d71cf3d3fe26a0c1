//! The scene format every crate speaks: one versioned, serde-derived type close to what the
//! Waymo Open Motion Dataset (WOMD) holds, so that importers lose nothing.
//!
//! A [`Scene`] has its timing ([`Timing`]), agents with per-step tracks ([`Agent`], [`Track`]),
//! the static road graph ([`RoadGraph`], [`Polyline`], [`PolylineKind`]), the dynamic road graph
//! ([`TrafficSignal`], [`SignalState`]) and metadata ([`SceneMetadata`]).
//!
//! Two encodings: JSON for people ([`Scene::to_json`], [`Scene::from_json`]) and a compact
//! binary one for transfer to the browser ([`Scene::to_binary`], [`Scene::from_binary`]).
//! Decoding always validates ([`Scene::validate`]).

mod agent;
pub mod angle;
mod codec;
pub mod listing;
mod resample;
mod road_graph;
mod signal;
mod validate;

pub use agent::{Agent, AgentKind, Track};
pub use codec::{BINARY_MAGIC, DecodeError, MAX_DECODED_BYTES};
pub use resample::Stride;
pub use road_graph::{Polyline, PolylineFamily, PolylineKind, RoadGraph};
pub use signal::{SignalState, TrafficSignal};
pub use validate::{ValidationError, ValidationErrors};

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Version of the scene format. Bumped on any change to the serialised layout; decoders refuse
/// versions they do not know.
pub const SCENE_FORMAT_VERSION: u32 = 1;

/// File name extension of a binary scene (`<id>.scene`); JSON scenes are `<id>.json`.
pub const BINARY_FILE_EXTENSION: &str = "scene";

/// Name of a scene directory's listing, which is not itself a scene.
pub const INDEX_FILE_NAME: &str = "index.json";

/// Whether a file name names a scene: `*.scene`, or `*.json` other than [`INDEX_FILE_NAME`].
/// Pure string logic (this crate does no file I/O); the server and the CLI share it.
pub fn is_scene_file_name(name: &str) -> bool {
    name != INDEX_FILE_NAME
        && name
            .rsplit_once('.')
            .is_some_and(|(stem, ext)| !stem.is_empty() && (ext == BINARY_FILE_EXTENSION || ext == "json"))
}

/// Most agents a source may mark as "to predict" (WOMD's limit).
pub const MAX_PREDICTED_AGENTS: usize = 8;

/// One driving scene: agents over time, the road graph and traffic signals.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// Format version, [`SCENE_FORMAT_VERSION`] for scenes made by this crate.
    pub version: u32,
    /// Identifier, unique within its source (WOMD `scenario_id`, AV2 scenario id, …).
    pub id: String,
    pub timing: Timing,
    pub agents: Vec<Agent>,
    /// Index into `agents` of the autonomous vehicle (WOMD `sdc_track_index`), if the source has one.
    pub av: Option<usize>,
    /// Indices into `agents` of the agents to predict (at most [`MAX_PREDICTED_AGENTS`]).
    pub to_predict: Vec<usize>,
    /// Indices into `agents` of the interacting pair (WOMD `objects_of_interest`), if named.
    pub interacting_pair: Option<[usize; 2]>,
    pub road_graph: RoadGraph,
    /// Dynamic road graph: one entry per controlled lane.
    pub signals: Vec<TrafficSignal>,
    pub metadata: SceneMetadata,
}

/// Sampling of a scene in time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Seconds between steps (0.1 for WOMD, AV2 and INTERACTION, 0.4 for ETH/UCY).
    pub dt: f32,
    /// Number of steps of every per-step array.
    pub num_steps: usize,
    /// Index of the current step: the last observed one. Steps after it are the future.
    pub current_step: usize,
}

impl Timing {
    /// WOMD timing: 10 Hz, 11 observed steps including the current one, 80 future steps.
    pub const WOMD: Timing = Timing { dt: 0.1, num_steps: 91, current_step: 10 };

    /// Number of observed steps, the current one included.
    pub fn observed_steps(&self) -> usize {
        self.current_step + 1
    }

    /// Number of future steps after the current one.
    pub fn future_steps(&self) -> usize {
        self.num_steps.saturating_sub(self.current_step + 1)
    }

    /// Time span covered by the scene in seconds.
    pub fn duration_s(&self) -> f32 {
        self.dt * self.num_steps.saturating_sub(1) as f32
    }
}

/// Where a scene comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SceneSource {
    Synthetic,
    Womd,
    Argoverse2,
    Interaction,
    EthUcy,
    Other,
}

impl SceneSource {
    pub fn as_str(self) -> &'static str {
        match self {
            SceneSource::Synthetic => "synthetic",
            SceneSource::Womd => "womd",
            SceneSource::Argoverse2 => "argoverse2",
            SceneSource::Interaction => "interaction",
            SceneSource::EthUcy => "eth-ucy",
            SceneSource::Other => "other",
        }
    }
}

/// Source and map metadata.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneMetadata {
    pub source: SceneSource,
    /// Map or location name (AV2 `map_id`, INTERACTION location, synthetic layout).
    pub map_id: Option<String>,
    /// City or region, where the source names one.
    pub city: Option<String>,
    /// Dataset split: `train`, `val` or `test`.
    pub split: Option<String>,
    /// Anything else the source records (file name, record offset, generator seed, …).
    pub extra: BTreeMap<String, String>,
}

impl SceneMetadata {
    pub fn new(source: SceneSource) -> Self {
        SceneMetadata { source, map_id: None, city: None, split: None, extra: BTreeMap::new() }
    }
}

impl Scene {
    /// The agent of interest, the one rule every crate uses: the AV, else the first agent to
    /// predict, else agent 0. The model's scene frame is centred on it, and CMP and GCP
    /// evaluation condition on it.
    pub fn agent_of_interest(&self) -> usize {
        self.av.filter(|&a| a < self.agents.len()).or_else(|| self.to_predict.first().copied()).unwrap_or(0)
    }

    /// Agent indices of one kind.
    pub fn agents_of_kind(&self, kind: AgentKind) -> impl Iterator<Item = usize> + '_ {
        self.agents.iter().enumerate().filter(move |(_, a)| a.kind == kind).map(|(i, _)| i)
    }

    /// A short summary: counts by kind, for listings.
    pub fn summary(&self) -> SceneSummary {
        // Ids of referenced agents; an index out of range (an invalid scene) shows as `#index`.
        let agent_id = |i: usize| self.agents.get(i).map_or_else(|| format!("#{i}"), |a| a.id.clone());
        let mut agents_by_kind = BTreeMap::new();
        for a in &self.agents {
            *agents_by_kind.entry(a.kind.as_str().to_string()).or_insert(0) += 1;
        }
        let mut polylines_by_kind = BTreeMap::new();
        for p in &self.road_graph.polylines {
            *polylines_by_kind.entry(p.kind.as_str().to_string()).or_insert(0) += 1;
        }
        SceneSummary {
            id: self.id.clone(),
            source: self.metadata.source,
            map_id: self.metadata.map_id.clone(),
            split: self.metadata.split.clone(),
            num_steps: self.timing.num_steps,
            dt: self.timing.dt,
            current_step: self.timing.current_step,
            duration_s: self.timing.duration_s(),
            num_agents: self.agents.len(),
            agents_by_kind,
            av: self.av.map(agent_id),
            to_predict: self.to_predict.iter().map(|&i| agent_id(i)).collect(),
            interacting_pair: self.interacting_pair.map(|p| p.map(agent_id)),
            num_polylines: self.road_graph.polylines.len(),
            num_polyline_points: self.road_graph.polylines.iter().map(|p| p.points.len()).sum(),
            polylines_by_kind,
            num_signals: self.signals.len(),
        }
    }
}

/// What a listing or `inspect` shows of a scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneSummary {
    pub id: String,
    pub source: SceneSource,
    pub map_id: Option<String>,
    pub split: Option<String>,
    pub num_steps: usize,
    pub dt: f32,
    pub current_step: usize,
    pub duration_s: f32,
    pub num_agents: usize,
    pub agents_by_kind: BTreeMap<String, usize>,
    /// Id of the AV agent.
    pub av: Option<String>,
    /// Ids of the agents to predict.
    pub to_predict: Vec<String>,
    /// Ids of the interacting pair.
    pub interacting_pair: Option<[String; 2]>,
    pub num_polylines: usize,
    pub num_polyline_points: usize,
    pub polylines_by_kind: BTreeMap<String, usize>,
    pub num_signals: usize,
}
