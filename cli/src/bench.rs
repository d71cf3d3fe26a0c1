//! `scene-transformer bench model`: forward latency of the presets at 8, 32, 64 and 128 agents on
//! each native CPU backend built in, with the analytic FLOP count, the achieved GFLOP/s and, in
//! the same run, a 1024² matmul as the machine's reference, so figures stay comparable on a
//! noisy machine. Prints a Markdown table (the README's), or JSON.

use crate::info::Preset;
use burn::tensor::{Device, Distribution, Tensor};
use clap::ValueEnum;
use model::ModelConfig;
use model::input::features::MAX_POLYLINE_POINTS;
use model::nn::encoder::{ANCHOR_CHANNELS, EncoderInput};
use model::nn::flops::ForwardSize;
use serde::Serialize;
use std::time::Instant;

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum BenchBackend {
    /// burn-flex (burn 0.22's recommended CPU backend).
    Flex,
    /// burn-ndarray (deprecated in burn 0.22 in favour of flex), default features.
    Ndarray,
}

impl BenchBackend {
    fn device(self) -> Device {
        match self {
            BenchBackend::Flex => Device::flex(),
            #[allow(deprecated)]
            BenchBackend::Ndarray => Device::ndarray(),
        }
    }
}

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
    backends: Vec<BenchBackend>,
    /// Static road-graph polylines of the synthetic input.
    #[arg(long, default_value_t = 256)]
    polylines: usize,
    /// Signals of the synthetic input.
    #[arg(long, default_value_t = 16)]
    signals: usize,
    /// Timed runs per point (after one warm-up run); the median is reported.
    #[arg(long, default_value_t = 3)]
    repeats: usize,
    /// Print JSON instead of a Markdown table.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Row {
    backend: BenchBackend,
    preset: String,
    agents: usize,
    steps: usize,
    gflop: f64,
    milliseconds: f64,
    gflops: f64,
    share_of_matmul: f64,
}

#[derive(Serialize)]
struct BackendReference {
    backend: BenchBackend,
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
                    let row = Row {
                        backend,
                        preset: name.clone(),
                        agents,
                        steps,
                        gflop,
                        milliseconds: seconds * 1e3,
                        gflops: gflop / seconds,
                        share_of_matmul: gflop / seconds / reference,
                    };
                    eprintln!(
                        "{backend:?} {name} {agents}×{steps}: {:.1} ms, {gflop:.2} GFLOP, {:.1} GFLOP/s",
                        row.milliseconds, row.gflops
                    );
                    rows.push(row);
                }
            }
        }
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&serde_json::json!({ "references": references, "rows": rows }))?);
        return Ok(());
    }
    println!("| backend | preset | agents × steps | GFLOP | forward ms | GFLOP/s | of matmul |");
    println!("|---|---|---|---|---|---|---|");
    for r in &rows {
        println!(
            "| {:?} | {} | {} × {} | {:.2} | {:.1} | {:.1} | {:.0} % |",
            r.backend,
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
                    .find(|r| r.backend == reference.backend && r.preset == preset && r.agents == a && r.steps == 91)
                    .map(|r| r.milliseconds)
            };
            if let (Some(t32), Some(t128)) = (at(32), at(128)) {
                println!("{preset}: 128 vs 32 agents × 91 steps: {:.2}× the time", t128 / t32);
            }
        }
    }
    Ok(())
}
