//! `tracker-app score`: the summary of a run directory's record, and of hardware runs
//! (one record per robot, no ground truth) scored against the truth the emulator wrote.
//!
//! Scoring hardware runs merges them into the one entry stream a simulated run of the
//! team would have recorded: the team's header, then per control-period slot the truth
//! (interpolated from the truth file at the slot's instant) and every robot's cycle of
//! that slot, and feeds it to the simulator's own [`SummaryBuilder`]. The robots stamp
//! each cycle with when it really started, a little after its slot; cycles are grouped
//! by slot, as the simulator's lockstep ticks group them. Times in the merged stream are
//! world time, the truth's `time_s`, so the summary reads like a simulated run's.

pub mod truth;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use team_file::{Team, TeamError};
use thiserror::Error;
use tracker_core::time::{Span, Time};

use crate::metrics::{Summary, SummaryBuilder};
use crate::outcome::{Outcome, RecordCheck};
use run_record::OutputError;
use run_record::dir::CONFIG_FILE;
use run_record::file::RECORD_FILE;
use run_record::{Entry, Header, RecordError, RecordReader, RecordStatus, Sink, Source, Truth};
use truth::{TruthError, TruthTable};

#[derive(Debug, Error)]
pub enum ScoreError {
    #[error(transparent)]
    Record(#[from] RecordError),
    #[error(transparent)]
    Truth(#[from] TruthError),
    /// The run's config.toml, which names the team's robots (its path is in the error).
    #[error("{source}")]
    Team {
        dir: PathBuf,
        source: Box<TeamError>,
    },
    #[error(
        "{dir} is a simulated run: it carries its own ground truth (score it alone, without --truth)"
    )]
    Simulated { dir: PathBuf },
    #[error("{dir} holds the emulator's ground truth, not a robot's run: give it to --truth")]
    TruthAsRun { dir: PathBuf },
    #[error("{dir} and {other} are runs of different teams: {what}")]
    DifferentTeams {
        dir: PathBuf,
        other: PathBuf,
        what: String,
    },
    #[error("{dir} and {other} are both runs of robot {id}: give one run per robot")]
    SameRobot {
        id: u8,
        dir: PathBuf,
        other: PathBuf,
    },
    #[error(
        "{truth} has no truth for robot {id} (it has robots {found}): is it the truth of this team's run?"
    )]
    NoTruthColumns {
        id: u8,
        truth: PathBuf,
        found: String,
    },
    #[error(
        "no cycle of the runs falls within the truth's time: the runs' cycles are at clock {runs}, {truth} covers {covered}; were they recorded together?"
    )]
    NoOverlap {
        runs: String,
        truth: PathBuf,
        covered: String,
    },
    #[error("{dir}: the record goes back in time at {at} (after {last})")]
    Backwards { dir: PathBuf, at: Time, last: Time },
    #[error("no run directory given")]
    NoRuns,
    #[error("scoring several runs together needs --truth FILE, their ground truth")]
    SeveralWithoutTruth,
    #[error(
        "{0} holds a run's record: writing the score there would replace the run's own summary.json; choose another --output"
    )]
    OutputIsARun(PathBuf),
    #[error(transparent)]
    Output(#[from] OutputError),
}

impl ScoreError {
    /// Whether the user gave something wrong (exit 2) rather than the output failing.
    pub fn is_bad_input(&self) -> bool {
        !matches!(self, ScoreError::Output(_))
    }
}

/// Where a record's entries come from: the file, or a vector in tests.
pub trait Entries {
    fn next_entry(&mut self) -> Result<Option<Entry>, RecordError>;

    /// Whether the source ended inside an entry (a killed run).
    fn truncated(&self) -> bool {
        false
    }

    /// What the reader found, once read (None for a source that is no file).
    fn status(&self) -> Option<RecordStatus> {
        None
    }
}

impl<R: std::io::Read> Entries for RecordReader<R> {
    fn next_entry(&mut self) -> Result<Option<Entry>, RecordError> {
        RecordReader::next_entry(self)
    }
    fn truncated(&self) -> bool {
        RecordReader::truncated(self)
    }
    fn status(&self) -> Option<RecordStatus> {
        Some(RecordReader::status(self))
    }
}

impl Entries for std::vec::IntoIter<Entry> {
    fn next_entry(&mut self) -> Result<Option<Entry>, RecordError> {
        Ok(self.next())
    }
}

/// One robot's hardware run: its header, its team's robot ids (from its config.toml),
/// and its entries after the header.
pub struct RobotRun<E> {
    pub dir: PathBuf,
    pub header: Header,
    pub team_ids: Vec<u8>,
    pub entries: E,
}

impl<E> RobotRun<E> {
    fn robot_id(&self) -> Option<u8> {
        match self.header.source {
            Source::Hardware { robot_id, .. } => Some(robot_id),
            Source::Simulation { .. } | Source::EmulatorTruth { .. } => None,
        }
    }
}

pub type FileRun = RobotRun<RecordReader<std::io::BufReader<std::fs::File>>>;

/// Opens a run directory: its record's header and its team.
pub fn open_run(dir: &Path) -> Result<FileRun, ScoreError> {
    let mut entries = RecordReader::open(&dir.join(RECORD_FILE))?;
    let header = entries.header()?;
    let team = Team::load(&dir.join(CONFIG_FILE)).map_err(|source| ScoreError::Team {
        dir: dir.to_path_buf(),
        source: Box::new(source),
    })?;
    Ok(RobotRun {
        dir: dir.to_path_buf(),
        header,
        team_ids: team.robots.iter().map(|r| r.id).collect(),
        entries,
    })
}

/// What the merge did besides feeding the summary.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MergeStats {
    /// Slots scored (each has a truth entry).
    pub ticks: u64,
    /// Per run, in team order: the robot and its cycles before the truth starts and
    /// after it ends (not scored).
    pub unscored: Vec<Unscored>,
    /// Team robots no run was given for.
    pub missing: Vec<u8>,
    /// Records that end inside an entry.
    pub truncated: Vec<PathBuf>,
    /// The truth's rows with a clock, and the line of a cut last row it ignored.
    pub truth_samples: usize,
    /// The truth record was cut short (a killed emulator).
    pub truth_cut_short: bool,
    /// What the reader found in each run's record, and in the truth's (last).
    pub records: Vec<(PathBuf, RecordStatus)>,
}

impl MergeStats {
    /// What the merge left out, as lines to print after the summary (indented as its
    /// lines are).
    pub fn notes(&self) -> Vec<String> {
        let mut notes = Vec::new();
        let unscored: Vec<String> = self
            .unscored
            .iter()
            .filter(|u| u.before + u.after > 0)
            .map(|u| {
                format!(
                    "robot {}: {} before the truth starts, {} after it ends",
                    u.robot, u.before, u.after
                )
            })
            .collect();
        notes.push(format!(
            "  cycles not scored:    {}",
            if unscored.is_empty() {
                "none (every cycle is within the truth's time)".to_string()
            } else {
                unscored.join("; ")
            }
        ));
        notes.push(format!(
            "  truth:                {} samples{}",
            self.truth_samples,
            if self.truth_cut_short {
                "; the record was cut short (the emulator killed?): scored up to its last whole block"
            } else {
                ""
            }
        ));
        if !self.missing.is_empty() {
            notes.push(format!(
                "  robots without a run: {:?} (the target is never in all views)",
                self.missing
            ));
        }
        notes
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Unscored {
    pub robot: u8,
    pub before: u64,
    pub after: u64,
}

/// The checked plan of a merge: the team's header and how the truth maps onto it.
struct Plan {
    header: Header,
    /// For each team robot, its column group in the truth file.
    truth_columns: Vec<usize>,
    /// Runs in team order: indices into the caller's runs.
    order: Vec<usize>,
    missing: Vec<u8>,
}

fn plan<E>(runs: &[RobotRun<E>], truth: &TruthTable) -> Result<Plan, ScoreError> {
    let Some(first) = runs.first() else {
        return Err(ScoreError::NoRuns);
    };
    let mut by_id: HashMap<u8, usize> = HashMap::new();
    for (index, run) in runs.iter().enumerate() {
        let Some(id) = run.robot_id() else {
            let dir = run.dir.clone();
            return Err(match run.header.source {
                Source::EmulatorTruth { .. } => ScoreError::TruthAsRun { dir },
                _ => ScoreError::Simulated { dir },
            });
        };
        let differ = |what: String| ScoreError::DifferentTeams {
            dir: first.dir.clone(),
            other: run.dir.clone(),
            what,
        };
        let (a, b) = (&first.header, &run.header);
        if a.scenario != b.scenario {
            return Err(differ(format!("'{}' and '{}'", a.scenario, b.scenario)));
        }
        if first.team_ids != run.team_ids {
            return Err(differ(format!(
                "robots {:?} and {:?}",
                first.team_ids, run.team_ids
            )));
        }
        if a.control_period != b.control_period {
            return Err(differ(format!(
                "control periods {} and {}",
                a.control_period, b.control_period
            )));
        }
        if a.expectation != b.expectation {
            return Err(differ(
                "their formations, event periods or bearing noise differ".into(),
            ));
        }
        if !run.team_ids.contains(&id) {
            return Err(differ(format!(
                "robot {id} is not among its own team's robots {:?}",
                run.team_ids
            )));
        }
        if let Some(&other) = by_id.get(&id) {
            return Err(ScoreError::SameRobot {
                id,
                dir: runs[other].dir.clone(),
                other: run.dir.clone(),
            });
        }
        by_id.insert(id, index);
    }
    // Runs first, so that the error names a run's robot when both lack columns.
    let run_ids = runs.iter().filter_map(|r| r.robot_id());
    let mut truth_columns = HashMap::new();
    for id in run_ids.chain(first.team_ids.iter().copied()) {
        let column = truth
            .robot_ids()
            .iter()
            .position(|&t| t == id)
            .ok_or_else(|| ScoreError::NoTruthColumns {
                id,
                truth: truth.path().to_path_buf(),
                found: format!("{:?}", truth.robot_ids()),
            })?;
        truth_columns.insert(id, column);
    }
    let team_ids = first.team_ids.clone();
    let header = Header {
        robot_ids: team_ids.clone(),
        // The record format has no merged source; the first run's stands for the team.
        ..first.header.clone()
    };
    Ok(Plan {
        header,
        truth_columns: team_ids.iter().map(|id| truth_columns[id]).collect(),
        order: team_ids
            .iter()
            .filter_map(|id| by_id.get(id).copied())
            .collect(),
        missing: team_ids
            .iter()
            .copied()
            .filter(|id| !by_id.contains_key(id))
            .collect(),
    })
}

/// A run being read slot by slot.
struct Cursor<E> {
    run: RobotRun<E>,
    robot: u8,
    ahead: Option<Entry>,
    /// The next slot's entries, once read.
    group: Option<(i64, Vec<Entry>)>,
    last: Option<Time>,
    first_cycle: Option<Time>,
    last_cycle: Option<Time>,
}

impl<E: Entries> Cursor<E> {
    /// Reads the entries of the next slot that has any (a cycle and its fixes, plan
    /// and events share its time).
    fn fill(&mut self, period: Span) -> Result<(), ScoreError> {
        if self.group.is_some() {
            return Ok(());
        }
        let mut slot = None;
        let mut entries = Vec::new();
        loop {
            let entry = match self.ahead.take() {
                Some(entry) => entry,
                None => match self.run.entries.next_entry()? {
                    Some(entry) => entry,
                    None => break,
                },
            };
            // A hardware record has neither; a second header would be a corrupt file.
            let Some(time) = entry.time().filter(|_| !matches!(entry, Entry::Truth(_))) else {
                continue;
            };
            if let Some(last) = self.last
                && time < last
            {
                return Err(ScoreError::Backwards {
                    dir: self.run.dir.clone(),
                    at: time,
                    last,
                });
            }
            self.last = Some(time);
            let entry_slot = time.periods(period).unwrap_or(0);
            match slot {
                None => slot = Some(entry_slot),
                Some(s) if s != entry_slot => {
                    self.ahead = Some(entry);
                    break;
                }
                Some(_) => {}
            }
            if matches!(entry, Entry::Cycle(_)) {
                self.first_cycle.get_or_insert(time);
                self.last_cycle = Some(time);
            }
            entries.push(entry);
        }
        self.group = slot.map(|s| (s, entries));
        Ok(())
    }
}

/// The entry with every instant in it passed through `map` (spans are kept).
pub fn map_times(entry: Entry, map: impl Fn(Time) -> Time) -> Entry {
    match entry {
        Entry::Cycle(mut c) => {
            c.time = map(c.time);
            if let Some(e) = &mut c.estimate {
                e.time = map(e.time);
            }
            Entry::Cycle(c)
        }
        Entry::Fix(mut f) => {
            f.time = map(f.time);
            f.fix_time = map(f.fix_time);
            Entry::Fix(f)
        }
        Entry::Plan(mut p) => {
            p.time = map(p.time);
            Entry::Plan(p)
        }
        Entry::Forged(mut f) => {
            f.time = map(f.time);
            f.stamp = map(f.stamp);
            Entry::Forged(f)
        }
        Entry::Event(mut e) => {
            e.time = map(e.time);
            e.what.map_times(map);
            Entry::Event(e)
        }
        Entry::Truth(mut t) => {
            t.time = map(t.time);
            Entry::Truth(t)
        }
        header @ Entry::Header(_) => header,
    }
}

/// Every instant of an entry moved to the start of its slot, then to world time: a
/// fix then finds the truth of its bearings' slot, as in simulation.
fn to_world(entry: Entry, period: Span, offset: Span) -> Entry {
    map_times(entry, |t| {
        Time::ZERO + period.times(t.periods(period).unwrap_or(0)) - offset
    })
}

/// A merge of hardware runs with their truth, checked and ready to stream.
pub struct Merger<'t, E> {
    plan: Plan,
    cursors: Vec<Cursor<E>>,
    truth: &'t TruthTable,
}

impl<'t, E: Entries> Merger<'t, E> {
    /// Checks the runs against each other and the truth: refuses runs of different
    /// teams, two runs of one robot, a simulated run and robots without truth columns.
    pub fn new(runs: Vec<RobotRun<E>>, truth: &'t TruthTable) -> Result<Self, ScoreError> {
        let plan = plan(&runs, truth)?;
        let mut runs: Vec<Option<RobotRun<E>>> = runs.into_iter().map(Some).collect();
        let cursors = plan
            .order
            .iter()
            .filter_map(|&i| runs[i].take())
            .map(|run| Cursor {
                robot: run.robot_id().unwrap_or(0),
                run,
                ahead: None,
                group: None,
                last: None,
                first_cycle: None,
                last_cycle: None,
            })
            .collect();
        Ok(Self {
            plan,
            cursors,
            truth,
        })
    }

    /// The team's header: every robot id, the runs' expectation and camera.
    pub fn header(&self) -> &Header {
        &self.plan.header
    }

    /// Streams the merged record into `sink`: the header, then per slot the truth and
    /// each robot's cycle, leaving out the slots outside the truth's clock range. An
    /// error when no slot is within it.
    pub fn run(mut self, sink: &mut impl Sink) -> Result<MergeStats, ScoreError> {
        let period = self.plan.header.control_period;
        let offset = self.truth.world_offset();
        let (truth_first, truth_last) = self.truth.clock_range();
        let mut stats = MergeStats {
            unscored: self
                .cursors
                .iter()
                .map(|c| Unscored {
                    robot: c.robot,
                    ..Unscored::default()
                })
                .collect(),
            missing: self.plan.missing.clone(),
            truth_samples: self.truth.samples(),
            truth_cut_short: self.truth.cut_short,
            ..MergeStats::default()
        };
        sink.record(&Entry::Header(self.plan.header.clone()))?;
        loop {
            for cursor in &mut self.cursors {
                cursor.fill(period)?;
            }
            let Some(slot) = self
                .cursors
                .iter()
                .filter_map(|c| c.group.as_ref().map(|(s, _)| *s))
                .min()
            else {
                break;
            };
            let clock = Time::ZERO + period.times(slot);
            let sample = self.truth.at(clock);
            if let Some(sample) = &sample {
                sink.record(&Entry::Truth(Truth {
                    time: clock - offset,
                    target: sample.target,
                    robots: self
                        .plan
                        .truth_columns
                        .iter()
                        .filter_map(|&c| sample.robots.get(c).copied())
                        .collect(),
                }))?;
                stats.ticks += 1;
            }
            for (cursor, unscored) in self.cursors.iter_mut().zip(&mut stats.unscored) {
                let Some((_, entries)) = cursor.group.take_if(|(s, _)| *s == slot) else {
                    continue;
                };
                if sample.is_some() {
                    for entry in entries {
                        sink.record(&to_world(entry, period, offset))?;
                    }
                    continue;
                }
                let cycles = entries
                    .iter()
                    .filter(|e| matches!(e, Entry::Cycle(_)))
                    .count() as u64;
                if clock < truth_first {
                    unscored.before += cycles;
                } else {
                    unscored.after += cycles;
                }
            }
        }
        sink.flush()?;
        stats.truncated = self
            .cursors
            .iter()
            .filter(|c| c.run.entries.truncated())
            .map(|c| c.run.dir.clone())
            .collect();
        stats.records = self
            .cursors
            .iter()
            .filter_map(|c| Some((c.run.dir.join(RECORD_FILE), c.run.entries.status()?)))
            .chain(
                self.truth
                    .status
                    .clone()
                    .map(|s| (self.truth.path().to_path_buf(), s)),
            )
            .collect();
        if stats.ticks == 0 {
            let spans: Vec<String> = self
                .cursors
                .iter()
                .map(|c| match (c.first_cycle, c.last_cycle) {
                    (Some(a), Some(b)) => format!("robot {} {a} to {b}", c.robot),
                    _ => format!("robot {} none", c.robot),
                })
                .collect();
            return Err(ScoreError::NoOverlap {
                runs: spans.join(", "),
                truth: self.truth.path().to_path_buf(),
                covered: format!("{truth_first} to {truth_last}"),
            });
        }
        Ok(stats)
    }
}

/// A score: the team's header, the summary and what went into it.
#[derive(Debug)]
pub struct Scored {
    pub header: Header,
    pub summary: Summary,
    pub stats: MergeStats,
}

impl Scored {
    /// The summary's title: the team, its robots, and the truth they were scored
    /// against.
    pub fn title(&self, truth: &Path) -> String {
        let ids: Vec<String> = self.header.robot_ids.iter().map(u8::to_string).collect();
        let missing: Vec<String> = self.stats.missing.iter().map(u8::to_string).collect();
        let missing = match missing.as_slice() {
            [] => String::new(),
            [one] => format!("; NO RUN of robot {one}"),
            many => format!("; NO RUN of robots {}", many.join(", ")),
        };
        format!(
            "{} (robots {}{missing}) scored against {}",
            self.header.scenario,
            ids.join(", "),
            truth.display()
        )
    }
}

/// Scores hardware run directories, one per robot, against a truth file.
pub fn score_runs(dirs: &[PathBuf], truth: &Path) -> Result<Scored, ScoreError> {
    let truth = TruthTable::load(truth)?;
    let runs = dirs
        .iter()
        .map(|dir| open_run(dir))
        .collect::<Result<Vec<_>, _>>()?;
    score_merged(runs, &truth, &mut ())
}

/// [`score_runs`], also writing the scored run into `out` as a run directory of its
/// own: the merged record with the truth in it (record.bin), the first run's
/// config.toml and summary.json, which `plot` and `export` take as a simulated run's.
/// `out` must not hold a run already.
pub fn score_runs_into(dirs: &[PathBuf], truth: &Path, out: &Path) -> Result<Scored, ScoreError> {
    if out.join(RECORD_FILE).exists() {
        return Err(ScoreError::OutputIsARun(out.to_path_buf()));
    }
    let unwritable = |source| OutputError::Unwritable {
        path: out.to_path_buf(),
        source,
    };
    std::fs::create_dir_all(out).map_err(unwritable)?;
    let truth = TruthTable::load(truth)?;
    let runs = dirs
        .iter()
        .map(|dir| open_run(dir))
        .collect::<Result<Vec<_>, _>>()?;
    let mut record = run_record::file::RecordWriter::create(&out.join(RECORD_FILE))?;
    let scored = score_merged(runs, &truth, &mut record)?;
    record.end(run_record::file::RunOutcome::Completed)?;
    if let Some(first) = dirs.first() {
        let config = run_record::dir::CONFIG_FILE;
        std::fs::copy(first.join(config), out.join(config)).map_err(unwritable)?;
    }
    crate::write_summary(out, &scored.summary)?;
    Ok(scored)
}

/// Merges the runs with the truth, streams the merged record into `also` and
/// summarises it with the simulator's [`SummaryBuilder`].
pub fn score_merged<E: Entries>(
    runs: Vec<RobotRun<E>>,
    truth: &TruthTable,
    also: &mut impl Sink,
) -> Result<Scored, ScoreError> {
    let merger = Merger::new(runs, truth)?;
    let header = merger.header().clone();
    let mut builder = SummaryBuilder::new(header.expectation.clone(), header.robot_ids.clone());
    let stats = merger.run(&mut run_record::Tee(&mut builder, also))?;
    let mut summary = builder.finish();
    summary.record = records_check(&stats.records);
    Ok(Scored {
        header,
        summary,
        stats,
    })
}

/// The records of a merge in one check: whole if every one is, else each one's state.
fn records_check(records: &[(PathBuf, RecordStatus)]) -> Option<RecordCheck> {
    if records.is_empty() {
        return None;
    }
    let complete = records.iter().all(|(_, s)| s.is_complete());
    let status = if complete {
        "complete (every run's and the truth's)".to_string()
    } else {
        records
            .iter()
            .filter(|(_, s)| !s.is_complete())
            .map(|(path, s)| format!("{}: {s}", path.display()))
            .collect::<Vec<_>>()
            .join("; ")
    };
    Some(RecordCheck { complete, status })
}

/// The summary of one run directory's own record (`tracker-app score DIR`), with what
/// the reader found in it (also in the summary's `record` and `outcome`).
pub fn score_record(dir: &Path) -> Result<(Header, Summary, RecordStatus), ScoreError> {
    let mut reader = RecordReader::open(&dir.join(RECORD_FILE))?;
    let header = reader.header()?;
    let mut summary = SummaryBuilder::new(header.expectation.clone(), header.robot_ids.clone());
    // The header too: its source and camera shape the summary as they did the run's.
    summary.record(&Entry::Header(header.clone()))?;
    while let Some(entry) = reader.next_entry()? {
        summary.record(&entry)?;
    }
    let status = reader.status();
    let mut summary = summary.finish();
    summary.record = Some(RecordCheck::from(&status));
    summary.outcome = status.outcome().map(Outcome::from);
    Ok((header, summary, status))
}

/// Writes the score's summary.json into `dir`, which must not hold a run (its own
/// summary would be replaced).
pub fn write_summary(dir: &Path, summary: &Summary) -> Result<PathBuf, ScoreError> {
    if dir.join(RECORD_FILE).exists() {
        return Err(ScoreError::OutputIsARun(dir.to_path_buf()));
    }
    std::fs::create_dir_all(dir).map_err(|source| OutputError::Unwritable {
        path: dir.to_path_buf(),
        source,
    })?;
    crate::write_summary(dir, summary)?;
    Ok(dir.join(run_record::dir::SUMMARY_FILE))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::Summary;
    use run_record::{Bearing, Cycle, Fix};

    /// The robot clock's slot 0 of the tests: about 3 years after the clock's epoch, as
    /// on hardware (a multiple of the paper scenario's 50 ms period).
    const SLOT0_US: i64 = 97_000_000_000_000;
    const PERIOD_US: i64 = 50_000;
    /// World time 0 on the robot clock: not on a slot, as with a real emulator.
    const WORLD0_US: i64 = SLOT0_US + 12_300;

    fn team() -> Team {
        Team::built_in("paper-simulation").expect("built in")
    }

    /// A robot's cycle stamped a little after slot `k`, as a paced loop stamps it.
    fn at(robot: u8, k: i64) -> Time {
        Time::from_micros(SLOT0_US + k * PERIOD_US + 150 + 700 * i64::from(robot))
    }

    fn cycle(robot: u8, k: i64) -> Entry {
        Entry::Cycle(Cycle {
            robot,
            time: at(robot, k),
            encoders: [0, 0],
            odometry: [0.0, 0.0, 0.0],
            bearing: Bearing::Seen {
                alpha_rad: 0.1,
                sigma_rad: 0.01,
            },
            estimate: None,
            reference: None,
            wheels: [0, 0],
        })
    }

    fn run(id: u8, entries: Vec<Entry>) -> RobotRun<std::vec::IntoIter<Entry>> {
        RobotRun {
            dir: PathBuf::from(format!("robot{id}-run")),
            header: runner::hardware::header(&team(), id, "/dev/pts/9"),
            team_ids: vec![1, 2],
            entries: entries.into_iter(),
        }
    }

    /// Robot `id`'s cycles in slots 0 to 8.
    fn cycles(id: u8) -> Vec<Entry> {
        (0..=8).map(|k| cycle(id, k)).collect()
    }

    /// Samples every 0.1 s of world time from world time 0 to 0.3 s, the target moving
    /// along +y at 3 cm/s; the robots still, `ids` the robots the truth has.
    fn truth_of(ids: &[u8], world0_us: i64) -> TruthTable {
        let mut header = runner::sim_run::truth_header(&team());
        header.robot_ids = ids.to_vec();
        header.source = Source::EmulatorTruth {
            world_start: Time::from_micros(world0_us),
        };
        let samples = (0..=3)
            .map(|j| Truth {
                time: Time::from_micros(world0_us + j * 100_000),
                target: [0.4, 0.003 * j as f64],
                robots: ids
                    .iter()
                    .map(|&id| [0.3 + 0.1 * f64::from(id), -0.2, 1.57])
                    .collect(),
            })
            .collect();
        TruthTable::new(Path::new("truth.bin"), &header, samples, false).expect("truth")
    }

    fn truth() -> TruthTable {
        truth_of(&[1, 2], WORLD0_US)
    }

    #[test]
    fn cycles_merge_by_slot_with_the_truth_at_the_slot_in_world_time() {
        let mut robot2 = cycles(2);
        // Made in slot 3 from the bearings of robot 2's cycle in slot 2.
        robot2.insert(
            4,
            Entry::Fix(Fix {
                robot: 2,
                time: at(2, 3),
                fix_time: at(2, 2),
                position: [0.4, 0.004],
                robots: vec![2, 1],
            }),
        );
        let mut merged = Vec::new();
        let stats = Merger::new(vec![run(2, robot2), run(1, cycles(1))], &truth())
            .expect("one team")
            .run(&mut merged)
            .expect("overlap");
        // The truth covers clock 12.3 ms to 312.3 ms after slot 0: slots 1 to 6.
        assert_eq!(stats.ticks, 6);
        assert_eq!(
            stats.unscored,
            vec![
                Unscored {
                    robot: 1,
                    before: 1,
                    after: 2
                },
                Unscored {
                    robot: 2,
                    before: 1,
                    after: 2
                }
            ],
            "in team order"
        );
        let Entry::Header(header) = &merged[0] else {
            panic!("header first: {:?}", merged[0]);
        };
        assert_eq!(header.robot_ids, vec![1, 2]);
        // Slot 1 is 50 ms after slot 0, 37.7 ms of world time: truth, robot 1, robot 2.
        let world = |k: i64| Time::from_micros(SLOT0_US + k * PERIOD_US - WORLD0_US);
        let Entry::Truth(first) = &merged[1] else {
            panic!("truth first in a tick: {:?}", merged[1]);
        };
        assert_eq!(first.time, world(1));
        assert!((first.target[1] - 0.03 * 0.0377).abs() < 1e-9, "{first:?}");
        assert_eq!(first.robots.len(), 2);
        assert!((first.robots[1][0] - 0.5).abs() < 1e-12, "robot 2's column");
        let robots: Vec<(u8, Time)> = merged[2..4]
            .iter()
            .map(|e| match e {
                Entry::Cycle(c) => (c.robot, c.time),
                other => panic!("cycles after the truth: {other:?}"),
            })
            .collect();
        assert_eq!(robots, vec![(1, world(1)), (2, world(1))]);
        let fix = merged
            .iter()
            .find_map(|e| match e {
                Entry::Fix(f) => Some(f),
                _ => None,
            })
            .expect("the fix");
        assert_eq!((fix.time, fix.fix_time), (world(3), world(2)));
        // So the summary scores it against the truth of slot 2, as a simulation would.
        let summary = Summary::of_entries(&header.expectation, &header.robot_ids, &merged[1..]);
        assert_eq!((summary.fixes, summary.scored_fixes), (1, 1));
        assert_eq!(summary.ticks, 6);
        assert_eq!(summary.truth_ticks, 6);
        assert_eq!(summary.all_in_view_share, 1.0);
        let expected = 0.004 - 0.03 * (world(2).as_secs_f64());
        let rmse = summary.snapshot_rmse_m.expect("scored");
        assert!((rmse - expected.abs()).abs() < 1e-9, "{rmse} {expected}");
    }

    fn refusal(runs: Vec<RobotRun<std::vec::IntoIter<Entry>>>, truth: &TruthTable) -> String {
        match Merger::new(runs, truth).and_then(|m| m.run(&mut Vec::new())) {
            Ok(stats) => panic!("merged: {stats:?}"),
            Err(error) => {
                assert!(error.is_bad_input(), "{error}");
                error.to_string()
            }
        }
    }

    #[test]
    fn runs_that_do_not_belong_together_are_refused_by_name() {
        let truth = truth();
        let mut other = run(2, cycles(2));
        other.header.scenario = "khepera-pair".into();
        let said = refusal(vec![run(1, cycles(1)), other], &truth);
        assert!(said.contains("different teams"), "{said}");
        assert!(
            said.contains("'paper-simulation' and 'khepera-pair'"),
            "{said}"
        );

        let mut other = run(2, cycles(2));
        other.team_ids = vec![1, 3];
        let said = refusal(vec![run(1, cycles(1)), other], &truth);
        assert!(said.contains("robots [1, 2] and [1, 3]"), "{said}");

        let mut other = run(2, cycles(2));
        other.header.control_period = Span::from_millis(100);
        let said = refusal(vec![run(1, cycles(1)), other], &truth);
        assert!(said.contains("control periods"), "{said}");

        let mut other = run(2, cycles(2));
        other.header.expectation.formation.separation_m = 0.12;
        let said = refusal(vec![run(1, cycles(1)), other], &truth);
        assert!(said.contains("formations"), "{said}");

        let said = refusal(vec![run(1, cycles(1)), run(1, cycles(1))], &truth);
        assert_eq!(
            said,
            "robot1-run and robot1-run are both runs of robot 1: give one run per robot"
        );

        let mut simulated = run(2, cycles(2));
        simulated.header.source = Source::Simulation { seed: 1 };
        let said = refusal(vec![run(1, cycles(1)), simulated], &truth);
        assert!(said.contains("robot2-run is a simulated run"), "{said}");

        let said = refusal(
            vec![run(1, cycles(1)), run(2, cycles(2))],
            &truth_of(&[1, 3], WORLD0_US),
        );
        assert!(
            said.contains("truth.bin has no truth for robot 2") && said.contains("[1, 3]"),
            "{said}"
        );
        // Robot 2 has no run here, but the formation needs its truth all the same.
        let said = refusal(vec![run(1, cycles(1))], &truth_of(&[1], WORLD0_US));
        assert!(said.contains("no truth for robot 2"), "{said}");

        // A truth of an hour later: nothing to score.
        let later = truth_of(&[1, 2], WORLD0_US + 3_600_000_000);
        let said = refusal(vec![run(1, cycles(1)), run(2, cycles(2))], &later);
        assert!(said.contains("no cycle of the runs falls within"), "{said}");
        assert!(
            said.contains("robot 1 97000000.001 s to 97000000.401 s"),
            "{said}"
        );
    }

    #[test]
    fn a_record_that_goes_back_in_time_is_an_error() {
        let mut entries = cycles(1);
        entries.swap(3, 4);
        let said = refusal(vec![run(1, entries), run(2, cycles(2))], &truth());
        assert!(
            said.contains("robot1-run: the record goes back in time"),
            "{said}"
        );
    }

    #[test]
    fn a_robot_without_a_run_is_reported_and_never_in_view() {
        let scored = score_merged(vec![run(2, cycles(2))], &truth(), &mut ()).expect("scored");
        assert_eq!(scored.stats.missing, vec![1]);
        assert_eq!(scored.summary.ticks, 6);
        assert_eq!(scored.summary.all_in_view_share, 0.0);
        assert_eq!(scored.summary.robots[1].in_view_share, 1.0);
    }

    /// A hardware run's record as `tracker-app --backend khepera` writes it: robot 1's
    /// entries of a simulated run, without the truth.
    #[test]
    fn a_hardware_record_counts_its_fixes_without_truth() {
        let team = team();
        let mut entries: Vec<Entry> = Vec::new();
        runner::sim_run::run_simulation(
            &team,
            runner::sim_run::RunOptions {
                seed: 3,
                duration_s: 5.0,
            },
            &mut entries,
        )
        .expect("runs");
        let own: Vec<Entry> = entries
            .into_iter()
            .filter(|e| match e {
                Entry::Cycle(c) => c.robot == 1,
                Entry::Fix(f) => f.robot == 1,
                Entry::Plan(p) => p.robot == 1,
                Entry::Event(e) => e.robot == 1,
                Entry::Header(_) | Entry::Truth(_) | Entry::Forged(_) => false,
            })
            .collect();
        let fixes = own.iter().filter(|e| matches!(e, Entry::Fix(_))).count();
        let cycles = own.iter().filter(|e| matches!(e, Entry::Cycle(_))).count();
        assert!(fixes > cycles / 2, "{fixes} fixes in {cycles} cycles");
        let dir = tempfile::tempdir().expect("tempdir");
        let header = runner::hardware::header(&team, 1, "/dev/pts/9");
        // The run directory as a hardware run writes it: its configuration, its record
        // and the summary of what it recorded.
        let config = toml::to_string_pretty(&team).expect("the team as TOML");
        std::fs::write(dir.path().join(CONFIG_FILE), config).expect("config.toml");
        let mut record =
            run_record::RecordWriter::create(&dir.path().join(RECORD_FILE)).expect("record");
        let mut summary = SummaryBuilder::new(header.expectation.clone(), header.robot_ids.clone());
        let mut outputs = run_record::Tee(&mut record, &mut summary);
        outputs.record(&Entry::Header(header)).expect("header");
        for entry in &own {
            outputs.record(entry).expect("entry");
        }
        record.flush().expect("flushed");
        let written = summary.finish();
        let (_, mut read_back, status) = score_record(dir.path()).expect("score");
        // Not ended: the record says it was cut short, the numbers are the written ones.
        assert!(status.cut_short());
        assert_eq!(read_back.record.take().map(|r| r.complete), Some(false));
        assert_eq!(written, read_back);
        assert_eq!(read_back.fixes, fixes);
        assert_eq!(read_back.ticks, cycles);
        assert_eq!(read_back.truth_ticks, 0, "nothing to score them against");
        assert_eq!(read_back.scored_fixes, 0);
        // Its directory holds a run: a score is not written over its summary.
        assert!(matches!(
            write_summary(dir.path(), &read_back),
            Err(ScoreError::OutputIsARun(_))
        ));
    }
}
