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
pub mod progress;
pub mod report;
pub mod score;

use std::path::Path;

use run_record::OutputError;
use run_record::dir::SUMMARY_FILE;

use crate::metrics::Summary;

/// Writes `summary.json` into `dir`.
pub fn write_summary(dir: &Path, summary: &Summary) -> Result<(), OutputError> {
    let path = dir.join(SUMMARY_FILE);
    let json = serde_json::to_string_pretty(summary).map_err(|e| OutputError::Write {
        path: path.clone(),
        reason: e.to_string(),
    })?;
    std::fs::write(&path, json + "\n").map_err(|e| OutputError::Write {
        path,
        reason: e.to_string(),
    })
}
