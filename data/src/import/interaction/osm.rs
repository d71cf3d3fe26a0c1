//! Parsing lanelet2 OSM XML into nodes, ways and relations, and picking out the lanelets.

use super::project;
use crate::import::{ImportError, Location};
use quick_xml::events::{BytesStart, Event};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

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

pub(super) fn way_points(osm: &Osm, way: &Way) -> Result<Vec<[f64; 3]>, String> {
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
