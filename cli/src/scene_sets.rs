//! The command-line description of a scene set, shared by `train`, `eval` and `bench`:
//! synthetic scenes by count, split and seed, or directories of scene files.

use data::synthetic::Split;
use std::path::PathBuf;
use training::SceneSet;

/// Builds a [`SceneSet`] from a synthetic count or directories (exactly one).
pub fn scene_set(dirs: &[PathBuf], synthetic: Option<usize>, split: Split, seed: u64) -> anyhow::Result<SceneSet> {
    match (dirs.is_empty(), synthetic) {
        (false, None) => Ok(SceneSet::load_dirs(dirs)?),
        (true, Some(count)) => Ok(SceneSet::synthetic(seed, split, 0, count)),
        (false, Some(_)) => anyhow::bail!("give scene directories or a synthetic count, not both"),
        (true, None) => anyhow::bail!("no scenes: give scene directories or a synthetic count"),
    }
}
