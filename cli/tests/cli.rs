//! The `scene-transformer` binary: generate, inspect, and the shipped default scenes.

use scene::Scene;
use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_scene-transformer"))
}

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cli-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `train` on two synthetic training scenes, a batch of one, MP only, into the run directory `run`
/// (the data and run a test needs beyond that in `extra`).
fn train_synthetic(run_dir: &Path, steps: usize, extra: &[&str]) -> (bool, String, String) {
    let mut cmd = bin();
    cmd.arg("train").args(["--steps", &steps.to_string(), "--batch-size", "1", "--train-synthetic", "2"]);
    run(cmd.args(["--tasks", "mp"]).arg("--run").arg(run_dir).args(extra))
}

fn run(cmd: &mut Command) -> (bool, String, String) {
    let out = cmd.output().expect("the binary runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn static_scenes() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../static/scenes")
}

#[test]
fn static_scenes_are_exactly_what_the_generator_makes() {
    // Guards cross-platform determinism: CI regenerates and compares bytes with the committed files.
    let dir = temp_dir("defaults");
    let (ok, _, err) = run(bin().args(["generate", "--defaults", "--out"]).arg(&dir));
    assert!(ok, "{err}");
    let committed = std::fs::read_dir(static_scenes()).unwrap().count();
    let generated = std::fs::read_dir(&dir).unwrap().count();
    assert_eq!(committed, generated, "static/scenes holds other files than the generator writes");
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap();
        let shipped = std::fs::read(static_scenes().join(name))
            .unwrap_or_else(|_| panic!("static/scenes/{} is missing", name.to_string_lossy()));
        assert!(
            shipped == std::fs::read(&path).unwrap(),
            "static/scenes/{} differs from the generator's output; regenerate with \
             `cargo run -p cli -- generate --defaults --out static/scenes`",
            name.to_string_lossy()
        );
    }
}

#[test]
fn generate_writes_valid_deterministic_scenes_and_an_index() {
    let a = temp_dir("gen-a");
    let b = temp_dir("gen-b");
    for dir in [&a, &b] {
        let (ok, _, err) =
            run(bin().args(["generate", "--seed", "7", "--count", "4", "--split", "val", "--out"]).arg(dir));
        assert!(ok, "{err}");
    }
    let index: serde_json::Value = serde_json::from_slice(&std::fs::read(a.join("index.json")).unwrap()).unwrap();
    let listed = index["scenes"].as_array().unwrap();
    assert_eq!(listed.len(), 4);
    for item in listed {
        let id = item["id"].as_str().unwrap();
        let bytes = std::fs::read(a.join(format!("{id}.scene"))).unwrap();
        let scene = Scene::from_binary(&bytes).expect("generated scenes validate");
        assert_eq!(scene.metadata.split.as_deref(), Some("val"));
        assert_eq!(bytes, std::fs::read(b.join(format!("{id}.scene"))).unwrap(), "same seed, same bytes");
    }
}

#[test]
fn generate_stats_reports_a_collision_free_ground_truth() {
    let (ok, out, err) = run(bin().args(["generate", "--seed", "3", "--count", "12", "--stats", "--json"]));
    assert!(ok, "{err}");
    let stats: serde_json::Value = serde_json::from_str(&out).expect("stats are JSON");
    assert_eq!(stats["collisions"], 0, "{stats}");
    assert_eq!(stats["scenes"], 12, "{stats}");
}

#[test]
fn generate_writes_counterfactuals_beside_their_scenes() {
    let a = temp_dir("cf-a");
    let b = temp_dir("cf-b");
    for dir in [&a, &b] {
        let (ok, _, err) = run(bin()
            .args(["generate", "--seed", "4", "--count", "3", "--split", "test", "--counterfactuals", "2", "--out"])
            .arg(dir));
        assert!(ok, "{err}");
    }
    let index: serde_json::Value = serde_json::from_slice(&std::fs::read(a.join("index.json")).unwrap()).unwrap();
    let ids: Vec<&str> = index["scenes"].as_array().unwrap().iter().map(|s| s["id"].as_str().unwrap()).collect();
    assert_eq!(ids.len(), 3 + 3 * 2, "{ids:?}");
    let mut counterfactuals = 0;
    for id in &ids {
        let bytes = std::fs::read(a.join(format!("{id}.scene"))).unwrap();
        assert_eq!(bytes, std::fs::read(b.join(format!("{id}.scene"))).unwrap(), "{id}: same seed, same bytes");
        let scene = Scene::from_binary(&bytes).expect("counterfactual scenes validate");
        if let Some(of) = scene.metadata.extra.get("counterfactual_of") {
            counterfactuals += 1;
            assert!(ids.contains(&of.as_str()), "{id}: its factual scene {of} is written beside it");
            let factual = Scene::from_binary(&std::fs::read(a.join(format!("{of}.scene"))).unwrap()).unwrap();
            let c = scene.timing.current_step;
            let av = &factual.agents[factual.av.unwrap()];
            let same = scene.agents.iter().find(|x| x.id == av.id).unwrap();
            assert_eq!(same.track.x[..=c], av.track.x[..=c], "{id}: the same past");
            assert_eq!(scene.metadata.extra["intervened_agent"], av.id);
            assert!(id.ends_with(&format!("-cf-{}", scene.metadata.extra["intervention"])), "{id}");
        }
    }
    assert_eq!(counterfactuals, 6);

    let (ok, out, err) = run(bin().args([
        "generate",
        "--seed",
        "4",
        "--count",
        "6",
        "--split",
        "test",
        "--counterfactuals",
        "2",
        "--stats",
        "--json",
    ]));
    assert!(ok, "{err}");
    let stats: serde_json::Value = serde_json::from_str(&out).expect("stats are JSON");
    assert_eq!(stats["counterfactual"]["counterfactuals"], 12, "{stats}");
    assert_eq!(stats["counterfactual"]["collisions_among_others"], 0, "{stats}");
    assert!(stats["counterfactual"]["reacting_share"].as_f64().unwrap() >= 0.5, "{stats}");
    assert_eq!(stats["factual"]["scenes"], 6, "{stats}");
    let (ok, _, err) = run(bin().args(["generate", "--count", "1", "--stats", "--counterfactuals", "0"]));
    assert!(!ok && err.contains("--counterfactuals 0"), "{err}");
}

#[test]
fn eval_scores_counterfactuals_and_finding_5() {
    let dir = temp_dir("cf-eval");
    let (ok, _, err) = run(bin()
        .args(["generate", "--seed", "11", "--count", "2", "--split", "test", "--counterfactuals", "2", "--out"])
        .arg(&dir));
    assert!(ok, "{err}");
    let weights = Path::new(env!("CARGO_MANIFEST_DIR")).join("../static/models/joint.stw");
    let (ok, out, err) =
        run(bin().arg("eval").arg("--weights").arg(&weights).arg("--counterfactuals").arg(&dir).arg("--json"));
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("JSON");
    let cf = &v["counterfactual"];
    assert_eq!(cf["pairs"], 4, "{v}");
    for key in ["reacting_agents", "min_ade", "min_fde", "reaction_error_m", "no_reaction_error_m", "order_accuracy"] {
        assert!(cf.get(key).is_some(), "no counterfactual.{key}: {v}");
    }
    assert!(cf["reacting_agents"].as_u64().unwrap() > 0, "{v}");
    let cv = &cf["constant_velocity"];
    assert_eq!(cv["reaction_error_m"], cv["no_reaction_error_m"], "constant velocity cannot react: {v}");
    assert!(cf["by_intervention"].as_object().is_some_and(|m| !m.is_empty()), "{v}");
    assert_eq!(cf["conditioning"], "future", "{v}");
    // The same pairs with only the intervened agent's goal shown (the app's star): another input,
    // so other predictions, the same pairs and reacting agents.
    let (ok, out, err) =
        run(bin().arg("eval").arg("--weights").arg(&weights).arg("--counterfactuals").arg(&dir).args([
            "--conditioning",
            "goal",
            "--json",
        ]));
    assert!(ok, "{err}");
    let goal: serde_json::Value = serde_json::from_str(&out).expect("JSON");
    let g = &goal["counterfactual"];
    assert_eq!(g["conditioning"], "goal", "{goal}");
    assert_eq!((&g["pairs"], &g["reacting_agents"]), (&cf["pairs"], &cf["reacting_agents"]), "{goal}");
    assert_eq!(g["no_reaction_error_m"], cf["no_reaction_error_m"], "{goal}");
    assert_ne!(g["reaction_error_m"], cf["reaction_error_m"], "a goal is not a future: {goal}");
    let (ok, _, err) = run(bin().arg("eval").arg("--weights").arg(&weights).args(["--conditioning", "goal"]));
    assert!(!ok && err.contains("--counterfactuals"), "--conditioning alone: {err}");
    // Finding 5 as numbers on ordinary scenes.
    let (ok, out, err) = run(bin().arg("eval").arg("--weights").arg(&weights).args(["--synthetic", "2", "--json"]));
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("JSON");
    assert!(v["findings"]["cmp_others_min_ade"].as_f64().is_some(), "{v}");
    assert!(v["findings"]["mp_others_min_ade"].as_f64().is_some(), "{v}");
    // … split by which others the simulator's re-runs of the AV move: the two groups are all the
    // others, their agent-weighted MP minADE the whole one's.
    let split = &v["findings"]["cmp_by_av_dependence"];
    assert_eq!(split["scenes"], 2, "{v}");
    let others = v["findings"]["mp_others_min_ade"].as_f64().unwrap();
    let (d, i) = (&split["dependent"], &split["independent"]);
    let (nd, ni) = (d["agents"].as_f64().unwrap(), i["agents"].as_f64().unwrap());
    let group = |g: &serde_json::Value| g["mp_min_ade"].as_f64().unwrap_or(0.0);
    let weighted = (nd * group(d) + ni * group(i)) / (nd + ni);
    assert!((weighted - others).abs() < 1e-6, "{weighted} against {others}: {v}");
    // The AV's path to its goal: the most likely future's, the anchors', and the best future's,
    // never farther than the most likely one (it is one of the futures).
    let path = &v["findings"]["gcp_av_path_m"];
    let (likely, best) = (path["model_m"].as_f64().expect("scored"), path["best_future_m"].as_f64().expect("scored"));
    assert!(path["anchors_alone_m"].as_f64().is_some(), "{v}");
    assert!(best <= likely + 1e-9, "best future {best} farther than the most likely {likely}: {v}");
    // A directory with no counterfactuals says how to make them.
    let plain = temp_dir("cf-eval-plain");
    let (ok, _, err) = run(bin().args(["generate", "--seed", "11", "--count", "1", "--out"]).arg(&plain));
    assert!(ok, "{err}");
    let (ok, _, err) = run(bin().arg("eval").arg("--weights").arg(&weights).arg("--counterfactuals").arg(&plain));
    assert!(!ok && err.contains("generate --counterfactuals"), "{err}");
}

/// `eval --anchors-alone`: the learned offsets removed, so a minimum over futures is the anchors'
/// whatever the weights — the joint and the marginal model (same anchors, other weights) score
/// the same minADE and minFDE, and their models do not.
#[test]
fn eval_anchors_alone_scores_the_anchors_whatever_the_weights() {
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("../static/models");
    let eval = |name: &str, alone: bool| {
        let mut cmd = bin();
        cmd.arg("eval").arg("--weights").arg(models.join(format!("{name}.stw"))).args(["--synthetic", "3", "--json"]);
        if alone {
            cmd.arg("--anchors-alone");
        }
        let (ok, out, err) = run(&mut cmd);
        assert!(ok, "{err}");
        serde_json::from_str::<serde_json::Value>(&out).expect("JSON")
    };
    let pooled = |v: &serde_json::Value, metric: &str| -> Vec<f64> {
        let rows = v["model"]["marginal"].as_array().expect("marginal rows");
        rows.iter().filter(|r| r["kind"] == "all").map(|r| r[metric].as_f64().expect("scored")).collect()
    };
    let (joint, marginal) = (eval("joint", true), eval("marginal", true));
    assert_eq!(joint["anchors_alone"], true, "{joint}");
    for metric in ["minADE", "minFDE"] {
        let (j, m) = (pooled(&joint, metric), pooled(&marginal, metric));
        assert!(!j.is_empty(), "{joint}");
        for (a, b) in j.iter().zip(&m) {
            assert!((a - b).abs() < 1e-4, "anchors alone {metric}: joint {j:?}, marginal {m:?}");
        }
    }
    let (trained_joint, trained_marginal) = (eval("joint", false), eval("marginal", false));
    assert!(trained_joint.get("anchors_alone").is_none(), "{trained_joint}");
    let (j, m) = (pooled(&trained_joint, "minADE"), pooled(&trained_marginal, "minADE"));
    assert!(j.iter().zip(&m).any(|(a, b)| (a - b).abs() > 1e-3), "the trained models differ: {j:?} {m:?}");
    assert!(pooled(&joint, "minADE").iter().zip(&j).any(|(a, b)| (a - b).abs() > 1e-3), "offsets removed");
}

/// `train --anchor-turns N --anchor-turn-rate R` writes the fan into the model's configuration
/// (so `eval` and the app build the same anchors); a fan of one path, a non-positive rate and
/// more turn rates than futures are refused by name, and either flag alone by clap.
#[test]
fn train_writes_a_fan_of_turning_anchors_into_the_model() {
    let dir = temp_dir("fan");
    let export = dir.to_str().expect("a UTF-8 temporary directory");
    let train = |extra: &[&str]| {
        let args = [&["--val-synthetic", "1", "--futures", "6", "--id", "fan", "--export", export], extra].concat();
        train_synthetic(&dir.join("run"), 1, &args)
    };
    let (ok, _, err) = train(&["--anchor-turns", "3", "--anchor-turn-rate", "0.2"]);
    assert!(ok, "{err}");
    let card: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("fan.card.json")).expect("card")).expect("JSON");
    let input = &card["config"]["input"];
    assert_eq!(
        (input["anchor_turns"].as_u64(), input["anchor_turn_rate_max"].as_f64()),
        (Some(3), Some(0.2)),
        "{card}"
    );
    for (extra, named) in [
        (["--anchor-turns", "1", "--anchor-turn-rate", "0.2"], "--anchor-turns must be at least 2"),
        (["--anchor-turns", "3", "--anchor-turn-rate", "0"], "--anchor-turn-rate must be a positive"),
        (["--anchor-turns", "7", "--anchor-turn-rate", "0.2"], "needs at least as many futures"),
    ] {
        let (ok, _, err) = train(&extra);
        assert!(!ok && err.contains(named), "{extra:?}: {err}");
    }
    let (ok, _, err) = train(&["--anchor-turns", "3"]);
    assert!(!ok && err.contains("--anchor-turn-rate"), "{err}");
}

/// `train --max-rotation` sets the augmentation's largest rotation in the run's configuration;
/// one outside [0, π] is refused by name.
#[test]
fn train_takes_the_largest_rotation_of_the_augmentation() {
    let dir = temp_dir("rotation");
    let train = |extra: &[&str]| train_synthetic(&dir.join("run"), 1, &[&["--val-synthetic", "1"], extra].concat());
    let (ok, _, err) = train(&["--max-rotation", "3.1"]);
    assert!(ok, "{err}");
    let config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("run/training.json")).expect("training.json"))
            .expect("JSON");
    assert_eq!(config["max_rotation"].as_f64(), Some(3.1), "{config}");
    for bad in ["--max-rotation=4", "--max-rotation=-0.1"] {
        let (ok, _, err) = train(&[bad]);
        assert!(!ok && err.contains("--max-rotation must lie in [0, π]"), "{bad}: {err}");
    }
}

/// `train --keep-best METRIC` exports the weights of the run's best validation (its card says which
/// step and holds that validation's figures, its run keeps them in checkpoints/best), validated
/// at the horizons `--val-horizons` names; a metric that is not one, a run without validation
/// scenes and a horizon that is not a positive time are refused by name.
#[test]
fn train_keeps_and_exports_the_best_validated_weights() {
    let dir = temp_dir("best");
    let export = dir.to_str().expect("a UTF-8 temporary directory");
    let args = ["--val-synthetic", "1", "--validate-every", "1", "--lr", "0.05", "--id", "best", "--export", export];
    let kept = ["--keep-best", "minADE", "--val-horizons", "4.8"];
    let (ok, _, err) = train_synthetic(&dir.join("run"), 3, &[&args[..], &kept].concat());
    assert!(ok, "{err}");
    let read = |path: PathBuf| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(&path).expect("written")).expect("JSON")
    };
    let best = read(dir.join("run/checkpoints/best/best.json"));
    let step = best["step"].as_u64().expect("the best step");
    assert!((1..=3).contains(&step) && best["metric"] == "minADE@4.8s", "{best}");
    let horizons: Vec<&String> = best["metrics"].as_object().expect("figures").keys().collect();
    assert!(horizons.iter().all(|k| !k.contains('@') || k.ends_with("@4.8s")), "{horizons:?}");
    let card = read(dir.join("best.card.json"));
    let tasks = card["training"]["tasks"].as_str().expect("tasks");
    assert!(tasks.contains(&format!("the best validated weights: step {step} of 3 by minADE@4.8s")), "{tasks}");
    assert_eq!(card["validation"], best["metrics"], "the card holds the kept weights' validation");
    assert!(err.contains(&format!("the model is the best validated weights: step {step} of 3")), "{err}");
    let (ok, _, err) = train_synthetic(&dir.join("bad"), 1, &["--val-synthetic", "1", "--keep-best", "ADE"]);
    assert!(!ok && err.contains("\"ADE\" is not a validation metric"), "{err}");
    let (ok, _, err) = train_synthetic(&dir.join("none"), 1, &["--keep-best", "minADE"]);
    assert!(!ok && err.contains("--keep-best needs validation scenes"), "{err}");
    let (ok, _, err) = train_synthetic(&dir.join("late"), 1, &["--val-synthetic", "1", "--val-horizons", "3,0"]);
    assert!(!ok && err.contains("validation horizon 0 is not a positive number"), "{err}");
}

/// `widen` writes a model of twice the width and heads, with its card, that predicts what the
/// trained one predicts (Net2WiderNet); a split outside [0, 1] is refused by name.
#[test]
fn widen_doubles_the_width_and_keeps_the_predictions() {
    let dir = temp_dir("widen");
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("../static/models");
    let out = dir.join("wide.stw");
    let (ok, stdout, err) = run(bin()
        .arg("widen")
        .arg(models.join("joint.stw"))
        .arg("--out")
        .arg(&out)
        .arg("--scenes")
        .arg(static_scenes()));
    assert!(ok, "{err}");
    assert!(stdout.contains("D = 32, 4 heads") && stdout.contains("D = 64, 8 heads"), "{stdout}");
    let moved: f64 = stdout
        .split("max ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no change measured: {stdout}"));
    assert!(moved < 1e-3, "the widened model moved the predictions {moved} m: {stdout}");
    let card: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("wide.card.json")).expect("card beside")).expect("JSON");
    assert_eq!((card["id"].as_str(), card["config"]["d_model"].as_u64()), (Some("wide"), Some(64)), "{card}");
    assert_eq!(card["config"]["num_heads"].as_u64(), Some(8), "{card}");
    let (ok, _, err) =
        run(bin().arg("widen").arg(models.join("joint.stw")).arg("--out").arg(&out).args(["--split", "2"]));
    assert!(!ok && err.contains("--split"), "{err}");
}

#[test]
fn generate_without_output_or_stats_says_so() {
    let (ok, _, err) = run(bin().args(["generate", "--count", "1"]));
    assert!(!ok);
    assert!(err.contains("nothing to do"), "{err}");
    let (ok, _, err) = run(bin().args(["generate", "--split", "holdout", "--stats"]));
    assert!(!ok);
    assert!(err.contains("holdout"), "{err}");
}

#[test]
fn inspect_summarises_a_file_and_a_directory() {
    let (ok, out, err) = run(bin().arg("inspect").arg(static_scenes()));
    assert!(ok, "{err}");
    let report: serde_json::Value = serde_json::from_str(&out).unwrap();
    let files = report["files"].as_array().unwrap();
    assert!(!files.is_empty());
    assert_eq!(report["invalid"], 0);
    assert_eq!(report["scenes"].as_u64().unwrap() as usize, files.len());
    let first = &files[0]["summary"];
    for key in
        ["num_steps", "dt", "current_step", "agents_by_kind", "av", "to_predict", "polylines_by_kind", "num_signals"]
    {
        assert!(!first[key].is_null(), "inspect reports {key}: {first}");
    }
    assert_eq!(first["num_steps"], 91);
    assert_eq!(first["current_step"], 10);

    let one = files[0]["path"].as_str().unwrap();
    let (ok, out, _) = run(bin().args(["inspect", one]));
    assert!(ok);
    let single: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(single["scenes"], 1);
    assert_eq!(single["files"][0]["summary"], *first);
}

#[test]
fn inspect_lists_validation_errors_and_strict_fails() {
    let dir = temp_dir("inspect-bad");
    let mut scene =
        Scene::from_binary(&std::fs::read(static_scenes().join("synthetic-signalised-0.scene")).unwrap()).unwrap();
    scene.agents[2].track.x[5] = f64::NAN;
    scene.av = Some(scene.agents.len());
    std::fs::write(dir.join("bad.scene"), scene.to_binary()).unwrap();
    std::fs::write(dir.join("garbage.json"), "{ not json").unwrap();

    let (ok, out, _) = run(bin().arg("inspect").arg(&dir));
    assert!(ok, "without --strict inspect reports and succeeds");
    let report: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(report["invalid"], 2);
    let all = report["files"].to_string();
    assert!(all.contains("agents[2].track.x[5]: not finite"), "{all}");
    assert!(all.contains("av: agent index"), "{all}");
    assert!(all.contains("malformed"), "{all}");

    let (ok, _, _) = run(bin().arg("inspect").arg("--strict").arg(&dir));
    assert!(!ok, "--strict fails on invalid scenes");
    let (ok, _, err) = run(bin().args(["inspect", "/no/such/path"]));
    assert!(!ok);
    assert!(err.contains("/no/such/path"), "{err}");
}

#[test]
fn info_prints_the_paper_layer_table() {
    let (ok, out, err) = run(bin().args(["info", "--preset", "paper-womd", "--json"]));
    assert!(ok, "{err}");
    let report: serde_json::Value = serde_json::from_str(&out).unwrap();
    let layers = report["layers"].as_array().unwrap();
    let names: Vec<&str> = layers.iter().map(|l| l["layer"].as_str().unwrap()).collect();
    assert_eq!(names.first(), Some(&"A"));
    assert_eq!(names.last(), Some(&"Z2"));
    // Every self-attention and cross-attention layer (D … Q, U … X) is the paper's transformer layer.
    for l in layers {
        let name = l["layer"].as_str().unwrap();
        if ("D"..="Q").contains(&name) || ("U"..="X").contains(&name) {
            assert_eq!(l["params"], 789_824, "layer {name}");
        }
    }
    let total = report["total"].as_u64().unwrap() as f64;
    assert!((total - 15_296_136.0).abs() / 15_296_136.0 < 0.005, "total {total} within 0.5 % of the paper");
    let sum: u64 = layers.iter().map(|l| l["params"].as_u64().unwrap()).sum();
    assert_eq!(sum as f64, total);
}

#[test]
fn bench_times_the_forward_pass_and_a_training_step() {
    let (ok, stdout, stderr) = run(bin().args([
        "bench",
        "model",
        "--presets",
        "small",
        "--agents",
        "2",
        "--polylines",
        "3",
        "--signals",
        "1",
        "--backends",
        "flex",
        "--repeats",
        "1",
        "--train-step",
        "--json",
    ]));
    assert!(ok, "{stderr}");
    let report: serde_json::Value = serde_json::from_str(&stdout).expect("bench --json prints JSON");
    let rows = report["rows"].as_array().expect("rows");
    let modes = |mode: &str| rows.iter().filter(|r| r["mode"] == mode).count();
    // The small preset runs at 91 steps and at its stride's 19; the training step only at 91.
    assert_eq!(modes("forward"), 2, "{stdout}");
    assert_eq!(modes("train_step"), 1, "{stdout}");
    for row in rows {
        assert_eq!(row["backend"], "flex");
        assert!(row["milliseconds"].as_f64().is_some_and(|ms| ms > 0.0), "{row}");
        assert!(row["gflop"].as_f64().is_some_and(|g| g > 0.0), "{row}");
    }
    assert!(report["references"][0]["matmul_gflops"].as_f64().is_some_and(|g| g > 0.0));
}

#[test]
fn render_writes_one_figure_per_scene_with_every_future_of_every_predicted_agent() {
    let out = temp_dir("render");
    let weights = Path::new(env!("CARGO_MANIFEST_DIR")).join("../static/models/joint.stw");
    let (ok, _, stderr) = run(bin()
        .args(["render", "--task", "gcp", "--weights"])
        .arg(&weights)
        .arg("--scenes")
        .arg(static_scenes())
        .arg("--out")
        .arg(&out));
    assert!(ok, "{stderr}");
    let scenes = std::fs::read_dir(static_scenes())
        .unwrap()
        .filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == "scene"));
    for entry in scenes {
        let scene = Scene::from_bytes(&std::fs::read(entry.unwrap().path()).unwrap()).unwrap();
        let svg = std::fs::read_to_string(out.join(format!("{}.svg", scene.id))).expect("one SVG per scene");
        assert!(svg.starts_with("<svg"), "{}", scene.id);
        // Each of the six futures: one line per predicted agent, and its swatch in the legend.
        for colour in ["#00D5FF", "#FF7AD9", "#B6F23A", "#FF9D2E", "#A78BFF", "#4DFFC3"] {
            let drawn = svg.matches(&format!("stroke=\"{colour}\"")).count();
            assert_eq!(drawn, scene.to_predict.len() + 1, "{}: future {colour}", scene.id);
        }
        assert!(
            svg.contains("joint scores") && svg.contains("future 5: ") && svg.contains(" m\n</text>"),
            "{}",
            scene.id
        );
    }
    let (ok, _, stderr) = run(bin()
        .args(["render", "--goal", "3", "--task", "gcp", "--weights"])
        .arg(&weights)
        .arg("--scenes")
        .arg(static_scenes())
        .arg("--out")
        .arg(&out));
    assert!(!ok && stderr.contains("expected two numbers x,y"), "{stderr}");
    std::fs::remove_dir_all(&out).ok();
}
