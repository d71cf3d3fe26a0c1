//! The static road graph: polylines with a kind from one vocabulary that WOMD, Argoverse 2 and
//! lanelet2 (INTERACTION) all map into.

use serde::{Deserialize, Serialize};

/// Kind of a road graph polyline. The WOMD map feature types, with lane centres split by lane
/// type and road lines by line type, plus the kinds Argoverse 2 and lanelet2 add (bus lanes,
/// stop lines, drivable area boundaries).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PolylineKind {
    LaneUndefined,
    LaneFreeway,
    LaneSurfaceStreet,
    LaneBike,
    LaneBus,
    RoadLineUnknown,
    RoadLineBrokenSingleWhite,
    RoadLineSolidSingleWhite,
    RoadLineSolidDoubleWhite,
    RoadLineBrokenSingleYellow,
    RoadLineBrokenDoubleYellow,
    RoadLineSolidSingleYellow,
    RoadLineSolidDoubleYellow,
    RoadLinePassingDoubleYellow,
    RoadEdgeUnknown,
    RoadEdgeBoundary,
    RoadEdgeMedian,
    StopSign,
    StopLine,
    Crosswalk,
    SpeedBump,
    Driveway,
    DrivableArea,
}

impl PolylineKind {
    pub const ALL: [PolylineKind; 23] = [
        PolylineKind::LaneUndefined,
        PolylineKind::LaneFreeway,
        PolylineKind::LaneSurfaceStreet,
        PolylineKind::LaneBike,
        PolylineKind::LaneBus,
        PolylineKind::RoadLineUnknown,
        PolylineKind::RoadLineBrokenSingleWhite,
        PolylineKind::RoadLineSolidSingleWhite,
        PolylineKind::RoadLineSolidDoubleWhite,
        PolylineKind::RoadLineBrokenSingleYellow,
        PolylineKind::RoadLineBrokenDoubleYellow,
        PolylineKind::RoadLineSolidSingleYellow,
        PolylineKind::RoadLineSolidDoubleYellow,
        PolylineKind::RoadLinePassingDoubleYellow,
        PolylineKind::RoadEdgeUnknown,
        PolylineKind::RoadEdgeBoundary,
        PolylineKind::RoadEdgeMedian,
        PolylineKind::StopSign,
        PolylineKind::StopLine,
        PolylineKind::Crosswalk,
        PolylineKind::SpeedBump,
        PolylineKind::Driveway,
        PolylineKind::DrivableArea,
    ];

    /// Position in [`PolylineKind::ALL`], for one-hot encodings.
    pub fn index(self) -> usize {
        self as usize
    }

    pub fn as_str(self) -> &'static str {
        match self {
            PolylineKind::LaneUndefined => "lane-undefined",
            PolylineKind::LaneFreeway => "lane-freeway",
            PolylineKind::LaneSurfaceStreet => "lane-surface-street",
            PolylineKind::LaneBike => "lane-bike",
            PolylineKind::LaneBus => "lane-bus",
            PolylineKind::RoadLineUnknown => "road-line-unknown",
            PolylineKind::RoadLineBrokenSingleWhite => "road-line-broken-single-white",
            PolylineKind::RoadLineSolidSingleWhite => "road-line-solid-single-white",
            PolylineKind::RoadLineSolidDoubleWhite => "road-line-solid-double-white",
            PolylineKind::RoadLineBrokenSingleYellow => "road-line-broken-single-yellow",
            PolylineKind::RoadLineBrokenDoubleYellow => "road-line-broken-double-yellow",
            PolylineKind::RoadLineSolidSingleYellow => "road-line-solid-single-yellow",
            PolylineKind::RoadLineSolidDoubleYellow => "road-line-solid-double-yellow",
            PolylineKind::RoadLinePassingDoubleYellow => "road-line-passing-double-yellow",
            PolylineKind::RoadEdgeUnknown => "road-edge-unknown",
            PolylineKind::RoadEdgeBoundary => "road-edge-boundary",
            PolylineKind::RoadEdgeMedian => "road-edge-median",
            PolylineKind::StopSign => "stop-sign",
            PolylineKind::StopLine => "stop-line",
            PolylineKind::Crosswalk => "crosswalk",
            PolylineKind::SpeedBump => "speed-bump",
            PolylineKind::Driveway => "driveway",
            PolylineKind::DrivableArea => "drivable-area",
        }
    }

    /// Broad family, for drawing and summaries.
    pub fn family(self) -> PolylineFamily {
        use PolylineKind::*;
        match self {
            LaneUndefined | LaneFreeway | LaneSurfaceStreet | LaneBike | LaneBus => PolylineFamily::Lane,
            RoadLineUnknown
            | RoadLineBrokenSingleWhite
            | RoadLineSolidSingleWhite
            | RoadLineSolidDoubleWhite
            | RoadLineBrokenSingleYellow
            | RoadLineBrokenDoubleYellow
            | RoadLineSolidSingleYellow
            | RoadLineSolidDoubleYellow
            | RoadLinePassingDoubleYellow => PolylineFamily::RoadLine,
            RoadEdgeUnknown | RoadEdgeBoundary | RoadEdgeMedian | DrivableArea => PolylineFamily::RoadEdge,
            StopSign | StopLine => PolylineFamily::Stop,
            Crosswalk | SpeedBump | Driveway => PolylineFamily::Area,
        }
    }

    /// Whether the points describe a closed polygon (crosswalks, speed bumps, driveways, areas).
    pub fn is_polygon(self) -> bool {
        matches!(
            self,
            PolylineKind::Crosswalk | PolylineKind::SpeedBump | PolylineKind::Driveway | PolylineKind::DrivableArea
        )
    }
}

/// Broad grouping of [`PolylineKind`]s.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PolylineFamily {
    Lane,
    RoadLine,
    RoadEdge,
    Stop,
    Area,
}

/// One road graph element: an open polyline or, for polygon kinds, a closed outline.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Polyline {
    /// Identifier from the source (WOMD map feature id, lanelet id, …); unique in a scene.
    pub id: i64,
    pub kind: PolylineKind,
    /// Points in metres, `[x, y, z]`. Never empty.
    pub points: Vec<[f64; 3]>,
}

/// All static road graph elements of a scene.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RoadGraph {
    pub polylines: Vec<Polyline>,
}
