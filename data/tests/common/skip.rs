//! Finding the real datasets, and recording each test that skips because they are absent.
//!
//! The datasets live in `../shared/data` beside the workspace; `SCENE_TRANSFORMER_SHARED_DATA`
//! points the tests elsewhere (a missing path shows what skips). A skipping test appends a line
//! to `skipped-tests.txt` in the target folder, because cargo hides what a passing test prints:
//! `scripts/test.sh` empties that file before `cargo test` and lists it afterwards. Also included
//! by `cli/tests/import.rs` (with `#[path]`), so it uses only the standard library.

use std::io::Write;
use std::path::{Path, PathBuf};

/// Where to look for the real datasets instead of `../shared/data`.
pub const SHARED_DATA_VAR: &str = "SCENE_TRANSFORMER_SHARED_DATA";

/// The list of skipped tests: `skipped-tests.txt` in the target folder (`CARGO_TARGET_DIR`, else
/// `target/`), one line a skip.
pub fn skipped_tests_file() -> PathBuf {
    let tmp = Path::new(env!("CARGO_TARGET_TMPDIR")); // <target folder>/tmp
    tmp.parent().unwrap_or(tmp).join("skipped-tests.txt")
}

/// `sub` in the real datasets' folder, or `None` after recording the calling test as skipped.
pub fn shared_data(sub: &str) -> Option<PathBuf> {
    let root = std::env::var_os(SHARED_DATA_VAR)
        .map_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"), PathBuf::from);
    let dir = root.join(sub);
    if dir.exists() {
        return Some(dir);
    }
    skip(&format!(
        "{} is absent (the real datasets: ../shared/data beside the project, or ${SHARED_DATA_VAR})",
        dir.display()
    ));
    None
}

/// Records the calling test (the test harness names its thread after it) as skipped for `reason`,
/// in [`skipped_tests_file`] and on stderr.
pub fn skip(reason: &str) {
    let thread = std::thread::current();
    let test = thread.name().unwrap_or("(unnamed test)");
    let line = format!("{} --test {} {test}: {reason}", env!("CARGO_PKG_NAME"), env!("CARGO_CRATE_NAME"));
    eprintln!("skipped: {line}");
    let file = skipped_tests_file();
    // One write per line: tests skip on several threads at once, and `writeln!` may write the
    // line and its newline separately, which ran two lines together.
    let written = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&file)
        .and_then(|mut f| f.write_all(format!("{line}\n").as_bytes()));
    if let Err(e) = written {
        eprintln!("cannot record the skip in {}: {e}", file.display());
    }
}
