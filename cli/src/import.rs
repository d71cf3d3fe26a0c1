//! `scene-transformer import`: real datasets (WOMD, Argoverse 2, INTERACTION, ETH/UCY) to a
//! directory of scenes with an index, a progress bar and a summary of what was written, skipped
//! and not representable.

use crate::scene_files::{Encoding, write_index, write_scene};
use anyhow::Context;
use data::import::{self, Format, ImportError, ImportOptions, Notes, interaction::WindowOptions};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct ImportArgs {
    /// Input format: womd, womd-example, av2, interaction or eth-ucy.
    #[arg(long)]
    format: Format,
    /// Input files or directories (searched recursively for the format's files: `*.tfrecord*`,
    /// `scenario_*.parquet` with the map JSON beside it, `*.csv` under `tracks/<location>/`, `*.txt`).
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Output directory (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// Encoding of the written files.
    #[arg(long, value_enum, default_value = "binary")]
    encoding: Encoding,
    /// Stop at the first corrupt record or file instead of skipping it.
    #[arg(long)]
    strict: bool,
    /// Split to record for WOMD and AV2 (default: taken from the path where it names one).
    #[arg(long)]
    split: Option<String>,
    /// INTERACTION: folder of the lanelet2 maps (default: `maps/` beside `tracks/`).
    #[arg(long)]
    maps: Option<PathBuf>,
    /// INTERACTION: observed frames per window, the current one included [default: 10].
    #[arg(long)]
    observed: Option<usize>,
    /// INTERACTION: future frames per window [default: 30].
    #[arg(long)]
    future: Option<usize>,
    /// INTERACTION: frames between window starts [default: 10].
    #[arg(long)]
    stride: Option<usize>,
    /// INTERACTION: WOMD-like windows (11 observed + 80 future frames) instead of 10 + 30.
    #[arg(long)]
    womd_like: bool,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// What an import did.
#[derive(Debug, Default, Serialize)]
pub struct Summary {
    pub format: String,
    pub files: usize,
    pub scenes_written: usize,
    pub agents: usize,
    pub scenes_by_split: BTreeMap<String, usize>,
    /// Records, windows or files skipped, each with its reason (file, place, problem).
    pub skipped: Vec<String>,
    /// What the scene format could not represent, by reason, with counts.
    pub not_representable: BTreeMap<String, u64>,
}

pub fn run(args: ImportArgs) -> anyhow::Result<()> {
    let mut window = if args.womd_like { WindowOptions::WOMD_LIKE } else { WindowOptions::INTERACTION };
    window.observed = args.observed.unwrap_or(window.observed);
    window.future = args.future.unwrap_or(window.future);
    window.stride = args.stride.unwrap_or(window.stride);
    let options = ImportOptions { split: args.split.clone(), window, maps_dir: args.maps.clone() };
    let files = import::input_files(args.format, &args.inputs)?;
    if files.is_empty() {
        anyhow::bail!("no {} input files in {:?}", args.format, args.inputs);
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;

    let bar = ProgressBar::new(files.len() as u64).with_style(
        ProgressStyle::with_template("{spinner} importing [{bar:40}] {pos}/{len} files, {msg}, eta {eta}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    let mut summary = Summary { format: args.format.to_string(), files: files.len(), ..Summary::default() };
    let mut summaries = Vec::new();
    let mut written_from: HashMap<String, PathBuf> = HashMap::new();
    let mut notes = Notes::default();
    for file in &files {
        let result = import::import_file(args.format, file, &options, &mut notes, &mut |item| {
            let scene = match item {
                Ok(scene) => scene,
                Err(e) if args.strict => return Err(e),
                Err(e) => {
                    summary.skipped.push(e.to_string());
                    return Ok(());
                }
            };
            if let Some(first) = written_from.get(&scene.id) {
                let e = ImportError::invalid(
                    file,
                    import::Location::File,
                    format!("scene id {:?} was already written from {} (not overwritten)", scene.id, first.display()),
                );
                if args.strict {
                    return Err(e);
                }
                summary.skipped.push(e.to_string());
                return Ok(());
            }
            write_scene(&args.out, &scene, args.encoding)
                .map_err(|e| ImportError::io(&args.out, std::io::Error::other(format!("{e:#}"))))?;
            written_from.insert(scene.id.clone(), file.clone());
            summary.scenes_written += 1;
            summary.agents += scene.agents.len();
            *summary
                .scenes_by_split
                .entry(scene.metadata.split.clone().unwrap_or_else(|| "none".into()))
                .or_insert(0) += 1;
            summaries.push(scene.summary());
            bar.set_message(format!("{} scenes", summary.scenes_written));
            Ok(())
        });
        if let Err(e) = result {
            if args.strict {
                bar.abandon();
                return Err(anyhow::Error::new(e).context("import stopped (--strict)"));
            }
            summary.skipped.push(format!("{e} (rest of the file skipped)"));
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    write_index(&args.out, &summaries)?;
    summary.not_representable = notes.counts;
    print_summary(&summary, &args)?;
    Ok(())
}

fn print_summary(s: &Summary, args: &ImportArgs) -> anyhow::Result<()> {
    if args.json {
        println!("{}", serde_json::to_string_pretty(s)?);
        return Ok(());
    }
    let splits: Vec<String> = s.scenes_by_split.iter().map(|(k, v)| format!("{v} {k}")).collect();
    println!(
        "wrote {} scenes ({}) with {} agents from {} {} files to {}",
        s.scenes_written,
        splits.join(", "),
        s.agents,
        s.files,
        s.format,
        args.out.display()
    );
    println!("skipped: {}", s.skipped.len());
    const SHOWN: usize = 20;
    for reason in s.skipped.iter().take(SHOWN) {
        println!("  {reason}");
    }
    if s.skipped.len() > SHOWN {
        println!("  … and {} more (--json lists all)", s.skipped.len() - SHOWN);
    }
    if !s.not_representable.is_empty() {
        println!("not representable in the scene format, or mapped with a loss (count, what and why):");
        for (what, count) in &s.not_representable {
            println!("{count:>9}  {what}");
        }
    }
    Ok(())
}
