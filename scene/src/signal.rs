//! The dynamic road graph: traffic signals with a per-step state.

use serde::{Deserialize, Serialize};

/// The nine WOMD traffic signal lane states (`TrafficSignalLaneState.state`), same order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SignalState {
    Unknown,
    ArrowStop,
    ArrowCaution,
    ArrowGo,
    Stop,
    Caution,
    Go,
    FlashingStop,
    FlashingCaution,
}

impl SignalState {
    pub const ALL: [SignalState; 9] = [
        SignalState::Unknown,
        SignalState::ArrowStop,
        SignalState::ArrowCaution,
        SignalState::ArrowGo,
        SignalState::Stop,
        SignalState::Caution,
        SignalState::Go,
        SignalState::FlashingStop,
        SignalState::FlashingCaution,
    ];

    /// The WOMD enum value (0 unknown … 8 flashing caution), also the one-hot index.
    pub fn womd_code(self) -> u8 {
        self as u8
    }

    /// The state of a WOMD enum value, `None` outside 0..=8.
    pub fn from_womd_code(code: u8) -> Option<Self> {
        Self::ALL.get(code as usize).copied()
    }

    pub fn as_str(self) -> &'static str {
        match self {
            SignalState::Unknown => "unknown",
            SignalState::ArrowStop => "arrow-stop",
            SignalState::ArrowCaution => "arrow-caution",
            SignalState::ArrowGo => "arrow-go",
            SignalState::Stop => "stop",
            SignalState::Caution => "caution",
            SignalState::Go => "go",
            SignalState::FlashingStop => "flashing-stop",
            SignalState::FlashingCaution => "flashing-caution",
        }
    }

    /// Whether a vehicle facing this state may not pass the stop point.
    pub fn is_stop(self) -> bool {
        matches!(self, SignalState::Stop | SignalState::ArrowStop | SignalState::FlashingStop)
    }
}

/// One signal controlling one lane.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrafficSignal {
    /// Id of the controlled lane (a [`super::Polyline::id`] of the road graph).
    pub lane_id: i64,
    /// Where vehicles stop, metres.
    pub stop_point: [f64; 3],
    /// State per step (`timing.num_steps` long); `None` where the source reports no state.
    pub states: Vec<Option<SignalState>>,
}
