//! The synthetic generator from the outside: every scene validates, generation is deterministic
//! (with golden hashes that guard cross-platform bit-identity), the ground truth is physically
//! plausible and collision-free, interactions happen in the future, and splits are disjoint.

use data::synthetic::{
    GeneratorConfig, Layout, RouteKind, Split, collisions, default_scenes, generate, pair_outcome, route_kind, stats,
    try_generate,
};
use scene::Scene;
use scene::{AgentKind, PolylineKind, SignalState};
use std::collections::BTreeSet;
use std::sync::OnceLock;

/// Scenes per split in the shared corpus (layouts in turn, so a third of each).
const PER_SPLIT: u64 = 100;

/// The corpus every test shares: `PER_SPLIT` scenes of each split under seed 0.
fn corpus() -> &'static [(Split, Vec<Scene>)] {
    static CORPUS: OnceLock<Vec<(Split, Vec<Scene>)>> = OnceLock::new();
    CORPUS.get_or_init(|| {
        let config = GeneratorConfig::default();
        Split::ALL
            .iter()
            .map(|&split| (split, (0..PER_SPLIT).map(|i| generate(&config, 0, split, i)).collect()))
            .collect()
    })
}

fn all_scenes() -> impl Iterator<Item = &'static Scene> {
    corpus().iter().flat_map(|(_, scenes)| scenes.iter())
}

fn split_scenes(split: Split) -> &'static [Scene] {
    &corpus().iter().find(|(s, _)| *s == split).expect("every split is in the corpus").1
}

/// FNV-1a, 64 bits.
fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Hash of a scene's content: compact JSON prints every float in its shortest round-trip form,
/// so equal hashes mean bit-identical scenes (and the hash does not depend on how the binary
/// encoding compresses).
fn scene_hash(scene: &Scene) -> u64 {
    fnv1a(&serde_json::to_vec(scene).expect("scenes serialise"))
}

#[test]
fn every_scene_validates_and_is_well_formed() {
    let mut ids = BTreeSet::new();
    let mut layouts = BTreeSet::new();
    for scene in all_scenes() {
        scene.validate().unwrap_or_else(|e| panic!("{}: {e}", scene.id));
        assert!(ids.insert(scene.id.clone()), "duplicate scene id {}", scene.id);
        assert_eq!(scene.timing, scene::Timing::WOMD);
        let n = scene.agents.len();
        assert!((10..=40).contains(&n), "{}: {n} agents", scene.id);
        let cyclists = scene.agents.iter().filter(|a| a.kind == AgentKind::Cyclist).count();
        assert!(cyclists <= 3, "{}: {cyclists} cyclists", scene.id);
        let vehicles = scene.agents.iter().filter(|a| a.kind == AgentKind::Vehicle).count();
        assert!(vehicles * 2 > n, "{}: vehicles are the majority", scene.id);
        for a in &scene.agents {
            assert!(a.track.valid.iter().any(|v| *v), "{}: {} is never valid", scene.id, a.id);
            assert!(a.length > 0.0 && a.width > 0.0 && a.height > 0.0);
        }
        let meta = &scene.metadata;
        assert_eq!(meta.source, scene::SceneSource::Synthetic);
        let layout = meta.map_id.as_deref().expect("map id");
        layouts.insert(layout.to_string());
        assert!(meta.split.is_some());
        for key in ["seed", "index", "layout", "generator_version", "redraws", "control"] {
            assert!(meta.extra.contains_key(key), "{}: extra lacks {key}", scene.id);
        }
        let kinds: BTreeSet<PolylineKind> = scene.road_graph.polylines.iter().map(|p| p.kind).collect();
        for k in
            [PolylineKind::LaneSurfaceStreet, PolylineKind::RoadEdgeBoundary, PolylineKind::RoadLineSolidDoubleYellow]
        {
            assert!(kinds.contains(&k), "{}: no {k:?}", scene.id);
        }
        let lane_ids: BTreeSet<i64> = scene
            .road_graph
            .polylines
            .iter()
            .filter(|p| p.kind == PolylineKind::LaneSurfaceStreet)
            .map(|p| p.id)
            .collect();
        match layout {
            "signalised" => {
                assert!(kinds.contains(&PolylineKind::Crosswalk) && kinds.contains(&PolylineKind::StopLine));
                assert_eq!(scene.signals.len(), 8, "{}", scene.id);
                for s in &scene.signals {
                    assert!(lane_ids.contains(&s.lane_id), "{}: signal on unknown lane {}", scene.id, s.lane_id);
                    assert!(s.states.iter().all(|st| st.is_some()), "{}: signal state missing", scene.id);
                }
            }
            "unsignalised" => {
                assert!(kinds.contains(&PolylineKind::Crosswalk) && kinds.contains(&PolylineKind::StopLine));
                assert!(scene.signals.is_empty());
            }
            "merge" => {
                assert!(kinds.contains(&PolylineKind::RoadLineBrokenSingleWhite));
                assert!(scene.signals.is_empty());
            }
            other => panic!("unknown map {other}"),
        }
        // Binary round trip (the format the app receives).
        assert_eq!(&Scene::from_binary(&scene.to_binary()).expect("decodes"), scene);
    }
    assert_eq!(layouts.len(), 3);
}

#[test]
fn generation_is_deterministic() {
    let config = GeneratorConfig::default();
    for (split, index) in [(Split::Train, 0), (Split::Val, 4), (Split::Test, 8)] {
        let a = generate(&config, 7, split, index);
        let b = generate(&config, 7, split, index);
        assert_eq!(a, b);
        assert_eq!(a.to_binary(), b.to_binary());
    }
    // The corpus was generated on other threads, possibly interleaved with other tests.
    assert_eq!(&generate(&config, 0, Split::Train, 5), &split_scenes(Split::Train)[5]);
}

/// Golden hashes of three fixed scenes (one per layout). They pin the generator's output bit
/// for bit, on every platform CI runs on. A deliberate change of the generator changes them:
/// bump `GENERATOR_VERSION` and replace the constants with the values this test prints
/// (`cargo test -p data --test synthetic golden -- --nocapture`).
#[test]
fn golden_hashes_pin_the_output() {
    let config = GeneratorConfig::default();
    let cases: [(u64, Split, u64, u64); 3] = [
        (0, Split::Train, 0, 0x5fe8_1ad9_461a_d384),
        (1, Split::Val, 1, 0x1389_a738_a6a8_41ac),
        (42, Split::Test, 2, 0x69bf_12f9_f9c1_6269),
    ];
    let mut mismatches = Vec::new();
    for (seed, split, index, expected) in cases {
        let h = scene_hash(&generate(&config, seed, split, index));
        println!("seed {seed} {split} index {index}: {h:#018x}");
        if h != expected {
            mismatches.push(format!("seed {seed} {split} {index}: {h:#018x} != {expected:#018x}"));
        }
    }
    assert!(mismatches.is_empty(), "generator output changed: {mismatches:?}");
}

#[test]
fn ground_truth_is_plausible_and_interactions_happen() {
    let scenes = split_scenes(Split::Train);
    let st = stats(scenes);
    println!("{st}");
    assert_eq!(st.scenes, PER_SPLIT as usize);
    assert_eq!(st.collisions, 0);
    assert!(st.max_abs_accel <= 8.0, "max |a| {}", st.max_abs_accel);
    assert!(st.p99_abs_accel <= 4.0, "p99 |a| {}", st.p99_abs_accel);
    assert!(st.max_abs_jerk <= 40.0, "max |jerk| {}", st.max_abs_jerk);
    assert!(st.p99_abs_jerk <= 10.0, "p99 |jerk| {}", st.p99_abs_jerk);
    assert_eq!(st.scenes_with_pair, st.scenes);
    assert_eq!(st.pairs_meeting, st.scenes);
    assert!(st.yield_share > 0.3, "yield share {}", st.yield_share);
    assert!(
        st.pairs_decided_in_future * 3 > st.scenes,
        "first passage in the future in {} scenes",
        st.pairs_decided_in_future
    );
    let r = &st.routes;
    assert!(r.left > 0 && r.right > 0 && r.straight > 0 && r.lane_change > 0, "{r:?}");
    assert!(st.signal_change_share > 0.2 && st.signal_change_share < 1.0, "signal changes {}", st.signal_change_share);
    for kind in ["vehicle", "pedestrian", "cyclist"] {
        assert!(st.agents_by_kind.get(kind).is_some_and(|n| *n > 0), "no {kind}");
    }
}

#[test]
fn scenes_start_in_flowing_traffic() {
    // Warm-up: at the first step traffic already moves (queues at stop lines aside).
    let mut flowing = 0;
    let mut total = 0;
    for scene in all_scenes() {
        let speed = |a: &scene::Agent| (a.track.vx[0] as f64).hypot(a.track.vy[0] as f64);
        let moving =
            scene.agents.iter().filter(|a| a.kind == AgentKind::Vehicle && a.track.valid[0] && speed(a) > 2.0).count();
        assert!(moving >= 1, "{}: no vehicle moves at the first step", scene.id);
        total += 1;
        if moving >= 3 {
            flowing += 1;
        }
    }
    assert!(flowing * 10 >= total * 9, "only {flowing} of {total} scenes start with three or more vehicles moving");
}

#[test]
fn av_pair_and_agents_to_predict() {
    for scene in all_scenes() {
        let c = scene.timing.current_step;
        let av = scene.av.expect("every scene has an AV");
        let a = &scene.agents[av];
        assert_eq!(a.kind, AgentKind::Vehicle, "{}", scene.id);
        assert!(a.track.valid.iter().all(|v| *v), "{}: the AV is seen throughout", scene.id);
        let path: f64 = (1..scene.timing.num_steps)
            .map(|t| (a.track.x[t] - a.track.x[t - 1]).hypot(a.track.y[t] - a.track.y[t - 1]))
            .sum();
        assert!(path > 2.0, "{}: the AV moves", scene.id);
        let pair = scene.interacting_pair.expect("every scene has an interacting pair");
        assert!(pair.contains(&av), "{}: the AV is one of the pair", scene.id);
        let outcome =
            pair_outcome(scene, pair[0], pair[1]).unwrap_or_else(|| panic!("{}: the pair never meets", scene.id));
        assert!(outcome.second_step > c, "{}: the pair meets in the future", scene.id);
        assert!(!outcome.same_path, "{}: the pair is not a leader and its follower", scene.id);
        let tp = &scene.to_predict;
        assert!((2..=8).contains(&tp.len()), "{}: {} to predict", scene.id, tp.len());
        assert!(tp.contains(&pair[0]) && tp.contains(&pair[1]));
        let unique: BTreeSet<usize> = tp.iter().copied().collect();
        assert_eq!(unique.len(), tp.len());
        for &i in tp {
            assert!(
                scene.agents[i].track.valid[c],
                "{}: predicted agent {} not seen now",
                scene.id, scene.agents[i].id
            );
        }
    }
}

#[test]
fn splits_are_disjoint() {
    let config = GeneratorConfig::default();
    for index in 0..6 {
        let scenes: Vec<Scene> = Split::ALL.iter().map(|&s| generate(&config, 3, s, index)).collect();
        for a in 0..3 {
            for b in (a + 1)..3 {
                assert_ne!(scenes[a].agents, scenes[b].agents, "index {index}: splits give the same agents");
            }
        }
    }
    let hashes: Vec<BTreeSet<u64>> = corpus().iter().map(|(_, s)| s.iter().map(scene_hash).collect()).collect();
    for h in &hashes {
        assert_eq!(h.len(), PER_SPLIT as usize, "scenes repeat within a split");
    }
    assert!(
        hashes[0].is_disjoint(&hashes[1]) && hashes[0].is_disjoint(&hashes[2]) && hashes[1].is_disjoint(&hashes[2])
    );
    // Seeds are streams too.
    assert_ne!(generate(&config, 0, Split::Train, 1).agents, generate(&config, 1, Split::Train, 1).agents);
}

#[test]
fn signals_follow_a_realistic_cycle() {
    let mut arrows = 0;
    for scene in all_scenes().filter(|s| !s.signals.is_empty()) {
        for s in &scene.signals {
            let states: Vec<SignalState> = s.states.iter().map(|x| x.expect("states at all steps")).collect();
            for w in states.windows(2) {
                let ok = w[0] == w[1]
                    || matches!(
                        (w[0], w[1]),
                        (SignalState::Go, SignalState::Caution)
                            | (SignalState::Caution, SignalState::Stop)
                            | (SignalState::Stop, SignalState::Go)
                            | (SignalState::Stop, SignalState::ArrowGo)
                            | (SignalState::ArrowGo, SignalState::ArrowCaution)
                            | (SignalState::ArrowCaution, SignalState::Go)
                            | (SignalState::ArrowCaution, SignalState::Stop)
                    );
                assert!(ok, "{}: signal goes {:?} -> {:?}", scene.id, w[0], w[1]);
            }
            arrows += states.iter().filter(|s| **s == SignalState::ArrowGo).count();
        }
        // Never a green for both axes: of the 8 signals, the ones showing go share an axis.
        for t in 0..scene.timing.num_steps {
            let go: Vec<usize> = (0..8)
                .filter(|&k| matches!(scene.signals[k].states[t], Some(SignalState::Go | SignalState::ArrowGo)))
                .collect();
            let axes: BTreeSet<usize> = go.iter().map(|k| (k / 2) % 2).collect();
            assert!(axes.len() <= 1, "{}: both axes green at step {t}", scene.id);
        }
    }
    assert!(arrows > 0, "no protected left turn in the corpus");
}

#[test]
fn routes_include_turns_at_intersections_and_lane_changes_at_merges() {
    let mut seen: BTreeSet<(String, RouteKind)> = BTreeSet::new();
    for scene in all_scenes() {
        let map = scene.metadata.map_id.clone().unwrap_or_default();
        for a in scene.agents.iter().filter(|a| a.kind == AgentKind::Vehicle) {
            if let Some(k) = route_kind(&a.track) {
                seen.insert((map.clone(), k));
            }
        }
    }
    for map in ["signalised", "unsignalised"] {
        for k in [RouteKind::Left, RouteKind::Right, RouteKind::Straight] {
            assert!(seen.contains(&(map.to_string(), k)), "{map}: no {k:?}");
        }
    }
    assert!(seen.contains(&("merge".to_string(), RouteKind::LaneChange)));
}

#[test]
fn default_scenes_are_the_fixed_test_set() {
    let d = default_scenes();
    assert_eq!(d.len(), 6);
    let ids: Vec<&str> = d.iter().map(|s| s.id.as_str()).collect();
    assert_eq!(
        ids,
        [
            "synthetic-signalised-0",
            "synthetic-signalised-1",
            "synthetic-unsignalised-0",
            "synthetic-unsignalised-1",
            "synthetic-merge-0",
            "synthetic-merge-1"
        ]
    );
    for (k, scene) in d.iter().enumerate() {
        scene.validate().expect("default scenes validate");
        let layout = Layout::ALL[k / 2];
        let config = GeneratorConfig { layout: Some(layout), ..GeneratorConfig::default() };
        let mut again = generate(&config, 0, Split::Test, (k % 2) as u64);
        again.id = scene.id.clone();
        assert_eq!(&again, scene);
        assert_eq!(scene.metadata.split.as_deref(), Some("test"));
        assert!(collisions(scene).is_empty());
    }
}

#[test]
fn a_config_the_generator_cannot_meet_is_an_error() {
    let config = GeneratorConfig { min_agents: 39, max_agents: 40, max_attempts: 2, ..GeneratorConfig::default() };
    let outcome = try_generate(&config, 0, Split::Train, 2);
    match outcome {
        Ok(scene) => assert!(scene.agents.len() >= 39),
        Err(e) => assert!(e.to_string().contains("attempts"), "{e}"),
    }
    let small = GeneratorConfig { min_agents: 4, max_agents: 15, ..GeneratorConfig::default() };
    for index in 0..3 {
        let s = generate(&small, 0, Split::Train, index);
        assert!((4..=15).contains(&s.agents.len()), "{} agents", s.agents.len());
    }
}
