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

use super::{ImportError, ImportOptions, Location, Notes, Sink, file_name, file_safe_id, set_to_predict, validated};
use model::scene::{
    Agent, AgentKind, Polyline, PolylineKind, RoadGraph, SCENE_FORMAT_VERSION, Scene, SceneMetadata, SceneSource,
    Timing, Track,
};
use quick_xml::events::{BytesStart, Event};
use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};

const SOURCE: &str = "interaction";

/// Seconds per frame.
pub const DT: f32 = 0.1;
/// Share of a recording's frames (from its start) that make the training part.
pub const TRAIN_FRACTION: f64 = 0.8;

/// How a recording is cut into scenes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WindowOptions {
    /// Observed frames, the current one included.
    pub observed: usize,
    /// Future frames after the current one.
    pub future: usize,
    /// Frames between the starts of consecutive windows.
    pub stride: usize,
}

impl WindowOptions {
    /// The INTERACTION benchmark's window: 1 s observed + 3 s future at 10 Hz, a new window every second.
    pub const INTERACTION: WindowOptions = WindowOptions { observed: 10, future: 30, stride: 10 };
    /// WOMD-like: 11 observed + 80 future frames (9.1 s), a new window every second.
    pub const WOMD_LIKE: WindowOptions = WindowOptions { observed: 11, future: 80, stride: 10 };

    pub fn len(&self) -> usize {
        self.observed + self.future
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Window starts (as offsets from the part's first frame) in a part of `frames` frames.
    pub fn starts(&self, frames: usize) -> impl Iterator<Item = usize> + use<> {
        let (len, stride) = (self.len(), self.stride.max(1));
        (0..).map(move |k| k * stride).take_while(move |s| s + len <= frames)
    }
}

/// The first and last frame (inclusive) of the training and validation parts of a recording
/// whose frames run from `first` to `last`.
pub fn split_parts(first: i64, last: i64) -> [(i64, i64); 2] {
    let frames = last - first + 1;
    let train = (frames as f64 * TRAIN_FRACTION).floor() as i64;
    [(first, first + train - 1), (first + train, last)]
}

// ---------------------------------------------------------------------------------------------
// Projection

/// WGS84 semi-major axis, metres.
const WGS84_A: f64 = 6_378_137.0;
/// WGS84 flattening.
const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// UTM scale on the central meridian.
const UTM_K0: f64 = 0.9996;
/// UTM false easting, metres.
const UTM_FALSE_EASTING: f64 = 500_000.0;

/// UTM (zone 31, northern-hemisphere convention, no false northing) easting and northing of a
/// WGS84 latitude/longitude in degrees, by the Krüger series to third order in n (sub-millimetre
/// within the zone and well beyond it).
pub fn utm_zone31(lat_deg: f64, lon_deg: f64) -> (f64, f64) {
    let lon0 = 3.0f64.to_radians(); // zone 31: 0° E to 6° E
    let n = WGS84_F / (2.0 - WGS84_F);
    let (n2, n3) = (n * n, n * n * n);
    let a_rect = WGS84_A / (1.0 + n) * (1.0 + n2 / 4.0 + n2 * n2 / 64.0);
    let alpha = [n / 2.0 - 2.0 * n2 / 3.0 + 5.0 * n3 / 16.0, 13.0 * n2 / 48.0 - 3.0 * n3 / 5.0, 61.0 * n3 / 240.0];
    let e = 2.0 * n.sqrt() / (1.0 + n);
    let phi = lat_deg.to_radians();
    let dlon = lon_deg.to_radians() - lon0;
    let t = (phi.sin().atanh() - e * (e * phi.sin()).atanh()).sinh();
    let xi_p = t.atan2(dlon.cos());
    let eta_p = (dlon.sin() / (1.0 + t * t).sqrt()).atanh();
    let (mut xi, mut eta) = (xi_p, eta_p);
    for (j, a) in alpha.iter().enumerate() {
        let k = 2.0 * (j + 1) as f64;
        xi += a * (k * xi_p).sin() * (k * eta_p).cosh();
        eta += a * (k * xi_p).cos() * (k * eta_p).sinh();
    }
    (UTM_FALSE_EASTING + UTM_K0 * a_rect * eta, UTM_K0 * a_rect * xi)
}

/// Map coordinates of a node as the dataset made them: UTM zone 31 minus the UTM coordinates of
/// the origin (0°, 0°).
pub fn project(lat_deg: f64, lon_deg: f64) -> [f64; 2] {
    let (e0, n0) = utm_zone31(0.0, 0.0);
    let (e, n) = utm_zone31(lat_deg, lon_deg);
    [e - e0, n - n0]
}

// ---------------------------------------------------------------------------------------------
// lanelet2 OSM

/// Tags of an OSM element.
pub type Tags = BTreeMap<String, String>;

#[derive(Clone, Debug, PartialEq)]
pub struct Way {
    pub id: i64,
    pub nodes: Vec<i64>,
    pub tags: Tags,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Member {
    pub kind: String,
    pub reference: i64,
    pub role: String,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Relation {
    pub id: i64,
    pub members: Vec<Member>,
    pub tags: Tags,
}

/// The raw content of an OSM file, nodes already projected.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Osm {
    /// Node id → projected `[x, y, z]` (z from an `ele` tag, else 0).
    pub nodes: HashMap<i64, [f64; 3]>,
    /// Node id → `[lat, lon]` in degrees, as stored.
    pub lat_lon: HashMap<i64, [f64; 2]>,
    pub ways: Vec<Way>,
    pub relations: Vec<Relation>,
}

/// A lanelet with its boundaries as points (as stored: not re-oriented).
#[derive(Clone, Debug, PartialEq)]
pub struct Lanelet {
    pub id: i64,
    pub subtype: String,
    pub left_way: i64,
    pub right_way: i64,
    pub left: Vec<[f64; 3]>,
    pub right: Vec<[f64; 3]>,
}

/// A lanelet2 map: the OSM content and its lanelets.
#[derive(Clone, Debug, PartialEq)]
pub struct LaneletMap {
    pub osm: Osm,
    pub lanelets: Vec<Lanelet>,
}

fn attr(e: &BytesStart<'_>, name: &[u8], path: &Path, at: u64) -> Result<Option<String>, ImportError> {
    for a in e.attributes() {
        let a = a.map_err(|err| ImportError::invalid(path, Location::Byte(at), format!("bad XML attribute: {err}")))?;
        if a.key.as_ref() == name {
            let v = a.unescape_value().map_err(|err| {
                ImportError::invalid(path, Location::Byte(at), format!("bad XML attribute value: {err}"))
            })?;
            return Ok(Some(v.into_owned()));
        }
    }
    Ok(None)
}

fn required<T: std::str::FromStr>(e: &BytesStart<'_>, name: &str, path: &Path, at: u64) -> Result<T, ImportError> {
    let element = String::from_utf8_lossy(e.name().as_ref()).into_owned();
    let v = attr(e, name.as_bytes(), path, at)?
        .ok_or_else(|| ImportError::invalid(path, Location::Byte(at), format!("<{element}> without {name}")))?;
    v.parse()
        .map_err(|_| ImportError::invalid(path, Location::Byte(at), format!("<{element}> {name}={v:?} is not valid")))
}

/// Parses lanelet2 OSM XML (`<node>`, `<way>` with `<nd>` and `<tag>`, `<relation>` with
/// `<member>` and `<tag>`), projecting nodes with [`project`]. Errors name the byte offset.
pub fn parse_osm(xml: &[u8], path: &Path) -> Result<Osm, ImportError> {
    enum Open {
        None,
        Node(i64, f64, f64, Tags),
        Way(Way),
        Relation(Relation),
    }
    let mut reader = quick_xml::Reader::from_reader(xml);
    let mut buf = Vec::new();
    let mut osm = Osm::default();
    let mut open = Open::None;
    let mut seen_osm = false;
    loop {
        let at = reader.buffer_position();
        let event = reader
            .read_event_into(&mut buf)
            .map_err(|e| ImportError::invalid(path, Location::Byte(at), format!("not well-formed XML: {e}")))?;
        let (e, empty) = match &event {
            Event::Start(e) => (Some(e.clone()), false),
            Event::Empty(e) => (Some(e.clone()), true),
            Event::End(e) => {
                let done = matches!(
                    (e.name().as_ref(), &open),
                    (b"node", Open::Node(..)) | (b"way", Open::Way(_)) | (b"relation", Open::Relation(_))
                );
                if done {
                    finish(std::mem::replace(&mut open, Open::None), &mut osm, path, at)?;
                }
                (None, false)
            }
            Event::Eof => break,
            _ => (None, false),
        };
        let Some(e) = e else {
            buf.clear();
            continue;
        };
        match e.name().as_ref() {
            b"osm" => seen_osm = true,
            b"node" => {
                let id = required(&e, "id", path, at)?;
                let lat: f64 = required(&e, "lat", path, at)?;
                let lon: f64 = required(&e, "lon", path, at)?;
                if !(lat.is_finite() && lon.is_finite() && lat.abs() <= 90.0 && lon.abs() <= 180.0) {
                    return Err(ImportError::invalid(
                        path,
                        Location::Byte(at),
                        format!("node {id}: lat {lat}, lon {lon} out of range"),
                    ));
                }
                open = Open::Node(id, lat, lon, Tags::new());
            }
            b"way" => open = Open::Way(Way { id: required(&e, "id", path, at)?, nodes: Vec::new(), tags: Tags::new() }),
            b"relation" => {
                open = Open::Relation(Relation {
                    id: required(&e, "id", path, at)?,
                    members: Vec::new(),
                    tags: Tags::new(),
                })
            }
            b"nd" => match &mut open {
                Open::Way(w) => w.nodes.push(required(&e, "ref", path, at)?),
                _ => return Err(ImportError::invalid(path, Location::Byte(at), "<nd> outside a <way>")),
            },
            b"member" => match &mut open {
                Open::Relation(r) => r.members.push(Member {
                    kind: required(&e, "type", path, at)?,
                    reference: required(&e, "ref", path, at)?,
                    role: attr(&e, b"role", path, at)?.unwrap_or_default(),
                }),
                _ => return Err(ImportError::invalid(path, Location::Byte(at), "<member> outside a <relation>")),
            },
            b"tag" => {
                let k: String = required(&e, "k", path, at)?;
                let v: String = required(&e, "v", path, at)?;
                match &mut open {
                    Open::Node(.., tags) => tags.insert(k, v),
                    Open::Way(w) => w.tags.insert(k, v),
                    Open::Relation(r) => r.tags.insert(k, v),
                    Open::None => {
                        return Err(ImportError::invalid(path, Location::Byte(at), "<tag> outside an element"));
                    }
                };
            }
            _ => {}
        }
        if empty && matches!(e.name().as_ref(), b"node" | b"way" | b"relation") {
            finish(std::mem::replace(&mut open, Open::None), &mut osm, path, at)?;
        }
        buf.clear();
    }
    if !seen_osm {
        return Err(ImportError::invalid(path, Location::File, "no <osm> element: not an OSM file"));
    }

    fn finish(open: Open, osm: &mut Osm, path: &Path, at: u64) -> Result<(), ImportError> {
        match open {
            Open::None => {}
            Open::Node(id, lat, lon, tags) => {
                let [x, y] = project(lat, lon);
                let z = match tags.get("ele") {
                    Some(v) => v.parse::<f64>().ok().filter(|z| z.is_finite()).ok_or_else(|| {
                        ImportError::invalid(path, Location::Byte(at), format!("node {id}: ele {v:?} is not a number"))
                    })?,
                    None => 0.0,
                };
                osm.lat_lon.insert(id, [lat, lon]);
                if osm.nodes.insert(id, [x, y, z]).is_some() {
                    return Err(ImportError::invalid(path, Location::Byte(at), format!("node id {id} appears twice")));
                }
            }
            Open::Way(w) => osm.ways.push(w),
            Open::Relation(r) => osm.relations.push(r),
        }
        Ok(())
    }
    Ok(osm)
}

/// Reads and parses a lanelet2 map file.
pub fn read_map(path: &Path) -> Result<LaneletMap, ImportError> {
    let xml = std::fs::read(path).map_err(|e| ImportError::io(path, e))?;
    let osm = parse_osm(&xml, path)?;
    lanelet_map(osm, path)
}

fn way_points(osm: &Osm, way: &Way) -> Result<Vec<[f64; 3]>, String> {
    way.nodes
        .iter()
        .map(|n| osm.nodes.get(n).copied().ok_or(format!("way {} refers to node {n}, which is not in the map", way.id)))
        .collect()
}

/// The lanelets of an OSM map (relations tagged `type=lanelet`, with a `left` and a `right` way).
pub fn lanelet_map(osm: Osm, path: &Path) -> Result<LaneletMap, ImportError> {
    let bad = |m: String| ImportError::invalid(path, Location::File, m);
    let ways: HashMap<i64, &Way> = osm.ways.iter().map(|w| (w.id, w)).collect();
    let mut lanelets = Vec::new();
    for r in osm.relations.iter().filter(|r| r.tags.get("type").map(String::as_str) == Some("lanelet")) {
        let bound = |role: &str| -> Result<(i64, Vec<[f64; 3]>), ImportError> {
            let mut found = r.members.iter().filter(|m| m.kind == "way" && m.role == role);
            let m = found.next().ok_or_else(|| bad(format!("lanelet {} has no {role} way", r.id)))?;
            if found.next().is_some() {
                return Err(bad(format!("lanelet {} has more than one {role} way", r.id)));
            }
            let way = ways
                .get(&m.reference)
                .ok_or_else(|| bad(format!("lanelet {}: {role} way {} is not in the map", r.id, m.reference)))?;
            let pts = way_points(&osm, way).map_err(bad)?;
            if pts.len() < 2 {
                return Err(bad(format!("lanelet {}: {role} way {} has {} node(s)", r.id, way.id, pts.len())));
            }
            Ok((way.id, pts))
        };
        let (left_way, left) = bound("left")?;
        let (right_way, right) = bound("right")?;
        let subtype = r.tags.get("subtype").cloned().unwrap_or_default();
        lanelets.push(Lanelet { id: r.id, subtype, left_way, right_way, left, right });
    }
    Ok(LaneletMap { osm, lanelets })
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// The point at arc-length fraction `u` (0 to 1) of a polyline.
fn at_fraction(points: &[[f64; 3]], cumulative: &[f64], u: f64) -> [f64; 3] {
    let total = *cumulative.last().expect("non-empty");
    if total == 0.0 {
        return points[0];
    }
    let s = u * total;
    let k = cumulative.partition_point(|&c| c < s).clamp(1, points.len() - 1);
    let (a, b) = (points[k - 1], points[k]);
    let seg = cumulative[k] - cumulative[k - 1];
    let w = if seg > 0.0 { (s - cumulative[k - 1]) / seg } else { 0.0 };
    [a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]), a[2] + w * (b[2] - a[2])]
}

fn cumulative(points: &[[f64; 3]]) -> Vec<f64> {
    let mut c = vec![0.0];
    for w in points.windows(2) {
        c.push(c.last().expect("non-empty") + dist(w[0], w[1]));
    }
    c
}

/// The centre line of a lanelet: both boundaries resampled at the same arc-length fractions
/// (as many as the longer boundary has points) and averaged. `right` must point the same way as `left`.
pub fn centre_line(left: &[[f64; 3]], right: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let n = left.len().max(right.len()).max(2);
    let (cl, cr) = (cumulative(left), cumulative(right));
    (0..n)
        .map(|i| {
            let u = i as f64 / (n - 1) as f64;
            let (a, b) = (at_fraction(left, &cl, u), at_fraction(right, &cr, u));
            [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0, (a[2] + b[2]) / 2.0]
        })
        .collect()
}

/// Whether `right` runs against `left` (its ends are nearer `left`'s opposite ends).
fn runs_against(left: &[[f64; 3]], right: &[[f64; 3]]) -> bool {
    let (l0, l1) = (left[0], left[left.len() - 1]);
    let (r0, r1) = (right[0], right[right.len() - 1]);
    dist(l0, r1) + dist(l1, r0) < dist(l0, r0) + dist(l1, r1)
}

fn line_kind(subtype: Option<&str>, yellow: bool) -> Option<PolylineKind> {
    use PolylineKind::*;
    Some(match (subtype?, yellow) {
        ("solid", false) => RoadLineSolidSingleWhite,
        ("solid", true) => RoadLineSolidSingleYellow,
        ("dashed", false) => RoadLineBrokenSingleWhite,
        ("dashed", true) => RoadLineBrokenSingleYellow,
        ("solid_solid", false) => RoadLineSolidDoubleWhite,
        ("solid_solid", true) => RoadLineSolidDoubleYellow,
        ("dashed_dashed", true) => RoadLineBrokenDoubleYellow,
        ("solid_dashed" | "dashed_solid", true) => RoadLinePassingDoubleYellow,
        _ => return None,
    })
}

/// The road graph of a lanelet map, and the regulatory elements as text.
pub fn road_graph(map: &LaneletMap, notes: &mut Notes) -> Result<(RoadGraph, String), String> {
    let osm = &map.osm;
    let mut polylines = Vec::new();
    let mut ids = HashSet::new();
    let mut push = |polylines: &mut Vec<Polyline>, p: Polyline| -> Result<(), String> {
        if !ids.insert(p.id) {
            return Err(format!("id {} names both a way and a lanelet: polyline ids would collide", p.id));
        }
        polylines.push(p);
        Ok(())
    };
    for l in &map.lanelets {
        let mut right = l.right.clone();
        if runs_against(&l.left, &right) {
            right.reverse();
            notes.add(
                format!("{SOURCE}: lanelets whose right boundary runs against the left (aligned for the centre line)"),
                1,
            );
        }
        let kind = match l.subtype.as_str() {
            "crosswalk" => {
                let mut outline = l.left.clone();
                outline.extend(right.iter().rev());
                push(&mut polylines, Polyline { id: l.id, kind: PolylineKind::Crosswalk, points: outline })?;
                continue;
            }
            "road" => PolylineKind::LaneSurfaceStreet,
            "highway" => PolylineKind::LaneFreeway,
            "bicycle_lane" => PolylineKind::LaneBike,
            "bus_lane" => PolylineKind::LaneBus,
            other => {
                notes.add(format!("{SOURCE}: lanelets of subtype {other:?} (written as lane-undefined)"), 1);
                PolylineKind::LaneUndefined
            }
        };
        push(&mut polylines, Polyline { id: l.id, kind, points: centre_line(&l.left, &right) })?;
    }
    for w in &osm.ways {
        let ty = w.tags.get("type").map(String::as_str).unwrap_or("");
        let subtype = w.tags.get("subtype").map(String::as_str);
        let color = w.tags.get("color").map(String::as_str).unwrap_or("white");
        let kind = match ty {
            "line_thin" | "line_thick" => {
                let kind = match color {
                    "white" | "yellow" => line_kind(subtype, color == "yellow"),
                    _ => None,
                };
                kind.unwrap_or_else(|| {
                    notes.add(
                        format!(
                            "{SOURCE}: painted lines of subtype {:?}, colour {color} (no WOMD line type: written as road-line-unknown)",
                            subtype.unwrap_or("")
                        ),
                        1,
                    );
                    PolylineKind::RoadLineUnknown
                })
            }
            "curbstone" | "road_border" => PolylineKind::RoadEdgeBoundary,
            "guard_rail" | "wall" | "fence" => {
                notes.add(format!("{SOURCE}: ways of type {ty} (written as road-edge-boundary)"), 1);
                PolylineKind::RoadEdgeBoundary
            }
            "stop_line" => PolylineKind::StopLine,
            "pedestrian_marking" => PolylineKind::Crosswalk,
            "traffic_sign" if matches!(subtype, Some("usR1-1" | "de206")) => PolylineKind::StopSign,
            "traffic_sign" => {
                notes.add(
                    format!("{SOURCE}: traffic signs other than stop signs (no place in the scene format; their regulatory elements are in metadata.extra)"),
                    1,
                );
                continue;
            }
            "virtual" => {
                notes.add(format!("{SOURCE}: virtual lines (unpainted lanelet boundaries: not road lines)"), 1);
                continue;
            }
            other => {
                notes.add(format!("{SOURCE}: ways of type {other:?} (no place in the scene format)"), 1);
                continue;
            }
        };
        let points = way_points(osm, w)?;
        if points.is_empty() {
            notes.add(format!("{SOURCE}: ways without nodes (not written)"), 1);
            continue;
        }
        push(&mut polylines, Polyline { id: w.id, kind, points })?;
    }
    let mut rules = Vec::new();
    for r in &osm.relations {
        match r.tags.get("type").map(String::as_str) {
            Some("lanelet") => {}
            Some("regulatory_element") => {
                let mut text = format!("{} {}", r.id, r.tags.get("subtype").map(String::as_str).unwrap_or("?"));
                for (k, v) in &r.tags {
                    if k != "type" && k != "subtype" {
                        text.push_str(&format!(" {k}={v}"));
                    }
                }
                let mut by_role: BTreeMap<&str, Vec<String>> = BTreeMap::new();
                for m in &r.members {
                    by_role.entry(m.role.as_str()).or_default().push(m.reference.to_string());
                }
                let users: Vec<String> = osm
                    .relations
                    .iter()
                    .filter(|l| l.members.iter().any(|m| m.kind == "relation" && m.reference == r.id))
                    .map(|l| l.id.to_string())
                    .collect();
                if !users.is_empty() {
                    by_role.insert("lanelets", users);
                }
                for (role, refs) in by_role {
                    text.push_str(&format!(" {role}={}", refs.join(",")));
                }
                rules.push(text);
            }
            other => notes.add(
                format!("{SOURCE}: relations of type {:?} (no place in the scene format)", other.unwrap_or("")),
                1,
            ),
        }
    }
    Ok((RoadGraph { polylines }, rules.join("; ")))
}

// ---------------------------------------------------------------------------------------------
// Tracks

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

fn agent_kind(agent_type: &str, notes: &mut Notes) -> AgentKind {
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
    let w = options.window;
    if w.observed == 0 || w.stride == 0 {
        return Err(ImportError::invalid(
            path,
            Location::File,
            "windows need at least one observed frame and a stride of at least 1",
        ));
    }
    let (location, map_file) = map_path(path, options)?;
    let map = read_map(&map_file)?;
    let (road_graph, rules) =
        road_graph(&map, notes).map_err(|m| ImportError::invalid(&map_file, Location::File, m))?;
    let bytes = std::fs::read(path).map_err(|e| ImportError::io(path, e))?;
    let rows = parse_tracks(&bytes, path, &mut |e| sink(Err(e)))?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_origin_of_zone_31_is_where_utm_puts_it() {
        // (0°, 0°) lies 3° west of zone 31's central meridian: easting 166,021.443 m, northing 0.
        let (e, n) = utm_zone31(0.0, 0.0);
        assert!((e - 166_021.443).abs() < 1e-3, "{e}");
        assert!(n.abs() < 1e-9, "{n}");
        // On the central meridian the easting is the false easting and the northing k0 times
        // the meridian arc: 1° of latitude at the equator is 110,574.4 m of arc.
        let (e, n) = utm_zone31(1.0, 3.0);
        assert!((e - 500_000.0).abs() < 1e-6);
        assert!((n - 0.9996 * 110_574.389).abs() < 0.01, "{n}");
    }

    #[test]
    fn windows_fit_inside_their_part() {
        let w = WindowOptions::INTERACTION;
        assert_eq!(w.starts(39).count(), 0);
        assert_eq!(w.starts(40).collect::<Vec<_>>(), [0]);
        assert_eq!(w.starts(59).count(), 2);
        assert_eq!(split_parts(1, 100), [(1, 80), (81, 100)]);
    }

    #[test]
    fn centre_lines_average_resampled_boundaries() {
        let left = [[0.0, 2.0, 0.0], [10.0, 2.0, 0.0]];
        let right = [[0.0, 0.0, 0.0], [5.0, 0.0, 0.0], [10.0, 0.0, 0.0]];
        assert_eq!(centre_line(&left, &right), [[0.0, 1.0, 0.0], [5.0, 1.0, 0.0], [10.0, 1.0, 0.0]]);
        assert!(!runs_against(&left, &right));
        let reversed: Vec<_> = right.iter().rev().copied().collect();
        assert!(runs_against(&left, &reversed));
    }
}
