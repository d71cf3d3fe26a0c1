//! A run interrupted after a checkpoint and resumed ends with the same weights as the run that was
//! never interrupted (same data order, masks, augmentation and optimiser state), and its metrics
//! log has one line per step.

use burn::tensor::Device;
use data::synthetic::Split;
use model::ModelConfig;
use model::artifact::weights::parameter_values;
use model::input::InputConfig;
use model::nn::loss::LossFormulation;
use training::trainer::Silent;
use training::{SceneSet, Tasks, TrainingConfig, train};

fn config(steps: usize) -> TrainingConfig {
    TrainingConfig::new(
        ModelConfig::new(16, 2, 8)
            .with_num_futures(2)
            .with_ff_multiplier(2)
            .with_input(InputConfig::new().with_max_agents(Some(8))),
        LossFormulation::Joint,
        Tasks::Multitask,
        steps,
    )
    .with_batch_size(2)
    .with_learning_rate(1e-3)
    .with_checkpoint_every(2)
    .with_validate_every(0)
}

/// The device's random stream is shared by every run of the process (`Device::seed`): two runs
/// at once would draw from it in turn and neither would repeat itself, so the tests take turns.
static ONE_RUN_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn tmp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("training-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn resumed_run_matches_uninterrupted_run() {
    let _turn = ONE_RUN_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let device = Device::flex();
    let scenes = SceneSet::synthetic(11, Split::Train, 0, 3).materialize().expect("scenes");
    let straight = tmp("straight");
    let whole = train(&config(4), &scenes, None, &straight, false, &device, &mut Silent).expect("train");
    let split = tmp("split");
    train(&config(2), &scenes, None, &split, false, &device, &mut Silent).expect("first half");
    // Starting over in a directory with checkpoints is refused without --resume.
    let err = train(&config(4), &scenes, None, &split, false, &device, &mut Silent).err().expect("refused");
    assert!(err.to_string().contains("--resume"), "{err}");
    // Another configuration is refused on resume.
    let other = config(4).with_learning_rate(5e-4);
    let err = train(&other, &scenes, None, &split, true, &device, &mut Silent).err().expect("refused");
    assert!(err.to_string().contains("another configuration"), "{err}");
    let resumed = train(&config(4), &scenes, None, &split, true, &device, &mut Silent).expect("resume");
    let (a, b) = (parameter_values(&whole.model), parameter_values(&resumed.model));
    assert_eq!(a.len(), b.len());
    let diff = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    assert!(diff < 1e-5, "resumed weights differ by {diff}");
    let log = std::fs::read_to_string(split.join("metrics.jsonl")).expect("log");
    let steps: Vec<u64> = log
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["kind"] == "step")
        .filter_map(|v| v["step"].as_u64())
        .collect();
    assert_eq!(steps, vec![1, 2, 3, 4]);
    for dir in [straight, split] {
        std::fs::remove_dir_all(dir).ok();
    }
}

/// With `average_from_step`, the exported model is the mean of the weights after each of those
/// steps — checked against the checkpoints' own last weights of a run stopped at every step — and
/// a run resumed in the middle of the average ends with the same mean as one never stopped.
#[test]
fn weight_average_is_the_mean_of_the_steps_and_survives_a_resume() {
    let _turn = ONE_RUN_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let device = Device::flex();
    let scenes = SceneSet::synthetic(12, Split::Train, 0, 3).materialize().expect("scenes");
    let averaged = |steps| config(steps).with_average_from_step(2).with_checkpoint_every(1);
    // Stopped and resumed at every step: each segment's last weights are the step's weights.
    let stepwise = tmp("average-stepwise");
    let mut after = Vec::new();
    for steps in 1..=4 {
        // The first segment ends before the average starts (a run that never reaches its start
        // is refused), so it has none; a resumed run may add one.
        let segment = if steps == 1 { config(1).with_checkpoint_every(1) } else { averaged(steps) };
        let outcome = train(&segment, &scenes, None, &stepwise, steps > 1, &device, &mut Silent).expect("segment");
        let weights = std::fs::read(stepwise.join(format!("checkpoints/step-{steps:06}/model.stw"))).expect("ckpt");
        let (_, last) = model::artifact::weights::from_bytes(&weights, &device).expect("weights");
        after.push(parameter_values(&last));
        if steps == 1 {
            assert!(outcome.averaged.is_none(), "nothing averaged before step 2");
            assert_eq!(parameter_values(&outcome.model), after[0], "without a mean the model is the last weights");
        } else {
            assert_eq!(outcome.averaged, Some(2..=steps));
        }
    }
    let never = config(1).with_average_from_step(2);
    let err = train(&never, &scenes, None, &tmp("average-never"), false, &device, &mut Silent).err().expect("refused");
    assert!(err.to_string().contains("weight average starts at step 2"), "{err}");
    let straight = tmp("average-straight");
    let whole = train(&averaged(4), &scenes, None, &straight, false, &device, &mut Silent).expect("train");
    assert_eq!(whole.averaged, Some(2..=4));
    let mean = parameter_values(&whole.model);
    let expected: Vec<f32> = (0..mean.len()).map(|i| (after[1][i] + after[2][i] + after[3][i]) / 3.0).collect();
    let diff = mean.iter().zip(&expected).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    assert!(diff < 1e-5, "the exported mean differs from the steps' mean by {diff}");
    let moved = after[3].iter().zip(&mean).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    assert!(moved > 1e-4, "the mean is not the last weights (they differ by {moved})");
    let resumed = tmp("average-resumed");
    train(&averaged(3), &scenes, None, &resumed, false, &device, &mut Silent).expect("first part");
    let resumed_outcome = train(&averaged(4), &scenes, None, &resumed, true, &device, &mut Silent).expect("resume");
    assert_eq!(resumed_outcome.averaged, Some(2..=4));
    let b = parameter_values(&resumed_outcome.model);
    let diff = mean.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    assert!(diff < 1e-5, "the resumed run's mean differs by {diff}");
    for dir in [stepwise, straight, resumed] {
        std::fs::remove_dir_all(dir).ok();
    }
}

/// With `keep_best`, a run exports the weights of its best validation (the first of the lowest
/// minADE at the longest horizon among those it logged), as written to `checkpoints/best`, not its
/// last weights; it needs a validation set; and a run resumed after its best validation keeps it.
#[test]
fn keep_best_exports_the_best_validated_weights_and_survives_a_resume() {
    let _turn = ONE_RUN_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let device = Device::flex();
    let scenes = SceneSet::synthetic(13, Split::Train, 0, 3).materialize().expect("scenes");
    let val = SceneSet::synthetic(13, Split::Val, 0, 2).materialize().expect("validation scenes");
    // A learning rate far too high for the model (0.3), so that later steps validate worse and
    // the best is not the last (at 0.05 each step was better than the one before).
    let kept =
        |steps| config(steps).with_learning_rate(0.3).with_validate_every(1).with_keep_best(Some("minADE".into()));
    let err = train(&kept(4), &scenes, None, &tmp("best-none"), false, &device, &mut Silent).err().expect("refused");
    assert!(err.to_string().contains("needs a validation set"), "{err}");
    let straight = tmp("best-straight");
    let whole = train(&kept(4), &scenes, Some(&val), &straight, false, &device, &mut Silent).expect("train");
    let best = whole.best.clone().expect("a best validation");
    assert!(best.metric.starts_with("minADE@"), "{}", best.metric);
    let log = std::fs::read_to_string(straight.join("metrics.jsonl")).expect("log");
    let validations: Vec<(u64, f64)> = log
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["kind"] == "validation")
        .map(|v| (v["step"].as_u64().expect("step"), v["metrics"][&best.metric].as_f64().expect("the metric")))
        .collect();
    assert_eq!(validations.iter().map(|v| v.0).collect::<Vec<_>>(), vec![1, 2, 3, 4]);
    let first_lowest = validations.iter().fold(validations[0], |b, &v| if v.1 < b.1 { v } else { b });
    assert_eq!((best.step as u64, best.value), first_lowest, "{validations:?}");
    assert!(best.step < 4, "the best is the last validation, the test shows nothing: {validations:?}");
    assert_eq!(whole.validation.as_ref().map(|v| v.step), Some(4), "the last validation is the last step's");
    let read = |path: std::path::PathBuf| {
        let bytes = std::fs::read(&path).expect("weights");
        parameter_values(&model::artifact::weights::from_bytes(&bytes, &device).expect("weights").1)
    };
    let exported = parameter_values(&whole.model);
    assert_eq!(read(straight.join("checkpoints/best/model.stw")), exported);
    let last = read(straight.join("checkpoints/step-000004/model.stw"));
    let moved = last.iter().zip(&exported).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    assert!(moved > 1e-4, "the exported weights are the last ones (they differ by {moved})");
    let split = tmp("best-split");
    train(&kept(2), &scenes, Some(&val), &split, false, &device, &mut Silent).expect("first half");
    let resumed = train(&kept(4), &scenes, Some(&val), &split, true, &device, &mut Silent).expect("resume");
    assert_eq!(resumed.best.as_ref().map(|b| b.step), Some(best.step));
    let diff =
        exported.iter().zip(&parameter_values(&resumed.model)).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    assert!(diff < 1e-5, "the resumed run's best weights differ by {diff}");
    for dir in [straight, split] {
        std::fs::remove_dir_all(dir).ok();
    }
}
