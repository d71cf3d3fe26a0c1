//! `scene-transformer import` on the real files in ../shared/data (skipped, and listed in
//! target/skipped-tests.txt, where that folder is absent): scenes and an index the server reads,
//! the summary, and corrupt input skipped by default or fatal with `--strict`.

use scene::INDEX_FILE_NAME;
use scene::Scene;
use std::path::{Path, PathBuf};
use std::process::Command;

#[path = "../../data/tests/common/skip.rs"]
mod skip;
use skip::shared_data;

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cli-import-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn import(args: &[&str], inputs: &[PathBuf], out: &Path) -> (bool, String, String) {
    let output = Command::new(env!("CARGO_BIN_EXE_scene-transformer"))
        .arg("import")
        .args(args)
        .args(inputs)
        .arg("--out")
        .arg(out)
        .output()
        .expect("the binary runs");
    (
        output.status.success(),
        String::from_utf8_lossy(&output.stdout).into_owned(),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

/// The scenes of a directory, decoded (and so validated), and the ids its index lists.
fn read_dir(dir: &Path) -> (Vec<Scene>, Vec<String>) {
    let mut scenes = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "scene") {
            scenes.push(Scene::from_binary(&std::fs::read(&path).unwrap()).unwrap());
        }
    }
    let index: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join(INDEX_FILE_NAME)).unwrap()).unwrap();
    let ids = index["scenes"].as_array().unwrap().iter().map(|s| s["id"].as_str().unwrap().to_string()).collect();
    (scenes, ids)
}

#[test]
fn every_format_imports_to_scenes_and_an_index() {
    let Some(data) = shared_data("") else { return };
    let cases: [(&str, Vec<PathBuf>, usize, usize); 5] = [
        ("womd", vec![data.join("womd/motion_data_one_scenario.tfrecord")], 1, 83),
        ("womd-example", vec![data.join("womd/motion_data_one_example.tfrecord")], 1, 128),
        ("av2", vec![data.join("av2")], 1, 58),
        ("interaction", vec![data.join("interaction/tracks/DR_USA_Intersection_EP0")], 294, 0),
        ("eth-ucy", vec![data.join("eth_ucy/eth/test")], 70, 0),
    ];
    for (format, inputs, scenes, agents) in cases {
        let out = temp_dir(format);
        let (ok, stdout, stderr) = import(&["--format", format], &inputs, &out);
        assert!(ok, "{format}: {stderr}");
        assert!(stdout.contains(&format!("wrote {scenes} scenes")), "{format}: {stdout}");
        assert!(stdout.contains("skipped: 0"), "{format}: {stdout}");
        let (written, mut ids) = read_dir(&out);
        assert_eq!(written.len(), scenes, "{format}");
        let mut names: Vec<String> = written.iter().map(|s| s.id.clone()).collect();
        names.sort();
        ids.sort();
        assert_eq!(names, ids, "{format}: the index lists exactly the scenes written");
        if agents > 0 {
            assert_eq!(written[0].agents.len(), agents, "{format}");
        }
        let _ = std::fs::remove_dir_all(&out);
    }
}

#[test]
fn the_summary_reports_what_the_format_cannot_hold_as_json() {
    let Some(data) = shared_data("") else { return };
    let out = temp_dir("json");
    let (ok, stdout, stderr) =
        import(&["--format", "womd", "--json"], &[data.join("womd/motion_data_one_scenario.tfrecord")], &out);
    assert!(ok, "{stderr}");
    let s: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(s["scenes_written"], 1);
    assert_eq!(s["agents"], 83);
    assert_eq!(s["not_representable"]["womd: lane speed limits (no place in the scene format)"], 199);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn interaction_windows_are_options() {
    let Some(data) = shared_data("") else { return };
    let out = temp_dir("womd-like");
    let input = data.join("interaction/tracks/DR_USA_Roundabout_FT/vehicle_tracks_000.csv");
    let (ok, stdout, stderr) = import(&["--format", "interaction", "--womd-like", "--stride", "50"], &[input], &out);
    assert!(ok, "{stderr}");
    // 3008 frames: 2406 train, 602 val; windows of 91 frames every 50: 47 and 11.
    assert!(stdout.contains("wrote 58 scenes (47 train, 11 val)"), "{stdout}");
    let (scenes, _) = read_dir(&out);
    assert!(scenes.iter().all(|s| s.timing.num_steps == 91 && s.timing.current_step == 10));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_corrupt_record_is_skipped_by_default_and_fatal_with_strict() {
    let Some(data) = shared_data("") else { return };
    let dir = temp_dir("corrupt-in");
    let good = std::fs::read(data.join("womd/motion_data_one_scenario.tfrecord")).unwrap();
    let mut bad = good.clone();
    bad[4096] ^= 0x04;
    let mut two = bad.clone();
    two.extend_from_slice(&good); // a corrupt record, then a good one
    std::fs::write(dir.join("two.tfrecord"), &two).unwrap();
    let out = temp_dir("corrupt-out");
    let (ok, stdout, stderr) = import(&["--format", "womd"], &[dir.join("two.tfrecord")], &out);
    assert!(ok, "{stderr}");
    assert!(stdout.contains("wrote 1 scenes") && stdout.contains("skipped: 1"), "{stdout}");
    assert!(stdout.contains("two.tfrecord at byte 0: TFRecord record: data CRC mismatch"), "{stdout}");
    let out = temp_dir("strict-out");
    let (ok, _, stderr) = import(&["--format", "womd", "--strict"], &[dir.join("two.tfrecord")], &out);
    assert!(!ok);
    assert!(stderr.contains("two.tfrecord at byte 0") && stderr.contains("data CRC mismatch"), "{stderr}");
    // The same scene twice is written once; the second is reported, not overwritten.
    std::fs::write(dir.join("dup.tfrecord"), [good.clone(), good].concat()).unwrap();
    let out = temp_dir("dup-out");
    let (ok, stdout, _) = import(&["--format", "womd"], &[dir.join("dup.tfrecord")], &out);
    assert!(ok && stdout.contains("wrote 1 scenes") && stdout.contains("already written"), "{stdout}");
    for d in [dir, out] {
        let _ = std::fs::remove_dir_all(d);
    }
}
