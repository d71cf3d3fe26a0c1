//! The forward pass's outputs stay what they were before the speed work (issue 16: the static
//! road graph's keys and values projected once per polyline, the decoder's layer T multiplied
//! once for all futures): the shipped joint model (the small preset) on two default scenes under
//! MP and CMP, against `model/tests/fixtures/reference_outputs.bin` (little-endian `f32`s), recorded with the
//! implementation before those changes (commit 324d6af; `RECORD_REFERENCE=1 cargo test -p model
//! --test reference_outputs` writes it), and recorded there again with the fix of issue 18's leak
//! applied (`model/src/input/frame.rs`: agents seen only after the current step no longer rank by
//! their future positions under the agent cap), which changes which agents these scenes keep.
//! Recorded again for each joint model shipped since (2026-12-20 three times, 2026-12-24: new weights, the
//! implementation as it was when this test last passed on the old ones). Tolerance 1e-5,
//! relative above 1.

use burn::tensor::Device;
use model::artifact::weights;
use model::input::masks::TaskMask;
use model::predict::{RawOutput, features, forward};
use scene::Scene;
use std::path::Path;

const WEIGHTS: &[u8] = include_bytes!("../../static/models/joint.stw");
const SCENES: [&[u8]; 2] = [
    include_bytes!("../../static/scenes/synthetic-signalised-0.scene"),
    include_bytes!("../../static/scenes/synthetic-merge-0.scene"),
];

fn outputs() -> Vec<(String, RawOutput)> {
    let device = Device::flex();
    let (config, net) = weights::from_bytes(WEIGHTS, &device).expect("shipped weights load");
    let mut out = Vec::new();
    for bytes in SCENES {
        let scene = config.prepare(&Scene::from_binary(bytes).expect("default scene"));
        let av = scene.agent_of_interest();
        for (task, mask) in [("mp", TaskMask::motion_prediction(&scene)), ("cmp", TaskMask::conditional(&scene, &[av]))]
        {
            let f = features(&config, &scene, &mask).expect("features");
            let raw = forward(&net, &config, std::slice::from_ref(&f), &device).expect("forward");
            out.push((format!("{}/{task}", scene.id), raw));
        }
    }
    out
}

/// Every output of every case in order, as little-endian `f32`s.
fn flatten(outputs: &[(String, RawOutput)]) -> Vec<f32> {
    let parts = outputs.iter().flat_map(|(_, r)| [&r.trajectories, &r.joint_logits, &r.marginal_logits]);
    parts.flat_map(|v| v.iter().copied()).collect()
}

#[test]
fn outputs_match_those_recorded_before_the_speed_work() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/reference_outputs.bin");
    let got = flatten(&outputs());
    if std::env::var_os("RECORD_REFERENCE").is_some() {
        let bytes: Vec<u8> = got.iter().flat_map(|v| v.to_le_bytes()).collect();
        std::fs::write(&path, bytes).expect("write the reference");
        return;
    }
    let bytes = std::fs::read(&path).expect("the recorded reference");
    let want: Vec<f32> = bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
    assert_eq!(got.len(), want.len(), "the recorded reference has another size");
    let (worst, at) = got
        .iter()
        .zip(&want)
        .map(|(g, w)| (g - w).abs() / w.abs().max(1.0))
        .enumerate()
        .fold((0.0f32, 0), |(m, i), (j, d)| if d > m { (d, j) } else { (m, i) });
    assert!(worst <= 1e-5, "outputs differ by up to {worst} (relative above 1) at value {at}");
}
