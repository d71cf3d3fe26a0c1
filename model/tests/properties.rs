//! Property tests of the whole model on scenes: permutation equivariance, padding invariance, no
//! leakage of hidden future inputs under MP, and finite outputs on degenerate scenes.

mod common;

use burn::tensor::{Device, Int, Tensor, TensorData};
use common::{all_finite, max_diff, mp_batch, property_models, scene, tiny};
use model::input::features::FeatureError;
use model::{SceneTransformer, SceneTransformerOutput};
use scene::Scene;

fn forward(model: &SceneTransformer, scenes: &[Scene], device: &Device) -> SceneTransformerOutput {
    let batch = mp_batch(&tiny(), scenes, device).expect("features of a valid scene");
    model.forward(batch.input)
}

#[test]
fn permuting_agents_permutes_outputs() {
    let d = Device::flex();
    permutation_check(&tiny().with_flat_attention(true).init(&d), &d);
    for (_, model) in property_models(&d) {
        permutation_check(&model, &d);
    }
}

fn permutation_check(model: &SceneTransformer, d: &Device) {
    let d = d.clone();
    let original = scene(4, 3, 2, (10.0, -4.0));
    // New order: scene agent perm[k] goes to slot k.
    let perm = [2usize, 0, 3, 1];
    let mut permuted = original.clone();
    permuted.agents = perm.iter().map(|&k| original.agents[k].clone()).collect();
    let slot_of = |k: usize| perm.iter().position(|&p| p == k).unwrap_or(usize::MAX);
    permuted.av = original.av.map(slot_of);
    permuted.to_predict = original.to_predict.iter().map(|&k| slot_of(k)).collect();
    let a = forward(model, &[original], &d);
    let b = forward(model, &[permuted], &d);
    let index = Tensor::<1, Int>::from_data(TensorData::new(perm.iter().map(|&p| p as i64).collect(), [4]), &d);
    let traj = max_diff(a.trajectories.select(2, index.clone()), b.trajectories);
    assert!(traj < 1e-4, "trajectories differ by {traj}");
    let marginal = max_diff(a.marginal_logits.select(2, index), b.marginal_logits);
    assert!(marginal < 1e-4, "marginal logits differ by {marginal}");
    let joint = max_diff(a.joint_logits, b.joint_logits);
    assert!(joint < 1e-4, "joint logits differ by {joint}");
}

#[test]
fn padded_agents_and_road_graph_change_no_real_output() {
    let d = Device::flex();
    for (_, model) in property_models(&d) {
        padding_check(&model, &d);
    }
}

fn padding_check(model: &SceneTransformer, d: &Device) {
    let (model, d) = (model, d.clone());
    let base = scene(3, 2, 1, (0.0, 0.0));
    let alone = forward(model, std::slice::from_ref(&base), &d);

    // An extra agent with no valid step is padded.
    let mut with_ghost = base.clone();
    let mut ghost = base.agents[1].clone();
    ghost.track = scene::Track::invalid(base.timing.num_steps);
    with_ghost.agents.push(ghost);
    let ghosted = forward(model, &[with_ghost], &d);
    let [_, f, _, t, c] = ghosted.trajectories.dims();
    let real = ghosted.trajectories.slice([0..1, 0..f, 0..3, 0..t, 0..c]);
    assert!(max_diff(alone.trajectories.clone(), real) < 1e-5);
    assert!(max_diff(alone.joint_logits.clone(), ghosted.joint_logits) < 1e-5);

    // Batched with a bigger scene, this scene is padded with agents, polylines and signals.
    let bigger = scene(6, 5, 3, (30.0, 7.0));
    let both = forward(model, &[base, bigger], &d);
    let first = both.trajectories.slice([0..1, 0..f, 0..3, 0..t, 0..c]);
    let diff = max_diff(alone.trajectories, first);
    assert!(diff < 1e-5, "batch padding changed the output by {diff}");
    let joint = both.joint_logits.slice([0..1, 0..f]);
    assert!(max_diff(alone.joint_logits, joint) < 1e-5);
    let marginal = both.marginal_logits.slice([0..1, 0..f, 0..3]);
    assert!(max_diff(alone.marginal_logits, marginal) < 1e-5);
}

#[test]
fn hidden_future_inputs_do_not_leak_under_mp() {
    let d = Device::flex();
    for (name, model) in property_models(&d) {
        leakage_check(name, &model, &d);
    }
}

fn leakage_check(name: &str, model: &SceneTransformer, d: &Device) {
    let (model, d) = (model, d.clone());
    let base = scene(3, 2, 2, (5.0, 5.0));
    let mut changed = base.clone();
    let c = base.timing.current_step;
    for agent in &mut changed.agents {
        let track = &mut agent.track;
        for s in c + 1..track.len() {
            track.x[s] += 37.0;
            track.y[s] -= 11.0;
            track.z[s] += 2.0;
            track.heading[s] += 1.3;
            track.vx[s] = -9.0;
            track.valid[s] = !track.valid[s];
        }
    }
    for signal in &mut changed.signals {
        for state in signal.states.iter_mut().skip(c + 1) {
            *state = None;
        }
    }
    let a = forward(model, &[base], &d);
    let b = forward(model, &[changed], &d);
    assert_eq!(max_diff(a.trajectories, b.trajectories), 0.0, "{name}");
    assert_eq!(max_diff(a.joint_logits, b.joint_logits), 0.0, "{name}");
    assert_eq!(max_diff(a.marginal_logits, b.marginal_logits), 0.0, "{name}");
}

/// Under an agent cap, agents seen only after the current step must not take a visible agent's
/// place, and where they will be must not decide which agents are kept: the same scene with their
/// futures moved far away gives the same outputs.
#[test]
fn agents_seen_only_in_the_future_do_not_leak_through_the_agent_cap() {
    let d = Device::flex();
    let c = common::TIMING.current_step;
    // Eight agents seen in the past, the AV and predicted agents among them; three more that
    // appear only after the current step, right at the AV, while the farthest visible agents are
    // tens of metres away.
    let mut base = scene(8, 2, 1, (0.0, 0.0));
    for (k, agent) in base.agents.iter_mut().enumerate().skip(3) {
        let track = &mut agent.track;
        for s in 0..track.len() {
            track.x[s] += 10.0 * k as f64;
        }
    }
    let mut late = scene(3, 0, 0, (0.0, 0.0)).agents;
    for (k, agent) in late.iter_mut().enumerate() {
        agent.id = format!("late{k}");
        for s in 0..=c {
            agent.track.valid[s] = false;
        }
    }
    base.agents.extend(late);
    let mut moved = base.clone();
    for agent in moved.agents.iter_mut().skip(8) {
        for s in c + 1..agent.track.len() {
            agent.track.x[s] += 500.0;
        }
    }
    let mut config = common::tiny();
    config.input.max_agents = Some(8);
    let kept = |s: &Scene| {
        let frame = model::input::frame::scene_frame(s);
        model::input::features::select_agents(s, &frame, config.input.max_agents)
    };
    assert_eq!(kept(&base), (0..8).collect::<Vec<_>>(), "the eight agents seen are kept");
    assert_eq!(kept(&moved), kept(&base));
    for (name, net) in property_models(&d) {
        let run = |s: &Scene| net.forward(mp_batch(&config, std::slice::from_ref(s), &d).expect("features").input);
        let (a, b) = (run(&base), run(&moved));
        assert_eq!(max_diff(a.trajectories, b.trajectories), 0.0, "{name}");
        assert_eq!(max_diff(a.joint_logits, b.joint_logits), 0.0, "{name}");
    }
}

fn assert_finite(scenes: &[Scene], what: &str) {
    let d = Device::flex();
    for (name, model) in property_models(&d) {
        let out = forward(&model, scenes, &d);
        assert!(all_finite(out.trajectories), "{what}, {name}: trajectories");
        assert!(all_finite(out.joint_logits), "{what}, {name}: joint logits");
        assert!(all_finite(out.marginal_logits), "{what}, {name}: marginal logits");
    }
}

#[test]
fn degenerate_scenes_give_finite_outputs() {
    assert_finite(&[scene(1, 2, 1, (0.0, 0.0))], "one agent");
    assert_finite(&[scene(3, 0, 1, (0.0, 0.0))], "no road graph");
    assert_finite(&[scene(3, 2, 0, (0.0, 0.0))], "no signals");
    assert_finite(&[scene(1, 0, 0, (0.0, 0.0))], "one agent, nothing else");
    let mut single = scene(3, 1, 1, (0.0, 0.0));
    let track = &mut single.agents[1].track;
    let steps = track.len();
    *track = scene::Track::invalid(steps);
    track.set(2, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0);
    assert_finite(&[single], "an agent with one valid step");
    let mut alone = scene(4, 2, 1, (0.0, 0.0));
    for agent in alone.agents.iter_mut().skip(1) {
        agent.track = scene::Track::invalid(steps);
    }
    assert_finite(&[alone], "all agents but the AV padded");
    assert_finite(&[scene(3, 2, 1, (1e5, -1e5))], "1e5 m from the origin");
}

#[test]
fn a_scene_without_agents_is_an_error() {
    let mut empty = scene(2, 1, 1, (0.0, 0.0));
    empty.agents.clear();
    empty.av = None;
    empty.to_predict.clear();
    let err = mp_batch(&tiny(), &[empty], &Device::flex()).err();
    assert_eq!(err, Some(FeatureError::NoAgents));
    assert!(err.map(|e| e.to_string()).unwrap_or_default().contains("no agent"));
}

#[test]
fn conditioning_and_goals_reach_the_outputs() {
    use model::input::batch::batch;
    use model::input::features::{FeatureConfig, scene_features};
    use model::input::masks::TaskMask;
    let d = Device::flex();
    let config = tiny();
    let model = config.init(&d);
    let base = scene(3, 2, 1, (0.0, 0.0));
    let mut moved = base.clone();
    let c = base.timing.current_step;
    let track = &mut moved.agents[0].track;
    for s in c + 1..track.len() {
        track.x[s] += 20.0;
    }
    let features = FeatureConfig::new(config.embedding_dim);
    let run = |scene: &Scene, mask: TaskMask| {
        let f = scene_features(scene, &mask, &features).expect("features");
        model.forward(batch(&[f], config.embedding_dim, &d).expect("batch").input).trajectories
    };
    for (name, make) in [
        ("CMP", TaskMask::conditional as fn(&Scene, &[usize]) -> TaskMask),
        ("GCP", TaskMask::goal_conditioned as fn(&Scene, &[usize]) -> TaskMask),
    ] {
        let a = run(&base, make(&base, &[0]));
        let b = run(&moved, make(&moved, &[0]));
        assert!(all_finite(a.clone()), "{name}");
        assert!(max_diff(a, b) > 1e-4, "{name}: the conditioned future did not reach the outputs");
    }
}

#[test]
fn padding_is_invisible_to_training_mode_batch_norm() {
    // On an autodiff device batch norm uses batch statistics; padded agents, polylines and
    // signals must not enter them.
    let d = Device::flex().autodiff();
    let model = tiny().init(&d);
    let base = scene(3, 2, 1, (0.0, 0.0));
    let mut padded = base.clone();
    let mut ghost = base.agents[2].clone();
    ghost.track = scene::Track::invalid(base.timing.num_steps);
    padded.agents.push(ghost);
    let mut dark = base.signals[0].clone();
    dark.states.iter_mut().for_each(|s| *s = None);
    padded.signals.push(dark);
    let a = forward(&model, &[base], &d);
    let b = forward(&model, &[padded], &d);
    let [_, f, _, t, c] = b.trajectories.dims();
    let diff = max_diff(a.trajectories, b.trajectories.slice([0..1, 0..f, 0..3, 0..t, 0..c]));
    assert!(diff < 1e-4, "padding changed training-mode outputs by {diff}");
    assert!(max_diff(a.joint_logits, b.joint_logits) < 1e-4);
}
