use super::*;
use crate::clock::{CancelOnCheck, ManualClock};
use run_record::{Entry, Happening};
use std::cell::Cell;
use std::rc::Rc;
use tracker_core::geometry::Pose;
use tracker_core::planning::Role;
use tracker_core::radio::RADIO_PAYLOAD_LEN;
use tracker_core::robot::{
    EncoderCounts, ErrorKind, ErrorType, LinearCamera, RadioPacket, Scan, TeamRadio, WheelCommand,
    Wheels,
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
