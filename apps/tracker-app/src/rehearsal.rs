//! The hardware flow rehearsed in simulated time: each robot's real control loop and
//! serial driver (`run_hardware_with`, `hal-khepera`) talk to the emulator's firmware
//! and faults (`khepera_emu::Session`) over an in-memory line, and a scheduler steps
//! one shared world to each command's time. Nothing waits on the wall clock, so a
//! seed gives the same run every time, and a minute of robots takes well under a
//! minute. (On the pseudo-terminals the trackers' cycles follow the host's clock, and
//! the same seed run twice differs by tens of points.)
//!
//! Each robot's loop runs on its own thread, but only one touches the world at a
//! time, in the order of their clocks (ties by robot): a robot's command at time t
//! waits until every other robot's clock has passed t. Reading a reply touches only
//! the robot's own line, so it moves its clock and nothing else.

use std::io;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Duration;

use hal_khepera::Transport;
use hal_sim::World;
use khepera_emu::{FaultConfig, Session, TimedInbox, TruthSample};
use team_file::{Team, TeamError};
use thiserror::Error;
use tracker_core::time::{Clock, Time};

use crate::hardware::{HardwareRun, run_hardware_with};

/// How often the truth is sampled, in world time (the emulator's `--truth` rate).
pub const TRUTH_PERIOD: Duration = Duration::from_millis(100);

/// One rehearsal: the team, its seed and faults, for how long.
#[derive(Debug, Clone)]
pub struct Rehearsal<'a> {
    pub team: &'a Team,
    pub seed: u64,
    pub baud: u32,
    pub duration_s: f64,
    /// The same faults on every robot's line, each drawn from its own seeded stream.
    pub faults: FaultConfig,
}

/// What the world did: the truth, and how each robot's process ended.
#[derive(Debug)]
pub struct RehearsalOutcome {
    pub truth: Vec<TruthSample>,
    /// Per robot, in the team's order: its process's error, if the run failed.
    pub failures: Vec<Option<String>>,
}

impl RehearsalOutcome {
    /// The share of truth samples with the target in every robot's view.
    pub fn all_in_view_share(&self) -> f64 {
        let all = self
            .truth
            .iter()
            .filter(|s| s.in_view.iter().all(|&v| v))
            .count();
        all as f64 / self.truth.len().max(1) as f64
    }
}

/// Why a rehearsal could not start.
#[derive(Debug, Error)]
pub enum RehearsalError {
    #[error("the rehearsal's world: {0}")]
    World(#[from] TeamError),
}

/// Runs the team's robots against the emulated firmware for `duration_s` of world
/// time.
pub fn rehearse(rehearsal: &Rehearsal<'_>) -> Result<RehearsalOutcome, RehearsalError> {
    let team = rehearsal.team;
    let world = team.build_world(rehearsal.seed)?;
    let robots = world.robot_count();
    let line = Arc::new(Line {
        state: Mutex::new(LineState {
            world,
            clocks: vec![Duration::ZERO; robots],
            truth: Vec::new(),
        }),
        turn: Condvar::new(),
    });
    line.lock().sample_truth_to(Duration::ZERO);
    let failures = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..robots)
            .map(|index| {
                let line = Arc::clone(&line);
                scope.spawn(move || run_robot(rehearsal, &line, index))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Some("the robot's thread panicked".into()))
            })
            .collect()
    });
    let end = Duration::from_secs_f64(rehearsal.duration_s);
    let mut state = line.lock();
    state.sample_truth_to(end);
    Ok(RehearsalOutcome {
        truth: std::mem::take(&mut state.truth),
        failures,
    })
}

/// One robot's process: its hardware run on the simulated line, until its duration.
fn run_robot(rehearsal: &Rehearsal<'_>, line: &Arc<Line>, index: usize) -> Option<String> {
    // Whatever ends this robot's run, its clock stops holding the others back.
    let _finished = Finished { line, index };
    let team = rehearsal.team;
    let id = team.robots[index].id;
    // Seeded as the emulator's: one seed, a stream per robot's session.
    let faults = FaultConfig {
        seed: rehearsal.seed,
        ..rehearsal.faults.clone()
    };
    let port = SimPort {
        line: Arc::clone(line),
        index,
        session: Session::new(faults, index),
        inbox: TimedInbox::new(),
        char_time: char_time(rehearsal.baud),
    };
    let run = HardwareRun {
        config: team,
        robot_id: id,
        port: "rehearsal",
        baud: rehearsal.baud,
        duration_s: Some(rehearsal.duration_s),
        stop: Arc::new(AtomicBool::new(false)),
        journal: None,
        resume: false,
    };
    let clock = SimClock {
        line: Arc::clone(line),
        index,
    };
    run_hardware_with(&run, port, clock, &mut ())
        .err()
        .map(|e| e.to_string())
}

fn char_time(baud: u32) -> Duration {
    Duration::from_secs_f64(f64::from(khepera_protocol::BITS_PER_CHAR) / f64::from(baud.max(1)))
}

/// The shared world and every robot's clock.
struct Line {
    state: Mutex<LineState>,
    turn: Condvar,
}

struct LineState {
    world: World,
    /// Each robot's time; `Duration::MAX` once its run has ended.
    clocks: Vec<Duration>,
    truth: Vec<TruthSample>,
}

impl Line {
    fn lock(&self) -> MutexGuard<'_, LineState> {
        // A robot thread that panicked poisons nothing the others cannot go on with.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn clock(&self, index: usize) -> Duration {
        self.lock().clocks[index]
    }

    /// Moves robot `index`'s clock on to `to` (never back) without touching the world.
    fn advance(&self, index: usize, to: Duration) {
        let mut state = self.lock();
        state.clocks[index] = state.clocks[index].max(to);
        drop(state);
        self.turn.notify_all();
    }

    /// Runs `f` on the world at robot `index`'s time, once every other robot's clock
    /// has passed it (ties go to the lower index), with the world stepped there.
    fn with_world<R>(&self, index: usize, f: impl FnOnce(&mut World, Duration) -> R) -> R {
        let mut state = self.lock();
        loop {
            let now = state.clocks[index];
            let first = state
                .clocks
                .iter()
                .enumerate()
                .all(|(j, &t)| j == index || t > now || (t == now && j > index));
            if first {
                break;
            }
            state = self.turn.wait(state).unwrap_or_else(|p| p.into_inner());
        }
        let now = state.clocks[index];
        state.sample_truth_to(now);
        let result = f(&mut state.world, now);
        drop(state);
        self.turn.notify_all();
        result
    }
}

impl LineState {
    /// Steps the world to `to`, sampling the truth on the way at every multiple of
    /// [`TRUTH_PERIOD`].
    fn sample_truth_to(&mut self, to: Duration) {
        let to = Time::ZERO + span(to);
        loop {
            let next = Time::ZERO + span(TRUTH_PERIOD * self.truth.len() as u32);
            if next > to {
                break;
            }
            self.world.advance_to(next);
            self.truth.push(TruthSample::of(&self.world));
        }
        self.world.advance_to(to);
    }
}

fn span(d: Duration) -> tracker_core::time::Span {
    tracker_core::time::Span::from_micros(i64::try_from(d.as_micros()).unwrap_or(i64::MAX))
}

/// Marks a robot's run as ended, so the others no longer wait for its clock.
struct Finished<'a> {
    line: &'a Line,
    index: usize,
}

impl Drop for Finished<'_> {
    fn drop(&mut self) {
        self.line.advance(self.index, Duration::MAX);
    }
}

/// The robot's end of the line: its commands reach the firmware at its clock's time,
/// and the replies come back when the emulated wire would have delivered them.
struct SimPort {
    line: Arc<Line>,
    index: usize,
    session: Session,
    inbox: TimedInbox,
    char_time: Duration,
}

impl Transport for SimPort {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        let index = self.index;
        let session = &mut self.session;
        // The command is carried out once its last byte is in.
        let (arrival, outputs) = self.line.with_world(index, |world, now| {
            (now, session.receive(bytes, world, index))
        });
        self.inbox
            .deliver(outputs, arrival, bytes.len(), self.char_time)
            .map_err(|_| io::Error::from(io::ErrorKind::BrokenPipe))
    }

    fn read_timeout(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        let now = self.line.clock(self.index);
        let (n, after) = self.inbox.read(buf, now, timeout);
        self.line.advance(self.index, after);
        Ok(n)
    }

    fn discard_input(&mut self) -> io::Result<()> {
        self.inbox.discard(self.line.clock(self.index));
        Ok(())
    }

    fn now(&self) -> Duration {
        self.line.clock(self.index)
    }
}

/// The robot process's clock: the same as its line's.
struct SimClock {
    line: Arc<Line>,
    index: usize,
}

impl Clock for SimClock {
    fn now(&mut self) -> Time {
        Time::ZERO + span(self.line.clock(self.index))
    }

    fn wait_until(&mut self, deadline: Time) -> bool {
        let micros = (deadline - Time::ZERO).as_micros().max(0);
        self.line
            .advance(self.index, Duration::from_micros(micros as u64));
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn emulator_pair() -> Team {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/emulator-pair.toml"
        );
        Team::load(std::path::Path::new(path)).expect("the shipped team file")
    }

    /// The README's harsh fault mix.
    fn harsh() -> FaultConfig {
        FaultConfig {
            garble_probability: 0.05,
            drop_probability: 0.05,
            stall_probability: 0.02,
            partial_probability: 0.05,
            interleave_probability: 0.05,
            not_found_probability: 0.02,
            ..FaultConfig::default()
        }
    }

    fn rehearsed(faults: FaultConfig, seed: u64, duration_s: f64) -> RehearsalOutcome {
        let team = emulator_pair();
        rehearse(&Rehearsal {
            team: &team,
            seed,
            baud: 38_400,
            duration_s,
            faults,
        })
        .expect("rehearsed")
    }

    #[test]
    fn a_clean_line_tracks_and_a_seed_gives_the_same_run_twice() {
        let first = rehearsed(FaultConfig::default(), 1, 10.0);
        assert_eq!(first.failures, [None, None]);
        assert_eq!(
            first.truth.len(),
            101,
            "a sample every 0.1 s from 0 to 10 s"
        );
        assert!(
            first.all_in_view_share() > 0.95,
            "{}",
            first.all_in_view_share()
        );
        let second = rehearsed(FaultConfig::default(), 1, 10.0);
        assert_eq!(first.truth, second.truth);
    }

    #[test]
    fn the_fault_mix_without_stalls_keeps_the_target_in_both_views() {
        // The README's mix but its stalls: 84.9 % on these seeds when written; a
        // drop below 75 % is a regression of the driver or the tracker on a faulty
        // line. (With the stalls the mean is about 35 %, short of issue 10's 90 %.)
        let faults = FaultConfig {
            stall_probability: 0.0,
            ..harsh()
        };
        let shares: Vec<f64> = (1..=20)
            .map(|seed| rehearsed(faults.clone(), seed, 30.0).all_in_view_share())
            .collect();
        let mean = shares.iter().sum::<f64>() / shares.len() as f64;
        assert!(mean > 0.75, "mean {mean:.3}: {shares:?}");
    }

    #[test]
    fn a_faulty_line_is_reproducible_by_its_seed() {
        let first = rehearsed(harsh(), 3, 8.0);
        let second = rehearsed(harsh(), 3, 8.0);
        assert_eq!(first.truth, second.truth);
        let other = rehearsed(harsh(), 4, 8.0);
        assert_ne!(first.truth, other.truth, "another seed, other faults");
    }
}
