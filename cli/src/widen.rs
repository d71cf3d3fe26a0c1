//! `scene-transformer widen`: a trained model widened to `2·D` and `2·H` heads that computes the
//! same function (Net2WiderNet, `model::nn::widen`), so that a larger model is fine-tuned from
//! where the trained one stands instead of trained from scratch; and how far the widening moved
//! its predictions (float rounding only).

use crate::convert::prediction_change;
use crate::eval::card_beside;
use crate::scene_sets::scene_set;
use anyhow::Context;
use data::synthetic::Split;
use model::artifact::model_card::CARD_FILE_SUFFIX;
use model::artifact::weights;
use rand::SeedableRng;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct WidenArgs {
    /// The trained weights (`.stw`), with their model card beside them.
    weights: PathBuf,
    /// The widened weights file to write (its card goes beside it).
    #[arg(long)]
    out: PathBuf,
    /// How unevenly the two copies of a unit are read (`r` in `W·(1 ± r)/2`, drawn from
    /// `[−split, split]`): any value keeps the function; 0 keeps the copies equal through training.
    #[arg(long, default_value_t = 0.5)]
    split: f32,
    /// Seed of the split.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Scene directories to measure the change on: every scene under MP, CMP and GCP, both
    /// heads, every future, agent and step (repeatable).
    #[arg(long = "scenes", value_name = "DIR")]
    scene_dirs: Vec<PathBuf>,
    /// CPU backend.
    #[arg(long, value_enum, default_value = "flex")]
    backend: crate::backend::Backend,
}

pub fn run(args: WidenArgs) -> anyhow::Result<()> {
    anyhow::ensure!((0.0..=1.0).contains(&args.split), "--split must lie in [0, 1], got {}", args.split);
    let device = args.backend.device();
    let path = &args.weights;
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let header = weights::read_header(&bytes).with_context(|| format!("{}", path.display()))?;
    let (config, model) = weights::from_bytes(&bytes, &device).with_context(|| format!("{}", path.display()))?;
    let mut card = card_beside(path)?.with_context(|| format!("no model card beside {}", path.display()))?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed);
    let (wide_config, wide) = model.widened(&config, args.split, &mut rng, &device);
    let out_bytes = weights::to_bytes(&wide, &wide_config, header.precision)?;
    anyhow::ensure!(
        std::fs::canonicalize(path).ok() != std::fs::canonicalize(&args.out).ok(),
        "--out would overwrite {} itself",
        path.display()
    );
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    std::fs::write(&args.out, &out_bytes).with_context(|| format!("cannot write {}", args.out.display()))?;
    let stem = args.out.file_stem().and_then(|s| s.to_str()).context("--out names a file")?;
    card.id = stem.to_string();
    card.config = wide_config.clone();
    card.parameters = weights::read_header(&out_bytes)?.parameters;
    card.training.command = format!(
        "{}; then scene-transformer widen {} --out {} --split {} --seed {}",
        card.training.command,
        path.display(),
        args.out.display(),
        args.split,
        args.seed
    );
    let out_card = args.out.with_file_name(format!("{stem}{CARD_FILE_SUFFIX}"));
    std::fs::write(&out_card, card.to_json()).with_context(|| format!("cannot write {}", out_card.display()))?;
    println!(
        "{}: D = {}, {} heads, {} parameters -> {}: D = {}, {} heads, {} parameters",
        path.display(),
        config.d_model,
        config.num_heads,
        header.parameters,
        args.out.display(),
        wide_config.d_model,
        wide_config.num_heads,
        card.parameters
    );
    if args.scene_dirs.is_empty() {
        return Ok(());
    }
    let set = scene_set(&args.scene_dirs, None, Split::Test, 0)?;
    let change = prediction_change((&model, &config), (&wide, &wide_config), &set, &device)?;
    println!("{}", change.describe(set.len()));
    Ok(())
}
