//! Rebuilds the server when the embedded directories change: `include_dir!` alone does not tell
//! cargo to look at them, so a new default scene or model would otherwise not be picked up.

fn main() {
    println!("cargo::rerun-if-changed=../static/scenes");
    println!("cargo::rerun-if-changed=../static/models");
}
