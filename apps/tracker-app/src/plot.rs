//! `tracker-app plot RUN_DIR`: the paper's figures from a run (in progress).

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("plotting is not built yet")]
    NotBuilt,
}

/// Draws the figures of the run in `run_dir` into `out_dir` (default
/// `run_dir/figures`) and returns the files written.
pub fn plot_run(run_dir: &Path, out_dir: Option<&Path>) -> Result<Vec<PathBuf>, PlotError> {
    let _ = (run_dir, out_dir);
    Err(PlotError::NotBuilt)
}
