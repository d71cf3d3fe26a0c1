//! `scene-transformer bench model`: forward latency of the presets at 8, 32, 64 and 128 agents on
//! each native CPU backend built in, with the analytic FLOP count, the achieved GFLOP/s and, in
//! the same run, a 1024² matmul as the machine's reference, so figures stay comparable on a
//! noisy machine; with `--train-step`, also one optimiser step (forward, joint loss, backward,
//! gradient clipping, Adam) as the PyTorch peer's `--train-step` times it. Prints a Markdown table
//! (the README's), or JSON.

use crate::backend::Backend;
use crate::info::Preset;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Distribution, Tensor};
use clap::ValueEnum;
use model::ModelConfig;
use model::input::batch::Batch;
use model::input::features::MAX_POLYLINE_POINTS;
use model::nn::encoder::{ANCHOR_CHANNELS, EncoderInput};
use model::nn::flops::ForwardSize;
use model::nn::loss::{LossConfig, LossFormulation};
use serde::Serialize;
use std::time::Instant;
use training::optimizer::clip_global_norm;

#[derive(clap::Subcommand)]
pub enum BenchCommand {
    /// Forward latency, FLOPs and GFLOP/s of the model presets.
    Model(ModelBenchArgs),
}

#[derive(clap::Args)]
pub struct ModelBenchArgs {
    /// Presets to measure.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "paper-womd,small")]
    presets: Vec<Preset>,
    /// Agent counts.
    #[arg(long, value_delimiter = ',', default_value = "8,32,64,128")]
    agents: Vec<usize>,
    /// Backends.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "flex,ndarray")]
    backends: Vec<Backend>,
    /// Static road-graph polylines of the synthetic input.
    #[arg(long, default_value_t = 256)]
    polylines: usize,
    /// Signals of the synthetic input.
    #[arg(long, default_value_t = 16)]
    signals: usize,
    /// Timed runs per point (after one warm-up run); the median is reported.
    #[arg(long, default_value_t = 3)]
    repeats: usize,
    /// Also time one training step (forward, joint loss, backward, clipping, Adam) at 91 steps.
    #[arg(long)]
    train_step: bool,
    /// Print JSON instead of a Markdown table.
    #[arg(long)]
    json: bool,
}

/// What a row times.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
enum Mode {
    /// One forward pass, batch 1.
    Forward,
    /// One optimiser step, batch 1.
    TrainStep,
}

#[derive(Serialize)]
struct Row {
    backend: Backend,
    mode: Mode,
    preset: String,
    agents: usize,
    steps: usize,
    gflop: f64,
    milliseconds: f64,
    gflops: f64,
    share_of_matmul: f64,
}

impl Row {
    /// The row of `seconds` for `gflop` of work, against the backend's matmul `reference` (GFLOP/s).
    fn new(
        backend: Backend,
        mode: Mode,
        preset: &str,
        size: ForwardSize,
        gflop: f64,
        seconds: f64,
        reference: f64,
    ) -> Row {
        Row {
            backend,
            mode,
            preset: preset.to_string(),
            agents: size.agents,
            steps: size.steps,
            gflop,
            milliseconds: seconds * 1e3,
            gflops: gflop / seconds,
            share_of_matmul: gflop / seconds / reference,
        }
    }
}

#[derive(Serialize)]
struct BackendReference {
    backend: Backend,
    matmul_gflops: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Seconds of `f`, forcing the computation by reading one value back.
fn time(f: &dyn Fn() -> Tensor<1>) -> f64 {
    let start = Instant::now();
    let _ = f().into_scalar::<f32>();
    start.elapsed().as_secs_f64()
}

fn matmul_gflops(device: &Device, repeats: usize) -> f64 {
    let n = 1024;
    let a = Tensor::<2>::random([n, n], Distribution::Normal(0.0, 1.0), device);
    let b = Tensor::<2>::random([n, n], Distribution::Normal(0.0, 1.0), device);
    let run = || a.clone().matmul(b.clone()).sum();
    time(&run);
    let t = median((0..repeats.max(3)).map(|_| time(&run)).collect());
    2.0 * (n as f64).powi(3) / t / 1e9
}

/// A batch of one random scene of `size` for a training step: every agent predicted, its whole
/// future hidden and valid (the motion-prediction task's shape of work).
fn training_batch(config: &ModelConfig, size: ForwardSize, device: &Device) -> Batch {
    let [a, t] = [size.agents, size.steps];
    let past = scene::Timing::WOMD.observed_steps().min(t);
    let hidden = Tensor::<1>::from_data(
        burn::tensor::TensorData::new((0..t).map(|s| if s < past { 0.0f32 } else { 1.0 }).collect(), [t]),
        device,
    );
    Batch {
        input: input(config, size, device),
        ground_truth: Tensor::random([1, a, t, 4], Distribution::Normal(0.0, 1.0), device),
        ground_truth_valid: Tensor::ones([1, a, t], device),
        predicted: Tensor::ones([1, a], device),
        hidden: hidden.reshape([1, 1, t]).expand([1, a, t]),
    }
}

/// Median seconds of one optimiser step (after one warm-up step).
fn train_step_seconds(config: &ModelConfig, size: ForwardSize, device: &Device, repeats: usize) -> f64 {
    let ad = device.clone().autodiff();
    let mut model = config.init(&ad);
    let mut optim = AdamConfig::new().init();
    let batch = training_batch(config, size, &ad);
    let loss = LossConfig::new(LossFormulation::Joint);
    let mut times = Vec::new();
    for run in 0..=repeats.max(1) {
        let start = Instant::now();
        let terms = loss.forward(&model.forward(batch.input.clone()), &batch);
        let mut grads = GradientsParams::from_grads(terms.total.backward(), &model);
        clip_global_norm(&model, &mut grads, 5.0);
        model = optim.step(1e-4, model, grads);
        // Adam's update is lazy on some backends: reading a parameter back forces it.
        let _ = model.decoder.future_mlp.weight.val().sum().into_scalar::<f32>();
        if run > 0 {
            times.push(start.elapsed().as_secs_f64());
        }
    }
    median(times)
}

fn input(config: &ModelConfig, size: ForwardSize, device: &Device) -> EncoderInput {
    let r = |shape: [usize; 4]| Tensor::<4>::random(shape, Distribution::Normal(0.0, 1.0), device);
    let ForwardSize { agents: a, steps: t, polylines: gs, signals: gd } = size;
    EncoderInput {
        agents: r([1, a, t, config.agent_input_dim()]),
        agent_mask: Tensor::ones([1, a], device),
        dynamic_road_graph: r([1, gd, t, config.dynamic_input_dim()]),
        dynamic_mask: Tensor::ones([1, gd], device),
        static_road_graph: r([1, gs, MAX_POLYLINE_POINTS, config.static_input_dim()]),
        static_point_mask: Tensor::ones([1, gs, MAX_POLYLINE_POINTS], device),
        // Anchors of zeros: the values do not change the work an anchored decoder does.
        anchors: Tensor::zeros([1, 1, a, t, ANCHOR_CHANNELS], device),
    }
}

pub fn run(command: BenchCommand) -> anyhow::Result<()> {
    let BenchCommand::Model(args) = command;
    let mut rows = Vec::new();
    let mut references = Vec::new();
    for &backend in &args.backends {
        let device = backend.device();
        let reference = matmul_gflops(&device, args.repeats);
        eprintln!("{backend:?}: 1024² matmul {reference:.1} GFLOP/s");
        references.push(BackendReference { backend, matmul_gflops: reference });
        for &preset in &args.presets {
            let config = preset.config();
            let model = config.init(&device);
            let name = preset.to_possible_value().map(|v| v.get_name().to_string()).unwrap_or_default();
            let mut step_counts = vec![91];
            if config.input.time_stride > 1 {
                step_counts.push(scene::Timing::WOMD.num_steps.div_ceil(config.input.time_stride));
            }
            for &steps in &step_counts {
                for &agents in &args.agents {
                    let size = ForwardSize { agents, steps, polylines: args.polylines, signals: args.signals };
                    let x = input(&config, size, &device);
                    let run = || model.forward(x.clone()).trajectories.sum();
                    time(&run);
                    let seconds = median((0..args.repeats.max(1)).map(|_| time(&run)).collect());
                    let gflop = config.forward_flops(size) / 1e9;
                    let at = |mode, gflop, seconds| Row::new(backend, mode, &name, size, gflop, seconds, reference);
                    let row = at(Mode::Forward, gflop, seconds);
                    eprintln!(
                        "{backend:?} {name} {agents}×{steps}: {:.1} ms, {gflop:.2} GFLOP, {:.1} GFLOP/s",
                        row.milliseconds, row.gflops
                    );
                    rows.push(row);
                    if args.train_step && steps == 91 {
                        let seconds = train_step_seconds(&config, size, &device, args.repeats);
                        // A training step is about three forward passes of work (forward, and
                        // backward's two products per matmul).
                        let gflop = 3.0 * gflop;
                        eprintln!(
                            "{backend:?} {name} {agents}×{steps} train step: {:.1} ms, ≈{gflop:.2} GFLOP",
                            seconds * 1e3
                        );
                        rows.push(at(Mode::TrainStep, gflop, seconds));
                    }
                }
            }
        }
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&serde_json::json!({ "references": references, "rows": rows }))?);
        return Ok(());
    }
    println!("| backend | what | preset | agents × steps | GFLOP | ms | GFLOP/s | of matmul |");
    println!("|---|---|---|---|---|---|---|---|");
    for r in &rows {
        println!(
            "| {:?} | {} | {} | {} × {} | {:.2} | {:.1} | {:.1} | {:.0} % |",
            r.backend,
            match r.mode {
                Mode::Forward => "forward",
                Mode::TrainStep => "train step",
            },
            r.preset,
            r.agents,
            r.steps,
            r.gflop,
            r.milliseconds,
            r.gflops,
            100.0 * r.share_of_matmul
        );
    }
    for reference in &references {
        println!("\n{:?}: 1024² matmul reference {:.1} GFLOP/s.", reference.backend, reference.matmul_gflops);
        for preset in rows.iter().map(|r| r.preset.clone()).collect::<std::collections::BTreeSet<_>>() {
            let at = |a: usize| {
                rows.iter()
                    .find(|r| {
                        r.backend == reference.backend
                            && r.mode == Mode::Forward
                            && r.preset == preset
                            && r.agents == a
                            && r.steps == 91
                    })
                    .map(|r| r.milliseconds)
            };
            if let (Some(t32), Some(t128)) = (at(32), at(128)) {
                println!("{preset}: 128 vs 32 agents × 91 steps: {:.2}× the time", t128 / t32);
            }
        }
    }
    Ok(())
}
