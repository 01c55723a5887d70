//! One control cycle against any [`Robot`]: read, step, send, act. Every backend runs
//! this same body.
//!
//! It only calls the capability traits; when and how often it runs (the clock) is the
//! caller's.

use crate::radio::RADIO_PAYLOAD_LEN;
use crate::robot::{RadioPacket, Robot, WheelCommand};
use crate::time::Time;
use crate::tracker::{RobotTracker, StepBuffers, StepInput, StepOutput, TrackerError};

/// Radio messages taken per cycle at most; the rest wait for the next cycle, so a
/// flooded radio cannot stall the control loop.
pub const MAX_RADIO_PER_CYCLE: usize = 16;

#[derive(Debug, thiserror::Error)]
pub enum CycleError<E: std::error::Error + 'static> {
    #[error("robot: {0}")]
    Robot(#[source] E),
    #[error("tracker: {0}")]
    Tracker(#[from] TrackerError),
}

/// Reads the robot, steps the tracker, commands the wheels and broadcasts. On any
/// failure the wheels are commanded to stop before the error is returned.
pub fn run_cycle<R: Robot>(
    robot: &mut R,
    tracker: &mut RobotTracker,
    time: Time,
) -> Result<StepOutput, CycleError<R::Error>> {
    run_cycle_with(robot, tracker, time, StepBuffers::default())
}

/// [`run_cycle`], the step filling `buffers` (an earlier output's, from
/// [`StepOutput::into_buffers`]), so that a loop's cycles allocate nothing.
pub fn run_cycle_with<R: Robot>(
    robot: &mut R,
    tracker: &mut RobotTracker,
    time: Time,
    buffers: StepBuffers,
) -> Result<StepOutput, CycleError<R::Error>> {
    run_cycle_stamped(robot, tracker, || time, buffers, MAX_RADIO_PER_CYCLE)
}

/// [`run_cycle_with`], the readings stamped with what `now` says between the encoder
/// and the camera reads: on a real link the reads before them (the radio, retries
/// after a fault) can take a good part of a period, and a bearing must carry the
/// time it was taken to pair with a teammate's. The caller's clock, not the core's.
/// At most `max_radio` radio messages are read (capped at [`MAX_RADIO_PER_CYCLE`]): on
/// a serial link each costs transactions.
pub fn run_cycle_stamped<R: Robot>(
    robot: &mut R,
    tracker: &mut RobotTracker,
    now: impl FnMut() -> Time,
    buffers: StepBuffers,
    max_radio: usize,
) -> Result<StepOutput, CycleError<R::Error>> {
    let result = cycle(
        robot,
        tracker,
        now,
        buffers,
        max_radio.min(MAX_RADIO_PER_CYCLE),
    );
    if result.is_err() {
        // Best effort: the original error is the one worth reporting.
        let _ = robot.set_wheel_speeds(WheelCommand::STOP);
    }
    result
}

fn cycle<R: Robot>(
    robot: &mut R,
    tracker: &mut RobotTracker,
    mut now: impl FnMut() -> Time,
    buffers: StepBuffers,
    max_radio: usize,
) -> Result<StepOutput, CycleError<R::Error>> {
    // The radio first: a frame it brings was sent before this cycle's time stamp
    // was taken (at its start), however long a faulty link makes the reads after it.
    let mut radio = [RadioPacket {
        from: 0,
        payload: [0; RADIO_PAYLOAD_LEN],
    }; MAX_RADIO_PER_CYCLE];
    let mut received = 0;
    // Frames already too old to use do not count against `max_radio`: after a stall
    // the turret holds a backlog, and reading it a few per cycle (while new frames
    // join it) keeps every frame read stale for cycles on end.
    let mut usable = 0;
    while usable < max_radio && received < MAX_RADIO_PER_CYCLE {
        match robot.receive_radio().map_err(CycleError::Robot)? {
            Some(packet) => {
                if !tracker.frame_is_stale(&packet) {
                    usable += 1;
                }
                radio[received] = packet;
                received += 1;
            }
            None => break,
        }
    }
    let encoders = robot.read_encoders().map_err(CycleError::Robot)?;
    let time = now();
    let scan = robot.read_scan().map_err(CycleError::Robot)?;
    let output = tracker.step_with(
        StepInput {
            time,
            encoders,
            scan: &scan,
            radio: &radio[..received],
        },
        buffers,
    )?;
    // The frame before the wheels: its bearing is already as old as this cycle's
    // reads, and a stall in the wheel command's reply would make it older still than
    // a teammate accepts; the wheels' commands are sized to stand through a stall.
    robot.send_radio(&output.radio).map_err(CycleError::Robot)?;
    robot
        .set_wheel_speeds(output.wheels)
        .map_err(CycleError::Robot)?;
    Ok(output)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose;
    use crate::planning::Role;
    use crate::radio::RADIO_PAYLOAD_LEN;
    use crate::robot::{
        EncoderCounts, ErrorKind, ErrorType, LinearCamera, RadioPacket, Scan, TeamRadio, Wheels,
    };
    use crate::time::Span;
    use crate::tracker::{RobotIdentity, TrackerConfig};

    #[derive(Debug, thiserror::Error)]
    #[error("mock robot: {0:?}")]
    struct MockError(ErrorKind);

    impl crate::robot::Error for MockError {
        fn kind(&self) -> ErrorKind {
            self.0
        }
    }

    /// A robot whose radio fails on demand, recording every wheel command and the
    /// order of the cycle's writes.
    #[derive(Default)]
    struct MockRobot {
        fail_send: bool,
        commands: Vec<WheelCommand>,
        inbox: Vec<RadioPacket>,
        writes: Vec<&'static str>,
    }

    impl ErrorType for MockRobot {
        type Error = MockError;
    }

    impl Wheels for MockRobot {
        fn read_encoders(&mut self) -> Result<EncoderCounts, MockError> {
            Ok(EncoderCounts::default())
        }
        fn set_wheel_speeds(&mut self, command: WheelCommand) -> Result<(), MockError> {
            self.commands.push(command);
            self.writes.push("wheels");
            Ok(())
        }
    }

    impl LinearCamera for MockRobot {
        fn read_scan(&mut self) -> Result<Scan, MockError> {
            Ok(Scan([60; 64]))
        }
    }

    impl TeamRadio for MockRobot {
        fn send_radio(&mut self, _: &[u8; RADIO_PAYLOAD_LEN]) -> Result<(), MockError> {
            self.writes.push("radio");
            if self.fail_send {
                Err(MockError(ErrorKind::Timeout))
            } else {
                Ok(())
            }
        }
        fn receive_radio(&mut self) -> Result<Option<RadioPacket>, MockError> {
            Ok(self.inbox.pop())
        }
    }

    fn tracker() -> RobotTracker {
        TrackerConfig::default()
            .check(RobotIdentity {
                id: 1,
                role: Role::Left,
                start: Pose::new(0.0, 0.0, 0.0),
                teammates: vec![(2, Role::Right)],
            })
            .map(RobotTracker::new)
            .expect("default configuration is valid")
    }

    #[test]
    fn a_failing_cycle_stops_the_wheels_and_reports_the_error() {
        let mut robot = MockRobot {
            fail_send: true,
            ..MockRobot::default()
        };
        let mut tracker = tracker();
        let error = run_cycle(&mut robot, &mut tracker, Time::ZERO).unwrap_err();
        assert!(matches!(
            error,
            CycleError::Robot(MockError(ErrorKind::Timeout))
        ));
        assert_eq!(robot.commands.last(), Some(&WheelCommand::STOP));
    }

    #[test]
    fn a_cycle_sends_its_frame_before_it_commands_the_wheels() {
        let mut robot = MockRobot::default();
        let mut tracker = tracker();
        run_cycle(&mut robot, &mut tracker, Time::ZERO).expect("a cycle");
        assert_eq!(robot.writes, ["radio", "wheels"]);
    }

    #[test]
    fn a_tracker_error_also_stops_the_wheels() {
        let mut robot = MockRobot::default();
        let mut tracker = tracker();
        run_cycle(&mut robot, &mut tracker, Time::from_millis(1000)).expect("first cycle");
        let error = run_cycle(&mut robot, &mut tracker, Time::from_millis(500)).unwrap_err();
        assert!(matches!(
            error,
            CycleError::Tracker(TrackerError::TimeWentBackwards { .. })
        ));
        assert_eq!(robot.commands.last(), Some(&WheelCommand::STOP));
    }

    #[test]
    fn a_backlog_of_stale_frames_does_not_use_up_the_reads_of_a_cycle() {
        use crate::radio::{FrameFlags, RadioFrame, wrap_time_ms};
        let frame_at = |sequence: u8, time: Time| RadioPacket {
            from: 2,
            payload: RadioFrame {
                sender: 2,
                sequence,
                time_ms: wrap_time_ms(time),
                pose: Pose::new(0.09, 0.0, 0.0),
                bearing: None,
                flags: FrameFlags::default(),
            }
            .encode()
            .expect("a valid frame"),
        };
        let now = Time::from_millis(10_000);
        let mut tracker = tracker();
        let mut robot = MockRobot::default();
        run_cycle(&mut robot, &mut tracker, now).expect("first cycle");
        // Ten frames from a stall half a second beyond max_frame_age_s, then four
        // usable ones, the first exactly max_frame_age_s old; the inbox pops from its
        // end, so the stale ones come first.
        let max_age = tracker.timing().max_frame_age;
        let next = now + Span::from_millis(125);
        let mut inbox: Vec<RadioPacket> = [
            Span::ZERO,
            Span::from_millis(100),
            Span::from_millis(200),
            max_age,
        ]
        .into_iter()
        .enumerate()
        .map(|(i, age)| frame_at(20 + i as u8, now - age))
        .collect();
        let stall = now - max_age - Span::from_millis(500);
        inbox.extend((0..10).map(|i| frame_at(i, stall + Span::from_millis(10 * i64::from(i)))));
        robot.inbox = inbox;
        let output =
            run_cycle_stamped(&mut robot, &mut tracker, || next, StepBuffers::default(), 3)
                .expect("cycle");
        // All ten stale frames and three usable ones were read: the newest waits. (The
        // one exactly max_frame_age_s old counted as usable; by this step it is too old.)
        assert_eq!(robot.inbox.len(), 1);
        let too_old = output
            .events
            .iter()
            .filter(|e| {
                matches!(
                    e,
                    crate::tracker::TrackerEvent::FrameRejected(
                        crate::tracker::FrameRejection::TooOld { .. }
                    )
                )
            })
            .count();
        assert_eq!(too_old, 11);
    }

    #[test]
    fn a_flooded_radio_is_drained_a_bounded_amount_per_cycle() {
        let packet = RadioPacket {
            from: 2,
            payload: [0; RADIO_PAYLOAD_LEN],
        };
        let mut robot = MockRobot {
            inbox: vec![packet; 3 * MAX_RADIO_PER_CYCLE],
            ..MockRobot::default()
        };
        let mut tracker = tracker();
        let output = run_cycle(&mut robot, &mut tracker, Time::ZERO).expect("cycle");
        assert_eq!(robot.inbox.len(), 2 * MAX_RADIO_PER_CYCLE);
        // All-zero frames fail their check sum: each is rejected and said so.
        let rejected = output
            .events
            .iter()
            .filter(|e| matches!(e, crate::tracker::TrackerEvent::FrameRejected(_)))
            .count();
        assert_eq!(rejected, MAX_RADIO_PER_CYCLE);
        assert_eq!(
            tracker.radio_counters().rejected,
            MAX_RADIO_PER_CYCLE as u64
        );
    }
}
