//! The WOMD importers against the real files in ../shared/data/womd: the counts of the `Scenario`
//! file (checked independently by a raw protobuf wire reader when the test was written), the
//! signal states at the steps they change, and corrupted copies that must give errors naming
//! file and byte offset, never a panic.

mod common;

use common::{Imported, import, import_bytes, shared_data};
use data::import::tfrecord::masked_crc32c;
use data::import::{Format, ImportOptions, Location};
use scene::{AgentKind, PolylineFamily, PolylineKind, Scene, SignalState};
use std::collections::BTreeMap;
use std::path::PathBuf;

const SCENARIO: &str = "motion_data_one_scenario.tfrecord";

fn scenario_file() -> Option<PathBuf> {
    shared_data("womd").map(|d| d.join(SCENARIO))
}

fn only_scene(out: &Imported) -> &Scene {
    assert!(out.fatal.is_none(), "{:?}", out.fatal);
    assert!(out.errors.is_empty(), "{:?}", out.errors);
    assert_eq!(out.scenes.len(), 1);
    &out.scenes[0]
}

fn count_by<T: Ord>(items: impl Iterator<Item = T>) -> BTreeMap<T, usize> {
    let mut m = BTreeMap::new();
    for i in items {
        *m.entry(i).or_insert(0) += 1;
    }
    m
}

#[test]
fn scenario_tracks_timing_av_and_tracks_to_predict() {
    let Some(file) = scenario_file() else { return };
    let out = import(Format::Womd, &file, &ImportOptions::default());
    let s = only_scene(&out);
    assert_eq!(s.id, "637f20cafde22ff8");
    assert_eq!(s.agents.len(), 83);
    let kinds = count_by(s.agents.iter().map(|a| a.kind));
    assert_eq!(kinds, BTreeMap::from([(AgentKind::Vehicle, 70), (AgentKind::Pedestrian, 10), (AgentKind::Cyclist, 3)]));
    assert_eq!((s.timing.num_steps, s.timing.current_step, s.timing.dt), (91, 10, 0.1));
    assert_eq!(s.av, Some(82));
    assert_eq!(s.agents[82].id, "2406");
    assert_eq!(s.to_predict.len(), 3);
    assert_eq!(s.metadata.extra["tracks_to_predict_difficulty"], "1,1,2");
    // Per-step validity is the source's: the AV is seen at every step, others come and go.
    assert!(s.agents[82].track.valid.iter().all(|v| *v));
    let partly = s.agents.iter().filter(|a| a.track.valid.iter().any(|v| !v)).count();
    assert!(partly > 0, "some tracks have invalid steps");
    // Sizes are positive for every agent seen at the current step.
    for a in s.agents.iter().filter(|a| a.track.valid[10]) {
        assert!(a.length > 0.0 && a.width > 0.0 && a.height > 0.0, "{}: {} {} {}", a.id, a.length, a.width, a.height);
    }
    // The binary encoding keeps every bit.
    assert_eq!(&Scene::from_binary(&s.to_binary()).unwrap(), s);
}

#[test]
fn scenario_map_features_by_kind() {
    let Some(file) = scenario_file() else { return };
    let out = import(Format::Womd, &file, &ImportOptions::default());
    let s = only_scene(&out);
    let polylines = &s.road_graph.polylines;
    assert_eq!(polylines.len(), 301);
    let families = count_by(polylines.iter().map(|p| format!("{:?}", p.kind.family())));
    assert_eq!(families["Lane"], 199);
    assert_eq!(families["RoadLine"], 59);
    assert_eq!(families["RoadEdge"], 28);
    let kinds = count_by(polylines.iter().map(|p| p.kind));
    assert_eq!(kinds[&PolylineKind::StopSign], 8);
    assert_eq!(kinds[&PolylineKind::Crosswalk], 4);
    assert_eq!(kinds[&PolylineKind::SpeedBump], 3);
    // 19,596 points of lanes, road lines and road edges (README); stop signs are one point each.
    let line_points: usize = polylines
        .iter()
        .filter(|p| {
            matches!(p.kind.family(), PolylineFamily::Lane | PolylineFamily::RoadLine | PolylineFamily::RoadEdge)
        })
        .map(|p| p.points.len())
        .sum();
    assert_eq!(line_points, 19_596);
    assert!(polylines.iter().filter(|p| p.kind == PolylineKind::StopSign).all(|p| p.points.len() == 1));
    // What the scene format cannot hold is counted, not dropped silently.
    assert_eq!(out.notes.get("womd: lane speed limits (no place in the scene format)"), 199);
    assert_eq!(out.notes.get("womd: stop sign → controlled lane links (no place in the scene format)"), 8);
}

#[test]
fn scenario_signal_states_change_on_the_right_steps() {
    let Some(file) = scenario_file() else { return };
    let out = import(Format::Womd, &file, &ImportOptions::default());
    let s = only_scene(&out);
    assert_eq!(s.signals.len(), 12);
    let states = |lane: i64| -> Vec<Option<SignalState>> {
        s.signals.iter().find(|g| g.lane_id == lane).unwrap_or_else(|| panic!("lane {lane}")).states.clone()
    };
    // (lane, [(first step, state)]) where the state changes, from an independent wire-level decode.
    use SignalState::*;
    let expected: [(i64, &[(usize, SignalState)]); 3] = [
        (443, &[(0, Stop), (49, Unknown), (59, Stop)]),
        (455, &[(0, ArrowStop), (45, Unknown), (51, ArrowStop)]),
        (
            431,
            &[
                (0, Unknown),
                (14, ArrowStop),
                (24, Unknown),
                (63, ArrowStop),
                (72, Unknown),
                (77, ArrowStop),
                (87, Unknown),
            ],
        ),
    ];
    for (lane, changes) in expected {
        let got = states(lane);
        assert_eq!(got.len(), 91);
        for (k, &(from, state)) in changes.iter().enumerate() {
            let to = changes.get(k + 1).map_or(91, |c| c.0);
            for (t, st) in got.iter().enumerate().take(to).skip(from) {
                assert_eq!(*st, Some(state), "lane {lane} step {t}");
            }
        }
    }
    let stop = s.signals.iter().find(|g| g.lane_id == 443).unwrap().stop_point;
    assert!((stop[0] - -7_798.494_561_494_621).abs() < 1e-9 && (stop[1] - -6_686.846_577_864_206).abs() < 1e-9);
}

/// Re-frames `data` with valid CRCs, so that a mutation reaches the protobuf decoder.
fn reframed(data: &[u8]) -> Vec<u8> {
    data::import::tfrecord::frame(data)
}

fn record_of(file: &[u8]) -> &[u8] {
    let len = u64::from_le_bytes(file[..8].try_into().unwrap()) as usize;
    &file[12..12 + len]
}

#[test]
fn corrupt_tfrecords_are_reported_with_file_and_offset_never_a_panic() {
    let Some(file) = scenario_file() else { return };
    let bytes = std::fs::read(&file).unwrap();
    let opts = ImportOptions::default();
    for format in [Format::Womd, Format::WomdExample] {
        // A flipped data bit: the record's CRC catches it; the error names the record's offset.
        let mut flipped = bytes.clone();
        flipped[5000] ^= 0x10;
        let out = import_bytes(format, "flipped.tfrecord", &flipped, &opts);
        assert!(out.scenes.is_empty() && out.fatal.is_none());
        let e = &out.errors[0];
        assert_eq!(e.location(), Location::Byte(0));
        let text = e.to_string();
        assert!(text.contains("flipped.tfrecord at byte 0") && text.contains("data CRC mismatch"), "{text}");
        // A flipped length bit: fatal for the file, with the offset.
        let mut bad_len = bytes.clone();
        bad_len[3] ^= 0x01;
        let out = import_bytes(format, "badlen.tfrecord", &bad_len, &opts);
        let fatal = out.fatal.expect("a wrong length CRC ends the file").to_string();
        assert!(fatal.contains("at byte 0") && fatal.contains("length CRC mismatch"), "{fatal}");
        // Truncations anywhere: an error, never a panic.
        for cut in [1, 11, 12, 13, 1000, bytes.len() / 2, bytes.len() - 5, bytes.len() - 1] {
            let out = import_bytes(format, "cut.tfrecord", &bytes[..cut], &opts);
            assert!(out.scenes.is_empty());
            let e = out.fatal.unwrap_or_else(|| panic!("cut at {cut}: no error"));
            assert!(e.to_string().contains("truncated"), "{e}");
        }
    }
    // Mutations behind valid CRCs reach the protobuf decoder and the mapping: errors or valid
    // scenes, never a panic (a deterministic sweep of bit flips, byte stores and truncations).
    let record = record_of(&bytes);
    let mut rng = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let mut errors = 0;
    for round in 0..60 {
        let mut data = record.to_vec();
        match round % 3 {
            0 => {
                for _ in 0..8 {
                    let i = (next() % data.len() as u64) as usize;
                    data[i] ^= 1 << (next() % 8);
                }
            }
            1 => {
                let i = (next() % data.len() as u64) as usize;
                data[i] = [0x00, 0xff, 0x7f, 0x80][(next() % 4) as usize];
            }
            _ => data.truncate((next() % data.len() as u64) as usize),
        }
        let out = import_bytes(Format::Womd, "mutated.tfrecord", &reframed(&data), &opts);
        assert!(out.fatal.is_none());
        for s in &out.scenes {
            s.validate().unwrap();
        }
        errors += out.errors.len();
    }
    assert!(errors > 0, "some mutations must be caught");
    assert_ne!(masked_crc32c(record), 0);
}
#[test]
fn example_counts_from_its_own_keys() {
    let Some(dir) = shared_data("womd") else { return };
    let out = import(Format::WomdExample, &dir.join("motion_data_one_example.tfrecord"), &ImportOptions::default());
    let s = only_scene(&out);
    // Figures from an independent wire-level decode of the example's keys.
    assert_eq!(s.id, "a3bb37c25ce56418");
    assert_eq!((s.timing.num_steps, s.timing.current_step, s.timing.dt), (91, 10, 0.1));
    assert_eq!(s.agents.len(), 128);
    let kinds = count_by(s.agents.iter().map(|a| a.kind));
    assert_eq!(kinds, BTreeMap::from([(AgentKind::Vehicle, 119), (AgentKind::Pedestrian, 8), (AgentKind::Cyclist, 1)]));
    assert_eq!(s.av, Some(8));
    assert_eq!(s.agents[8].id, "336");
    assert_eq!(s.to_predict.len(), 8);
    let pair = s.interacting_pair.expect("objects_of_interest names two agents");
    assert_eq!([s.agents[pair[0]].id.as_str(), s.agents[pair[1]].id.as_str()], ["7", "333"]);
    // 20,000 valid samples regrouped into 254 polylines by id.
    assert_eq!(s.road_graph.polylines.len(), 254);
    assert_eq!(s.road_graph.polylines.iter().map(|p| p.points.len()).sum::<usize>(), 20_000);
    let kinds = count_by(s.road_graph.polylines.iter().map(|p| p.kind));
    use PolylineKind::*;
    assert_eq!(
        kinds,
        BTreeMap::from([
            (LaneSurfaceStreet, 123),
            (LaneBike, 8),
            (RoadLineBrokenSingleWhite, 18),
            (RoadLineSolidSingleWhite, 48),
            (RoadLineSolidSingleYellow, 11),
            (RoadLineSolidDoubleYellow, 1),
            (RoadEdgeBoundary, 39),
            (RoadEdgeMedian, 6),
        ])
    );
    assert_eq!(s.signals.len(), 21);
    let current: Vec<(i64, u8)> = s
        .signals
        .iter()
        .filter_map(|g| g.states[10].map(|st| (g.lane_id, st.womd_code())))
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    assert_eq!(
        current,
        [(231, 0), (236, 6), (237, 6), (346, 3), (347, 3), (348, 3), (351, 6), (352, 6), (353, 0), (354, 0), (355, 0)]
    );
}

#[test]
fn both_womd_layouts_map_object_kinds_alike() {
    let (Some(dir), Some(file)) = (shared_data("womd"), scenario_file()) else { return };
    let a = import(Format::Womd, &file, &ImportOptions::default());
    let b = import(Format::WomdExample, &dir.join("motion_data_one_example.tfrecord"), &ImportOptions::default());
    let (a, b) = (only_scene(&a), only_scene(&b));
    // Both name kinds by the same WOMD object type codes: every kind either file has maps to the
    // same scene kind, and the AV is a vehicle in both.
    for s in [a, b] {
        assert_eq!(s.agents[s.av.unwrap()].kind, AgentKind::Vehicle);
        assert!(s.agents.iter().all(|x| x.kind != AgentKind::Other));
    }
    let kinds_a: std::collections::BTreeSet<_> = a.agents.iter().map(|x| x.kind).collect();
    let kinds_b: std::collections::BTreeSet<_> = b.agents.iter().map(|x| x.kind).collect();
    assert_eq!(kinds_a, kinds_b);
    // Lane kinds: the Scenario's lane type 2 and the example's sample type 2 are both surface streets.
    assert!(a.road_graph.polylines.iter().any(|p| p.kind == PolylineKind::LaneSurfaceStreet));
    assert!(b.road_graph.polylines.iter().any(|p| p.kind == PolylineKind::LaneSurfaceStreet));
}

/// What the browser's importer does with a shard: list the scenarios record by record (only
/// their ids decoded), then import the one picked from its offset — the same scene as a whole
/// import gives. Three copies of the real record, the middle one corrupted, stand in for a shard.
#[test]
fn a_shard_lists_its_scenarios_and_imports_one_from_its_offset() {
    use data::import::womd_scenario::{ListItem, Listed, listing, scene_at_offset};
    let Some(file) = scenario_file() else { return };
    let bytes = std::fs::read(&file).unwrap();
    let whole = only_scene(&import(Format::Womd, &file, &ImportOptions::default())).clone();
    let mut corrupt = bytes.clone();
    let last = corrupt.len() - 8;
    corrupt[last] ^= 0x40;
    let mut shard: Vec<u8> = [bytes.as_slice(), corrupt.as_slice(), bytes.as_slice()].concat();
    let name = std::path::Path::new("shard.tfrecord");
    let mut listed: Vec<Listed> = Vec::new();
    let mut errors = Vec::new();
    for item in listing(shard.as_slice(), name) {
        match item {
            ListItem::Scenario(l) => listed.push(l),
            ListItem::Problem(e) => errors.push(e.to_string()),
            ListItem::Fatal(e) => panic!("the stream's framing is sound: {e}"),
        }
    }
    assert_eq!(listed.len(), 2, "{listed:?}");
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(
        errors[0].contains("shard.tfrecord") && errors[0].contains(&format!("at byte {}", bytes.len())),
        "{errors:?}"
    );
    assert_eq!(listed[0].offset, 0);
    assert_eq!(listed[1].offset, 2 * bytes.len() as u64);
    assert_eq!(listed[1].scene_id, whole.id);
    let at = listed[1].offset as usize;
    let mut notes = data::import::Notes::default();
    let picked = scene_at_offset(&shard[at..], name, listed[1].offset, &ImportOptions::default(), &mut notes).unwrap();
    let mut expected = whole;
    expected.metadata.extra.clear();
    let mut got = picked;
    got.metadata.extra.clear();
    // The file name (metadata) differs; everything the model reads is the same.
    assert_eq!(
        (got.agents, got.road_graph, got.signals, got.timing),
        (expected.agents, expected.road_graph, expected.signals, expected.timing)
    );
    let bad = scene_at_offset(&shard[bytes.len()..], name, bytes.len() as u64, &ImportOptions::default(), &mut notes);
    assert!(bad.unwrap_err().to_string().contains(&format!("at byte {}", bytes.len())));
    // A cut-off shard: the listing ends with a fatal error naming where.
    shard.truncate(2 * bytes.len() + 20);
    let items: Vec<ListItem> = listing(shard.as_slice(), name).collect();
    assert_eq!(items.len(), 3, "{items:?}");
    match &items[2] {
        ListItem::Fatal(e) => assert!(e.to_string().contains(&format!("at byte {}", 2 * bytes.len())), "{e}"),
        other => panic!("a truncated record ends the listing: {other:?}"),
    }
}
