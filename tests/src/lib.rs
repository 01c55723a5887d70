//! Shared helpers for the closed-loop tests: run a built-in scenario, with changes, and
//! summarise it exactly as `tracker-app` does.

use hal_sim::scenario::Scenario;
use tracker_app::metrics::{Summary, SummaryBuilder};
use tracker_app::record::file::encode_record;
use tracker_app::record::{Cycle, Entry, Event, Header, Tee, Truth};
use tracker_app::sim_run::{RunOptions, header, run_simulation};

/// The default scenario, `paper-simulation`.
pub fn default_scenario() -> Scenario {
    Scenario::built_in("paper-simulation").expect("the default scenario is valid")
}

/// A whole run's record, held in memory.
pub struct Recording {
    pub header: Header,
    pub entries: Vec<Entry>,
}

impl Recording {
    pub fn truths(&self) -> impl Iterator<Item = &Truth> {
        self.entries.iter().filter_map(|e| match e {
            Entry::Truth(t) => Some(t),
            _ => None,
        })
    }

    pub fn cycles(&self) -> impl Iterator<Item = &Cycle> {
        self.entries.iter().filter_map(|e| match e {
            Entry::Cycle(c) => Some(c),
            _ => None,
        })
    }

    pub fn events(&self) -> impl Iterator<Item = &Event> {
        self.entries.iter().filter_map(|e| match e {
            Entry::Event(ev) => Some(ev),
            _ => None,
        })
    }

    /// The last cycle of robot `id`.
    pub fn last_cycle(&self, id: u8) -> Option<&Cycle> {
        self.cycles().filter(|c| c.robot == id).last()
    }

    /// The record as `tracker-app` writes it to record.bin.
    pub fn bytes(&self) -> Vec<u8> {
        let mut all = vec![Entry::Header(self.header.clone())];
        all.extend(self.entries.iter().cloned());
        encode_record(&all).expect("entries encode")
    }
}

/// Runs `scenario` with `seed` for `duration_s` and returns the record and summary.
pub fn run(scenario: &Scenario, seed: u64, duration_s: f64) -> (Recording, Summary) {
    let head = header(scenario, seed);
    let mut entries = Vec::new();
    let mut summary = SummaryBuilder::new(head.expectation.clone(), head.robot_ids.clone());
    run_simulation(
        scenario,
        RunOptions { seed, duration_s },
        &mut Tee(&mut entries, &mut summary),
    )
    .expect("the simulated run completes");
    // The header went to the sinks first; the recording keeps it apart.
    let entries: Vec<Entry> = entries
        .into_iter()
        .filter(|e| !matches!(e, Entry::Header(_)))
        .collect();
    (
        Recording {
            header: head,
            entries,
        },
        summary.finish(),
    )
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

pub mod fuzz;
