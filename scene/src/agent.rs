//! Agents and their per-step tracks.

use serde::{Deserialize, Serialize};

/// What an agent is (WOMD `object_type`, without "unset").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AgentKind {
    Vehicle,
    Pedestrian,
    Cyclist,
    Other,
}

impl AgentKind {
    pub const ALL: [AgentKind; 4] = [AgentKind::Vehicle, AgentKind::Pedestrian, AgentKind::Cyclist, AgentKind::Other];

    pub fn as_str(self) -> &'static str {
        match self {
            AgentKind::Vehicle => "vehicle",
            AgentKind::Pedestrian => "pedestrian",
            AgentKind::Cyclist => "cyclist",
            AgentKind::Other => "other",
        }
    }

    /// Position in [`AgentKind::ALL`], for one-hot encodings.
    pub fn index(self) -> usize {
        self as usize
    }
}

/// One agent of a scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Agent {
    /// Identifier from the source (WOMD track id, AV2 `track_id` such as "AV", …); unique in a scene.
    pub id: String,
    pub kind: AgentKind,
    /// Bounding box length along the heading, metres.
    pub length: f32,
    /// Bounding box width, metres.
    pub width: f32,
    /// Bounding box height, metres.
    pub height: f32,
    pub track: Track,
}

/// Per-step state of one agent, one array per quantity ("columnar"), each `timing.num_steps` long.
///
/// Positions are `f64` as in WOMD's `Scenario` (`center_x` is a double); the rest is `f32`.
/// Values at invalid steps carry no meaning but are kept as the source gave them.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Track {
    /// Box centre, metres.
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub z: Vec<f64>,
    /// Heading of the box, radians, counter-clockwise from +x.
    pub heading: Vec<f32>,
    /// Velocity, metres per second.
    pub vx: Vec<f32>,
    pub vy: Vec<f32>,
    /// Whether the agent was observed at this step.
    pub valid: Vec<bool>,
}

impl Track {
    /// A track of `num_steps` invalid, zeroed steps.
    pub fn invalid(num_steps: usize) -> Self {
        Track {
            x: vec![0.0; num_steps],
            y: vec![0.0; num_steps],
            z: vec![0.0; num_steps],
            heading: vec![0.0; num_steps],
            vx: vec![0.0; num_steps],
            vy: vec![0.0; num_steps],
            valid: vec![false; num_steps],
        }
    }

    /// Number of steps (the length of `valid`).
    pub fn len(&self) -> usize {
        self.valid.len()
    }

    pub fn is_empty(&self) -> bool {
        self.valid.is_empty()
    }

    /// Indices of the valid steps.
    pub fn valid_steps(&self) -> impl Iterator<Item = usize> + '_ {
        self.valid.iter().enumerate().filter(|(_, v)| **v).map(|(t, _)| t)
    }

    /// Sets step `t` to a valid state.
    #[allow(clippy::too_many_arguments)]
    pub fn set(&mut self, t: usize, x: f64, y: f64, z: f64, heading: f32, vx: f32, vy: f32) {
        self.x[t] = x;
        self.y[t] = y;
        self.z[t] = z;
        self.heading[t] = heading;
        self.vx[t] = vx;
        self.vy[t] = vy;
        self.valid[t] = true;
    }
}
