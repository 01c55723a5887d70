//! The evaluation: what a run achieved, judged from its record. The summary of a
//! run as its entries stream (`metrics`), hardware runs scored against the emulated
//! world's truth (`score`), seeded Monte Carlo runs and generated robustness suites
//! against the Cramer-Rao bound (`montecarlo`), the search for the formation with
//! the smallest bound (`design`), and the summary as the text a run prints
//! (`report`).
//!
//! It reads records and runs simulations through the runners; it draws nothing, has
//! no command line, and never drives a robot.

pub mod design;
pub mod metrics;
pub mod montecarlo;
pub mod outcome;
pub mod progress;
pub mod report;
pub mod score;

use std::path::Path;

use run_record::OutputError;
use run_record::dir::SUMMARY_FILE;

use crate::metrics::Summary;

/// Room kept for the summary: far above a team of 8 robots' (about 9 KB).
const SUMMARY_RESERVE_BYTES: usize = 32 * 1024;

/// Writes `summary.json` into `dir`, whole (a temporary file renamed over it). If that
/// cannot be written (a full disk), the summary goes into the room
/// [`reserve_summary`] kept, in place.
pub fn write_summary(dir: &Path, summary: &Summary) -> Result<(), OutputError> {
    let path = dir.join(SUMMARY_FILE);
    let json = serde_json::to_string_pretty(summary).map_err(|e| OutputError::Write {
        path: path.clone(),
        reason: e.to_string(),
    })? + "\n";
    match run_record::dir::write_whole(&path, json.as_bytes()) {
        Ok(()) => Ok(()),
        Err(error) => write_in_reserve(&path, json.as_bytes()).map_err(|_| error),
    }
}

/// Writes `summary.json` as a run that has not ended yet, padded to keep room for the
/// last summary: a run killed before its end leaves this, and on a full disk the
/// last summary is written into its room.
pub fn reserve_summary(dir: &Path) -> Result<(), OutputError> {
    let mut json = serde_json::json!({
        "outcome": {"failed": "the run did not end: it is running, or its process was killed"}
    })
    .to_string();
    json.push('\n');
    let padded = format!("{json:<SUMMARY_RESERVE_BYTES$}");
    run_record::dir::write_whole(&dir.join(SUMMARY_FILE), padded.as_bytes())
}

/// Overwrites the reserved file in place (its blocks are already the file's, so a full
/// disk does not refuse them), then cuts it to `bytes`.
fn write_in_reserve(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write as _;
    let mut file = std::fs::OpenOptions::new().write(true).open(path)?;
    if file.metadata()?.len() < bytes.len() as u64 {
        return Err(std::io::Error::other("no room kept for the summary"));
    }
    file.write_all(bytes)?;
    file.set_len(bytes.len() as u64)?;
    file.sync_all()
}
