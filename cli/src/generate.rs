//! `scene-transformer generate`: synthetic scenes to a directory, with an optional statistics report.

use crate::scene_files::{Encoding, write_index, write_scene};
use anyhow::Context;
use data::synthetic::counterfactual::{self, CounterfactualStats, Intervention};
use data::synthetic::{self, GeneratorConfig, Layout, Split};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct GenerateArgs {
    /// Seed of the scene stream; the same seed, split and index always give the same scene.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Number of scenes.
    #[arg(long, default_value_t = 100)]
    count: u64,
    /// Index of the first scene in the stream.
    #[arg(long, default_value_t = 0)]
    start: u64,
    /// Split (disjoint scene streams).
    #[arg(long, default_value = "train")]
    split: Split,
    /// Only this layout (default: all layouts in turn).
    #[arg(long)]
    layout: Option<Layout>,
    /// Output directory (created if missing). Without it nothing is written (useful with --stats).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Encoding of the written files.
    #[arg(long, value_enum, default_value = "binary")]
    encoding: Encoding,
    /// Print the ground-truth statistics report (collisions, acceleration, jerk, yielding, routes).
    #[arg(long)]
    stats: bool,
    /// Print the statistics as JSON instead of a table.
    #[arg(long, requires = "stats")]
    json: bool,
    /// Write the fixed default set the app opens with (ignores --seed, --count, --split, --layout).
    #[arg(long)]
    defaults: bool,
    /// Also write, beside each scene, K counterfactual re-runs: the same past with the AV's
    /// behaviour changed (go first, yield, stop, brake hard, another route, faster, slower),
    /// every other agent reacting; the K with the largest reaction are kept. --stats then
    /// reports them.
    #[arg(long, value_name = "K")]
    counterfactuals: Option<usize>,
}

pub fn run(args: GenerateArgs) -> anyhow::Result<()> {
    if args.out.is_none() && !args.stats {
        anyhow::bail!("nothing to do: give --out DIR to write scenes, or --stats for the report");
    }
    if let Some(out) = &args.out {
        std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    }
    let config = GeneratorConfig { layout: args.layout, ..GeneratorConfig::default() };
    let total = if args.defaults { synthetic::default_scenes().len() as u64 } else { args.count };
    let bar = ProgressBar::new(total).with_style(
        ProgressStyle::with_template("{spinner} generating [{bar:40}] {pos}/{len} scenes, {per_sec}, eta {eta}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    let scenes: Vec<_> = if args.defaults {
        synthetic::default_scenes()
    } else {
        (args.start..args.start + args.count)
            .map(|index| {
                let scene = synthetic::generate(&config, args.seed, args.split, index);
                bar.inc(1);
                scene
            })
            .collect()
    };
    let mut cf_stats = CounterfactualStats::default();
    let mut counterfactual_scenes = Vec::new();
    if let Some(k) = args.counterfactuals {
        anyhow::ensure!(k > 0, "--counterfactuals 0 writes nothing: give K of 1 to {}", Intervention::BEHAVIOURS.len());
        bar.set_position(0);
        bar.set_message("counterfactuals");
        for scene in &scenes {
            let selection = counterfactual::select(scene, k).with_context(|| format!("scene {}", scene.id))?;
            cf_stats.add(&selection);
            counterfactual_scenes.extend(selection.chosen.into_iter().map(|c| c.counterfactual.scene));
            bar.inc(1);
        }
    }
    let mut summaries = Vec::with_capacity(scenes.len() + counterfactual_scenes.len());
    if let Some(out) = &args.out {
        bar.set_position(0);
        for scene in scenes.iter().chain(&counterfactual_scenes) {
            write_scene(out, scene, args.encoding)?;
            summaries.push(scene.summary());
            bar.inc(1);
        }
        write_index(out, &summaries)?;
    }
    bar.finish_and_clear();
    if let Some(out) = &args.out {
        eprintln!(
            "wrote {} scenes and {} counterfactuals to {}",
            scenes.len(),
            counterfactual_scenes.len(),
            out.display()
        );
    }
    if args.stats {
        let stats = synthetic::stats(&scenes);
        if args.json {
            let value = if args.counterfactuals.is_some() {
                serde_json::json!({ "factual": stats, "counterfactual": cf_stats })
            } else {
                serde_json::to_value(&stats)?
            };
            println!("{}", serde_json::to_string_pretty(&value)?);
        } else {
            println!("{stats}");
            if args.counterfactuals.is_some() {
                println!("counterfactuals");
                println!("{cf_stats}");
            }
        }
    }
    Ok(())
}
