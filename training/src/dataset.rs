//! Where training and evaluation scenes come from, and the order they are seen in.
//!
//! A [`SceneSet`] is either synthetic scenes generated on demand (deterministic: scene `i` is
//! always the same scene) or scenes read from directories of scene files (the generator's or the
//! importers' output). The order of a run is a fixed function of the seed and the sample number
//! ([`sample_scene`]): epoch `e` is a seeded permutation of the set, so a resumed run sees exactly
//! the scenes the uninterrupted run would have.

use data::synthetic::{self, GeneratorConfig, Split};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use scene::Scene;
use scene::is_scene_file_name;
use std::path::{Path, PathBuf};

/// Why scenes could not be read.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("cannot read {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path} is not a valid scene: {reason}")]
    Invalid { path: PathBuf, reason: String },
    #[error("{0} holds no scene files (.scene or .json)")]
    Empty(PathBuf),
    #[error("synthetic scene {index} of the {split} split (seed {seed}) could not be generated: {reason}")]
    Generate { seed: u64, split: &'static str, index: u64, reason: String },
}

/// A finite, indexable set of scenes.
#[derive(Debug, Clone)]
pub enum SceneSet {
    /// `count` synthetic scenes of `split` under `seed`, indices `start..start + count`.
    Synthetic { generator: GeneratorConfig, seed: u64, split: Split, start: u64, count: usize },
    /// Scenes in memory, with a description of where they came from.
    Loaded { scenes: Vec<Scene>, description: String },
}

impl SceneSet {
    /// Synthetic scenes with the default generator.
    pub fn synthetic(seed: u64, split: Split, start: u64, count: usize) -> SceneSet {
        SceneSet::Synthetic { generator: GeneratorConfig::default(), seed, split, start, count }
    }

    /// Every scene file (`.scene`, `.json`) of `dirs`, in name order; the first unreadable or
    /// invalid file is an error naming it.
    pub fn load_dirs(dirs: &[PathBuf]) -> Result<SceneSet, DatasetError> {
        let mut scenes = Vec::new();
        for dir in dirs {
            let files = scene_files(dir)?;
            if files.is_empty() {
                return Err(DatasetError::Empty(dir.clone()));
            }
            for path in files {
                let bytes = std::fs::read(&path).map_err(|source| DatasetError::Io { path: path.clone(), source })?;
                let scene = Scene::from_bytes(&bytes)
                    .map_err(|e| DatasetError::Invalid { path: path.clone(), reason: e.to_string() })?;
                scenes.push(scene);
            }
        }
        let description = dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", ");
        Ok(SceneSet::Loaded { description: format!("{} scenes from {description}", scenes.len()), scenes })
    }

    /// Number of scenes.
    pub fn len(&self) -> usize {
        match self {
            SceneSet::Synthetic { count, .. } => *count,
            SceneSet::Loaded { scenes, .. } => scenes.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Scene `i` (`i < len`).
    pub fn get(&self, i: usize) -> Result<Scene, DatasetError> {
        match self {
            SceneSet::Synthetic { generator, seed, split, start, .. } => {
                let index = start + i as u64;
                synthetic::try_generate(generator, *seed, *split, index).map_err(|e| DatasetError::Generate {
                    seed: *seed,
                    split: split.as_str(),
                    index,
                    reason: e.to_string(),
                })
            }
            SceneSet::Loaded { scenes, .. } => Ok(scenes[i].clone()),
        }
    }

    /// Generates every scene now (for sets read many times, such as validation), on every core
    /// (each scene depends only on its index); the first scene that fails is the error.
    pub fn materialize(self) -> Result<SceneSet, DatasetError> {
        match self {
            SceneSet::Loaded { .. } => Ok(self),
            SceneSet::Synthetic { .. } => {
                let description = self.describe();
                let generated: Vec<Result<Scene, DatasetError>> =
                    (0..self.len()).into_par_iter().map(|i| self.get(i)).collect();
                let scenes = generated.into_iter().collect::<Result<Vec<_>, _>>()?;
                Ok(SceneSet::Loaded { scenes, description })
            }
        }
    }

    /// Where the scenes come from, in words (for model cards and logs).
    pub fn describe(&self) -> String {
        match self {
            SceneSet::Synthetic { seed, split, start, count, .. } => format!(
                "{count} synthetic scenes ({} split, seed {seed}, indices {start}..{}, generator v{})",
                split.as_str(),
                start + *count as u64,
                synthetic::GENERATOR_VERSION
            ),
            SceneSet::Loaded { description, .. } => description.clone(),
        }
    }
}

/// The scene files of a directory, sorted by name.
pub fn scene_files(dir: &Path) -> Result<Vec<PathBuf>, DatasetError> {
    let io = |source| DatasetError::Io { path: dir.to_path_buf(), source };
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        if path.is_file() && path.file_name().and_then(|n| n.to_str()).is_some_and(is_scene_file_name) {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

/// The scene index of sample `sample` (0-based, counted over the whole run) for a set of `len`
/// scenes: position `sample % len` of epoch `sample / len`'s permutation.
pub fn sample_scene(seed: u64, sample: u64, len: usize) -> usize {
    let epoch = sample / len as u64;
    let mut order: Vec<usize> = (0..len).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5ce4_e000_0000_0000 ^ epoch.wrapping_mul(0x9e37_79b9_7f4a_7c15));
    order.shuffle(&mut rng);
    order[(sample % len as u64) as usize]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_epoch_is_a_permutation_and_epochs_differ() {
        let n = 50;
        let epoch = |e: u64| (0..n as u64).map(|k| sample_scene(3, e * n as u64 + k, n)).collect::<Vec<_>>();
        let (a, b) = (epoch(0), epoch(1));
        let mut sorted = a.clone();
        sorted.sort();
        assert_eq!(sorted, (0..n).collect::<Vec<_>>());
        assert_ne!(a, b);
        assert_eq!(a, epoch(0));
    }

    #[test]
    fn an_empty_or_missing_directory_is_named() {
        let dir = std::env::temp_dir().join(format!("training-empty-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("tmp");
        let err = SceneSet::load_dirs(std::slice::from_ref(&dir)).expect_err("empty");
        assert!(err.to_string().contains("holds no scene files"), "{err}");
        std::fs::remove_dir_all(&dir).ok();
        let err = SceneSet::load_dirs(&[dir.join("missing")]).expect_err("missing");
        assert!(err.to_string().contains("missing"), "{err}");
    }
}
