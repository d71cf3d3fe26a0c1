//! Colours of the map, shared by the drawing and the legend.

use scene::{AgentKind, PolylineFamily, SignalState};

pub const BACKGROUND: &str = "#14171c";
pub const AV: &str = "#e8457c";
pub const PREDICTED_OUTLINE: &str = "#ffffff";
pub const TRUTH: &str = "#e6e6e6";
/// The simulator's re-run of the current edit.
pub const RERUN: &str = "#c77dff";
pub const CONDITIONED: &str = "#3ee07a";
pub const REMOVED: &str = "#ff5050";
pub const OVERLAP: &str = "#ff3030";
pub const SELECTED: &str = "#ffe060";
pub const STAR: &str = "#ffc400";

/// Colour of future `k` (the same `k` is one joint future across agents).
pub fn future(k: usize) -> &'static str {
    const FUTURES: [&str; 8] = ["#00d5ff", "#ff7ad9", "#b6f23a", "#ff9d2e", "#a78bff", "#4dffc3", "#ffd84d", "#ff6060"];
    FUTURES[k % FUTURES.len()]
}

pub fn agent(kind: AgentKind) -> &'static str {
    match kind {
        AgentKind::Vehicle => "#4c9be8",
        AgentKind::Pedestrian => "#f0a030",
        AgentKind::Cyclist => "#50c878",
        AgentKind::Other => "#a0a0a0",
    }
}

pub fn polyline(family: PolylineFamily) -> &'static str {
    match family {
        PolylineFamily::Lane => "#3a4250",
        PolylineFamily::RoadLine => "#c8c8b4",
        PolylineFamily::RoadEdge => "#6b7380",
        PolylineFamily::Stop => "#d04040",
        PolylineFamily::Area => "#5a6270",
    }
}

pub fn signal(state: Option<SignalState>) -> &'static str {
    match state {
        Some(SignalState::Go | SignalState::ArrowGo) => "#30d050",
        Some(SignalState::Caution | SignalState::ArrowCaution | SignalState::FlashingCaution) => "#f0c020",
        Some(SignalState::Stop | SignalState::ArrowStop | SignalState::FlashingStop) => "#f03030",
        Some(SignalState::Unknown) | None => "#707070",
    }
}
