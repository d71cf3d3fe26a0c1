//! The ETH/UCY importer against ../shared/data/eth_ucy: window counts per file of the standard
//! protocol (Social-GAN's loader: 8 + 12 frames over the distinct frames, a window at every frame,
//! kept where more than one pedestrian is present at all 20), and corrupted files.

mod common;

use common::{import, import_bytes, shared_data};
use data::import::{Format, ImportOptions};

/// (file, windows, fully present pedestrians over all windows), counted by a Python port of the
/// Social-GAN `TrajectoryDataset` loop when this test was written.
const PROTOCOL: [(&str, usize, usize); 13] = [
    ("eth/test/biwi_eth.txt", 70, 181),
    ("hotel/test/biwi_hotel.txt", 301, 1053),
    ("univ/test/students001.txt", 425, 14295),
    ("univ/test/students003.txt", 522, 10039),
    ("zara1/test/crowds_zara01.txt", 602, 2253),
    ("zara2/test/crowds_zara02.txt", 921, 5833),
    ("eth/train/biwi_hotel_train.txt", 231, 758),
    ("eth/train/crowds_zara02_train.txt", 713, 4403),
    ("eth/train/students001_train.txt", 336, 11691),
    ("eth/train/uni_examples_train.txt", 159, 423),
    ("eth/val/biwi_hotel_val.txt", 69, 293),
    ("eth/val/students001_val.txt", 70, 1887),
    ("eth/val/uni_examples_val.txt", 27, 62),
];

#[test]
fn window_counts_per_file_match_the_standard_protocol() {
    let Some(dir) = shared_data("eth_ucy") else { return };
    for (file, windows, peds) in PROTOCOL {
        let out = import(Format::EthUcy, &dir.join(file), &ImportOptions::default());
        assert!(out.fatal.is_none() && out.errors.is_empty(), "{file}: {:?} {:?}", out.fatal, out.errors);
        assert_eq!(out.scenes.len(), windows, "{file}");
        // The protocol's pedestrians: the agents to predict plus any beyond the format's 8.
        let full: usize = out
            .scenes
            .iter()
            .map(|s| {
                s.to_predict.len() + s.metadata.extra.get("to_predict_overflow").map_or(0, |o| o.split(',').count())
            })
            .sum();
        assert_eq!(full, peds, "{file}");
        let split = file.split('/').nth(1).unwrap();
        for s in &out.scenes {
            assert_eq!((s.timing.num_steps, s.timing.current_step, s.timing.dt), (20, 7, 0.4));
            assert_eq!(s.metadata.split.as_deref(), Some(split));
            assert!(s.road_graph.polylines.is_empty());
            for &i in &s.to_predict {
                assert!(s.agents[i].track.valid.iter().all(|v| *v));
            }
        }
    }
}

#[test]
fn scene_ids_are_unique_across_the_leave_one_out_folders() {
    let Some(dir) = shared_data("eth_ucy") else { return };
    let a = import(Format::EthUcy, &dir.join("eth/train/crowds_zara02_train.txt"), &ImportOptions::default());
    let b = import(Format::EthUcy, &dir.join("hotel/train/crowds_zara02_train.txt"), &ImportOptions::default());
    assert_eq!(a.scenes.len(), b.scenes.len());
    assert_ne!(a.scenes[0].id, b.scenes[0].id);
    assert_eq!(a.scenes[0].id, "eth-train-crowds_zara02_train-10");
    assert_eq!(a.scenes[0].metadata.map_id.as_deref(), Some("crowds_zara02"));
}

#[test]
fn malformed_lines_are_reported_with_file_and_line_never_a_panic() {
    let Some(dir) = shared_data("eth_ucy") else { return };
    let text = std::fs::read_to_string(dir.join("eth/test/biwi_eth.txt")).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    lines[41] = "780\tone\t8.46\t3.59";
    let bad = lines.join("\n");
    let out = import_bytes(Format::EthUcy, "biwi_eth.txt", bad.as_bytes(), &ImportOptions::default());
    assert_eq!(out.errors.len(), 1);
    assert_eq!(
        out.errors[0].to_string().rsplit('/').next().unwrap(),
        "biwi_eth.txt line 42: ped_id \"one\" is not a number"
    );
    // Truncations and arbitrary bytes: errors or scenes, never a panic.
    let bytes = text.as_bytes();
    for cut in (0..bytes.len()).step_by(bytes.len() / 7) {
        let out = import_bytes(Format::EthUcy, "cut.txt", &bytes[..cut], &ImportOptions::default());
        out.scenes.iter().for_each(|s| s.validate().unwrap());
    }
    let out = import_bytes(Format::EthUcy, "binary.txt", &[0xff, 0xfe, 0x00, 0x09, 0x0a], &ImportOptions::default());
    assert!(out.fatal.is_some(), "not UTF-8");
}
