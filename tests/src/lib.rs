//! Shared helpers for the closed-loop tests: run a built-in scenario, with changes, and
//! summarise it exactly as `tracker-app` does.

use hal_sim::scenario::Scenario;
use tracker_app::metrics::Summary;
use tracker_app::record::RunRecord;
use tracker_app::sim_run::{RunOptions, expectation, run_simulation};

/// The default scenario, `paper-simulation`.
pub fn default_scenario() -> Scenario {
    Scenario::built_in("paper-simulation").expect("the default scenario is valid")
}

/// Runs `scenario` with `seed` for `duration_s` and returns the record and summary.
pub fn run(scenario: &Scenario, seed: u64, duration_s: f64) -> (RunRecord, Summary) {
    let record = run_simulation(scenario, RunOptions { seed, duration_s })
        .expect("the simulated run completes");
    let summary = Summary::compute(&record, &expectation(scenario));
    (record, summary)
}

/// Runs several seeds, two at a time (the machines have two cores).
pub fn run_seeds(scenario: &Scenario, seeds: &[u64], duration_s: f64) -> Vec<(u64, Summary)> {
    let mut results: Vec<(u64, Summary)> = Vec::new();
    for chunk in seeds.chunks(2) {
        let chunk_results: Vec<(u64, Summary)> = std::thread::scope(|scope| {
            let handles: Vec<_> = chunk
                .iter()
                .map(|&seed| scope.spawn(move || (seed, run(scenario, seed, duration_s).1)))
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("run thread"))
                .collect()
        });
        results.extend(chunk_results);
    }
    results
}

/// The CSV of a run, as `tracker-app` writes it.
pub fn csv(record: &RunRecord) -> String {
    let mut bytes = Vec::new();
    record.write_csv(&mut bytes).expect("writing to memory");
    String::from_utf8(bytes).expect("CSV is UTF-8")
}

pub mod fuzz;
