//! Shared by the importer tests: where the real data lives (`skip`), and running an importer into
//! memory.

#![allow(dead_code)] // each test crate uses a part

use data::import::{Format, ImportError, ImportOptions, Notes, import_file};
use scene::Scene;
use std::path::Path;

mod skip;
pub use skip::shared_data;

/// Everything one import of one file produced.
#[derive(Debug, Default)]
pub struct Imported {
    pub scenes: Vec<Scene>,
    pub errors: Vec<ImportError>,
    /// The error that ended the file, if any.
    pub fatal: Option<ImportError>,
    pub notes: Notes,
}

/// Imports `path` with `options`, keeping the scenes and the per-record errors.
pub fn import(format: Format, path: &Path, options: &ImportOptions) -> Imported {
    let mut out = Imported::default();
    let mut scenes = Vec::new();
    let mut errors = Vec::new();
    let result = import_file(format, path, options, &mut out.notes, &mut |item| {
        match item {
            Ok(scene) => scenes.push(scene),
            Err(e) => errors.push(e),
        }
        Ok(())
    });
    out.fatal = result.err();
    out.scenes = scenes;
    out.errors = errors;
    out
}

/// Imports `bytes` written to a temporary file named `name` (for corrupted copies of real files).
pub fn import_bytes(format: Format, name: &str, bytes: &[u8], options: &ImportOptions) -> Imported {
    let dir = std::env::temp_dir().join(format!("data-import-test-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    let out = import(format, &path, options);
    let _ = std::fs::remove_dir_all(&dir);
    out
}
