//! One control cycle against any [`Robot`]: read, step, send, act. Every backend runs
//! this same body.
//!
//! It only calls the capability traits; when and how often it runs (the clock) is the
//! caller's.

use crate::radio::RADIO_PAYLOAD_LEN;
use crate::robot::{EncoderCounts, RadioPacket, Robot, WheelCommand};
use crate::time::{Span, Time};
use crate::tracker::{RobotTracker, StepBuffers, StepInput, StepOutput, TrackerError};

/// Usable radio messages taken per cycle at most (see [`RadioBudget`]); the rest wait
/// for the next cycle, so a backlog cannot stall the control loop.
pub const MAX_RADIO_PER_CYCLE: usize = 16;

/// Radio messages read per cycle at most, usable or not: the buffer they are read
/// into. Where reads cost nothing (the simulator) a cycle reads this many, so a
/// flood of forgeries is drained (at 100 a second, the fastest the simulated attacker
/// sends, for control periods up to 0.6 s) instead of queueing ahead of the genuine
/// frames.
pub const MAX_RADIO_READS_PER_CYCLE: usize = 64;

/// How many radio messages a cycle reads: at most `usable` that pass its first
/// checks (they decode, pass the key's check and are not too old; each may give a
/// fix), and at most `reads` in all. Frames those checks refuse, a flood of forgeries
/// or a backlog from a stall, cost a read but not a usable one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RadioBudget {
    usable: usize,
    reads: usize,
}

impl RadioBudget {
    /// Reads are free (a simulated radio): the radio is drained.
    pub const DRAIN: Self = Self::new(MAX_RADIO_PER_CYCLE, MAX_RADIO_READS_PER_CYCLE);

    /// `usable` capped at [`MAX_RADIO_PER_CYCLE`] and `reads` at
    /// [`MAX_RADIO_READS_PER_CYCLE`]; `usable` never more than `reads`.
    pub const fn new(usable: usize, reads: usize) -> Self {
        let reads = if reads < MAX_RADIO_READS_PER_CYCLE {
            reads
        } else {
            MAX_RADIO_READS_PER_CYCLE
        };
        let usable = if usable < MAX_RADIO_PER_CYCLE {
            usable
        } else {
            MAX_RADIO_PER_CYCLE
        };
        Self {
            usable: if usable < reads { usable } else { reads },
            reads,
        }
    }

    pub const fn usable(&self) -> usize {
        self.usable
    }

    pub const fn reads(&self) -> usize {
        self.reads
    }
}

/// An image taken this long or more after the cycle's stamp (its read was retried:
/// the first reply was lost, often to a stall) is seen from a pose read again.
const IMAGE_AFTER_STAMP: Span = Span::from_millis(40);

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
    run_cycle_stamped(robot, tracker, || time, buffers, RadioBudget::DRAIN)
}

/// [`run_cycle_with`], the readings stamped with what `now` says between the encoder
/// and the camera reads: on a real link the reads before them (the radio, retries
/// after a fault) can take a good part of a period, and a bearing must carry the
/// time it was taken to pair with a teammate's. The caller's clock, not the core's.
/// An image the camera says it took well after that stamp (a retried read) is dated
/// by the camera, and the encoders are read once more to place the robot then.
/// The radio is read within `radio` ([`RadioBudget`]): on a serial link each read
/// costs transactions.
pub fn run_cycle_stamped<R: Robot>(
    robot: &mut R,
    tracker: &mut RobotTracker,
    now: impl FnMut() -> Time,
    buffers: StepBuffers,
    radio: RadioBudget,
) -> Result<StepOutput, CycleError<R::Error>> {
    let result = cycle(robot, tracker, now, buffers, radio);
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
    budget: RadioBudget,
) -> Result<StepOutput, CycleError<R::Error>> {
    // The radio first: a frame it brings was sent before this cycle's time stamp
    // was taken (at its start), however long a faulty link makes the reads after it.
    let mut radio = [RadioPacket {
        from: 0,
        payload: [0; RADIO_PAYLOAD_LEN],
    }; MAX_RADIO_READS_PER_CYCLE];
    let mut received = 0;
    // Frames the first checks refuse do not count as usable. After a stall the
    // turret holds a backlog of frames too old to use, and under a flood of
    // forgeries most frames fail the key's check: read a few a cycle, counted, such
    // frames queue ahead of the genuine ones, which then come late or never.
    let mut usable = 0;
    while usable < budget.usable && received < budget.reads {
        match robot.receive_radio().map_err(CycleError::Robot)? {
            Some(packet) => {
                if !tracker.frame_is_refused_early(&packet) {
                    usable += 1;
                }
                radio[received] = packet;
                received += 1;
            }
            None => break,
        }
    }
    let mut encoders = robot.read_encoders().map_err(CycleError::Robot)?;
    let mut time = now();
    let scan = robot.read_scan().map_err(CycleError::Robot)?;
    if let Some(age) = robot.last_scan_age() {
        let taken = now() - age;
        if taken - time >= IMAGE_AFTER_STAMP {
            // The robot moved on between the counters and the image, with the wheels
            // at one command throughout: the counters at the image's time lie on the
            // line between two readings that bracket it.
            let later = robot.read_encoders().map_err(CycleError::Robot)?;
            let later_time = now();
            encoders = interpolate(encoders, time, later, later_time, taken);
            time = taken.min(later_time);
        }
    }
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

/// The counters at `at`, on the line from `(before, before_time)` to
/// `(after, after_time)`, `at` clamped to the interval.
fn interpolate(
    before: EncoderCounts,
    before_time: Time,
    after: EncoderCounts,
    after_time: Time,
    at: Time,
) -> EncoderCounts {
    let whole = (after_time - before_time).as_secs_f64();
    if whole <= 0.0 {
        return after;
    }
    let share = ((at - before_time).as_secs_f64() / whole).clamp(0.0, 1.0);
    let between = |a: i32, b: i32| {
        let value = f64::from(a) + share * (f64::from(b) - f64::from(a));
        // Between two i32 values, so in range.
        value.round() as i32
    };
    EncoderCounts {
        left: between(before.left, after.left),
        right: between(before.right, after.right),
    }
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
        /// What the encoder reads return, in turn (zeros once used up).
        counts: Vec<EncoderCounts>,
        encoder_reads: usize,
        /// Calls of `receive_radio`, an empty radio's included.
        radio_reads: usize,
        scan_age: Option<Span>,
    }

    impl ErrorType for MockRobot {
        type Error = MockError;
    }

    impl Wheels for MockRobot {
        fn read_encoders(&mut self) -> Result<EncoderCounts, MockError> {
            self.encoder_reads += 1;
            Ok(if self.counts.is_empty() {
                EncoderCounts::default()
            } else {
                self.counts.remove(0)
            })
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
        fn last_scan_age(&self) -> Option<Span> {
            self.scan_age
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
            self.radio_reads += 1;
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

    /// One cycle whose clock reads `times` in turn, its camera saying its image is
    /// `scan_age` old when returned; the encoders read 0 then 220 pulses a wheel.
    fn cycle_with_image_age(times: [i64; 3], scan_age: Option<Span>) -> (StepOutput, usize) {
        let mut robot = MockRobot {
            counts: vec![
                EncoderCounts { left: 0, right: 0 },
                EncoderCounts {
                    left: 220,
                    right: 220,
                },
            ],
            scan_age,
            ..MockRobot::default()
        };
        let mut tracker = tracker();
        let mut clock = times.into_iter().map(Time::from_millis);
        let mut last = Time::ZERO;
        let mut now = || {
            last = clock.next().unwrap_or(last);
            last
        };
        let output = run_cycle_stamped(
            &mut robot,
            &mut tracker,
            &mut now,
            StepBuffers::default(),
            RadioBudget::new(0, 0),
        )
        .expect("cycle");
        (output, robot.encoder_reads)
    }

    #[test]
    fn an_image_taken_after_the_stamp_is_seen_from_the_counters_of_its_time() {
        // Counters at 1.0 s, the scan back at 2.0 s holding an image taken at 1.95 s
        // (a retry after a stall), the counters read again at 2.1 s: the cycle is of
        // 1.95 s, its counters 0.95 / 1.1 of the way from the first to the second.
        let (output, reads) = cycle_with_image_age([1000, 2000, 2100], Some(Span::from_millis(50)));
        assert_eq!(reads, 2);
        assert_eq!(output.time, Time::from_millis(1950));
        assert_eq!(
            output.encoders,
            EncoderCounts {
                left: 190,
                right: 190
            }
        );
        // An image taken with the counters (less than 40 ms after them) needs no read.
        let (output, reads) = cycle_with_image_age([1000, 1050, 2100], Some(Span::from_millis(20)));
        assert_eq!(reads, 1);
        assert_eq!(output.time, Time::from_millis(1000));
        assert_eq!(output.encoders, EncoderCounts::default());
        // A camera that cannot tell is taken to have read as the call began.
        let (output, reads) = cycle_with_image_age([1000, 2000, 2100], None);
        assert_eq!((reads, output.time), (1, Time::from_millis(1000)));
    }

    #[test]
    fn counters_between_two_readings_lie_on_the_line_between_them() {
        let before = EncoderCounts {
            left: -100,
            right: 50,
        };
        let after = EncoderCounts {
            left: 100,
            right: 150,
        };
        let (t0, t1) = (Time::from_millis(0), Time::from_millis(1000));
        let at = |ms| interpolate(before, t0, after, t1, Time::from_millis(ms));
        assert_eq!(
            at(250),
            EncoderCounts {
                left: -50,
                right: 75
            }
        );
        assert_eq!(at(-5), before);
        assert_eq!(at(2000), after);
        assert_eq!(interpolate(before, t1, after, t1, t1), after);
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
        let output = run_cycle_stamped(
            &mut robot,
            &mut tracker,
            || next,
            StepBuffers::default(),
            RadioBudget::new(3, MAX_RADIO_PER_CYCLE),
        )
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
            inbox: vec![packet; 3 * MAX_RADIO_READS_PER_CYCLE],
            ..MockRobot::default()
        };
        let mut tracker = tracker();
        run_cycle(&mut robot, &mut tracker, Time::ZERO).expect("first cycle");
        let read_before = robot.radio_reads;
        let output = run_cycle(&mut robot, &mut tracker, Time::from_millis(50)).expect("cycle");
        // Garbage never counts as usable, so the cycle reads its whole budget.
        assert_eq!(robot.radio_reads - read_before, MAX_RADIO_READS_PER_CYCLE);
        assert_eq!(robot.inbox.len(), 3 * MAX_RADIO_READS_PER_CYCLE - 16 - 64);
        // All-zero frames fail their check sum: each is rejected and said so.
        let rejected = output
            .events
            .iter()
            .filter(|e| matches!(e, crate::tracker::TrackerEvent::FrameRejected(_)))
            .count();
        assert_eq!(rejected, MAX_RADIO_READS_PER_CYCLE);
    }

    /// A keyed pair's robot 1, and what its teammate 2 or a forger (without the key)
    /// sends it: a frame stamped `at`.
    fn keyed() -> (RobotTracker, impl Fn(Time, bool) -> RadioPacket) {
        use crate::radio::{FrameAuth, FrameFlags, RadioFrame, TeamKey, wrap_time_ms};
        let key = |hex| FrameAuth::Keyed {
            key: TeamKey::from_hex(hex).expect("a key"),
            team: "pair".into(),
        };
        let team = key("5f3c2a9e0b7d4168a1e6c3f2d9b08e47");
        let forger = key("00112233445566778899aabbccddeeff");
        let mut tracker = tracker();
        tracker.set_frame_auth(team.clone());
        let sequence = std::cell::Cell::new(0u8);
        let frame = move |at: Time, genuine: bool| {
            sequence.set(sequence.get().wrapping_add(1));
            let frame = RadioFrame {
                sender: 2,
                sequence: sequence.get(),
                time_ms: wrap_time_ms(at),
                pose: Pose::new(0.09, 0.0, 0.0),
                bearing: None,
                flags: FrameFlags::default(),
            };
            let auth = if genuine { &team } else { &forger };
            RadioPacket {
                from: 2,
                payload: auth.seal(&frame, at).expect("sealed"),
            }
        };
        (tracker, frame)
    }

    #[test]
    fn forgeries_do_not_use_up_the_usable_reads_and_the_genuine_frame_is_taken() {
        let (mut tracker, frame) = keyed();
        let mut robot = MockRobot::default();
        let start = Time::from_millis(10_000);
        run_cycle(&mut robot, &mut tracker, start).expect("first cycle");
        // A 100 Hz flood at a 50 ms period: five forgeries then the teammate's frame
        // (the inbox pops from its end), and three usable reads a cycle, a pair's.
        let budget = RadioBudget::new(3, MAX_RADIO_PER_CYCLE);
        for k in 1..=20 {
            let now = start + Span::from_millis(50 * k);
            let mut inbox = vec![frame(now - Span::from_millis(30), true)];
            inbox.extend((0..5).map(|i| frame(now - Span::from_millis(40 - 10 * i), false)));
            robot.inbox = inbox;
            let reads = robot.radio_reads;
            let output = run_cycle_stamped(
                &mut robot,
                &mut tracker,
                || now,
                StepBuffers::default(),
                budget,
            )
            .expect("cycle");
            // Six frames and the read that found the radio empty.
            assert_eq!(robot.radio_reads - reads, 7, "cycle {k}");
            assert!(robot.inbox.is_empty());
            let accepted = output
                .events
                .iter()
                .filter(|e| matches!(e, crate::tracker::TrackerEvent::FrameAccepted { .. }))
                .count();
            assert_eq!(accepted, 1, "cycle {k}: the genuine frame");
        }
        let counters = tracker.radio_counters();
        assert_eq!(
            (counters.accepted, counters.rejected_unauthenticated),
            (20, 100)
        );
    }

    #[test]
    fn a_flood_past_the_read_budget_is_left_for_the_next_cycle() {
        // A serial link's budget: 16 reads in all, 3 usable. Twenty forgeries: the
        // cycle reads 16 and leaves four; the genuine frame behind them waits.
        let (mut tracker, frame) = keyed();
        let mut robot = MockRobot::default();
        let start = Time::from_millis(10_000);
        run_cycle(&mut robot, &mut tracker, start).expect("first cycle");
        let now = start + Span::from_millis(50);
        let mut inbox = vec![frame(now, true)];
        inbox.extend((0..20).map(|_| frame(now, false)));
        robot.inbox = inbox;
        let reads = robot.radio_reads;
        let budget = RadioBudget::new(3, MAX_RADIO_PER_CYCLE);
        run_cycle_stamped(
            &mut robot,
            &mut tracker,
            || now,
            StepBuffers::default(),
            budget,
        )
        .expect("cycle");
        assert_eq!(robot.radio_reads - reads, MAX_RADIO_PER_CYCLE);
        assert_eq!(robot.inbox.len(), 5);
        // Genuine frames count against the usable three: the fourth is left.
        robot.inbox = (0..5).map(|_| frame(now, true)).collect();
        let reads = robot.radio_reads;
        run_cycle_stamped(
            &mut robot,
            &mut tracker,
            || now,
            StepBuffers::default(),
            budget,
        )
        .expect("cycle");
        assert_eq!(robot.radio_reads - reads, 3);
    }

    #[test]
    fn a_radio_budget_is_capped_by_the_buffer_and_usable_by_reads() {
        let budget = RadioBudget::new(100, 1000);
        assert_eq!(
            (budget.usable(), budget.reads()),
            (MAX_RADIO_PER_CYCLE, MAX_RADIO_READS_PER_CYCLE)
        );
        let budget = RadioBudget::new(5, 2);
        assert_eq!((budget.usable(), budget.reads()), (2, 2));
    }
}
