//! The subcommands, one module each (its clap arguments and its `run`), and what
//! several of them share: the exit-status classes of a failure, the baud rates, the
//! Ctrl-C flag, loading a team, and the summary a run prints.

pub mod calibrate;
pub mod design;
pub mod export;
pub mod khepera;
pub mod montecarlo;
pub mod plot;
pub mod probe;
pub mod rehearse;
pub mod run;
pub mod score;
pub mod sim;
pub mod supervised;
pub mod team_key;

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context as _;
use eval::metrics::Summary;
use team_file::Team;

/// Failures sorted by whose fault they are, for the exit status.
pub enum Failure {
    BadInput(anyhow::Error),
    Runtime(anyhow::Error),
    /// The control loop ended with this status and has said why itself.
    Reported(u8),
}

/// A failure of the user's making, said in `message`.
pub fn bad_input(message: String) -> Failure {
    Failure::BadInput(anyhow::anyhow!(message))
}

/// The team file at `config`, else the scenario shipped by that name.
pub fn load_team(config: Option<&Path>, scenario: &str) -> Result<Team, Failure> {
    match config {
        Some(path) => Team::load(path),
        None => Team::built_in(scenario),
    }
    .map_err(|e| Failure::BadInput(e.into()))
}

/// A flag that Ctrl-C, SIGTERM and SIGHUP set.
pub fn stop_on_ctrl_c() -> Result<Arc<AtomicBool>, Failure> {
    let stop = Arc::new(AtomicBool::new(false));
    let handler_flag = stop.clone();
    ctrlc::set_handler(move || handler_flag.store(true, Ordering::Relaxed))
        .context("cannot install the Ctrl-C handler")
        .map_err(Failure::Runtime)?;
    Ok(stop)
}

/// A run's summary, and where its outputs are.
pub fn print_summary(title: &str, s: &Summary, elapsed_s: f64, dir: &Path) {
    print!("{}", eval::report::summary_text(title, s, elapsed_s));
    println!("  outputs in {}", dir.display());
}
