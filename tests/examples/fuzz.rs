//! Long fuzzing runs of every parser that reads outside input.
//!
//!     cargo run --release -p integration-tests --example fuzz -- [INPUTS_PER_TARGET] [SEED]
//!
//! Prints, per target, how many inputs it took and how many it accepted; exits 1 with
//! the reproducing seed, index and input on the first panic.

use std::time::Instant;

use integration_tests::fuzz::{fuzz, targets};

fn main() -> std::process::ExitCode {
    let inputs: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(2_000_000);
    let seed: u64 = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    // A panic is caught and reported below; the default hook would print each one.
    std::panic::set_hook(Box::new(|_| {}));
    println!("| target | inputs | accepted | rejected | seconds |");
    println!("|---|---:|---:|---:|---:|");
    for (name, target, seeds, max_len) in targets() {
        // Configuration files are slower to parse: a tenth as many.
        let count = if max_len > 2000 { inputs / 10 } else { inputs };
        let start = Instant::now();
        match fuzz(name, target, &seeds, max_len, count, seed) {
            Ok(stats) => println!(
                "| {name} | {} | {} | {} | {:.1} |",
                stats.inputs,
                stats.accepted,
                stats.rejected,
                start.elapsed().as_secs_f64()
            ),
            Err(failure) => {
                println!(
                    "PANIC in {}: seed {} index {} input {:?}",
                    failure.target,
                    failure.seed,
                    failure.index,
                    String::from_utf8_lossy(&failure.input)
                );
                return std::process::ExitCode::from(1);
            }
        }
    }
    std::process::ExitCode::SUCCESS
}
