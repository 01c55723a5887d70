//! The real driver (`hal-khepera`) against a fake robot with each of the variants
//! the public sources leave open ([`khepera_firmware::Quirks`]): it must connect to
//! every one, and drive it.

use std::collections::VecDeque;
use std::io;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use hal_khepera::{CameraRead, KheperaConfig, KheperaError, KheperaRobot, LinkConfig};
use hal_khepera::{SharedClock, Transport};
use hal_sim::TeamWorld as _;
use hal_sim::World;
use khepera_firmware::quirks::{AcquisitionReply, Banner, LineEnd};
use khepera_firmware::{FaultConfig, Output, Quirks, Session, TimedInbox};
use team_file::Team;
use tracker_core::robot::{EncoderCounts, LinearCamera, TeamRadio, Wheels};
use tracker_core::time::{ReadClock, Span, Time};

/// The acquisition period id the driver sets on connecting (50 ms by KiKS's table).
const PERIOD_ID: u8 = 1;

/// The driver's `Transport` fed straight into a fake robot's `Session` (as the
/// emulator's tests do), on a simulated clock that only a read's wait moves; the
/// world follows that clock, so a move goes on while the driver polls.
struct FakePort {
    session: Arc<Mutex<Session>>,
    world: Arc<Mutex<World>>,
    inbox: TimedInbox,
    clock: SharedClock,
}

impl Transport for FakePort {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        let outputs = {
            let mut world = self.world.lock().expect("world lock");
            let mut session = self.session.lock().expect("session lock");
            session.receive(bytes, &mut world, 0)
        };
        let now = as_duration(self.clock.now());
        self.inbox
            .deliver(outputs, now, bytes.len(), Duration::ZERO)
            .map_err(|_| io::Error::from(io::ErrorKind::BrokenPipe))
    }

    fn read_timeout(&mut self, buf: &mut [u8], timeout: Span) -> io::Result<usize> {
        let now = as_duration(self.clock.now());
        let (n, after) = self.inbox.read(buf, now, as_duration(Time::ZERO + timeout));
        self.clock
            .advance_to(Time::from_micros(after.as_micros() as i64));
        let mut world = self.world.lock().expect("world lock");
        let now = self.clock.now();
        if now > world.now() {
            world.advance_to(now);
        }
        Ok(n)
    }

    fn discard_input(&mut self) -> io::Result<()> {
        self.inbox.discard(as_duration(self.clock.now()));
        Ok(())
    }
}

fn as_duration(time: Time) -> Duration {
    Duration::from_micros(time.as_micros().max(0) as u64)
}

/// A fake robot, switched on as the port opens (its banner waiting on the line), and
/// the session to look into.
struct Fake {
    session: Arc<Mutex<Session>>,
    world: Arc<Mutex<World>>,
    port: FakePort,
}

fn fake(quirks: Quirks, faults: FaultConfig) -> Fake {
    let scenario = Team::built_in("paper-simulation").expect("built-in scenario");
    let world = Arc::new(Mutex::new(scenario.build_world(1).expect("valid world")));
    let session = Arc::new(Mutex::new(Session::with_quirks(faults, 0, quirks)));
    let banner = {
        let mut world = world.lock().expect("world lock");
        session
            .lock()
            .expect("session lock")
            .power_up(&mut world, 0)
    };
    let mut inbox = TimedInbox::new();
    for output in banner {
        if let Output::Bytes(bytes) = output {
            inbox.push(Duration::ZERO, bytes);
        }
    }
    let port = FakePort {
        session: Arc::clone(&session),
        world: Arc::clone(&world),
        inbox,
        clock: SharedClock::new(),
    };
    Fake {
        session,
        world,
        port,
    }
}

fn config() -> KheperaConfig {
    KheperaConfig {
        link: LinkConfig {
            baud: 115_200,
            reply_slack_ms: 20,
            drain_quiet_ms: 5,
            stall_wait_ms: 30,
            ..LinkConfig::default()
        },
        camera_read: CameraRead::Full,
        radio_destinations: vec![2],
        acquisition_period_id: Some(PERIOD_ID),
        ..KheperaConfig::default()
    }
}

fn connect(fake: Fake) -> (Result<KheperaRobot<FakePort>, KheperaError>, Fake2) {
    let clock = fake.port.clock.clone();
    let rest = Fake2 {
        session: fake.session,
        world: fake.world,
    };
    (KheperaRobot::connect_on(fake.port, clock, config()), rest)
}

/// What the test keeps of a fake robot once the driver holds its port.
struct Fake2 {
    session: Arc<Mutex<Session>>,
    world: Arc<Mutex<World>>,
}

impl Fake2 {
    fn period_id(&self) -> u8 {
        let session = self.session.lock().expect("session lock");
        session.firmware().acquisition_period_id()
    }
}

fn with(quirks: Quirks) -> (KheperaRobot<FakePort>, Fake2) {
    let (robot, fake) = connect(fake(quirks, FaultConfig::default()));
    let robot = robot.unwrap_or_else(|error| panic!("connects: {error}"));
    (robot, fake)
}

/// A robot that connected drives: versions, counters, a scan, a wheel command.
fn drives(robot: &mut KheperaRobot<FakePort>) {
    assert_eq!(robot.versions().expect("B").bios.as_str(), "5.02");
    robot.set_counters(0, 0).expect("G");
    assert_eq!(robot.read_encoders().expect("H").left, 0);
    robot.read_scan().expect("a scan");
    robot
        .set_wheel_speeds(tracker_core::robot::WheelCommand { left: 3, right: 3 })
        .expect("D");
    robot.stop().expect("stops");
    let stats = robot.link_stats();
    assert_eq!((stats.garbled, stats.resets), (0, 0), "{stats:?}");
}

#[test]
fn a_bare_u_sets_the_acquisition_period() {
    let (mut robot, fake) = with(Quirks {
        acquisition_reply: AcquisitionReply::Bare,
        ..Quirks::default()
    });
    assert_eq!(robot.acquisition_period_refused(), None);
    assert_eq!(fake.period_id(), PERIOD_ID);
    // Taken at the first attempt: a bare u is a reply, not a garbled line.
    assert_eq!(robot.link_stats().retries, 0);
    drives(&mut robot);
}

#[test]
fn a_refused_acquisition_period_is_warned_about_and_the_run_goes_on() {
    for (answer, text) in [
        (AcquisitionReply::ProtocolError, "z,Protocol error"),
        (AcquisitionReply::CommandNotFound, "Command not found"),
    ] {
        let (mut robot, fake) = with(Quirks {
            acquisition_reply: answer,
            ..Quirks::default()
        });
        assert_eq!(robot.acquisition_period_refused(), Some(text));
        // The camera keeps its own (power-on) period.
        assert_eq!(
            fake.period_id(),
            khepera_firmware::firmware::DEFAULT_ACQUISITION_PERIOD_ID
        );
        drives(&mut robot);
    }
}

#[test]
fn replies_ending_in_lf_alone_are_read() {
    let (mut robot, _) = with(Quirks {
        line_end: LineEnd::Lf,
        ..Quirks::default()
    });
    drives(&mut robot);
    assert_eq!(robot.link_stats().retries, 0);
}

#[test]
fn a_four_line_banner_connects_and_is_a_reset_mid_run() {
    // Replies: 0 B, 1 T,2,U, 2 G, 3 H, then a reset instead of reply 4.
    let faults = FaultConfig {
        reset_at_reply: Some(4),
        ..FaultConfig::default()
    };
    let quirks = Quirks {
        banner: Banner::FourLines,
        ..Quirks::default()
    };
    let (robot, fake) = connect(fake(quirks, faults));
    let mut robot = robot.expect("connects through the four-line banner");
    assert!(robot.booted_at_connect());
    assert_eq!(robot.resets(), 0);
    robot.set_counters(0, 0).expect("G");
    assert_eq!(robot.read_encoders().expect("H").left, 0);
    // The reset's four lines are one reset, and the driver sets the robot up again.
    robot.read_encoders().expect("H after the reset");
    assert_eq!(robot.resets(), 1);
    assert_eq!(robot.link_stats().resets, 1);
    assert_eq!(robot.link_stats().garbled, 0);
    assert_eq!(fake.period_id(), PERIOD_ID);
}

fn frame() -> Vec<u8> {
    (1..=16).collect()
}

#[test]
fn a_message_shorter_than_a_frame_is_counted_and_not_used() {
    let text = b"Terribly sorry!".to_vec();
    let (mut robot, _) = with(Quirks {
        waiting_messages: VecDeque::from([(2, text), (2, frame())]),
        ..Quirks::default()
    });
    let packet = robot.receive_radio().expect("reads").expect("the frame");
    assert_eq!(packet.from, 2);
    assert_eq!(packet.payload.to_vec(), frame());
    assert_eq!(robot.radio_foreign_messages(), 1);
    assert_eq!(robot.receive_radio().expect("reads"), None);
    drives(&mut robot);
}

#[test]
fn a_message_padded_to_sixteen_bytes_is_handed_on_as_a_frame() {
    // The old shape: the length says 16 whatever was sent; the tracker's frame check
    // is then what refuses it.
    let (mut robot, _) = with(Quirks {
        radio_read_padded: true,
        waiting_messages: VecDeque::from([(2, b"hi".to_vec())]),
        ..Quirks::default()
    });
    let packet = robot.receive_radio().expect("reads").expect("a packet");
    assert_eq!(&packet.payload[..3], b"hi\0");
    assert_eq!(robot.radio_foreign_messages(), 0);
}

#[test]
fn a_move_k_never_reports_on_target_is_done_when_h_reads_the_targets() {
    let (mut robot, fake) = with(Quirks {
        never_on_target: true,
        ..Quirks::default()
    });
    robot.set_counters(0, 0).expect("G");
    let started = robot.link_clock();
    robot
        .move_by(600, -600, Span::from_secs(5))
        .expect("the counters show the move done");
    assert_eq!(robot.moves_done_by_counters(), 1);
    // The default profile takes about 1 s for 600 pulses; the fallback adds a poll.
    let took = robot.link_clock() - started;
    assert!(took < Span::from_millis(1500), "{took}");
    let counts = fake.world.lock().expect("world lock").encoders(0);
    assert_eq!(
        counts,
        EncoderCounts {
            left: 600,
            right: -600
        }
    );
}

#[test]
fn a_move_k_reports_on_target_needs_no_fallback() {
    let (mut robot, _) = with(Quirks::default());
    robot.set_counters(0, 0).expect("G");
    robot.move_by(600, -600, Span::from_secs(5)).expect("K");
    assert_eq!(robot.moves_done_by_counters(), 0);
}

#[test]
fn a_move_that_cannot_end_still_times_out() {
    let (mut robot, fake) = with(Quirks {
        never_on_target: true,
        ..Quirks::default()
    });
    robot.set_counters(0, 0).expect("G");
    // 60 000 pulses at the default profile take far longer than the timeout.
    let error = robot
        .move_by(60_000, 60_000, Span::from_secs(2))
        .expect_err("not there in 2 s");
    assert!(matches!(error, KheperaError::MoveTimeout { .. }), "{error}");
    assert_eq!(robot.moves_done_by_counters(), 0);
    let world = fake.world.lock().expect("world lock");
    assert_eq!(world.command(0), tracker_core::robot::WheelCommand::STOP);
}
