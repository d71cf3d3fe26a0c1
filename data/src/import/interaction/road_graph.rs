//! The road graph of a lanelet2 map: lanelet centre lines and outlines (the drivable area, under
//! the lanelet's id negated), painted lines, edges, stop lines, crosswalks and stop signs as
//! polylines, and the regulatory elements as text.

use super::SOURCE;
use super::osm::{LaneletMap, way_points};
use crate::import::Notes;
use scene::{Polyline, PolylineKind, RoadGraph};
use std::collections::{BTreeMap, HashSet};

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
        // Its outline, the drivable area (the off-road metric's), under the negated id.
        let mut outline = l.left.clone();
        outline.extend(right.iter().rev());
        push(&mut polylines, Polyline { id: -l.id, kind: PolylineKind::DrivableArea, points: outline })?;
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

#[cfg(test)]
mod tests {
    use super::*;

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
