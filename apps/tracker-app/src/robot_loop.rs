//! The per-robot loop every backend runs: read, step, act, send (the core's
//! `run_cycle`), then record and log. The simulator calls [`RobotLoop::cycle`] for each
//! robot at each lockstep tick; a robot on a real clock runs [`run_paced`], which calls
//! the same cycle on the multiples of the control period.

use thiserror::Error;
use tracker_core::driver::{CycleError, run_cycle_with};
use tracker_core::robot::Robot;
use tracker_core::time::{Clock, Span, Time};
use tracker_core::tracker::{RobotTracker, StepBuffers, TrackerEvent};

use crate::record::{RecordError, Sink, record_cycle};

#[derive(Debug, Error)]
pub enum LoopError {
    #[error("robot {id}'s control loop failed at {time} (wheels stopped): {message}")]
    Cycle { id: u8, time: Time, message: String },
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
}

impl RobotLoop {
    pub fn new(tracker: RobotTracker) -> Self {
        Self {
            tracker,
            buffers: StepBuffers::default(),
        }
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
        let id = self.id();
        let buffers = std::mem::take(&mut self.buffers);
        let output = run_cycle_with(robot, &mut self.tracker, time, buffers).map_err(|error| {
            let message = match &error {
                CycleError::Robot(e) => e.to_string(),
                CycleError::Tracker(e) => e.to_string(),
            };
            tracing::error!(robot = id, %time, "control loop failed, wheels stopped: {message}");
            LoopError::Cycle { id, time, message }
        })?;
        log_events(id, time, &output.events);
        let sigma = self.tracker.config().bearing_sigma_rad;
        let recorded = record_cycle(sink, id, time, sigma, &output);
        self.buffers = output.into_buffers();
        recorded.map_err(|source| LoopError::Record { id, time, source })
    }
}

/// Logs a cycle's events: losses and recoveries as info, rejected frames and failed
/// fixes as warnings, the rest as debug.
pub fn log_events(robot: u8, time: Time, events: &[TrackerEvent]) {
    for event in events {
        match event {
            TrackerEvent::TargetLost { .. } | TrackerEvent::TargetReacquired { .. } => {
                tracing::info!(robot, %time, "{event}")
            }
            TrackerEvent::FrameRejected(_)
            | TrackerEvent::NoFix { .. }
            | TrackerEvent::TeammatesSilent { .. } => {
                tracing::warn!(robot, %time, "{event}")
            }
            _ => tracing::debug!(robot, %time, "{event}"),
        }
    }
}

/// When a robot on a clock runs its cycles.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pacing {
    /// Cycles start on the multiples of this period of the shared clock, so every
    /// robot of the team samples at the same instants.
    pub period: Span,
    /// Stop after this many cycles; None runs until the clock is stopped.
    pub cycles: Option<u64>,
}

/// What a paced run did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PacedRun {
    pub cycles: u64,
    /// Cycles that ran past the start of the next slot (the slots missed are skipped).
    pub overruns: u64,
    /// The clock was stopped (Ctrl-C) before the cycles were done.
    pub stopped: bool,
}

/// Runs `robot_loop` on `robot` at the slots of `pacing` on `clock`, flushing the
/// record after every cycle, until the cycles are done, the clock is stopped or a cycle
/// fails. `on_wait` runs before and after every wait (a watchdog feeds there).
pub fn run_paced<R: Robot, C: Clock, S: Sink>(
    robot_loop: &mut RobotLoop,
    robot: &mut R,
    clock: &mut C,
    pacing: Pacing,
    sink: &mut S,
    mut on_wait: impl FnMut(),
) -> Result<PacedRun, LoopError> {
    let period = pacing.period;
    let slot_of = |time: Time| time.periods(period).unwrap_or(0);
    let mut run = PacedRun::default();
    let mut slot = slot_of(clock.now()) + 1;
    while pacing.cycles.is_none_or(|n| run.cycles < n) {
        on_wait();
        let on_time = clock.wait_until(Time::ZERO + period.times(slot));
        on_wait();
        if !on_time {
            run.stopped = true;
            break;
        }
        // Stamped with when the cycle really starts, so a late cycle pairs (or not) by
        // its real time rather than by the slot it was meant for.
        let time = clock.now();
        robot_loop.cycle(robot, time, sink)?;
        sink.flush().map_err(|source| LoopError::Record {
            id: robot_loop.id(),
            time,
            source,
        })?;
        run.cycles += 1;
        slot += 1;
        let now = clock.now();
        if slot_of(now) >= slot {
            // The link could not keep up: skip the slots already missed.
            run.overruns += 1;
            slot = slot_of(now) + 1;
            tracing::warn!(
                cycle_s = (now - time).as_secs_f64(),
                period_s = period.as_secs_f64(),
                "control cycle overran its period"
            );
        }
    }
    if run.overruns > 0 {
        tracing::warn!(
            overruns = run.overruns,
            "cycles overran; consider a longer control period or a cheaper camera read"
        );
    }
    Ok(run)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::ManualClock;
    use crate::record::{Entry, Happening};
    use tracker_core::geometry::Pose;
    use tracker_core::planning::Role;
    use tracker_core::radio::RADIO_PAYLOAD_LEN;
    use tracker_core::robot::{
        EncoderCounts, ErrorKind, ErrorType, LinearCamera, RadioPacket, Scan, TeamRadio,
        WheelCommand, Wheels,
    };
    use tracker_core::tracker::{RobotIdentity, TrackerConfig};

    #[derive(Debug, thiserror::Error)]
    #[error("test robot failed")]
    struct Broken;

    impl tracker_core::robot::Error for Broken {
        fn kind(&self) -> ErrorKind {
            ErrorKind::Timeout
        }
    }

    /// A robot that sees nothing, counts its cycles and fails on the cycle asked.
    #[derive(Default)]
    struct TestRobot {
        reads: u64,
        fail_at_read: Option<u64>,
        commands: Vec<WheelCommand>,
    }

    impl ErrorType for TestRobot {
        type Error = Broken;
    }
    impl Wheels for TestRobot {
        fn read_encoders(&mut self) -> Result<EncoderCounts, Broken> {
            self.reads += 1;
            if self.fail_at_read == Some(self.reads) {
                return Err(Broken);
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

    const PACING: Pacing = Pacing {
        period: Span::from_millis(100),
        cycles: Some(4),
    };

    /// Four paced cycles of a robot that never fails, and what they recorded.
    fn paced(clock: &mut ManualClock) -> (PacedRun, Vec<Entry>) {
        let mut entries = Vec::new();
        let run = run_paced(
            &mut robot_loop(),
            &mut TestRobot::default(),
            clock,
            PACING,
            &mut entries,
            || {},
        )
        .expect("runs");
        (run, entries)
    }

    #[test]
    fn cycles_start_on_the_next_slots_of_the_shared_clock() {
        let (run, entries) = paced(&mut ManualClock::starting_at(Time::from_millis(1234)));
        assert_eq!(
            run,
            PacedRun {
                cycles: 4,
                overruns: 0,
                stopped: false
            }
        );
        assert_eq!(cycle_times(&entries), vec![1300, 1400, 1500, 1600]);
        // No teammate, so no fix: the events at 0 (the first cycle) and 1.5 s hold.
        assert!(entries.iter().any(|e| matches!(
            e,
            Entry::Event(ev) if matches!(ev.what, Happening::Held { index: 3 })
        )));
    }

    #[test]
    fn an_overrunning_cycle_skips_the_slots_it_missed() {
        let mut clock = ManualClock::starting_at(Time::from_millis(1000));
        // Each reading of the clock costs 120 ms: every cycle ends past its slot.
        clock.cost_per_read = Span::from_millis(120);
        let (run, entries) = paced(&mut clock);
        assert_eq!(run.overruns, 4);
        // Each starts at the first slot after the overrun, stamped when it really ran.
        assert_eq!(cycle_times(&entries), vec![1120, 1360, 1600, 1840]);
    }

    #[test]
    fn a_stop_ends_the_run_and_a_failed_cycle_stops_the_wheels() {
        let mut clock = ManualClock::starting_at(Time::ZERO);
        clock.stop_at_wait = Some(3);
        let mut entries = Vec::new();
        let mut waits = 0;
        let run = run_paced(
            &mut robot_loop(),
            &mut TestRobot::default(),
            &mut clock,
            Pacing {
                cycles: None,
                ..PACING
            },
            &mut entries,
            || waits += 1,
        )
        .expect("stops cleanly");
        assert_eq!(
            run,
            PacedRun {
                cycles: 2,
                overruns: 0,
                stopped: true
            }
        );
        assert_eq!(waits, 6, "fed before and after each wait");

        let mut robot = TestRobot {
            fail_at_read: Some(3),
            ..TestRobot::default()
        };
        let error = run_paced(
            &mut robot_loop(),
            &mut robot,
            &mut ManualClock::starting_at(Time::ZERO),
            PACING,
            &mut Vec::new(),
            || {},
        )
        .expect_err("the third cycle fails");
        assert!(
            matches!(&error, LoopError::Cycle { id: 1, time, .. } if *time == Time::from_millis(300)),
            "{error}"
        );
        assert_eq!(robot.commands.last(), Some(&WheelCommand::STOP));
    }
}
