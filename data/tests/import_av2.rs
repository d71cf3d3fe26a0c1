//! The Argoverse 2 importer against the scenario in ../shared/data/av2, and corrupted copies.

mod common;

use common::{import, import_bytes, shared_data};
use data::import::{Format, ImportOptions};
use scene::PolylineKind;
use std::path::PathBuf;

const ID: &str = "0a1e6f0a-1817-4a98-b02e-db8c9327d151";

fn scenario() -> Option<PathBuf> {
    shared_data("av2").map(|d| d.join(ID).join(format!("scenario_{ID}.parquet")))
}

#[test]
fn scenario_tracks_steps_rows_and_agents_to_predict() {
    let Some(file) = scenario() else { return };
    let out = import(Format::Av2, &file, &ImportOptions::default());
    assert!(out.fatal.is_none() && out.errors.is_empty(), "{:?} {:?}", out.fatal, out.errors);
    let s = &out.scenes[0];
    assert_eq!(s.id, ID);
    assert_eq!(s.agents.len(), 58);
    assert_eq!((s.timing.num_steps, s.timing.current_step, s.timing.dt), (110, 49, 0.1));
    // One valid step per parquet row.
    let rows: usize = s.agents.iter().map(|a| a.track.valid_steps().count()).sum();
    assert_eq!(rows, 2_434);
    assert_eq!(s.agents[s.av.expect("the AV track")].id, "AV");
    assert_eq!(s.agents[s.to_predict[0]].id, "138951", "the focal track comes first");
    assert_eq!(s.metadata.extra["focal_track_id"], "138951");
    assert_eq!(s.metadata.city.as_deref(), Some("austin"));
    // Every scored track (category 2) follows the focal one.
    let categories: Vec<&str> = s.metadata.extra["object_category"].split(',').collect();
    assert_eq!(categories.len(), 58);
    let scored: Vec<usize> = (0..58).filter(|&i| categories[i] == "2").collect();
    assert_eq!(&s.to_predict[1..], &scored[..]);
    assert_eq!(s.metadata.extra["object_type"].split(',').count(), 58);
}

#[test]
fn scenario_map_lanes_crosswalks_areas_and_boundaries() {
    let Some(file) = scenario() else { return };
    let out = import(Format::Av2, &file, &ImportOptions::default());
    let s = &out.scenes[0];
    let count = |k: PolylineKind| s.road_graph.polylines.iter().filter(|p| p.kind == k).count();
    let lanes = count(PolylineKind::LaneSurfaceStreet) + count(PolylineKind::LaneBike) + count(PolylineKind::LaneBus);
    assert_eq!(lanes, 71);
    assert_eq!((count(PolylineKind::LaneSurfaceStreet), count(PolylineKind::LaneBike)), (34, 37));
    assert_eq!(count(PolylineKind::Crosswalk), 6);
    assert_eq!(count(PolylineKind::DrivableArea), 2);
    assert!(s.road_graph.polylines.iter().filter(|p| p.kind == PolylineKind::Crosswalk).all(|p| p.points.len() == 4));
    // 142 lane boundaries: 92 unpainted (NONE), 13 shared by two lanes, 37 painted road lines.
    let lines = s.road_graph.polylines.iter().filter(|p| p.kind.family() == scene::PolylineFamily::RoadLine).count();
    assert_eq!(lines, 37);
    assert_eq!(out.notes.get("av2: lane boundaries of mark type NONE (no painted line: not a road line)"), 92);
    assert_eq!(out.notes.get("av2: lane boundaries shared by two lane segments (written once)"), 13);
}

#[test]
fn corrupt_parquet_and_map_files_give_errors_never_a_panic() {
    let Some(file) = scenario() else { return };
    let bytes = std::fs::read(&file).unwrap();
    let map = std::fs::read(file.with_file_name(format!("log_map_archive_{ID}.json"))).unwrap();
    let opts = ImportOptions::default();
    let run = |parquet: &[u8], json: &[u8]| {
        let dir = std::env::temp_dir().join(format!("av2-corrupt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(format!("scenario_{ID}.parquet")), parquet).unwrap();
        std::fs::write(dir.join(format!("log_map_archive_{ID}.json")), json).unwrap();
        let out = import(Format::Av2, &dir.join(format!("scenario_{ID}.parquet")), &opts);
        let _ = std::fs::remove_dir_all(&dir);
        out
    };
    for cut in [0, 4, 100, bytes.len() / 2, bytes.len() - 8, bytes.len() - 1] {
        let out = run(&bytes[..cut], &map);
        assert!(out.scenes.is_empty(), "cut at {cut}");
        let e = out.errors.first().unwrap_or_else(|| panic!("cut at {cut}: no error"));
        assert!(e.to_string().contains(&format!("scenario_{ID}.parquet")), "{e}");
    }
    let mut rng = 0x2545_f491_4f6c_dd1du64;
    let mut caught = 0;
    for _ in 0..40 {
        let mut b = bytes.clone();
        for _ in 0..4 {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            let i = (rng % b.len() as u64) as usize;
            b[i] ^= 1 << (rng % 8);
        }
        let out = run(&b, &map);
        caught += out.errors.len();
        for s in &out.scenes {
            s.validate().unwrap();
        }
    }
    assert!(caught > 0);
    // A broken map names its line.
    let mut bad = map.clone();
    let at = bad.iter().position(|&c| c == b':').unwrap();
    bad[at] = b';';
    let out = run(&bytes, &bad);
    let e = out.errors[0].to_string();
    assert!(e.contains("log_map_archive_") && e.contains(" line "), "{e}");
    let _ = import_bytes; // shared helper, used by the other importer tests
}
