//! ARCHITECTURE.md stays true: every path it names exists, and the invariants that can be read off
//! the sources hold (which crate depends on which, the app never building a task mask by hand).

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ is inside the workspace").to_path_buf()
}

fn read(path: &str) -> String {
    std::fs::read_to_string(root().join(path)).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The top-level folders whose paths ARCHITECTURE.md names.
const TOP_LEVEL: [&str; 11] =
    ["scene", "model", "data", "training", "cli", "server", "app", "tests", "static", "scripts", "vendor"];

/// Backticked words of `text` that are paths into the workspace: `model/src/input/`,
/// `scene/src/codec.rs`, `tests/tests/architecture.rs`.
fn named_paths(text: &str) -> Vec<String> {
    text.split('`')
        .skip(1)
        .step_by(2)
        .filter(|w| !w.contains(char::is_whitespace) && w.contains('/'))
        .filter(|w| TOP_LEVEL.iter().any(|top| w.starts_with(&format!("{top}/"))))
        .map(str::to_string)
        .collect()
}

#[test]
fn every_path_in_architecture_md_exists() {
    let text = read("ARCHITECTURE.md");
    let paths = named_paths(&text);
    assert!(paths.len() >= 30, "expected ARCHITECTURE.md to name its files, found {paths:?}");
    let missing: Vec<&String> = paths.iter().filter(|p| !root().join(p).exists()).collect();
    assert!(missing.is_empty(), "ARCHITECTURE.md names paths that do not exist: {missing:?}");
}

#[test]
fn the_path_finder_sees_paths_and_only_paths() {
    let found = named_paths("`model/src/input/` and `scene/src/codec.rs`, not `?v=<sha256>`, `--scenes DIR` or `a/b`");
    assert_eq!(found, ["model/src/input/", "scene/src/codec.rs"]);
}

/// The names of a manifest's `[dependencies]` (not dev- or build-dependencies).
fn dependencies(manifest: &str) -> Vec<String> {
    let text = read(manifest);
    let mut in_deps = false;
    let mut names = Vec::new();
    for line in text.lines().map(str::trim) {
        if line.starts_with('[') {
            in_deps = line == "[dependencies]";
            continue;
        }
        if in_deps && let Some((name, _)) = line.split_once('=') {
            let name = name.trim().trim_end_matches(".workspace").to_string();
            if !name.is_empty() && !name.starts_with('#') {
                names.push(name);
            }
        }
    }
    names
}

#[test]
fn scene_depends_on_nothing_of_ours_and_data_has_no_burn() {
    let ours = ["scene", "model", "data", "training", "server", "cli", "app", "importer"];
    let scene = dependencies("scene/Cargo.toml");
    assert!(scene.iter().all(|d| !ours.contains(&d.as_str()) && d != "burn"), "scene depends on {scene:?}");
    let data = dependencies("data/Cargo.toml");
    assert!(data.contains(&"scene".to_string()), "data speaks the scene crate: {data:?}");
    assert!(!data.iter().any(|d| d == "model" || d.starts_with("burn")), "data depends on {data:?}");
    let app = dependencies("app/Cargo.toml");
    let app_ours: Vec<&String> = app.iter().filter(|d| ours.contains(&d.as_str())).collect();
    assert_eq!(
        app_ours,
        ["scene", "importer", "model"],
        "the app depends on scene, model and the importer's messages only among our crates"
    );
    // The importer worker is the data crate in the browser: no model, no burn (so it stays small).
    let importer = dependencies("importer/Cargo.toml");
    let importer_ours: Vec<&String> = importer.iter().filter(|d| ours.contains(&d.as_str())).collect();
    assert_eq!(importer_ours, ["scene", "data"], "the importer depends on scene and data only among our crates");
    assert!(!importer.iter().any(|d| d.starts_with("burn")), "importer depends on {importer:?}");
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let path = entry.expect("readable directory").path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The way `line` edits or builds a task mask by hand, if it does: writing a mask's fields, or a
/// struct literal, instead of `TaskMask::builder`.
fn hand_built(line: &str) -> Option<&'static str> {
    const BY_HAND: [&str; 7] =
        ["TaskMask {", ".hidden[", ".hidden.", ".goals.push", ".goals.retain", ".kind =", "TaskMask::custom"];
    // A function returning a mask (`-> TaskMask {`) is not a struct literal.
    let line = line.replace("-> TaskMask {", "");
    BY_HAND.into_iter().find(|p| line.contains(p))
}

#[test]
fn hand_built_masks_are_recognised() {
    assert_eq!(hand_built("    m.hidden[a].iter_mut().for_each(|h| *h = false);"), Some(".hidden["));
    assert_eq!(hand_built("    mask.kind = TaskKind::Custom;"), Some(".kind ="));
    assert_eq!(hand_built("pub fn mask_for(prepared: &Scene, query: &Query) -> TaskMask {"), None);
    assert_eq!(hand_built("    TaskMask::builder(prepared).condition(query.conditioned())"), None);
}

#[test]
fn the_app_never_builds_a_mask_by_hand() {
    let mut files = Vec::new();
    rust_files(&root().join("app/src"), &mut files);
    assert!(files.len() > 5, "app sources not found");
    let mut found = Vec::new();
    for file in &files {
        let text = std::fs::read_to_string(file).expect("readable source");
        for (n, line) in text.lines().enumerate() {
            if let Some(p) = hand_built(line) {
                found.push(format!("{}:{}: {p}", file.display(), n + 1));
            }
        }
    }
    assert!(found.is_empty(), "the app edits task masks by hand:\n{}", found.join("\n"));
}
