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
#[path = "robot_loop_tests.rs"]
mod tests;
