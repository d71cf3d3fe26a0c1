//! `scene-transformer info --preset NAME`: the parameter count of every layer of a preset, named as
//! the paper's architecture table names them (A … Z2), and the total.

use burn::tensor::Device;
use model::ModelConfig;
use serde::Serialize;

/// The model presets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Preset {
    /// The paper's WOMD model (D = 256, H = 4, k = 4, F = 6).
    PaperWomd,
    /// The paper's Argoverse model (D = 512).
    PaperArgoverse,
    /// The browser and CPU model.
    Small,
}

impl Preset {
    pub fn config(self) -> ModelConfig {
        match self {
            Preset::PaperWomd => ModelConfig::paper_womd(),
            Preset::PaperArgoverse => ModelConfig::paper_argoverse(),
            Preset::Small => ModelConfig::small(),
        }
    }
}

#[derive(clap::Args)]
pub struct InfoArgs {
    /// Which preset.
    #[arg(long, value_enum, default_value = "paper-womd")]
    preset: Preset,
    /// Replace each factorized time/agent pair by one flat attention (the paper's ablation).
    #[arg(long)]
    flat: bool,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Report {
    preset: String,
    d_model: usize,
    num_heads: usize,
    ff_multiplier: usize,
    num_futures: usize,
    flat_attention: bool,
    layers: Vec<Row>,
    total: usize,
}

#[derive(Serialize)]
struct Row {
    layer: &'static str,
    params: usize,
}

pub fn run(args: InfoArgs) -> anyhow::Result<()> {
    let config = args.preset.config().with_flat_attention(args.flat);
    let model = config.init(&Device::flex());
    let layers: Vec<Row> =
        model.parameter_table().into_iter().map(|r| Row { layer: r.name, params: r.params }).collect();
    let report = Report {
        preset: clap::ValueEnum::to_possible_value(&args.preset).map_or_else(String::new, |v| v.get_name().to_string()),
        d_model: config.d_model,
        num_heads: config.num_heads,
        ff_multiplier: config.ff_multiplier,
        num_futures: config.num_futures,
        flat_attention: config.flat_attention,
        total: layers.iter().map(|r| r.params).sum(),
        layers,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "preset {} (D = {}, H = {}, k = {}, F = {}{})",
            report.preset,
            report.d_model,
            report.num_heads,
            report.ff_multiplier,
            report.num_futures,
            if report.flat_attention { ", flat attention" } else { "" }
        );
        println!("{:<6} {:>12}", "layer", "parameters");
        for row in &report.layers {
            println!("{:<6} {:>12}", row.layer, row.params);
        }
        println!("{:<6} {:>12}", "total", report.total);
    }
    Ok(())
}
