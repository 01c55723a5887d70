//! The per-robot loop every backend runs: read, step, act, send (the core's
//! `run_cycle`), then record and log. The simulator calls [`RobotLoop::cycle`] for each
//! robot at each lockstep tick; a robot on a real clock runs [`run_paced`], which calls
//! the same cycle on the multiples of the control period.

use thiserror::Error;
use tracker_core::driver::{CycleError, MAX_RADIO_PER_CYCLE, RadioBudget, run_cycle_stamped};
use tracker_core::robot::{Error as _, ErrorKind, Robot};
use tracker_core::time::{Cancel, Clock, Span, Time, Waited};
use tracker_core::tracker::{RobotTracker, StepBuffers, TrackerEvent};

use run_record::{Entry, Event, Happening, RecordError, Sink, record_cycle};

#[derive(Debug, Error)]
pub enum LoopError {
    #[error("robot {id}'s control loop failed at {time}: {message}")]
    Cycle {
        id: u8,
        time: Time,
        message: String,
        /// What kind of robot error it was; None when the tracker failed.
        kind: Option<ErrorKind>,
    },
    #[error(
        "robot {id}'s link has been down since {since}, longer than its outage budget of {budget} (link.outage_budget_s); last error: {message}"
    )]
    LinkLost {
        id: u8,
        since: Time,
        budget: Span,
        message: String,
    },
    #[error("recording robot {id}'s cycle at {time}: {source}")]
    Record {
        id: u8,
        time: Time,
        source: RecordError,
    },
}

/// One robot's tracker and what its loop needs besides the robot.
pub struct RobotLoop {
    tracker: RobotTracker,
    /// The last cycle's output vectors, reused so that a cycle allocates nothing.
    buffers: StepBuffers,
    /// Usable radio messages read per cycle at most.
    radio_reads: usize,
    /// Radio messages read per cycle at most, usable or not.
    radio_read_limit: usize,
    /// Nobody else is on the radio channel (a simulated world without an attacker):
    /// unauthenticated frames are then noted, not warned about.
    closed_channel: bool,
}

impl RobotLoop {
    pub fn new(tracker: RobotTracker) -> Self {
        Self {
            tracker,
            buffers: StepBuffers::default(),
            radio_reads: MAX_RADIO_PER_CYCLE,
            // What a serial link's cycle can afford (each read is a transaction).
            radio_read_limit: MAX_RADIO_PER_CYCLE,
            closed_channel: false,
        }
    }

    /// The radio channel carries the team's frames and nothing else (a simulated
    /// world with no attacker): frames without a key are an info note, not a warning.
    pub fn on_closed_channel(mut self, closed: bool) -> Self {
        self.closed_channel = closed;
        self
    }

    /// Reads at most `reads` radio messages per cycle (a serial link's `[link]
    /// radio_reads_per_cycle`).
    pub fn with_radio_reads(mut self, reads: usize) -> Self {
        self.radio_reads = reads;
        self
    }

    /// Reads at most `reads` radio messages per cycle in all, those its first checks
    /// refuse included ([`RadioBudget`]); [`MAX_RADIO_PER_CYCLE`] unless set.
    pub fn with_radio_read_limit(mut self, reads: usize) -> Self {
        self.radio_read_limit = reads;
        self
    }

    pub fn id(&self) -> u8 {
        self.tracker.id()
    }

    pub fn tracker(&self) -> &RobotTracker {
        &self.tracker
    }

    /// One cycle at `time`: read, step, act, send, record. When the robot or the
    /// tracker fails, the wheels have been commanded to stop before this returns; when
    /// the recording fails, the robot has acted and the error says what was lost.
    pub fn cycle<R: Robot>(
        &mut self,
        robot: &mut R,
        time: Time,
        sink: &mut impl Sink,
    ) -> Result<(), LoopError> {
        self.cycle_stamped(robot, time, || time, sink).map(|_| ())
    }

    /// [`RobotLoop::cycle`] on a real clock, started at `started`: the readings are
    /// stamped with what `now` says when they are taken (see `run_cycle_stamped`).
    /// Returns that stamp. A failure is reported at `started`.
    pub fn cycle_stamped<R: Robot>(
        &mut self,
        robot: &mut R,
        started: Time,
        mut now: impl FnMut() -> Time,
        sink: &mut impl Sink,
    ) -> Result<Time, LoopError> {
        let id = self.id();
        let buffers = std::mem::take(&mut self.buffers);
        let output = run_cycle_stamped(
            robot,
            &mut self.tracker,
            &mut now,
            buffers,
            RadioBudget::new(self.radio_reads, self.radio_read_limit),
        )
        .map_err(|error| {
            let (message, kind) = match &error {
                CycleError::Robot(e) => (e.to_string(), Some(e.kind())),
                CycleError::Tracker(e) => (e.to_string(), None),
            };
            LoopError::Cycle {
                id,
                time: started,
                message,
                kind,
            }
        })?;
        let time = output.time;
        log_events(id, time, &output.events, self.closed_channel);
        let sigma = self.tracker.config().bearing_sigma_rad;
        let recorded = record_cycle(sink, id, time, sigma, &output);
        self.buffers = output.into_buffers();
        recorded.map_err(|source| LoopError::Record { id, time, source })?;
        Ok(time)
    }
}

/// Logs a cycle's events: losses and recoveries as info, rejected frames and failed
/// fixes as warnings, the rest as debug. On a `closed_channel` (nobody else on the
/// radio) unauthenticated frames are info: nothing could have forged them.
pub fn log_events(robot: u8, time: Time, events: &[TrackerEvent], closed_channel: bool) {
    for event in events {
        match event {
            TrackerEvent::TargetLost { .. } | TrackerEvent::TargetReacquired { .. } => {
                tracing::info!(robot, %time, "{event}")
            }
            TrackerEvent::FramesUnauthenticated if closed_channel => {
                tracing::info!(robot, %time, "{event}")
            }
            TrackerEvent::FrameRejected(_)
            | TrackerEvent::NoFix { .. }
            | TrackerEvent::TeammatesSilent { .. }
            | TrackerEvent::TeammateClockAhead { .. }
            | TrackerEvent::FramesUnauthenticated => {
                tracing::warn!(robot, %time, "{event}")
            }
            _ => tracing::debug!(robot, %time, "{event}"),
        }
    }
}

/// A robot whose link can be brought back after a failed cycle.
pub trait Resync: Robot {
    /// Throws away what is in flight, checks that the robot answers and commands its
    /// wheels to stop; an error means the link is not back yet.
    fn resync(&mut self) -> Result<(), Self::Error>;

    /// How many replies the robot has sent so far, whatever they answered: while the
    /// count grows the robot is alive, only slow or faulty, and its outage budget is
    /// not spent.
    fn lines_heard(&self) -> u64;
}

impl<T: Resync + ?Sized> Resync for &mut T {
    fn resync(&mut self) -> Result<(), Self::Error> {
        T::resync(self)
    }

    fn lines_heard(&self) -> u64 {
        T::lines_heard(self)
    }
}

/// When a robot on a clock runs its cycles.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pacing {
    /// Cycles start on the multiples of this period of the shared clock, so every
    /// robot of the team samples at the same instants.
    pub period: Span,
    /// Stop after this many control slots (the run's length in periods: slots that
    /// overran or went by while the link was down count too); None runs until the
    /// clock is stopped.
    pub slots: Option<u64>,
    /// How long the robot may stay silent while its link is down (from the failed
    /// cycle, or the last line it sent since) before the run ends.
    pub outage_budget: Span,
}

/// First wait between attempts to bring a link back; it doubles up to
/// [`MAX_BACK_OFF`], so a robot that stalls is not flooded with commands.
pub const FIRST_BACK_OFF: Span = Span::from_millis(50);
pub const MAX_BACK_OFF: Span = Span::from_millis(800);

/// What a paced run did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PacedRun {
    pub cycles: u64,
    /// Cycles that ran past the start of the next slot (the slots missed are skipped).
    pub overruns: u64,
    /// The clock was stopped (Ctrl-C) before the cycles were done.
    pub stopped: bool,
    /// Times a cycle failed on the link and the link was brought back.
    pub outages: u64,
    /// Control slots that went by while the link was down.
    pub missed_cycles: u64,
    pub longest_outage: Span,
}

impl LoopError {
    /// A failure the link may recover from: a time-out or a damaged reply. A port
    /// that is gone, a refused argument or a tracker error ends the run.
    fn is_transient(&self) -> bool {
        matches!(
            self,
            LoopError::Cycle {
                kind: Some(ErrorKind::Timeout | ErrorKind::Protocol),
                ..
            }
        )
    }
}

/// Runs `robot_loop` on `robot` at the slots of `pacing` on `clock`, flushing the
/// record after every cycle, until the cycles are done, a wait is cancelled (`stop`,
/// or a clock with no more time) or the link is lost. A cycle that fails on the link has commanded the wheels to stop; the
/// link is then brought back (with a growing back-off) and the cycles go on: the
/// tracker sees the slots missed as readings it did not get. Only a link down for
/// longer than the outage budget, or a fatal error, ends the run. Returns what ran,
/// also when the run ended on an error. (The watchdog is the supervisor's: it watches
/// the bytes this loop sends, not a hook in it.)
pub fn run_paced<R: Resync, C: Clock, S: Sink>(
    robot_loop: &mut RobotLoop,
    robot: &mut R,
    clock: &mut C,
    stop: &dyn Cancel,
    pacing: Pacing,
    sink: &mut S,
) -> (PacedRun, Result<(), LoopError>) {
    let mut run = PacedRun::default();
    let ended = paced_cycles(robot_loop, robot, clock, stop, pacing, sink, &mut run);
    if run.overruns > 0 {
        tracing::warn!(
            overruns = run.overruns,
            cycles = run.cycles,
            "cycles overran their period; consider a longer control period or a cheaper camera read"
        );
    }
    (run, ended)
}

fn paced_cycles<R: Resync, C: Clock, S: Sink>(
    robot_loop: &mut RobotLoop,
    robot: &mut R,
    clock: &mut C,
    stop: &dyn Cancel,
    pacing: Pacing,
    sink: &mut S,
    run: &mut PacedRun,
) -> Result<(), LoopError> {
    let period = pacing.period;
    let id = robot_loop.id();
    let slot_of = |time: Time| time.periods(period).unwrap_or(0);
    let mut slot = slot_of(clock.now()) + 1;
    let end = pacing
        .slots
        .map(|n| slot.saturating_add(i64::try_from(n).unwrap_or(i64::MAX)));
    while end.is_none_or(|end| slot < end) {
        let waited = clock.wait_until(Time::ZERO + period.times(slot), stop);
        if waited == Waited::Cancelled {
            run.stopped = true;
            break;
        }
        // Stamped with when the cycle really starts, so a late cycle pairs (or not) by
        // its real time rather than by the slot it was meant for.
        let time = clock.now();
        let heard_before = robot.lines_heard();
        let cycled = robot_loop.cycle_stamped(robot, time, || clock.now(), sink);
        if cycled.is_err() && stop.is_cancelled() {
            // A stop cancels the link's waits: the cycle it cut short failed because
            // of it, and the run ends as stopped, not as failed.
            run.stopped = true;
            break;
        }
        let flushed = match cycled {
            Err(error) if error.is_transient() => {
                let down = Outage::begin(id, time, &error, sink)?;
                let Some(back) = down.recover(robot, clock, stop, pacing, heard_before)? else {
                    run.stopped = true;
                    break;
                };
                // The failed cycle's slot and those that went by while it was down.
                let next = slot_of(back) + 1;
                let missed = u64::try_from(next - slot).unwrap_or(0);
                down.record(
                    back,
                    Happening::LinkBack {
                        after: back - time,
                        missed_cycles: missed,
                    },
                    sink,
                )?;
                tracing::info!(
                    robot = id,
                    after_s = (back - time).as_secs_f64(),
                    missed,
                    "link back"
                );
                run.outages += 1;
                run.missed_cycles += missed;
                run.longest_outage = run.longest_outage.max(back - time);
                slot = next;
                continue;
            }
            other => other.map(|_| sink.flush()),
        }?;
        flushed.map_err(|source| LoopError::Record { id, time, source })?;
        run.cycles += 1;
        slot += 1;
        let now = clock.now();
        if slot_of(now) >= slot {
            // The link could not keep up: skip the slots already missed.
            run.overruns += 1;
            slot = slot_of(now) + 1;
            tracing::debug!(
                cycle_s = (now - time).as_secs_f64(),
                period_s = period.as_secs_f64(),
                "control cycle overran its period"
            );
        }
    }
    Ok(())
}

/// A link that went down in the cycle at `since`.
struct Outage {
    id: u8,
    since: Time,
}

impl Outage {
    fn begin(
        id: u8,
        since: Time,
        error: &LoopError,
        sink: &mut impl Sink,
    ) -> Result<Self, LoopError> {
        let message = match error {
            LoopError::Cycle { message, .. } => message.clone(),
            other => other.to_string(),
        };
        tracing::warn!(robot = id, %since, "link down, wheels commanded to stop: {message}");
        let down = Self { id, since };
        let kind = match error {
            LoopError::Cycle { kind, .. } => *kind,
            _ => None,
        };
        down.record(since, Happening::LinkDown { kind }, sink)?;
        Ok(down)
    }

    fn record(&self, time: Time, what: Happening, sink: &mut impl Sink) -> Result<(), LoopError> {
        let id = self.id;
        sink.record(&Entry::Event(Event {
            robot: id,
            time,
            what,
        }))
        .and_then(|()| sink.flush())
        .map_err(|source| LoopError::Record { id, time, source })
    }

    /// Tries to bring the link back until it answers (its time), the clock is stopped
    /// (None) or the budget is spent (an error). `heard_before` is the count of lines
    /// heard when the failed cycle began.
    fn recover<R: Resync, C: Clock>(
        &self,
        robot: &mut R,
        clock: &mut C,
        stop: &dyn Cancel,
        pacing: Pacing,
        heard_before: u64,
    ) -> Result<Option<Time>, LoopError> {
        let mut back_off = FIRST_BACK_OFF;
        let mut heard = robot.lines_heard();
        // A cycle that failed after its retries may have lasted seconds while the robot
        // kept answering (garbled, cut short): its silence starts at the failure then,
        // not at the cycle's start, or one slow cycle spends the whole budget.
        let mut silent_since = if heard == heard_before {
            self.since
        } else {
            clock.now()
        };
        loop {
            let message = match robot.resync() {
                Ok(()) => return Ok(Some(clock.now())),
                Err(error) => {
                    if !matches!(error.kind(), ErrorKind::Timeout | ErrorKind::Protocol) {
                        return Err(LoopError::Cycle {
                            id: self.id,
                            time: clock.now(),
                            message: error.to_string(),
                            kind: Some(error.kind()),
                        });
                    }
                    error.to_string()
                }
            };
            let now = clock.now();
            // A robot that answers, however badly, is not gone: a run of stalls is
            // waited out as long as lines keep coming.
            if robot.lines_heard() != heard {
                heard = robot.lines_heard();
                silent_since = now;
            }
            let give_up = silent_since + pacing.outage_budget;
            if now >= give_up {
                let _ = robot.stop();
                return Err(LoopError::LinkLost {
                    id: self.id,
                    since: silent_since,
                    budget: pacing.outage_budget,
                    message,
                });
            }
            // The last attempt comes at the budget's end, not a back-off past it.
            let waited = clock.wait_until((now + back_off).min(give_up), stop);
            if waited == Waited::Cancelled {
                let _ = robot.stop();
                return Ok(None);
            }
            back_off = (back_off + back_off).min(MAX_BACK_OFF);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::{CancelOnCheck, ManualClock};
    use run_record::{Entry, Happening};
    use std::cell::Cell;
    use std::rc::Rc;
    use tracker_core::geometry::Pose;
    use tracker_core::planning::Role;
    use tracker_core::radio::RADIO_PAYLOAD_LEN;
    use tracker_core::robot::{
        EncoderCounts, ErrorKind, ErrorType, LinearCamera, RadioPacket, Scan, TeamRadio,
        WheelCommand, Wheels,
    };
    use tracker_core::time::{NeverCancelled, ReadClock};
    use tracker_core::tracker::{RobotIdentity, TrackerConfig};

    #[derive(Debug, thiserror::Error)]
    #[error("test robot failed ({0:?})")]
    struct Broken(ErrorKind);

    impl tracker_core::robot::Error for Broken {
        fn kind(&self) -> ErrorKind {
            self.0
        }
    }

    /// A robot that sees nothing, counts its cycles, fails the encoder reads asked
    /// (with the error kind asked) and fails its first resyncs.
    struct TestRobot {
        reads: u64,
        failing_reads: Option<std::ops::RangeInclusive<u64>>,
        failure: ErrorKind,
        resyncs: u32,
        failing_resyncs: u32,
        /// Failing resyncs still hear a line from the robot (a stalled one).
        heard_while_failing: bool,
        lines: u64,
        commands: Vec<WheelCommand>,
        /// The failing reads take this long on the clock, the robot answering
        /// (garbled, cut short) throughout or not.
        slow_failure: Option<SlowFailure>,
    }

    struct SlowFailure {
        clock_owes: Rc<Cell<Span>>,
        lasts: Span,
        heard: bool,
    }

    /// A manual clock that also runs on by what the robot's slow failures took.
    struct SharedClock {
        clock: ManualClock,
        owes: Rc<Cell<Span>>,
    }

    impl ReadClock for SharedClock {
        fn now(&self) -> Time {
            self.clock.advance(self.owes.replace(Span::ZERO));
            self.clock.now()
        }
    }

    impl Clock for SharedClock {
        fn wait_until(&mut self, deadline: Time, cancel: &dyn Cancel) -> Waited {
            self.clock.advance(self.owes.replace(Span::ZERO));
            self.clock.wait_until(deadline, cancel)
        }
    }

    impl Default for TestRobot {
        fn default() -> Self {
            Self {
                reads: 0,
                failing_reads: None,
                failure: ErrorKind::Timeout,
                resyncs: 0,
                failing_resyncs: 0,
                heard_while_failing: false,
                lines: 0,
                commands: Vec::new(),
                slow_failure: None,
            }
        }
    }

    impl ErrorType for TestRobot {
        type Error = Broken;
    }
    impl Wheels for TestRobot {
        fn read_encoders(&mut self) -> Result<EncoderCounts, Broken> {
            self.reads += 1;
            if self
                .failing_reads
                .as_ref()
                .is_some_and(|r| r.contains(&self.reads))
            {
                if let Some(slow) = &self.slow_failure {
                    slow.clock_owes.set(slow.clock_owes.get() + slow.lasts);
                    if slow.heard {
                        self.lines += 1;
                    }
                }
                return Err(Broken(self.failure));
            }
            Ok(EncoderCounts::default())
        }
        fn set_wheel_speeds(&mut self, command: WheelCommand) -> Result<(), Broken> {
            self.commands.push(command);
            Ok(())
        }
    }
    impl LinearCamera for TestRobot {
        fn read_scan(&mut self) -> Result<Scan, Broken> {
            Ok(Scan([60; 64]))
        }
    }
    impl TeamRadio for TestRobot {
        fn send_radio(&mut self, _: &[u8; RADIO_PAYLOAD_LEN]) -> Result<(), Broken> {
            Ok(())
        }
        fn receive_radio(&mut self) -> Result<Option<RadioPacket>, Broken> {
            Ok(None)
        }
    }
    impl Resync for TestRobot {
        fn resync(&mut self) -> Result<(), Broken> {
            self.resyncs += 1;
            if self.resyncs <= self.failing_resyncs {
                if self.heard_while_failing {
                    self.lines += 1;
                }
                return Err(Broken(ErrorKind::Timeout));
            }
            self.lines += 1;
            self.commands.push(WheelCommand::STOP);
            Ok(())
        }

        fn lines_heard(&self) -> u64 {
            self.lines
        }
    }

    fn robot_loop() -> RobotLoop {
        let checked = TrackerConfig {
            control_period_s: 0.1,
            ..TrackerConfig::default()
        }
        .check(RobotIdentity {
            id: 1,
            role: Role::Left,
            start: Pose::new(-0.045, 0.0, 0.0),
            teammates: vec![(2, Role::Right)],
        })
        .expect("valid");
        let tracker = RobotTracker::new(checked);
        RobotLoop::new(tracker)
    }

    fn cycle_times(entries: &[Entry]) -> Vec<i64> {
        entries
            .iter()
            .filter_map(|e| match e {
                Entry::Cycle(c) => Some(c.time.as_millis()),
                _ => None,
            })
            .collect()
    }

    fn happenings(entries: &[Entry]) -> Vec<(i64, Happening)> {
        entries
            .iter()
            .filter_map(|e| match e {
                Entry::Event(ev)
                    if matches!(
                        ev.what,
                        Happening::LinkDown { .. } | Happening::LinkBack { .. }
                    ) =>
                {
                    Some((ev.time.as_millis(), ev.what.clone()))
                }
                _ => None,
            })
            .collect()
    }

    const PACING: Pacing = Pacing {
        period: Span::from_millis(100),
        slots: Some(4),
        outage_budget: Span::from_millis(1000),
    };

    /// A paced run of `robot` from `clock`, and what it recorded.
    fn paced_with(
        robot: &mut TestRobot,
        clock: &mut ManualClock,
        pacing: Pacing,
    ) -> (PacedRun, Result<(), LoopError>, Vec<Entry>) {
        let mut entries = Vec::new();
        let (run, ended) = run_paced(
            &mut robot_loop(),
            robot,
            clock,
            &NeverCancelled,
            pacing,
            &mut entries,
        );
        (run, ended, entries)
    }

    #[test]
    fn cycles_start_on_the_next_slots_of_the_shared_clock() {
        let (run, ended, entries) = paced_with(
            &mut TestRobot::default(),
            &mut ManualClock::starting_at(Time::from_millis(1234)),
            PACING,
        );
        ended.expect("runs");
        assert_eq!(
            run,
            PacedRun {
                cycles: 4,
                ..PacedRun::default()
            }
        );
        assert_eq!(cycle_times(&entries), vec![1300, 1400, 1500, 1600]);
        // No teammate, so no fix: the events at 0 (the first cycle) and 1.5 s hold.
        assert!(entries.iter().any(|e| matches!(
            e,
            Entry::Event(ev) if ev.what == Happening::Tracker(TrackerEvent::Held { index: 3 })
        )));
    }

    #[test]
    fn an_overrunning_cycle_skips_the_slots_it_missed_and_they_count_to_the_length() {
        let mut clock = ManualClock::starting_at(Time::from_millis(1000));
        // Each reading of the clock costs 120 ms: every cycle ends past its slot.
        clock.cost_per_read = Span::from_millis(120);
        let pacing = Pacing {
            slots: Some(8),
            ..PACING
        };
        let (run, ended, entries) = paced_with(&mut TestRobot::default(), &mut clock, pacing);
        ended.expect("runs");
        // Each starts at the first slot after the overrun (1120, 1480, 1840 ms) and is
        // stamped when its readings are taken, one clock reading later; the run ends
        // after its 8 slots (1.1 to 1.8 s), not after 8 cycles.
        assert_eq!(cycle_times(&entries), vec![1240, 1600, 1960]);
        assert_eq!(run.overruns, 3);
        assert_eq!(run.cycles, 3);
    }

    #[test]
    fn a_stop_ends_the_run() {
        let mut clock = ManualClock::starting_at(Time::ZERO);
        let mut entries = Vec::new();
        let (run, ended) = run_paced(
            &mut robot_loop(),
            &mut TestRobot::default(),
            &mut clock,
            &CancelOnCheck::at(3),
            Pacing {
                slots: None,
                ..PACING
            },
            &mut entries,
        );
        ended.expect("stops cleanly");
        assert_eq!(
            run,
            PacedRun {
                cycles: 2,
                stopped: true,
                ..PacedRun::default()
            }
        );
        assert_eq!(clock.waits(), 3, "the third wait was cut short");
    }

    #[test]
    fn a_cycle_cut_short_by_a_stop_ends_the_run_as_stopped_not_failed() {
        // The third cycle's read fails as a cancelled wait does (not a link fault),
        // and the stop is seen right after: checks 1 to 3 are the slots' waits.
        let mut robot = TestRobot {
            failing_reads: Some(3..=3),
            failure: ErrorKind::Other,
            ..TestRobot::default()
        };
        let mut entries = Vec::new();
        let (run, ended) = run_paced(
            &mut robot_loop(),
            &mut robot,
            &mut ManualClock::starting_at(Time::ZERO),
            &CancelOnCheck::at(4),
            Pacing {
                slots: None,
                ..PACING
            },
            &mut entries,
        );
        ended.expect("a stop, not a failure");
        assert!(run.stopped);
        assert_eq!(run.cycles, 2);
        // Without the stop, the same failure ends the run with an error.
        let mut robot = TestRobot {
            failing_reads: Some(3..=3),
            failure: ErrorKind::Other,
            ..TestRobot::default()
        };
        let pacing = Pacing {
            slots: Some(10),
            ..PACING
        };
        let (_, ended, _) = paced_with(
            &mut robot,
            &mut ManualClock::starting_at(Time::ZERO),
            pacing,
        );
        assert!(ended.is_err());
    }

    #[test]
    fn a_cycle_that_fails_on_the_link_stops_the_wheels_and_the_run_goes_on() {
        // The third read fails; the first two resyncs fail too (back-offs of 50 and
        // 100 ms), the third brings the link back 150 ms after the failed cycle.
        let mut robot = TestRobot {
            failing_reads: Some(3..=3),
            failing_resyncs: 2,
            ..TestRobot::default()
        };
        let pacing = Pacing {
            slots: Some(10),
            ..PACING
        };
        let (run, ended, entries) = paced_with(
            &mut robot,
            &mut ManualClock::starting_at(Time::ZERO),
            pacing,
        );
        ended.expect("the link came back within its budget");
        // The failed cycle stopped the wheels before the resyncs did.
        let stops = robot
            .commands
            .iter()
            .filter(|c| **c == WheelCommand::STOP)
            .count();
        assert!(stops >= 2, "{:?}", robot.commands);
        assert_eq!(robot.resyncs, 3);
        assert_eq!(
            happenings(&entries),
            vec![
                (
                    300,
                    Happening::LinkDown {
                        kind: Some(ErrorKind::Timeout)
                    }
                ),
                (
                    450,
                    Happening::LinkBack {
                        after: Span::from_millis(150),
                        missed_cycles: 2
                    }
                ),
            ]
        );
        // Slots 0.3 and 0.4 s were missed; the cycles go on at 0.5 s to the end.
        assert_eq!(
            cycle_times(&entries),
            vec![100, 200, 500, 600, 700, 800, 900, 1000]
        );
        assert_eq!(
            (run.outages, run.missed_cycles, run.longest_outage),
            (1, 2, Span::from_millis(150))
        );
    }

    #[test]
    fn a_robot_that_keeps_answering_is_waited_for_past_the_budget() {
        // Ten resyncs fail, each after hearing a line (a robot stalling again and
        // again): the back-offs add up to 5.3 s, past the 1 s budget, yet the robot
        // was never silent for a whole budget, so the run goes on.
        let mut robot = TestRobot {
            failing_reads: Some(2..=2),
            failing_resyncs: 10,
            heard_while_failing: true,
            ..TestRobot::default()
        };
        let pacing = Pacing {
            slots: Some(80),
            ..PACING
        };
        let (run, ended, _) = paced_with(
            &mut robot,
            &mut ManualClock::starting_at(Time::ZERO),
            pacing,
        );
        ended.expect("a robot that answers is not lost");
        assert_eq!(robot.resyncs, 11);
        assert_eq!(run.outages, 1);
        assert!(run.longest_outage > Span::from_millis(5000), "{run:?}");
    }

    #[test]
    fn a_link_down_for_longer_than_its_budget_ends_the_run_with_the_wheels_stopped() {
        // Every resync fails: after back-offs of 50, 100, 200 and 400 ms the fifth
        // attempt is at 750 ms, the sixth and last at the budget's end, 1 s.
        let mut robot = TestRobot {
            failing_reads: Some(2..=2),
            failing_resyncs: u32::MAX,
            ..TestRobot::default()
        };
        let (run, ended, entries) = paced_with(
            &mut robot,
            &mut ManualClock::starting_at(Time::ZERO),
            PACING,
        );
        let error = ended.expect_err("the link stays down");
        assert!(
            matches!(&error, LoopError::LinkLost { id: 1, since, .. } if *since == Time::from_millis(200)),
            "{error}"
        );
        assert!(
            error.to_string().contains("outage budget of 1.000 s"),
            "{error}"
        );
        assert_eq!(robot.resyncs, 6);
        assert_eq!(robot.commands.last(), Some(&WheelCommand::STOP));
        assert_eq!(cycle_times(&entries), vec![100]);
        assert_eq!(run.outages, 0);
    }

    /// A run whose second cycle fails after 1.5 s of retries (a 1 s budget), the
    /// robot answering during them or not, and whose first resync after it fails
    /// silently.
    fn after_a_slow_failure(heard: bool) -> (TestRobot, PacedRun, Result<(), LoopError>) {
        let owes = Rc::new(Cell::new(Span::ZERO));
        let mut robot = TestRobot {
            failing_reads: Some(2..=2),
            failing_resyncs: 1,
            slow_failure: Some(SlowFailure {
                clock_owes: Rc::clone(&owes),
                lasts: Span::from_millis(1500),
                heard,
            }),
            ..TestRobot::default()
        };
        let mut clock = SharedClock {
            clock: ManualClock::starting_at(Time::ZERO),
            owes,
        };
        let mut entries = Vec::new();
        let (run, ended) = run_paced(
            &mut robot_loop(),
            &mut robot,
            &mut clock,
            &NeverCancelled,
            PACING,
            &mut entries,
        );
        (robot, run, ended)
    }

    #[test]
    fn a_cycle_that_failed_slowly_while_the_robot_answered_leaves_the_budget_whole() {
        let (robot, run, ended) = after_a_slow_failure(true);
        ended.expect("the robot answered until the cycle failed: its silence starts then");
        assert_eq!(robot.resyncs, 2);
        assert_eq!(run.outages, 1);
    }

    #[test]
    fn a_cycle_that_failed_slowly_in_silence_spent_the_budget() {
        let (robot, _, ended) = after_a_slow_failure(false);
        let error = ended.expect_err("silent for 1.5 s of a 1 s budget");
        assert!(
            matches!(&error, LoopError::LinkLost { id: 1, since, .. } if *since == Time::from_millis(200)),
            "{error}"
        );
        assert_eq!(robot.resyncs, 1);
    }

    #[test]
    fn a_port_that_is_gone_ends_the_run_at_once() {
        let mut robot = TestRobot {
            failing_reads: Some(3..=3),
            failure: ErrorKind::Disconnected,
            ..TestRobot::default()
        };
        let (_, ended, entries) = paced_with(
            &mut robot,
            &mut ManualClock::starting_at(Time::ZERO),
            PACING,
        );
        let error = ended.expect_err("the third cycle fails");
        assert!(
            matches!(&error, LoopError::Cycle { id: 1, time, .. } if *time == Time::from_millis(300)),
            "{error}"
        );
        assert_eq!(robot.resyncs, 0, "a port that is gone is not resynced");
        assert_eq!(robot.commands.last(), Some(&WheelCommand::STOP));
        assert!(happenings(&entries).is_empty());
    }

    #[test]
    fn after_an_overrun_the_next_cycle_waits_for_the_next_slot() {
        let mut clock = ManualClock::starting_at(Time::from_millis(1000));
        // Each reading of the clock costs 50 ms: a cycle's three readings end it on the
        // next slot (an overrun), but the slot after that is still ahead.
        clock.cost_per_read = Span::from_millis(50);
        let pacing = Pacing {
            slots: Some(6),
            ..PACING
        };
        let (run, ended, entries) = paced_with(&mut TestRobot::default(), &mut clock, pacing);
        ended.expect("runs");
        // Started on the slots 1.1, 1.3 and 1.5 s (stamped one reading later), not
        // straight after the overrun.
        assert_eq!(cycle_times(&entries), vec![1150, 1350, 1550]);
        assert_eq!((run.cycles, run.overruns), (3, 3));
    }

    #[test]
    fn a_robot_lent_by_reference_is_resynced_itself() {
        // The hardware backend lends its robot to the loop: the reference must pass
        // the resync on, failures included.
        let mut robot = TestRobot {
            failing_resyncs: 1,
            ..TestRobot::default()
        };
        let mut lent = &mut robot;
        assert!(Resync::resync(&mut lent).is_err());
        assert!(Resync::resync(&mut lent).is_ok());
        assert_eq!(robot.resyncs, 2);
    }
}
