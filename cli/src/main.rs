//! `scene-transformer`: the native command line of the project.

mod allocator;
mod backend;
mod bench;
mod convert;
mod eval;
mod findings;
mod generate;
mod import;
mod info;
mod inspect;
mod plot;
mod reaction_floor;
mod render;
mod scene_files;
mod scene_sets;
mod train;
mod widen;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "scene-transformer", version, about = "Scene Transformer: data, training and evaluation")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Generate deterministic synthetic driving scenes.
    Generate(generate::GenerateArgs),
    /// Print a JSON summary of a scene file or a directory of scenes, with validation errors.
    Inspect(inspect::InspectArgs),
    /// Print the parameter count of every layer of a model preset (A … Z2) and the total.
    Info(info::InfoArgs),
    /// Import real datasets (WOMD, WOMD tf.Example, Argoverse 2, INTERACTION, ETH/UCY) as scenes with an index.
    Import(import::ImportArgs),
    /// Train a model (paper defaults), with checkpoints, validation and a model card.
    Train(Box<train::TrainArgs>),
    /// Marginal and joint metrics of trained weights beside the constant-velocity baseline.
    Eval(eval::EvalArgs),
    /// Figures (SVG) of a model's prediction for every scene of a directory: futures with scores, recorded futures, goal, legend, scale bar.
    Render(render::RenderArgs),
    /// Store models (weights + card) at another precision (f16: half the bytes) and measure how far that moves their predictions.
    Convert(convert::ConvertArgs),
    /// A trained model widened to twice its width D and heads, computing the same function (Net2WiderNet), to fine-tune a larger model from it.
    Widen(widen::WidenArgs),
    /// How much of the others' reaction to an intervention the drivers' hidden parameters leave open: the floor of `eval --counterfactuals`'s reaction error.
    ReactionFloor(reaction_floor::ReactionFloorArgs),
    /// Benchmarks (`bench model`: forward latency, FLOPs and GFLOP/s per backend).
    #[command(subcommand)]
    Bench(bench::BenchCommand),
}

fn main() -> anyhow::Result<()> {
    allocator::keep_freed_memory();
    match Cli::parse().command {
        Command::Generate(args) => generate::run(args),
        Command::Inspect(args) => inspect::run(args),
        Command::Info(args) => info::run(args),
        Command::Import(args) => import::run(args),
        Command::Train(args) => train::run(*args),
        Command::Eval(args) => eval::run(args),
        Command::Render(args) => render::run(args),
        Command::Convert(args) => convert::run(args),
        Command::Widen(args) => widen::run(args),
        Command::ReactionFloor(args) => reaction_floor::run(args),
        Command::Bench(command) => bench::run(command),
    }
}
