//! Round trips of both encodings, the binary size bound, and every rejection `validate` makes.

use scene::{
    Agent, AgentKind, DecodeError, Polyline, PolylineKind, RoadGraph, SCENE_FORMAT_VERSION, Scene, SceneMetadata,
    SceneSource, SignalState, Timing, Track, TrafficSignal,
};

/// A WOMD-sized scene: `num_agents` agents on smooth arcs over 91 steps, 2 m-spaced lane points,
/// a few invalid steps, signals that cycle. Values are exact f32-representable numbers stored in
/// f64, as WOMD's doubles are.
fn scene(num_agents: usize, num_polylines: usize) -> Scene {
    let timing = Timing::WOMD;
    let n = timing.num_steps;
    let agents = (0..num_agents)
        .map(|a| {
            let mut track = Track::invalid(n);
            let (x0, y0) = (8000.0 + 3.7 * a as f64, -2500.0 + 1.3 * (a * a % 97) as f64);
            let speed = 2.0 + (a % 13) as f64;
            let turn = 0.002 * ((a % 7) as f64 - 3.0);
            for t in 0..n {
                if (a + t) % 37 == 0 {
                    continue;
                }
                let h = 0.3 * a as f64 + turn * t as f64;
                let s = speed * 0.1 * t as f64;
                let x = (x0 + s * h.cos()) as f32 as f64;
                let y = (y0 + s * h.sin()) as f32 as f64;
                track.set(t, x, y, 12.5, h as f32, (speed * h.cos()) as f32, (speed * h.sin()) as f32);
            }
            Agent {
                id: format!("{}", 1000 + a),
                kind: AgentKind::ALL[a % 4],
                length: 4.5,
                width: 1.9,
                height: 1.6,
                track,
            }
        })
        .collect();
    let polylines = (0..num_polylines)
        .map(|p| Polyline {
            id: p as i64,
            kind: PolylineKind::ALL[p % PolylineKind::ALL.len()],
            points: (0..20)
                .map(|i| {
                    let x = (8000.0 + 2.0 * i as f64 + p as f64) as f32 as f64;
                    let y = (-2500.0 + 0.5 * p as f64 + 0.01 * (i * i) as f64) as f32 as f64;
                    [x, y, 12.0]
                })
                .collect(),
        })
        .collect();
    let signals = (0..8)
        .map(|g| TrafficSignal {
            lane_id: g,
            stop_point: [8010.0, -2490.0 + g as f64, 12.0],
            states: (0..n)
                .map(|t| if t == 0 { None } else { Some(SignalState::ALL[(t / 30 + g as usize) % 9]) })
                .collect(),
        })
        .collect();
    let mut metadata = SceneMetadata::new(SceneSource::Womd);
    metadata.map_id = Some("test-map".into());
    metadata.extra.insert("file".into(), "made-in-test".into());
    Scene {
        version: SCENE_FORMAT_VERSION,
        id: "scene-under-test".into(),
        timing,
        agents,
        av: Some(0),
        to_predict: vec![0, 1, 2],
        interacting_pair: Some([1, 2]),
        road_graph: RoadGraph { polylines },
        signals,
        metadata,
    }
}

#[test]
fn json_round_trip_is_exact() {
    let s = scene(16, 30);
    assert_eq!(Scene::from_json(&s.to_json()).unwrap(), s);
}

#[test]
fn binary_round_trip_is_exact() {
    let s = scene(16, 30);
    let back = Scene::from_binary(&s.to_binary()).unwrap();
    assert_eq!(back, s);
    // Bit-exact, NaN-free values: compare the raw bits too.
    for (a, b) in s.agents.iter().zip(&back.agents) {
        assert!(a.track.x.iter().zip(&b.track.x).all(|(p, q)| p.to_bits() == q.to_bits()));
    }
}

#[test]
fn full_precision_doubles_survive_both_encodings() {
    let mut s = scene(4, 2);
    s.agents[0].track.x[5] = std::f64::consts::PI * 1e4;
    s.agents[0].track.y[5] = -1.0 / 3.0;
    s.road_graph.polylines[1].points[3] = [1e5 + 1e-9, -7.123456789012345, 0.1];
    for t in 0..s.timing.num_steps {
        s.agents[1].track.x[t] = 90.57994511029145 + 1.4892 * t as f64 / 3.0;
    }
    assert_eq!(Scene::from_binary(&s.to_binary()).unwrap(), s);
    assert_eq!(Scene::from_json(&s.to_json()).unwrap(), s);
}

#[test]
fn from_bytes_detects_the_encoding() {
    let s = scene(3, 2);
    assert_eq!(Scene::from_bytes(&s.to_binary()).unwrap(), s);
    assert_eq!(Scene::from_bytes(s.to_json().as_bytes()).unwrap(), s);
}

#[test]
fn binary_of_a_womd_sized_scene_is_at_most_a_quarter_of_its_json() {
    let s = scene(128, 300);
    let json = s.to_json().len();
    let compact_json = serde_json::to_string(&s).unwrap().len();
    let binary = s.to_binary().len();
    println!("128 agents x 91 steps, 300 polylines: JSON {json} B (compact {compact_json} B), binary {binary} B");
    assert!(binary * 4 <= compact_json, "binary {binary} B is more than a quarter of compact JSON {compact_json} B");
}

fn problems(s: &Scene) -> Vec<String> {
    match s.validate() {
        Ok(()) => vec![],
        Err(e) => e.errors.iter().map(|e| e.to_string()).collect(),
    }
}

fn assert_rejects(s: &Scene, field: &str, words: &str) {
    let p = problems(s);
    assert!(
        p.iter().any(|m| m.starts_with(field) && m.contains(words)),
        "expected a problem at {field} mentioning {words:?}, got {p:?}"
    );
}

#[test]
fn a_good_scene_validates() {
    assert_eq!(problems(&scene(8, 4)), Vec::<String>::new());
}

#[test]
fn rejects_non_finite_values_naming_field_and_index() {
    let mut s = scene(4, 3);
    s.agents[2].track.x[17] = f64::NAN;
    assert_rejects(&s, "agents[2].track.x[17]", "not finite");
    let mut s = scene(4, 3);
    s.agents[1].track.vy[3] = f32::INFINITY;
    assert_rejects(&s, "agents[1].track.vy[3]", "not finite");
    let mut s = scene(4, 3);
    s.road_graph.polylines[2].points[4][1] = f64::NEG_INFINITY;
    assert_rejects(&s, "road_graph.polylines[2].points[4]", "not finite");
    let mut s = scene(4, 3);
    s.agents[3].width = f32::NAN;
    assert_rejects(&s, "agents[3].width", "finite");
    let mut s = scene(4, 3);
    s.timing.dt = f32::NAN;
    assert_rejects(&s, "timing.dt", "positive");
}

#[test]
fn rejects_ragged_per_step_arrays() {
    let mut s = scene(4, 3);
    s.agents[1].track.heading.pop();
    assert_rejects(&s, "agents[1].track.heading", "90 steps, timing.num_steps is 91");
    let mut s = scene(4, 3);
    s.agents[0].track.valid.push(true);
    assert_rejects(&s, "agents[0].track.valid", "92 steps");
    let mut s = scene(4, 3);
    s.signals[5].states.truncate(10);
    assert_rejects(&s, "signals[5].states", "10 steps");
}

#[test]
fn rejects_duplicate_ids() {
    let mut s = scene(4, 3);
    s.agents[3].id = s.agents[1].id.clone();
    assert_rejects(&s, "agents[3].id", "duplicate agent id");
    let mut s = scene(4, 3);
    s.road_graph.polylines[2].id = 0;
    assert_rejects(&s, "road_graph.polylines[2].id", "duplicate polyline id");
}

#[test]
fn rejects_indices_out_of_range() {
    let mut s = scene(4, 3);
    s.timing.current_step = 91;
    assert_rejects(&s, "timing.current_step", "out of range");
    let mut s = scene(4, 3);
    s.av = Some(4);
    assert_rejects(&s, "av", "agent index 4 out of range for 4 agents");
    let mut s = scene(4, 3);
    s.to_predict = vec![0, 9];
    assert_rejects(&s, "to_predict[1]", "agent index 9 out of range");
    let mut s = scene(4, 3);
    s.to_predict = vec![1, 1];
    assert_rejects(&s, "to_predict[1]", "listed twice");
    let mut s = scene(12, 3);
    s.to_predict = (0..9).collect();
    assert_rejects(&s, "to_predict", "9 agents to predict, at most 8");
    let mut s = scene(4, 3);
    s.interacting_pair = Some([0, 7]);
    assert_rejects(&s, "interacting_pair[1]", "out of range");
    let mut s = scene(4, 3);
    s.interacting_pair = Some([2, 2]);
    assert_rejects(&s, "interacting_pair", "twice");
}

#[test]
fn rejects_empty_polylines_and_empty_scenes() {
    let mut s = scene(4, 3);
    s.road_graph.polylines[1].points.clear();
    assert_rejects(&s, "road_graph.polylines[1].points", "no point");
    let mut s = scene(4, 3);
    s.agents.clear();
    s.av = None;
    s.to_predict.clear();
    s.interacting_pair = None;
    assert_rejects(&s, "agents", "no agent");
}

#[test]
fn rejects_unknown_versions() {
    let mut s = scene(2, 1);
    s.version = 99;
    assert!(matches!(Scene::from_json(&s.to_json()), Err(DecodeError::UnsupportedVersion { found: 99, .. })));
    let mut bytes = scene(2, 1).to_binary();
    bytes[4] = 99;
    assert!(matches!(Scene::from_binary(&bytes), Err(DecodeError::UnsupportedVersion { found: 99, .. })));
}

#[test]
fn decoding_rejects_invalid_scenes() {
    let mut s = scene(4, 3);
    s.agents[0].track.z[2] = f64::NAN;
    let err = Scene::from_binary(&s.to_binary()).unwrap_err();
    assert!(err.to_string().contains("agents[0].track.z[2]"), "{err}");
}

#[test]
fn truncated_or_mutated_binary_is_an_error_never_a_panic() {
    let bytes = scene(6, 5).to_binary();
    assert!(matches!(Scene::from_binary(&[]), Err(DecodeError::Truncated(_))));
    assert!(matches!(Scene::from_binary(b"JSON"), Err(DecodeError::BadMagic)));
    for cut in (0..bytes.len()).step_by(7) {
        assert!(Scene::from_binary(&bytes[..cut]).is_err(), "truncated at {cut} decoded");
    }
    // Flip every bit of the header and a spread of payload bytes; anything may come back but a panic.
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    for i in 0..2000 {
        let mut m = bytes.clone();
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let at = if i < 64 { i / 8 } else { (state as usize) % m.len() };
        m[at] ^= 1 << (state % 8);
        let _ = Scene::from_binary(&m);
    }
}

#[test]
fn malformed_json_is_an_error() {
    assert!(matches!(Scene::from_json("{\"version\": 1"), Err(DecodeError::Json(_))));
    assert!(matches!(Scene::from_bytes(&[0xff, 0xfe, 0x00]), Err(DecodeError::Corrupt(_))));
}

#[test]
fn scene_file_names() {
    use scene::is_scene_file_name;
    for name in ["a.scene", "synthetic-merge-0.scene", "x.json"] {
        assert!(is_scene_file_name(name), "{name}");
    }
    for name in ["index.json", "a.scene.tmp", "notes.txt", "scene", ".scene", "a.json.bak"] {
        assert!(!is_scene_file_name(name), "{name}");
    }
}
