//! Shared helpers for the closed-loop tests: run a built-in scenario, with changes, and
//! summarise it exactly as `tracker-app` does.

use eval::metrics::{Summary, SummaryBuilder};
use run_record::file::encode_record;
use run_record::{Cycle, Entry, Event, Header, Tee, Truth};
use runner::sim_run::{RunOptions, header, run_simulation};
use team_file::{Team, TeamFile};

/// The default scenario, `paper-simulation`, as a file to change; [`run`] checks it.
pub fn default_scenario() -> TeamFile {
    Team::built_in("paper-simulation")
        .expect("the default scenario is valid")
        .file()
        .clone()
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

/// Checks `scenario`, runs it with `seed` for `duration_s` and returns the record and
/// summary.
pub fn run(scenario: &TeamFile, seed: u64, duration_s: f64) -> (Recording, Summary) {
    let team = Team::new(scenario.clone(), "the test's scenario").expect("a valid scenario");
    run_team(&team, seed, duration_s)
}

/// [`run`] for a team already checked.
pub fn run_team(scenario: &Team, seed: u64, duration_s: f64) -> (Recording, Summary) {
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
pub fn run_seeds(scenario: &TeamFile, seeds: &[u64], duration_s: f64) -> Vec<(u64, Summary)> {
    let team = Team::new(scenario.clone(), "the test's scenario").expect("a valid scenario");
    let scenario = &team;
    let mut results: Vec<(u64, Summary)> = Vec::new();
    for chunk in seeds.chunks(2) {
        let chunk_results: Vec<(u64, Summary)> = std::thread::scope(|scope| {
            let handles: Vec<_> = chunk
                .iter()
                .map(|&seed| scope.spawn(move || (seed, run_team(scenario, seed, duration_s).1)))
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
