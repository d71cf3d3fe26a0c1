//! `scene-transformer reaction-floor`: how much of the others' reaction to an intervention the
//! drivers' hidden parameters leave open (`data::synthetic::reaction_floor`) — the floor a
//! model's `eval --counterfactuals` reaction error is compared with.

use anyhow::Context;
use data::synthetic::reaction_floor::{FloorAccumulator, FloorMetrics, pair_floor};
use std::path::PathBuf;
use training::counterfactual::pair_indices;

#[derive(clap::Args)]
pub struct ReactionFloorArgs {
    /// A directory written by `generate --counterfactuals K` (what `eval --counterfactuals`
    /// reads).
    #[arg(long)]
    counterfactuals: PathBuf,
    /// New sets of drivers per pair (the floor's prediction is the mean of their changes).
    #[arg(long, default_value_t = 16)]
    draws: u32,
    /// Time stride of the model the floor is compared with: the steps it predicts and `eval`
    /// scores (the shipped models' 5: every 0.5 s).
    #[arg(long, default_value_t = 5)]
    time_stride: usize,
    /// Draw every other agent's route anew too, uniformly from those it can still take from
    /// where it is (by default the agents keep their routes: where they go is then known to the
    /// floor, which no scene shows a model).
    #[arg(long)]
    redraw_routes: bool,
    /// Threads the pairs are split over.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Print the report as JSON instead of a table.
    #[arg(long)]
    json: bool,
}

pub fn run(args: ReactionFloorArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.draws > 0, "--draws must be at least 1");
    anyhow::ensure!(args.threads > 0, "--threads must be at least 1");
    anyhow::ensure!(args.time_stride > 0, "--time-stride must be at least 1");
    let dir = &args.counterfactuals;
    let set = training::SceneSet::load_dirs(std::slice::from_ref(dir))?;
    let scenes = (0..set.len()).map(|i| set.get(i)).collect::<Result<Vec<_>, _>>()?;
    let pairs = pair_indices(&scenes).with_context(|| format!("{}", dir.display()))?;
    anyhow::ensure!(!pairs.is_empty(), "{}: no counterfactual scenes among its {} scenes", dir.display(), scenes.len());
    let chunk = pairs.len().div_ceil(args.threads);
    let results: Vec<_> = std::thread::scope(|s| {
        let handles: Vec<_> = pairs
            .chunks(chunk)
            .map(|part| {
                let scenes = &scenes;
                s.spawn(move || {
                    part.iter()
                        .map(|p| {
                            let (f, c) = (&scenes[p.factual], &scenes[p.counterfactual]);
                            (
                                p.intervention.clone(),
                                c.id.clone(),
                                pair_floor(f, c, args.draws, args.time_stride, args.redraw_routes),
                            )
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles.into_iter().flat_map(|h| h.join().expect("a floor thread panicked")).collect()
    });
    let mut acc = FloorAccumulator::default();
    for (intervention, id, result) in results {
        match result {
            Ok(sums) => acc.add(&intervention, &sums),
            Err(e) => acc.skip(format!("{id}: {e}")),
        }
    }
    let report = acc.finish(args.draws, args.redraw_routes);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    let row = |name: &str, m: &FloorMetrics| {
        let f = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
        println!(
            "{name:<14} {:>5} {:>8} {:>12} {:>10} {:>8} {:>10} {:>10}",
            m.pairs,
            m.reacting_agents,
            f(m.no_reaction_error_m),
            f(m.floor_error_m),
            f(m.floor_ratio),
            f(m.one_draw_error_m),
            f(m.replay_error_m)
        );
    };
    println!(
        "{:<14} {:>5} {:>8} {:>12} {:>10} {:>8} {:>10} {:>10}",
        "intervention", "pairs", "reacting", "no reaction", "floor", "ratio", "one draw", "replay"
    );
    row("all", &report.all);
    for (name, m) in &report.by_intervention {
        row(name, m);
    }
    println!(
        "{} draws of the other drivers{} per pair; errors in metres per agent-step, every {} steps",
        report.draws,
        if args.redraw_routes { " and their routes" } else { "" },
        args.time_stride
    );
    for why in &report.skipped {
        println!("skipped {why}");
    }
    Ok(())
}
