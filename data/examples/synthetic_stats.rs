//! Generates synthetic scenes and prints their statistics and the generation time.
//!
//! `cargo run -p data --example synthetic_stats -- [count] [split] [seed]` (defaults: 200 train 0).

use data::synthetic::{GeneratorConfig, Split, generate, stats};
use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let count: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(200);
    let split: Split = match args.next().map(|a| a.parse()) {
        Some(Ok(s)) => s,
        Some(Err(e)) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
        None => Split::Train,
    };
    let seed: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(0);
    let config = GeneratorConfig::default();
    let start = Instant::now();
    let scenes: Vec<_> = (0..count).map(|i| generate(&config, seed, split, i)).collect();
    let elapsed = start.elapsed();
    println!("{}", stats(&scenes));
    println!(
        "generated {count} {split} scenes of seed {seed} in {:.2} s ({:.1} ms per scene)",
        elapsed.as_secs_f64(),
        1000.0 * elapsed.as_secs_f64() / count.max(1) as f64
    );
}
