//! `tracker-app montecarlo`: seeded runs in parallel, summarised per variant (in progress).

use std::path::PathBuf;

use hal_sim::scenario::Scenario;

#[derive(Debug, Clone)]
pub struct MonteCarloOptions {
    /// Runs per variant, seeds first_seed .. first_seed + runs.
    pub runs: usize,
    pub first_seed: u64,
    /// Simulated seconds per run (default: the scenario's).
    pub duration_s: Option<f64>,
    /// Worker threads (default: all cores).
    pub threads: Option<usize>,
    /// Also run every variant the core offers, not only the scenario as written.
    pub variants: bool,
    /// Directory for montecarlo.md and montecarlo.json.
    pub output: PathBuf,
}

#[derive(Debug, thiserror::Error)]
pub enum MonteCarloError {
    #[error("the Monte Carlo evaluation is not built yet")]
    NotBuilt,
}

/// Runs the evaluation and writes its tables; returns the Markdown table.
pub fn run(scenario: &Scenario, options: &MonteCarloOptions) -> Result<String, MonteCarloError> {
    let _ = (scenario, options);
    Err(MonteCarloError::NotBuilt)
}
