//! `scene-transformer inspect PATH`: a JSON summary of a scene file or directory.

use anyhow::Context;
use scene::Scene;
use scene::SceneSummary;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use training::dataset::scene_files;

#[derive(clap::Args)]
pub struct InspectArgs {
    /// A scene file (`.scene` or `.json`) or a directory of them.
    path: PathBuf,
    /// Exit with status 1 when any scene is invalid or unreadable.
    #[arg(long)]
    strict: bool,
}

#[derive(Serialize)]
struct FileReport {
    path: String,
    /// Present when the file decoded (even if invalid).
    summary: Option<SceneSummary>,
    /// Validation problems, or the reason the file could not be decoded.
    errors: Vec<String>,
}

#[derive(Serialize)]
struct Report {
    path: String,
    scenes: usize,
    invalid: usize,
    agents: usize,
    agents_by_kind: BTreeMap<String, usize>,
    polylines_by_kind: BTreeMap<String, usize>,
    signals: usize,
    files: Vec<FileReport>,
}

fn inspect_file(path: &Path) -> FileReport {
    let display = path.display().to_string();
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) => return FileReport { path: display, summary: None, errors: vec![format!("cannot read: {e}")] },
    };
    match Scene::from_bytes_unvalidated(&bytes) {
        Err(e) => FileReport { path: display, summary: None, errors: vec![e.to_string()] },
        Ok(scene) => {
            let errors = match scene.validate() {
                Ok(()) => vec![],
                Err(e) => {
                    let mut v: Vec<String> = e.errors.iter().map(|e| e.to_string()).collect();
                    if e.total > e.errors.len() {
                        v.push(format!("and {} more", e.total - e.errors.len()));
                    }
                    v
                }
            };
            FileReport { path: display, summary: Some(scene.summary()), errors }
        }
    }
}

pub fn run(args: InspectArgs) -> anyhow::Result<()> {
    let meta = std::fs::metadata(&args.path).with_context(|| format!("cannot open {}", args.path.display()))?;
    let files = if meta.is_dir() { scene_files(&args.path)? } else { vec![args.path.clone()] };
    let files: Vec<FileReport> = files.iter().map(|p| inspect_file(p)).collect();
    let mut report = Report {
        path: args.path.display().to_string(),
        scenes: 0,
        invalid: 0,
        agents: 0,
        agents_by_kind: BTreeMap::new(),
        polylines_by_kind: BTreeMap::new(),
        signals: 0,
        files: vec![],
    };
    for f in &files {
        if !f.errors.is_empty() {
            report.invalid += 1;
        }
        if let Some(s) = &f.summary {
            report.scenes += 1;
            report.agents += s.num_agents;
            report.signals += s.num_signals;
            for (k, n) in &s.agents_by_kind {
                *report.agents_by_kind.entry(k.clone()).or_default() += n;
            }
            for (k, n) in &s.polylines_by_kind {
                *report.polylines_by_kind.entry(k.clone()).or_default() += n;
            }
        }
    }
    report.files = files;
    println!("{}", serde_json::to_string_pretty(&report)?);
    if args.strict && report.invalid > 0 {
        std::process::exit(1);
    }
    Ok(())
}
