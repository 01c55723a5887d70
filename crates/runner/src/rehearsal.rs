//! The hardware flow rehearsed in simulated time: each robot's real control loop and
//! serial driver (`run_hardware_with`, `hal-khepera`) talk to the emulator's firmware
//! and faults (`khepera_firmware::Session`) over an in-memory line, and a scheduler steps
//! one shared world to each command's time. Nothing waits on the wall clock, so a
//! seed gives the same run every time, and a minute of robots takes well under a
//! minute. (On the pseudo-terminals the trackers' cycles follow the host's clock, and
//! the same seed run twice differs by tens of points.)
//!
//! Each robot's loop runs on its own thread, but only one touches the world at a
//! time, in the order of their clocks (ties by robot): a robot's command at time t
//! waits until every other robot's clock has passed t. Reading a reply touches only
//! the robot's own line, so it moves its clock and nothing else.
//!
//! As on the emulator, each robot's body obeys its commands from the first, and the
//! target stands still until every robot has sent its first wheel command (connecting
//! over a faulty line may take seconds): the run's time 0 is that moment, and the truth
//! starts there.

use hal_sim::TeamWorld as _;
use std::cell::Cell;
use std::io;
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Duration;

use hal_khepera::Transport;
use hal_sim::World;
use hal_sim::target::TargetPath;
use khepera_firmware::truth::{in_view, truth_of};
use khepera_firmware::{FaultConfig, Session, TimedInbox};
use team_file::{Team, TeamError};
use thiserror::Error;
use tracker_core::estimation::motion::TargetEstimator;
use tracker_core::estimation::{
    BearingOutcome, BearingRay, FilterCounters, RangePrior, TargetEstimate,
};
use tracker_core::geometry::Point2;
use tracker_core::time::{Cancel, Clock, ReadClock, Span, Time, Waited};

use crate::hardware::{EstimatorFactory, HardwareRun, header, run_hardware_with};
use run_record::{Header, OutputError, RecordError, RunSink, Truth};

/// How often the truth is sampled, in world time (the emulator's `--truth` rate).
pub const TRUTH_PERIOD: Duration = Duration::from_millis(100);

/// One rehearsal: the team, its seed and faults, for how long.
#[derive(Clone)]
pub struct Rehearsal<'a> {
    /// The team file the robots' processes read.
    pub team: &'a Team,
    /// The scenario whose world the emulator runs (the team file itself when it has a
    /// world; khepera-emu's default scenario when it has none): its robots' true start
    /// poses and the target's path, which the team file may not know.
    pub world: &'a Team,
    pub seed: u64,
    pub baud: u32,
    /// World time to run, from when the world starts.
    pub duration: Span,
    /// The same faults on every robot's line, each drawn from its own seeded stream.
    pub faults: FaultConfig,
    /// Give every tracker the world's truth in place of (part of) its estimate: what
    /// the rest of the loop (link, planning, control) achieves with a perfect one.
    pub oracle: Option<OracleKind>,
    /// Where each robot's run goes, as `--backend khepera --output` writes it (for
    /// `tracker-app score` with the truth): made from the robot's header (its id is
    /// in its source) before anything runs, so a bad directory stops the rehearsal.
    pub outputs: Option<&'a SinkFactory<'a>>,
}

/// What the world did: the truth, and how each robot's process ended.
#[derive(Debug)]
pub struct RehearsalOutcome {
    /// On the robots' clock, as the emulator's truth.
    pub truth: Vec<Truth>,
    /// Per truth sample: whether the target was in every robot's view.
    pub in_every_view: Vec<bool>,
    /// Per robot, in the team's order: its process's error, if the run failed.
    pub failures: Vec<Option<String>>,
    /// When, on the robots' clocks, the last robot's first wheel command started the
    /// target; None if some robot never drove.
    pub world_start: Option<Duration>,
}

impl RehearsalOutcome {
    /// The share of truth samples with the target in every robot's view.
    pub fn all_in_view_share(&self) -> f64 {
        let all = self.in_every_view.iter().filter(|&&all| all).count();
        all as f64 / self.in_every_view.len().max(1) as f64
    }

    /// Whether every robot's run failed (none answered, say): `rehearse` then exits 1
    /// rather than report the share of a world that hardly ran as a result.
    pub fn no_robot_ran(&self) -> bool {
        self.failures.iter().all(Option::is_some)
    }

    /// The seed's line of `tracker-app rehearse`: the share, when the target started,
    /// and how each robot that failed ended.
    pub fn seed_line(&self, seed: u64, team: &Team) -> String {
        let ended: Vec<String> = team
            .robots
            .iter()
            .zip(&self.failures)
            .filter_map(|(robot, failure)| {
                failure
                    .as_ref()
                    .map(|f| format!("robot {} ended: {f}", robot.id))
            })
            .collect();
        let started = self.world_start.map_or_else(
            || "the target never started: a robot never drove".to_string(),
            |t| format!("target started at {:.2} s", t.as_secs_f64()),
        );
        format!(
            "seed {seed}: target in every view {:.1} % of {} truth samples ({started}){}",
            self.all_in_view_share() * 100.0,
            self.truth.len(),
            if ended.is_empty() {
                String::new()
            } else {
                format!("; {}", ended.join("; "))
            }
        )
    }
}

/// The closing line over every seed's share of truth samples in every view: their
/// mean, and how many were poor (below 50 %) or good (90 % or more).
pub fn shares_line(shares: &[f64]) -> String {
    let runs = shares.len() as f64;
    let mean = shares.iter().sum::<f64>() / runs;
    let below = shares.iter().filter(|&&s| s < 0.5).count();
    let above = shares.iter().filter(|&&s| s >= 0.9).count();
    format!(
        "{} runs: mean {:.1} % in every view; {below} below 50 %, {above} at 90 % or more",
        shares.len(),
        mean * 100.0
    )
}

/// The file a rehearsal's truth goes to in each seed's directory.
pub const TRUTH_FILE: &str = "truth.bin";

/// Writes a rehearsal's truth to `path` as `khepera-emu --truth` writes it (a record
/// with the team's header), making its directory.
pub fn write_truth(
    path: &Path,
    team: &Team,
    outcome: &RehearsalOutcome,
) -> Result<(), RecordError> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|source| RecordError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    let world_start = Time::ZERO + span(outcome.world_start.unwrap_or_default());
    khepera_firmware::truth::write_truth(
        path,
        crate::sim_run::truth_header(team),
        world_start,
        &outcome.truth,
    )
}

/// What `--oracle` hands the trackers from the world's truth.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum OracleKind {
    /// The target's position and velocity: the estimator is not run.
    All,
    /// The position; the velocity is the tracker's own filter's.
    Position,
    /// The velocity; the position is the tracker's own filter's.
    Velocity,
}

/// Opens where one rehearsed robot's run goes, from the header its record starts
/// with.
pub type SinkFactory<'a> = dyn Fn(&Header) -> Result<Box<dyn RunSink>, OutputError> + Sync + 'a;

/// Why a rehearsal could not start.
#[derive(Debug, Error)]
pub enum RehearsalError {
    #[error(
        "the team file's robots {team:?} are not the world's {world:?}: the emulator presents the world's robots"
    )]
    Robots { team: Vec<u8>, world: Vec<u8> },
    #[error("the rehearsal's world: {0}")]
    World(#[from] TeamError),
    #[error("a robot's run: {0}")]
    Output(#[from] OutputError),
}

/// Runs the team's robots against the emulated firmware for `duration_s` of world
/// time.
pub fn rehearse(rehearsal: &Rehearsal<'_>) -> Result<RehearsalOutcome, RehearsalError> {
    let team = rehearsal.team;
    let world_ids: Vec<u8> = rehearsal.world.robots.iter().map(|r| r.id).collect();
    let team_ids: Vec<u8> = team.robots.iter().map(|r| r.id).collect();
    if world_ids != team_ids {
        return Err(RehearsalError::Robots {
            team: team_ids,
            world: world_ids,
        });
    }
    let world = rehearsal.world.build_world(rehearsal.seed)?;
    let line = Arc::new(Line::new(world, None, world_duration(rehearsal)));
    // Each robot's outputs, opened before anything runs so a bad directory stops it.
    let mut outputs = Vec::with_capacity(team.robots.len());
    for robot in &team.robots {
        outputs.push(match rehearsal.outputs {
            Some(open) => Some(open(&header(team, robot.id, REHEARSAL_PORT))?),
            None => None,
        });
    }
    let ended: Vec<Result<Option<String>, OutputError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = outputs
            .into_iter()
            .enumerate()
            .map(|(index, sink)| {
                let line = Arc::clone(&line);
                scope.spawn(move || run_robot(rehearsal, &line, index, sink))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Ok(Some("the robot's thread panicked".into())))
            })
            .collect()
    });
    let failures = ended.into_iter().collect::<Result<Vec<_>, _>>()?;
    let mut state = line.lock();
    if let Some(start) = state.world_start {
        state.sample_truth_to(start + world_duration(rehearsal));
    }
    if state.truth.is_empty() {
        // No robot ever drove: the target stood at its start the whole time.
        state.sample(Time::ZERO);
    }
    Ok(RehearsalOutcome {
        truth: std::mem::take(&mut state.truth),
        in_every_view: std::mem::take(&mut state.in_every_view),
        failures,
        world_start: state.world_start,
    })
}

/// One robot's process: its hardware run on the simulated line, until its duration.
/// What the robots' runs call their port.
const REHEARSAL_PORT: &str = "rehearsal";

fn run_robot(
    rehearsal: &Rehearsal<'_>,
    line: &Arc<Line>,
    index: usize,
    mut sink: Option<Box<dyn RunSink>>,
) -> Result<Option<String>, OutputError> {
    // Whatever ends this robot's run, its clock stops holding the others back.
    let _finished = Finished { line, index };
    let team = rehearsal.team;
    let id = team.robots[index].id;
    // The robots share one log: each line of this thread's says whose it is.
    let _span = tracing::info_span!("rehearsed", robot = id).entered();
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
    let path = rehearsal.world.target_path().ok().cloned();
    let world_line = Arc::clone(line);
    let own = team.tracker(index).config().estimator.clone();
    let own_window = team.timing(index).estimator_window;
    let kind = rehearsal.oracle.unwrap_or(OracleKind::All);
    let oracle = move || -> Box<dyn TargetEstimator> {
        Box::new(Oracle {
            kind,
            own: own.build_with(own_window),
            path: path.clone(),
            line: Arc::clone(&world_line),
            asked: Cell::new(None),
        })
    };
    let run = HardwareRun {
        config: team,
        robot_id: id,
        port: REHEARSAL_PORT,
        baud: rehearsal.baud,
        // The clock ends the run, once the world has run its duration.
        duration: None,
        stop: Arc::new(AtomicBool::new(false)),
        journal: None,
        resume: false,
        estimator: rehearsal
            .oracle
            .is_some()
            .then_some(&oracle as &EstimatorFactory),
        guard: None,
    };
    let clock = SimClock {
        line: Arc::clone(line),
        index,
        world_duration: world_duration(rehearsal),
    };
    let link_clock = LineClock {
        line: Arc::clone(line),
        index,
    };
    let failure = run_hardware_with(&run, port, link_clock, clock, None, &mut sink)
        .err()
        .map(|e| e.to_string());
    if let Some(outputs) = sink {
        outputs.finish()?;
    }
    Ok(failure)
}

/// How long a robot waits for the world to start (every robot's first wheel
/// command) before its run ends anyway.
const START_WAIT_LIMIT: Duration = Duration::from_secs(60);

fn world_duration(rehearsal: &Rehearsal<'_>) -> Duration {
    crate::hardware::duration_of(rehearsal.duration)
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
    /// Which robots wait for their turn at the world.
    waiting: Vec<bool>,
    /// Which robots have sent a wheel command.
    driven: Vec<bool>,
    /// The robots' time at which the target started (the run's time 0), once all
    /// drove. The world's clock is the robots' own: their bodies obey from the first.
    world_start: Option<Duration>,
    /// The truth is sampled up to this world time (the robots' last commands, the
    /// stops after their runs, still step the world).
    world_duration: Duration,
    truth: Vec<Truth>,
    in_every_view: Vec<bool>,
}

impl Line {
    /// A line to each robot of `world`, the target started at `world_start` (None: once
    /// every robot has driven) and the truth sampled for `world_duration` from then.
    fn new(mut world: World, world_start: Option<Duration>, world_duration: Duration) -> Self {
        let robots = world.robot_count();
        if world_start != Some(Duration::ZERO) {
            world.hold_targets();
        }
        Line {
            state: Mutex::new(LineState {
                world,
                clocks: vec![Duration::ZERO; robots],
                waiting: vec![false; robots],
                driven: vec![false; robots],
                world_start,
                world_duration,
                truth: Vec::new(),
                in_every_view: Vec::new(),
            }),
            turn: Condvar::new(),
        }
    }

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
        // Only a waiting robot whose turn this makes is woken: a wake-up for nothing
        // costs two thread switches, and clocks advance on every read of a reply.
        let wake = (0..state.clocks.len()).any(|j| state.waiting[j] && state.has_turn(j));
        drop(state);
        if wake {
            self.turn.notify_all();
        }
    }

    /// Runs `f` on the world at robot `index`'s time, once every other robot's clock
    /// has passed it (ties go to the lower index), with the world stepped there.
    /// `drives` says that this is a wheel command: the target starts once every robot
    /// has sent one.
    fn with_world<R>(
        &self,
        index: usize,
        drives: bool,
        f: impl FnOnce(&mut World, Duration) -> R,
    ) -> R {
        let mut state = self.lock();
        while !state.has_turn(index) {
            state.waiting[index] = true;
            state = self.turn.wait(state).unwrap_or_else(|p| p.into_inner());
        }
        state.waiting[index] = false;
        let now = state.clocks[index];
        if drives && state.world_start.is_none() {
            state.driven[index] = true;
            if state.driven.iter().all(|&d| d) {
                state.world.advance_to(Time::ZERO + span(now));
                state.world.release_targets();
                state.world_start = Some(now);
            }
        }
        state.sample_truth_to(now);
        // No clock moves here, so no other robot's turn comes of it.
        f(&mut state.world, now)
    }
}

impl LineState {
    /// Whether robot `index` may touch the world: every other robot's clock has
    /// passed its own (ties go to the lower index).
    fn has_turn(&self, index: usize) -> bool {
        let now = self.clocks[index];
        self.clocks
            .iter()
            .enumerate()
            .all(|(j, &t)| j == index || t > now || (t == now && j > index))
    }

    /// The target's time at the robots' time `at`: 0 until it starts.
    fn target_time(&self, at: Duration) -> Duration {
        self.world_start
            .map_or(Duration::ZERO, |start| at.saturating_sub(start))
    }

    /// Steps the world to robot time `to`, sampling the truth on the way at every
    /// multiple of [`TRUTH_PERIOD`] from the target's start (none before it).
    fn sample_truth_to(&mut self, to: Duration) {
        let to = Time::ZERO + span(to);
        if let Some(start) = self.world_start {
            let start = Time::ZERO + span(start);
            let last = start + span(self.world_duration);
            loop {
                let next = start + span(TRUTH_PERIOD * self.truth.len() as u32);
                if next > to || next > last {
                    break;
                }
                self.world.advance_to(next);
                // On the robots' clock, as the emulator's truth: records line up.
                self.sample(next);
            }
        }
        self.world.advance_to(to);
    }

    /// Keeps the world's truth now, stamped `clock` on the robots' clock.
    fn sample(&mut self, clock: Time) {
        let truth = truth_of(&self.world, clock);
        self.in_every_view
            .push(in_view(&self.world, &truth).iter().all(|&seen| seen));
        self.truth.push(truth);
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
        let drives = bytes.first() == Some(&b'D');
        let (arrival, outputs) = self.line.with_world(index, drives, |world, now| {
            (now, session.receive(bytes, world, index))
        });
        self.inbox
            .deliver(outputs, arrival, bytes.len(), self.char_time)
            .map_err(|_| io::Error::from(io::ErrorKind::BrokenPipe))
    }

    fn read_timeout(&mut self, buf: &mut [u8], timeout: Span) -> io::Result<usize> {
        let now = self.line.clock(self.index);
        let timeout = Duration::from_micros(u64::try_from(timeout.as_micros()).unwrap_or(0));
        let (n, after) = self.inbox.read(buf, now, timeout);
        self.line.advance(self.index, after);
        Ok(n)
    }

    fn discard_input(&mut self) -> io::Result<()> {
        self.inbox.discard(self.line.clock(self.index));
        Ok(())
    }
}

/// Robot `index`'s time on the line: the one clock its driver's time-outs, its
/// control loop ([`SimClock`]) and its line's replies all run on.
struct LineClock {
    line: Arc<Line>,
    index: usize,
}

impl ReadClock for LineClock {
    fn now(&self) -> Time {
        Time::ZERO + span(self.line.clock(self.index))
    }
}

/// The first robot of `world` on an in-memory line to the emulated firmware at `baud`,
/// with `faults`, and the line's clock for the driver's time-outs: its world runs
/// from the line's time 0 and moves only as that clock does, which only the driver's
/// waits move. For what drives one robot (calibration, position moves) without a
/// pseudo-terminal or the wall clock.
pub fn simulated_line(
    world: World,
    faults: FaultConfig,
    baud: u32,
) -> (impl Transport, impl ReadClock + 'static) {
    let line = Arc::new(Line::new(world, Some(Duration::ZERO), Duration::MAX));
    let port = SimPort {
        line: Arc::clone(&line),
        index: 0,
        session: Session::new(faults, 0),
        inbox: TimedInbox::new(),
        char_time: char_time(baud),
    };
    (port, LineClock { line, index: 0 })
}

/// The robot process's clock: the same as its line's.
struct SimClock {
    line: Arc<Line>,
    index: usize,
    /// The run ends once the world has run this long.
    world_duration: Duration,
}

impl ReadClock for SimClock {
    fn now(&self) -> Time {
        Time::ZERO + span(self.line.clock(self.index))
    }
}

impl Clock for SimClock {
    fn wait_until(&mut self, deadline: Time, cancel: &dyn Cancel) -> Waited {
        if cancel.is_cancelled() {
            return Waited::Cancelled;
        }
        let micros = (deadline - Time::ZERO).as_micros().max(0);
        let at = Duration::from_micros(micros as u64);
        self.line.advance(self.index, at);
        // As a Ctrl-C ends a hardware run, the world's end ends this.
        let over = match self.line.lock().world_start {
            Some(start) => at >= start + self.world_duration,
            None => at >= START_WAIT_LIMIT,
        };
        if over {
            Waited::Cancelled
        } else {
            Waited::Reached
        }
    }
}

/// The world's truth as an estimator (`--oracle`): all of the estimate, or its position
/// or its velocity over the tracker's own filter's (which still gets every fix and
/// bearing), with a covariance of nothing for what the truth gives.
struct Oracle {
    kind: OracleKind,
    /// The tracker's own estimator, for what the truth does not give.
    own: Box<dyn TargetEstimator>,
    /// None if the team has no target path (the estimate is then never known).
    path: Option<TargetPath>,
    /// Where the world's time is kept.
    line: Arc<Line>,
    /// The latest time asked about: the whole truth is always as fresh as that.
    asked: Cell<Option<Time>>,
}

impl Oracle {
    fn target_seconds(&self, time: Time) -> f64 {
        let micros = u64::try_from((time - Time::ZERO).as_micros()).unwrap_or(0);
        self.line
            .lock()
            .target_time(Duration::from_micros(micros))
            .as_secs_f64()
    }
}

impl TargetEstimator for Oracle {
    fn observe_fix(&mut self, time: Time, position: Point2<f64>) {
        self.own.observe_fix(time, position);
    }

    fn observe_fix_rays(&mut self, time: Time, position: Point2<f64>, rays: &[BearingRay]) {
        self.own.observe_fix_rays(time, position, rays);
    }

    fn start_from_rays_apart(
        &mut self,
        time: Time,
        position: Point2<f64>,
        rays: &[BearingRay],
        apart: Span,
    ) -> bool {
        self.own.start_from_rays_apart(time, position, rays, apart)
    }

    fn start_from_one_ray(&mut self, time: Time, ray: &BearingRay, range: RangePrior) -> bool {
        self.own.start_from_one_ray(time, ray, range)
    }

    fn set_camera_range(&mut self, max_m: f64) {
        self.own.set_camera_range(max_m);
    }

    fn observe_bearing(&mut self, time: Time, ray: BearingRay) -> BearingOutcome {
        self.own.observe_bearing(time, ray)
    }

    fn filter_counters(&self) -> Option<FilterCounters> {
        self.own.filter_counters()
    }

    fn estimate_at(&self, time: Time) -> Option<TargetEstimate> {
        let path = self.path.as_ref()?;
        let seconds = self.target_seconds(time);
        let nothing = Some(nalgebra::Matrix2::zeros());
        match self.kind {
            OracleKind::All => {
                self.asked
                    .set(Some(self.asked.get().map_or(time, |t| t.max(time))));
                Some(TargetEstimate {
                    time,
                    position: path.position(seconds),
                    velocity: path.velocity(seconds),
                    position_covariance: nothing,
                    velocity_covariance: nothing,
                })
            }
            OracleKind::Position => self.own.estimate_at(time).map(|own| TargetEstimate {
                position: path.position(seconds),
                position_covariance: nothing,
                ..own
            }),
            OracleKind::Velocity => self.own.estimate_at(time).map(|own| TargetEstimate {
                velocity: path.velocity(seconds),
                velocity_covariance: nothing,
                ..own
            }),
        }
    }

    fn last_fix_time(&self) -> Option<Time> {
        match self.kind {
            OracleKind::All => self.asked.get(),
            OracleKind::Position | OracleKind::Velocity => self.own.last_fix_time(),
        }
    }

    fn reset(&mut self) {
        self.own.reset();
    }
}

#[cfg(test)]
#[path = "rehearsal_tests.rs"]
mod tests;
