//! The INTERACTION importer against ../shared/data/interaction: the map lines up with the
//! tracks (only with the dataset's own projection), windows and the time-based split, and
//! corrupted CSV and OSM files.

mod common;

use common::{import, import_bytes, shared_data};
use data::import::interaction::{self, WindowOptions, project, read_map};
use data::import::{Format, ImportOptions};
use scene::PolylineKind;
use std::path::{Path, PathBuf};

const LOCATIONS: [&str; 2] = ["DR_USA_Roundabout_FT", "DR_USA_Intersection_EP0"];

fn tracks(dir: &Path, location: &str) -> PathBuf {
    dir.join(format!("tracks/{location}/vehicle_tracks_000.csv"))
}

/// Distance from `p` to segment `a`–`b`.
fn seg_dist(p: [f64; 2], a: [f64; 3], b: [f64; 3]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 { (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
    ((p[0] - a[0] - t * dx).powi(2) + (p[1] - a[1] - t * dy).powi(2)).sqrt()
}

/// Whether `p` is inside the polygon or within `tolerance` of its outline.
fn inside_or_near(p: [f64; 2], polygon: &[[f64; 3]], tolerance: f64) -> bool {
    let mut inside = false;
    let n = polygon.len();
    for i in 0..n {
        let (a, b) = (polygon[i], polygon[(i + 1) % n]);
        if (a[1] > p[1]) != (b[1] > p[1]) && p[0] < a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]) {
            inside = !inside;
        }
    }
    inside || (0..n).any(|i| seg_dist(p, polygon[i], polygon[(i + 1) % n]) <= tolerance)
}

/// Share of all vehicle positions of a recording inside or within 0.5 m of a lanelet.
fn share_on_lanelets(polygons: &[Vec<[f64; 3]>], csv: &Path) -> f64 {
    let rows = interaction::parse_tracks(&std::fs::read(csv).unwrap(), csv, &mut |e| panic!("{e}")).unwrap();
    let on = rows.iter().filter(|r| polygons.iter().any(|poly| inside_or_near([r.x, r.y], poly, 0.5))).count();
    on as f64 / rows.len() as f64
}

/// Each lanelet's area: the polygon of its left boundary and reversed right boundary, with the
/// nodes placed by `place` (the right boundary re-oriented first where `aligned`).
fn lanelet_polygons(
    map: &interaction::LaneletMap,
    place: impl Fn(i64) -> [f64; 3],
    aligned: bool,
) -> Vec<Vec<[f64; 3]>> {
    let ways: std::collections::HashMap<i64, &interaction::Way> = map.osm.ways.iter().map(|w| (w.id, w)).collect();
    map.lanelets
        .iter()
        .map(|l| {
            let left: Vec<_> = ways[&l.left_way].nodes.iter().map(|&n| place(n)).collect();
            let mut right: Vec<_> = ways[&l.right_way].nodes.iter().map(|&n| place(n)).collect();
            let d = |a: [f64; 3], b: [f64; 3]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
            let (l0, l1, r0, r1) = (left[0], left[left.len() - 1], right[0], right[right.len() - 1]);
            if aligned && d(l0, r1) + d(l1, r0) < d(l0, r0) + d(l1, r1) {
                right.reverse();
            }
            let mut poly = left;
            poly.extend(right.iter().rev());
            poly
        })
        .collect()
}

#[test]
fn the_map_lines_up_with_the_tracks_under_the_datasets_projection() {
    let Some(dir) = shared_data("interaction") else { return };
    // Measured with this test's geometry (even-odd point in polygon, 0.5 m from the outline) and
    // reproduced by a separate Python check; see the README for why the 98.5 % and 81.5 %
    // (shapely's buffer of the self-intersecting polygons) differ.
    for (location, expected) in LOCATIONS.into_iter().zip([0.994, 0.887]) {
        let map = read_map(&dir.join(format!("maps/{location}.osm"))).unwrap();
        let csv = tracks(&dir, location);
        let utm = share_on_lanelets(&lanelet_polygons(&map, |n| map.osm.nodes[&n], false), &csv);
        let aligned = share_on_lanelets(&lanelet_polygons(&map, |n| map.osm.nodes[&n], true), &csv);
        // A wrong projection shows at once: spherical Mercator around (0, 0).
        let mercator = |n: i64| {
            let [lat, lon] = map.osm.lat_lon[&n];
            let r = 6_378_137.0;
            [r * lon.to_radians(), r * (std::f64::consts::FRAC_PI_4 + lat.to_radians() / 2.0).tan().ln(), 0.0]
        };
        let merc = share_on_lanelets(&lanelet_polygons(&map, mercator, false), &csv);
        eprintln!(
            "{location}: vehicle positions on or within 0.5 m of a lanelet: {:.1} % (UTM 31), {:.1} % (UTM 31, \
             boundaries aligned), {:.1} % (spherical Mercator)",
            100.0 * utm,
            100.0 * aligned,
            100.0 * merc
        );
        assert!((utm - expected).abs() <= 0.01, "{location}: {utm} against {expected}");
        assert!(aligned >= utm);
        assert!(merc < utm - 0.1, "{location}: Mercator {merc} is not clearly worse than UTM {utm}");
    }
    // The projection itself: node coordinates of the map are the importer's `project`.
    let map = read_map(&dir.join("maps/DR_USA_Roundabout_FT.osm")).unwrap();
    let (id, [lat, lon]) = map.osm.lat_lon.iter().next().map(|(k, v)| (*k, *v)).unwrap();
    assert_eq!(project(lat, lon), [map.osm.nodes[&id][0], map.osm.nodes[&id][1]]);
}

#[test]
fn windows_and_the_time_split_are_as_expected() {
    let Some(dir) = shared_data("interaction") else { return };
    for location in LOCATIONS {
        let csv = tracks(&dir, location);
        // Frames run 1..=3008 (FT) and 1..=3007 (EP0): the first 80 % train, the rest validation.
        let text = std::fs::read_to_string(&csv).unwrap();
        let frames: Vec<i64> = text.lines().skip(1).map(|l| l.split(',').nth(1).unwrap().parse().unwrap()).collect();
        let (first, last) = (*frames.iter().min().unwrap(), *frames.iter().max().unwrap());
        let total = (last - first + 1) as usize;
        let train = total * 8 / 10;
        for (window, name) in [(WindowOptions::INTERACTION, "interaction"), (WindowOptions::WOMD_LIKE, "womd-like")] {
            let opts = ImportOptions { window, ..ImportOptions::default() };
            let out = import(Format::Interaction, &csv, &opts);
            assert!(out.fatal.is_none() && out.errors.is_empty(), "{:?} {:?}", out.fatal, out.errors);
            let expect =
                |frames: usize| if frames < window.len() { 0 } else { (frames - window.len()) / window.stride + 1 };
            let n_train = out.scenes.iter().filter(|s| s.metadata.split.as_deref() == Some("train")).count();
            let n_val = out.scenes.iter().filter(|s| s.metadata.split.as_deref() == Some("val")).count();
            assert_eq!((n_train, n_val), (expect(train), expect(total - train)), "{location} {name}");
            // No validation window overlaps a training window in time.
            let span = |s: &scene::Scene| {
                let f: i64 = s.metadata.extra["first_frame"].parse().unwrap();
                (f, f + s.timing.num_steps as i64 - 1)
            };
            let last_train =
                out.scenes.iter().filter(|s| s.metadata.split.as_deref() == Some("train")).map(|s| span(s).1).max();
            let first_val =
                out.scenes.iter().filter(|s| s.metadata.split.as_deref() == Some("val")).map(|s| span(s).0).min();
            assert!(last_train.unwrap() < first_val.unwrap());
            assert!(last_train.unwrap() < first + train as i64);
            for s in &out.scenes {
                assert_eq!((s.timing.num_steps, s.timing.current_step), (window.len(), window.observed - 1));
                assert!(s.av.is_none());
                assert!(s.to_predict.iter().all(|&i| s.agents[i].track.valid.iter().all(|v| *v)));
            }
        }
        // In the default window, 294 scenes: (2405 or 2406 − 40) / 10 + 1 = 237 train, 57 val.
        let out = import(Format::Interaction, &csv, &ImportOptions::default());
        assert_eq!(out.scenes.len(), 294);
        // The map: one centre line per lanelet, stop lines and crosswalk markings where present.
        let s = &out.scenes[0];
        let map = read_map(&dir.join(format!("maps/{location}.osm"))).unwrap();
        let lanes = s.road_graph.polylines.iter().filter(|p| p.kind == PolylineKind::LaneSurfaceStreet).count();
        assert_eq!(lanes, map.lanelets.len());
        // Each lanelet's outline, the drivable area, under its id negated.
        let outlines: Vec<_> = s.road_graph.polylines.iter().filter(|p| p.kind == PolylineKind::DrivableArea).collect();
        assert_eq!(outlines.len(), lanes);
        assert!(outlines.iter().all(|o| o.points.len() >= 4
            && s.road_graph.polylines.iter().any(|p| p.id == -o.id && p.kind == PolylineKind::LaneSurfaceStreet)));
        let crosswalks = s.road_graph.polylines.iter().filter(|p| p.kind == PolylineKind::Crosswalk).count();
        assert!(crosswalks > 0);
        if location == "DR_USA_Intersection_EP0" {
            assert_eq!(s.road_graph.polylines.iter().filter(|p| p.kind == PolylineKind::StopLine).count(), 5);
            assert_eq!(crosswalks, 9);
            let rules = &s.metadata.extra["lanelet2.regulatory_elements"];
            assert!(rules.contains("50001 all_way_stop") && rules.contains("50003 right_of_way"), "{rules}");
        }
    }
}

#[test]
fn corrupt_csv_and_osm_files_give_errors_with_their_place_never_a_panic() {
    let Some(dir) = shared_data("interaction") else { return };
    let csv = std::fs::read_to_string(tracks(&dir, "DR_USA_Intersection_EP0")).unwrap();
    let osm = std::fs::read(dir.join("maps/DR_USA_Intersection_EP0.osm")).unwrap();
    // The importer finds the map by location: lay out a copy with a broken row.
    let run = |csv: &str, osm: &[u8]| {
        let root = std::env::temp_dir().join(format!("interaction-corrupt-{}", std::process::id()));
        let loc = root.join("tracks/DR_USA_Intersection_EP0");
        std::fs::create_dir_all(&loc).unwrap();
        std::fs::create_dir_all(root.join("maps")).unwrap();
        std::fs::write(loc.join("vehicle_tracks_000.csv"), csv).unwrap();
        std::fs::write(root.join("maps/DR_USA_Intersection_EP0.osm"), osm).unwrap();
        let out = import(Format::Interaction, &loc.join("vehicle_tracks_000.csv"), &ImportOptions::default());
        let _ = std::fs::remove_dir_all(&root);
        out
    };
    let mut lines: Vec<String> = csv.lines().map(String::from).collect();
    lines[99] = lines[99].replace(",car,", ",car,x").replacen(',', ",NaN_", 4);
    let out = run(&lines.join("\n"), &osm);
    assert_eq!(out.errors.len(), 1, "{:?}", out.errors);
    let e = out.errors[0].to_string();
    assert!(e.contains("vehicle_tracks_000.csv line 100:"), "{e}");
    assert_eq!(out.scenes.len(), 294);
    // A broken map: the byte offset of the bad element.
    let mut bad = osm.clone();
    let at = bad.windows(5).position(|w| w == b"<node").unwrap() + 200;
    bad[at..at + 10].copy_from_slice(b"<<<<<<<<<<");
    let out = run(&csv, &bad);
    let e = out.fatal.expect("an unreadable map ends the import").to_string();
    assert!(e.contains("DR_USA_Intersection_EP0.osm at byte"), "{e}");
    // Truncated and bit-flipped maps: errors or scenes, never a panic.
    let mut rng = 0x853c_49e6_748f_ea9bu64;
    for round in 0..24 {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        let mut b = osm.clone();
        if round % 2 == 0 {
            b.truncate((rng % b.len() as u64) as usize);
        } else {
            let i = (rng % b.len() as u64) as usize;
            b[i] ^= 1 << (rng % 8);
        }
        let out = import_bytes(Format::Interaction, "x.csv", csv.as_bytes(), &ImportOptions::default());
        assert!(out.fatal.is_some(), "no map beside it");
        let r = interaction::parse_osm(&b, Path::new("m.osm"));
        if let Ok(osm) = r {
            let _ = interaction::lanelet_map(osm, Path::new("m.osm"));
        }
    }
    // Truncated CSVs.
    for cut in (0..csv.len()).step_by(csv.len() / 5).skip(1) {
        let out = run(&csv[..cut], &osm);
        out.scenes.iter().for_each(|s| s.validate().unwrap());
    }
}
