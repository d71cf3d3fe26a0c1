//! `eval --counterfactuals` on hand-made predictions ([`CounterfactualScorer`]): a "model" that
//! predicts the re-run exactly, one that ignores the intervention, and constant velocity, on
//! factual synthetic scenes and their re-runs with the AV stopped or yielding.

use data::synthetic::counterfactual::{Intervention, counterfactual};
use data::synthetic::{GeneratorConfig, Split, generate};
use model::input::features::{FeatureConfig, scene_features};
use model::input::masks::TaskMask;
use model::nn::loss::LossFormulation;
use model::output::forecast::{AgentForecast, AgentTruth, Forecast};
use scene::Scene;
use training::counterfactual::{Conditioning, CounterfactualPair, CounterfactualScorer, PairError, pair_up};
use training::evaluate::Prediction;

/// Factual scenes with re-runs of the AV stopping, yielding and going first (where they apply).
fn scenes() -> Vec<Scene> {
    let mut out = Vec::new();
    for index in 0..6 {
        let factual = generate(&GeneratorConfig::default(), 9, Split::Test, index);
        let av = factual.av.unwrap();
        for intervention in [Intervention::Stop, Intervention::Yield, Intervention::GoFirst] {
            if let Ok(cf) = counterfactual(&factual, av, &intervention) {
                out.push(cf.scene);
            }
        }
        out.push(factual);
    }
    out
}

/// One future per scored agent, the positions of `truth_of(agent)` (its truth in `scene`'s
/// frame), probability 1, in both views.
fn predict_as(scene: &Scene, agent: usize, truth_of: &dyn Fn(usize) -> AgentTruth) -> Prediction {
    let mask = TaskMask::conditional(scene, &[agent]);
    let features = scene_features(scene, &mask, &FeatureConfig::new(8)).expect("features");
    let scored: Vec<usize> = scene.to_predict.iter().copied().filter(|&a| a != agent).collect();
    let truths: Vec<AgentTruth> = scored.iter().map(|&a| AgentTruth::from_scene(scene, a, &features.frame)).collect();
    let agents: Vec<AgentForecast> = scored
        .iter()
        .map(|&a| {
            let t = truth_of(a);
            AgentForecast::certain(a, t.positions, t.headings)
        })
        .collect();
    Prediction::certain(scene.id.clone(), features, agents, truths)
}

fn truth(scene: &Scene, a: usize) -> AgentTruth {
    let mask = TaskMask::conditional(scene, &[scene.av.unwrap()]);
    let frame = scene_features(scene, &mask, &FeatureConfig::new(8)).unwrap().frame;
    AgentTruth::from_scene(scene, a, &frame)
}

/// Agent `a` of `to` in `from` (matched by id).
fn same(from: &Scene, to: &Scene, a: usize) -> usize {
    to.agents.iter().position(|x| x.id == from.agents[a].id).unwrap()
}

/// Scores single-future predictions of every pair: the factual scene's agent `a` predicted as
/// `factual(pair, a)`, the counterfactual scene's as `counterfactual(pair, a)` (truths in the
/// factual scene's frame, which both scenes share).
fn score_as(
    pairs: &[CounterfactualPair],
    factual: &dyn Fn(&CounterfactualPair, usize) -> AgentTruth,
    counterfactual: &dyn Fn(&CounterfactualPair, usize) -> AgentTruth,
) -> training::counterfactual::CounterfactualReport {
    let mut scorer = CounterfactualScorer::new(LossFormulation::Joint, Conditioning::Future);
    for p in pairs {
        let f = predict_as(&p.factual, p.factual_agent, &|a| factual(p, a));
        let cf = predict_as(&p.counterfactual, p.counterfactual_agent, &|a| counterfactual(p, a));
        scorer.add(p, &f, &cf);
    }
    scorer.finish()
}

/// The factual truth of the counterfactual scene's agent `a` (matched by id).
fn factual_truth(p: &CounterfactualPair, a: usize) -> AgentTruth {
    truth(&p.factual, same(&p.counterfactual, &p.factual, a))
}

fn score(pairs: &[CounterfactualPair], ignores: bool) -> training::counterfactual::CounterfactualReport {
    if ignores {
        // Its counterfactual futures are its factual ones.
        score_as(pairs, &|p, a| truth(&p.factual, a), &factual_truth)
    } else {
        score_as(pairs, &|p, a| truth(&p.factual, a), &|p, a| truth(&p.counterfactual, a))
    }
}

#[test]
fn a_model_that_predicts_the_rerun_scores_perfectly() {
    let pairs = pair_up(&scenes()).unwrap();
    assert!(pairs.len() >= 10, "{} pairs", pairs.len());
    let r = score(&pairs, false);
    assert!(r.model.reacting_agents >= 5, "{:?}", r.model);
    assert_eq!(r.model.min_ade, Some(0.0));
    assert_eq!(r.model.min_fde, Some(0.0));
    assert!(r.model.reaction_error_m.unwrap() < 1e-5, "{:?}", r.model);
    assert!(r.model.no_reaction_error_m.unwrap() > 1.0, "{:?}", r.model);
    // Its predicted change is the true change.
    assert!((r.model.predicted_change_m.unwrap() - r.model.no_reaction_error_m.unwrap()).abs() < 1e-5);
    assert!((r.model.reaction_gain.unwrap() - 1.0).abs() < 1e-9, "{:?}", r.model);
    // The agents that do not react are counted apart; their predicted change is their truth's,
    // at most the threshold and above zero (someone drifts a little).
    let still = r.model.still_change_m.unwrap();
    assert!(r.model.still_agents >= 5 && still > 0.0 && still <= 2.0, "{:?}", r.model);
    // … and the pooled reaction error over everyone is zero too, against a no-reaction error
    // between the still agents' and the reacting agents'.
    assert!(r.model.still_error_m.unwrap() < 1e-5, "{:?}", r.model);
    assert!(r.model.all_reaction_error_m.unwrap() < 1e-5, "{:?}", r.model);
    let all_none = r.model.all_no_reaction_error_m.unwrap();
    assert!(all_none > still && all_none < r.model.no_reaction_error_m.unwrap(), "{:?}", r.model);
    // It tells who reacts without fail: every reacting agent moves more than every still one.
    assert_eq!(r.model.who_reacts_auc, Some(1.0), "{:?}", r.model);
    assert_eq!(r.model.reacting_detected, Some(1.0), "{:?}", r.model);
    assert_eq!(r.model.still_false_alarms, Some(0.0), "{:?}", r.model);
    assert!(r.model.order_pairs >= 3, "{:?}", r.model);
    assert_eq!(r.model.order_accuracy, Some(1.0));
    assert!(r.model.order_flip_pairs >= 1 && r.model.order_flip_pairs < r.model.order_pairs, "{:?}", r.model);
    assert_eq!(r.model.order_flip_accuracy, Some(1.0));
    assert_eq!(r.model.horizon_s, 8.0);
    // Constant velocity cannot react: its reaction error is the no-reaction error.
    let cv = &r.constant_velocity;
    assert_eq!(cv.reacting_agents, r.model.reacting_agents);
    assert!((cv.reaction_error_m.unwrap() - cv.no_reaction_error_m.unwrap()).abs() < 1e-9, "{cv:?}");
    assert!(cv.min_ade.unwrap() > 0.5);
    let stops = &r.by_intervention["stop"];
    assert!(stops.pairs >= 5 && stops.reacting_agents >= 1, "{stops:?}");
}

/// `a`'s and `b`'s single futures as two futures of one prediction, with joint probabilities
/// `joint` (each agent's marginal probabilities the same).
fn two_futures(a: Prediction, b: Prediction, joint: [f32; 2]) -> Prediction {
    let merge = |x: &Forecast, y: &Forecast, with_joint: bool| Forecast {
        agents: x
            .agents
            .iter()
            .zip(&y.agents)
            .map(|(x, y)| AgentForecast {
                agent: x.agent,
                positions: vec![x.positions[0].clone(), y.positions[0].clone()],
                headings: vec![x.headings[0].clone(), y.headings[0].clone()],
                scales: vec![x.scales[0].clone(), y.scales[0].clone()],
                probabilities: joint.to_vec(),
            })
            .collect(),
        joint: with_joint.then(|| joint.to_vec()),
    };
    Prediction { joint: merge(&a.joint, &b.joint, true), marginal: merge(&a.marginal, &b.marginal, false), ..a }
}

#[test]
fn the_change_is_read_from_the_most_likely_future_the_same_future_and_the_best_one() {
    // The factual prediction: the factual truth twice, the first most likely. The counterfactual
    // one: the factual truth, then the re-run, the re-run most likely. Its most likely future
    // switches to the re-run (exact change); future 0 in both does not move (no reaction); the
    // best index is 1 (exact).
    let pairs = pair_up(&scenes()).unwrap();
    let mut scorer = CounterfactualScorer::new(LossFormulation::Joint, Conditioning::Future);
    for p in &pairs {
        let (f, cf) = (&p.factual, &p.counterfactual);
        let stays = predict_as(f, p.factual_agent, &|a| truth(f, a));
        let factual = two_futures(stays.clone(), stays, [0.6, 0.4]);
        let stays = predict_as(cf, p.counterfactual_agent, &|a| truth(f, same(cf, f, a)));
        let reacts = predict_as(cf, p.counterfactual_agent, &|a| truth(cf, a));
        scorer.add(p, &factual, &two_futures(stays, reacts, [0.4, 0.6]));
    }
    let m = scorer.finish().model;
    let none = m.no_reaction_error_m.unwrap();
    assert!(none > 1.0, "{m:?}");
    assert!(m.reaction_error_m.unwrap() < 1e-5, "{m:?}");
    assert!((m.reaction_error_same_future_m.unwrap() - none).abs() < 1e-5, "{m:?}");
    assert!(m.reaction_error_best_future_m.unwrap() < 1e-5, "{m:?}");
}

#[test]
fn a_model_that_ignores_the_intervention_scores_like_no_reaction() {
    let pairs = pair_up(&scenes()).unwrap();
    let r = score(&pairs, true);
    let (e, none) = (r.model.reaction_error_m.unwrap(), r.model.no_reaction_error_m.unwrap());
    assert!((e - none).abs() < 1e-6, "{e} vs {none}");
    assert!(r.model.predicted_change_m.unwrap() < 1e-6, "it predicts no change: {:?}", r.model);
    assert!(r.model.reaction_gain.unwrap().abs() < 1e-9, "{:?}", r.model);
    assert!(r.model.still_change_m.unwrap() < 1e-6, "nor for the others: {:?}", r.model);
    // Its error on the others is their true change, and so is the pooled error over everyone.
    let truth_still = r.model.still_error_m.unwrap();
    assert!(truth_still > 0.0 && truth_still <= 2.0, "{:?}", r.model);
    let (all, all_none) = (r.model.all_reaction_error_m.unwrap(), r.model.all_no_reaction_error_m.unwrap());
    assert!((all - all_none).abs() < 1e-6 && all < none, "{:?}", r.model);
    // Moving nobody, it cannot tell who reacts: chance, nobody detected, no false alarm.
    assert_eq!(r.model.who_reacts_auc, Some(0.5), "{:?}", r.model);
    assert_eq!(r.model.reacting_detected, Some(0.0), "{:?}", r.model);
    assert_eq!(r.model.still_false_alarms, Some(0.0), "{:?}", r.model);
    assert!(r.model.min_ade.unwrap() > 0.5, "{:?}", r.model);
    // Whoever went first in the factual future is predicted to go first again: wrong where the
    // intervention changed the order.
    assert!(r.model.order_accuracy.unwrap() < 1.0, "{:?}", r.model);
    // … and it is wrong on the pairs whose order the intervention changed, far more often than on
    // all pairs.
    let flips = r.model.order_flip_accuracy.unwrap();
    assert!(flips < 0.5 && flips < r.model.order_accuracy.unwrap(), "{:?}", r.model);
}

#[test]
fn scenes_without_their_factual_scene_are_refused() {
    let all = scenes();
    let only_cf: Vec<Scene> =
        all.iter().filter(|s| s.metadata.extra.contains_key("counterfactual_of")).cloned().collect();
    let e = pair_up(&only_cf).unwrap_err();
    assert!(matches!(e, PairError::MissingFactual { .. }), "{e}");
    let only_factual: Vec<Scene> =
        all.into_iter().filter(|s| !s.metadata.extra.contains_key("counterfactual_of")).collect();
    let e = pair_up(&only_factual).unwrap_err();
    assert!(e.to_string().contains("generate --counterfactuals"), "{e}");
}

#[test]
fn a_model_that_moves_everyone_alike_cannot_tell_who_reacts() {
    // Its factual futures are the truth rounded to whole metres (so that the change below is
    // exact in f32), its counterfactual ones those moved 3 m sideways, for every agent: each
    // predicted change is 3 m, above the threshold for the reacting and the still agents alike.
    let rounded = |mut t: AgentTruth, dy: f32| {
        t.positions.iter_mut().for_each(|q| (q[0], q[1]) = (q[0].round(), q[1].round() + dy));
        t
    };
    let m = score_as(&pair_up(&scenes()).unwrap(), &|p, a| rounded(truth(&p.factual, a), 0.0), &|p, a| {
        rounded(factual_truth(p, a), 3.0)
    })
    .model;
    assert!(m.reacting_agents >= 5 && m.still_agents >= 5, "{m:?}");
    assert!((m.still_change_m.unwrap() - 3.0).abs() < 1e-5, "{m:?}");
    assert_eq!(m.who_reacts_auc, Some(0.5), "{m:?}");
    assert_eq!(m.reacting_detected, Some(1.0), "{m:?}");
    assert_eq!(m.still_false_alarms, Some(1.0), "{m:?}");
}

#[test]
fn the_reaction_gain_is_the_share_of_the_true_change_predicted() {
    // The counterfactual futures move half way from the factual truth to the re-run: the gain
    // is one half, and the reaction error half the no-reaction error.
    let half = |p: &CounterfactualPair, a: usize| {
        let mut t = truth(&p.counterfactual, a);
        for (q, w) in t.positions.iter_mut().zip(&factual_truth(p, a).positions) {
            (q[0], q[1]) = ((q[0] + w[0]) / 2.0, (q[1] + w[1]) / 2.0);
        }
        t
    };
    let m = score_as(&pair_up(&scenes()).unwrap(), &|p, a| truth(&p.factual, a), &half).model;
    assert!((m.reaction_gain.unwrap() - 0.5).abs() < 1e-4, "{m:?}");
    assert!((m.reaction_error_m.unwrap() - 0.5 * m.no_reaction_error_m.unwrap()).abs() < 1e-4, "{m:?}");
}
