//! The real driver (`hal-khepera`) against the emulator: in memory, where the test
//! steps the world and faults are scripted, and over real pseudo-terminals.

use hal_sim::TeamWorld as _;
use std::io;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use hal_khepera::{
    CameraRead, KheperaConfig, KheperaError, KheperaRobot, LinkConfig, SerialTransport,
    SharedClock, Transport,
};
use hal_sim::World;
use khepera_firmware::firmware::{BIOS_VERSION, PROTOCOL_VERSION};
use khepera_firmware::{Emulator, EmulatorConfig, Fault, FaultConfig, Output, Session, TimedInbox};
use team_file::Team;
use tracker_core::bearing::BearingExtractor;
use tracker_core::robot::{LinearCamera, Scan, TeamRadio, WheelCommand, Wheels};
use tracker_core::time::{ReadClock, Span, Time};

fn paper_world(seed: u64) -> World {
    let scenario = Team::built_in("paper-simulation").expect("built-in scenario");
    scenario.build_world(seed).expect("valid world")
}

/// Checks that a scan shows the target where the world says it is: within the
/// bearing noise (0.02 rad) plus a pixel (9.8 mrad) of quantisation.
fn assert_bearing_matches(scan: &Scan, world: &World, index: usize) {
    let bearing = BearingExtractor::default()
        .extract(scan)
        .expect("the target is in view");
    let truth = world
        .true_pose(index)
        .relative_bearing_to(&world.target_position());
    assert!(
        (bearing.alpha_rad - truth).abs() < 0.04,
        "measured {} rad, true {truth} rad",
        bearing.alpha_rad
    );
}

/// The driver's `Transport` fed straight into a `Session`: no threads, the world
/// stepped by the test, an instant wire, and a simulated clock that only a read's
/// wait moves (so a stall costs no real time).
struct MemoryPort {
    session: Session,
    world: Arc<Mutex<World>>,
    index: usize,
    inbox: TimedInbox,
    clock: SharedClock,
    closed: bool,
}

impl MemoryPort {
    fn new(world: &Arc<Mutex<World>>, index: usize, faults: FaultConfig) -> Self {
        Self {
            session: Session::new(faults, index),
            world: Arc::clone(world),
            index,
            inbox: TimedInbox::new(),
            clock: SharedClock::new(),
            closed: false,
        }
    }
}

impl Transport for MemoryPort {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        if self.closed {
            return Err(io::ErrorKind::BrokenPipe.into());
        }
        let outputs = {
            let mut world = self.world.lock().expect("world lock");
            self.session.receive(bytes, &mut world, self.index)
        };
        if self
            .inbox
            .deliver(
                outputs,
                as_duration(self.clock.now()),
                bytes.len(),
                Duration::ZERO,
            )
            .is_err()
        {
            self.closed = true;
        }
        Ok(())
    }

    fn read_timeout(&mut self, buf: &mut [u8], timeout: Span) -> io::Result<usize> {
        if self.closed {
            // What a pty's slave reads once its master has gone: EIO.
            return Err(io::Error::from_raw_os_error(5));
        }
        let now = as_duration(self.clock.now());
        let (n, after) = self.inbox.read(buf, now, as_duration(Time::ZERO + timeout));
        self.clock
            .advance_to(Time::from_micros(after.as_micros() as i64));
        Ok(n)
    }

    fn discard_input(&mut self) -> io::Result<()> {
        self.inbox.discard(as_duration(self.clock.now()));
        Ok(())
    }
}

/// The line's time as the inbox keeps it.
fn as_duration(time: Time) -> Duration {
    Duration::from_micros(time.as_micros().max(0) as u64)
}

/// The driver over a memory port, its time-outs on the port's clock.
fn connect_memory(
    port: MemoryPort,
    config: KheperaConfig,
) -> Result<KheperaRobot<MemoryPort>, KheperaError> {
    let clock = port.clock.clone();
    KheperaRobot::connect_on(port, clock, config)
}

/// Short time-outs: in memory the wire takes no time.
fn fast_link() -> LinkConfig {
    LinkConfig {
        baud: 115_200,
        reply_slack_ms: 20,
        drain_quiet_ms: 5,
        stall_wait_ms: 30,
        ..LinkConfig::default()
    }
}

fn memory_robot(
    world: &Arc<Mutex<World>>,
    index: usize,
    faults: FaultConfig,
    camera_read: CameraRead,
) -> KheperaRobot<MemoryPort> {
    let destinations = {
        let world = world.lock().expect("world lock");
        (0..world.robot_count())
            .filter(|&i| i != index)
            .map(|i| world.radio_id(i))
            .collect()
    };
    let config = KheperaConfig {
        link: fast_link(),
        camera_read,
        radio_destinations: destinations,
        acquisition_period_id: None,
        ..KheperaConfig::default()
    };
    connect_memory(MemoryPort::new(world, index, faults), config).expect("connects")
}

fn shared_world() -> Arc<Mutex<World>> {
    Arc::new(Mutex::new(paper_world(1)))
}

#[test]
fn memory_versions_encoders_and_wheel_speeds() {
    let world = shared_world();
    let mut robot = memory_robot(&world, 0, FaultConfig::default(), CameraRead::Full);
    let versions = robot.versions().expect("versions");
    assert_eq!(
        (versions.bios.as_str(), versions.protocol.as_str()),
        (BIOS_VERSION, PROTOCOL_VERSION)
    );
    robot.set_counters(0, 0).expect("G");
    robot
        .set_wheel_speeds(WheelCommand { left: 6, right: -6 })
        .expect("D");
    assert_eq!(robot.measured_speeds().expect("E"), (6, -6));
    world
        .lock()
        .expect("world lock")
        .advance_to(Time::from_millis(500));
    let counts = robot.read_encoders().expect("H");
    // 6 pulses per 10 ms for 0.5 s.
    assert_eq!((counts.left, counts.right), (300, -300));
    robot.stop().expect("stops");
    assert_eq!(
        world.lock().expect("world lock").command(0),
        WheelCommand::STOP
    );
    assert_eq!(robot.link_stats().retries, 0);
}

#[test]
fn memory_scans_of_every_kind_show_the_target() {
    let world = shared_world();
    for read in [
        CameraRead::Full,
        CameraRead::Subsampled2,
        CameraRead::Brightest,
    ] {
        let mut robot = memory_robot(&world, 1, FaultConfig::default(), read);
        let scan = robot.read_scan().expect("a scan");
        assert_bearing_matches(&scan, &world.lock().expect("world lock"), 1);
    }
}

#[test]
fn memory_an_occlusion_is_a_loss_in_every_camera_mode() {
    // Robot 2's view of the target is blocked from 0.3 s to 0.7 s (it stands still,
    // and the target leaves its view by itself after about 1.2 s).
    let mut file = (*Team::built_in("paper-simulation").expect("scenario")).clone();
    file.world
        .faults
        .camera
        .occlusions
        .push(hal_sim::faults::Occlusion {
            robot_id: Some(2),
            from_s: 0.3,
            to_s: 0.7,
        });
    let team = Team::new(file, "occluded").expect("valid");
    for read in CameraRead::ALL {
        let world = Arc::new(Mutex::new(team.build_world(1).expect("world")));
        let mut robot = memory_robot(&world, 1, FaultConfig::default(), read);
        let extractor = BearingExtractor::default();
        let seen = |robot: &mut KheperaRobot<MemoryPort>| {
            extractor
                .extract(&robot.read_scan().expect("a scan"))
                .is_ok()
        };
        let at = |ms| {
            world
                .lock()
                .expect("world lock")
                .advance_to(Time::from_millis(ms))
        };
        at(100);
        assert!(seen(&mut robot), "{read:?}: the target in view before");
        at(500);
        assert!(
            !seen(&mut robot),
            "{read:?}: the occlusion not seen as a loss"
        );
        at(900);
        assert!(seen(&mut robot), "{read:?}: the target in view after");
    }
}

#[test]
fn memory_radio_between_the_two_robots() {
    let world = shared_world();
    let mut first = memory_robot(&world, 0, FaultConfig::default(), CameraRead::Full);
    let mut second = memory_robot(&world, 1, FaultConfig::default(), CameraRead::Full);
    let payload: [u8; 16] = std::array::from_fn(|i| 100 + i as u8);
    first.send_radio(&payload).expect("sent");
    assert_eq!(
        second.receive_radio().expect("status"),
        None,
        "not before the latency"
    );
    world
        .lock()
        .expect("world lock")
        .advance_to(Time::from_millis(50));
    let packet = second
        .receive_radio()
        .expect("read")
        .expect("a message waits");
    let first_id = world.lock().expect("world lock").radio_id(0);
    assert_eq!((packet.from, packet.payload), (first_id, payload));
    assert_eq!(second.receive_radio().expect("status"), None);
    assert_eq!(first.receive_radio().expect("status"), None, "no echo");
}

#[test]
fn memory_a_cycle_reads_its_teammate_s_frame_directly_then_asks_the_status_once() {
    let world = shared_world();
    let mut first = memory_robot(&world, 0, FaultConfig::default(), CameraRead::Full);
    let mut second = memory_robot(&world, 1, FaultConfig::default(), CameraRead::Full);
    let transactions = |robot: &KheperaRobot<MemoryPort>| robot.link_stats().transactions;
    let before = transactions(&second);
    assert_eq!(second.receive_radio().expect("status"), None);
    assert_eq!(
        transactions(&second) - before,
        1,
        "before any send, the status alone"
    );
    // Each cycle ends with this robot's send.
    second.send_radio(&[0; 16]).expect("sent");
    // A cycle: the teammate's frame read without asking, then one status ("no more").
    let mut now = 0;
    let mut cycle = |frames: u8| {
        for k in 0..frames {
            first.send_radio(&[k; 16]).expect("sent");
        }
        now += 50;
        world
            .lock()
            .expect("world lock")
            .advance_to(Time::from_millis(now));
        let before = transactions(&second);
        let mut got = Vec::new();
        while let Some(packet) = second.receive_radio().expect("read") {
            got.push(packet.payload[0]);
        }
        second.send_radio(&[0; 16]).expect("sent");
        (got, transactions(&second) - before - 1)
    };
    assert_eq!(cycle(1), (vec![0], 2), "R, then F");
    assert_eq!(cycle(0), (vec![], 1), "an empty R ends the reads");
    // A backlog: R, F (more wait), then R until an empty one.
    assert_eq!(cycle(3), (vec![0, 1, 2], 5), "R, F, R, R, R(empty)");
    assert_eq!(
        (second.radio_messages_lost(), second.radio_reads_failed()),
        (0, 0)
    );
}

/// A robot whose reply number 1 (the first after `connect`'s `B`) is faulted.
fn faulted_robot(fault: Fault) -> KheperaRobot<MemoryPort> {
    let world = shared_world();
    memory_robot(
        &world,
        0,
        FaultConfig::scripted(vec![(1, fault)]),
        CameraRead::Full,
    )
}

#[test]
fn memory_faults_once_are_recovered_by_one_retry() {
    for fault in [
        Fault::Garble,
        Fault::Drop,
        Fault::Partial,
        Fault::CommandNotFound,
    ] {
        let mut robot = faulted_robot(fault.clone());
        let counts = robot.read_encoders();
        assert!(counts.is_ok(), "{fault:?}: {counts:?}");
        assert_eq!(robot.link_stats().retries, 1, "{fault:?}");
    }
}

#[test]
fn memory_interleaved_stale_line_is_skipped() {
    let mut robot = faulted_robot(Fault::Interleave);
    let counts = robot.read_encoders().expect("the real reply follows");
    assert_eq!((counts.left, counts.right), (0, 0));
    let stats = robot.link_stats();
    // The link skips a well-formed line that answers something else, without a retry.
    assert_eq!((stats.stale_lines, stats.retries), (1, 0));
}

#[test]
fn memory_stall_past_the_time_out() {
    // Far longer than every attempt together: a typed time-out.
    let mut robot = faulted_robot(Fault::Stall(Duration::from_secs(2)));
    let started = robot.link_clock();
    let result = robot.read_encoders();
    assert!(
        matches!(result, Err(KheperaError::Timeout { .. })),
        "{result:?}"
    );
    assert!(robot.link_clock() - started < Span::from_secs(2));
    // A little longer than one attempt: a later attempt gets an answer.
    let mut robot = faulted_robot(Fault::Stall(Duration::from_millis(60)));
    robot.read_encoders().expect("recovered on a retry");
    assert!(robot.link_stats().retries >= 1);
}

#[test]
fn memory_a_late_reply_is_drained_not_taken_for_the_retry() {
    // The reply comes 40 ms late, after the ~25 ms time-out, while the link waits for
    // the answer to its marker (B): it is skipped as a stale line, and the retry's own
    // reply is the answer. Taken for the retry's answer instead, the retry's reply
    // would turn up during the next command as a stale line.
    let mut robot = faulted_robot(Fault::Stall(Duration::from_millis(40)));
    robot.read_encoders().expect("recovered on a retry");
    let after_retry = robot.link_stats();
    assert!(after_retry.retries >= 1, "{after_retry:?}");
    assert_eq!(after_retry.late_replies, 1, "{after_retry:?}");
    robot.measured_speeds().expect("the next command");
    let stats = robot.link_stats();
    assert_eq!(
        stats.stale_lines, after_retry.stale_lines,
        "the late reply was taken for the retry's: {stats:?}"
    );
}

#[test]
fn memory_port_closing_is_a_typed_error() {
    let mut robot = faulted_robot(Fault::Close);
    let result = robot.read_encoders();
    assert!(
        matches!(
            result,
            Err(KheperaError::Disconnected | KheperaError::Timeout { .. })
        ),
        "{result:?}"
    );
    assert!(matches!(
        robot.versions(),
        Err(KheperaError::Disconnected | KheperaError::Timeout { .. })
    ));
}

#[test]
fn memory_random_faults_are_absorbed_by_retries() {
    let world = shared_world();
    let faults = FaultConfig {
        garble_probability: 0.1,
        drop_probability: 0.1,
        seed: 11,
        ..FaultConfig::default()
    };
    let mut robot = memory_robot(&world, 0, faults, CameraRead::Full);
    for _ in 0..40 {
        robot.read_encoders().expect("retries absorb 10% faults");
    }
    assert!(robot.link_stats().retries > 0);
}

/// An emulator at 115200 baud, so the paced replies are quick.
fn fast_emulator(faults: FaultConfig) -> Emulator {
    let config = EmulatorConfig {
        baud: 115_200,
        faults,
        ..EmulatorConfig::default()
    };
    Emulator::start(paper_world(1), config).expect("emulator starts")
}

fn pty_robot(
    emulator: &Emulator,
    index: usize,
    baud: u32,
) -> Result<KheperaRobot<SerialTransport>, KheperaError> {
    let path = emulator.device_paths()[index].display().to_string();
    let transport = SerialTransport::open(&path, baud).map_err(|source| KheperaError::Open {
        path: path.clone(),
        source,
    })?;
    let ids = emulator.radio_ids();
    let config = KheperaConfig {
        link: LinkConfig {
            baud,
            ..LinkConfig::default()
        },
        camera_read: CameraRead::Full,
        radio_destinations: ids
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != index)
            .map(|(_, id)| *id)
            .collect(),
        acquisition_period_id: None,
        ..KheperaConfig::default()
    };
    KheperaRobot::connect(transport, config)
}

#[test]
fn pty_driver_runs_both_robots() {
    let emulator = fast_emulator(FaultConfig::default());
    assert_eq!(emulator.device_paths().len(), 2);
    let mut first = pty_robot(&emulator, 0, 115_200).expect("robot 1 answers");
    let mut second = pty_robot(&emulator, 1, 115_200).expect("robot 2 answers");
    let versions = first.versions().expect("versions");
    assert_eq!(versions.bios.as_str(), BIOS_VERSION);

    first.set_counters(0, 0).expect("G");
    first
        .set_wheel_speeds(WheelCommand { left: 5, right: 5 })
        .expect("D");
    // The emulator's world runs on the wall clock: this test is of that thread.
    first.pause(Span::from_millis(300)).expect("a pause");
    first.stop().expect("stop");
    let counts = first.read_encoders().expect("H");
    // 5 pulses per 10 ms for about 0.3 s of wall (and world) time.
    assert!((100..300).contains(&counts.left), "{counts:?}");
    assert_eq!(counts.left, counts.right);

    let scan = second.read_scan().expect("full scan");
    emulator.with_world(|world| assert_bearing_matches(&scan, world, 1));
    for camera in [
        khepera_protocol::CameraCommand::Subsampled2,
        khepera_protocol::CameraCommand::BrightestPixel,
    ] {
        let reply = second.camera(camera).expect("camera read");
        let scan = hal_khepera::camera::scan_from_reply(&reply).expect("a scan");
        emulator.with_world(|world| assert_bearing_matches(&scan, world, 1));
    }

    let payload = [42u8; 16];
    second.send_radio(&payload).expect("sent");
    second.pause(Span::from_millis(80)).expect("a pause");
    let packet = first.receive_radio().expect("read").expect("delivered");
    assert_eq!(
        (packet.from, packet.payload),
        (emulator.radio_ids()[1], payload)
    );
    assert_eq!(first.link_stats().retries, 0);

    drop((first, second));
    let truth = emulator.truth();
    assert!(truth.len() >= 3, "{} samples", truth.len());
    assert_eq!(Some(truth[0].time), emulator.world_start());
    assert!(
        truth
            .windows(2)
            .all(|w| w[1].time - w[0].time == tracker_core::time::Span::from_millis(100))
    );
    assert!(emulator.in_view(&truth[0]).iter().all(|&seen| seen));
    let started = Instant::now();
    emulator.shutdown();
    assert!(
        started.elapsed() < Duration::from_millis(200),
        "slow shutdown"
    );
}

#[test]
fn pty_replies_take_their_wire_time() {
    let emulator = Emulator::start(paper_world(2), EmulatorConfig::default()).expect("starts");
    let mut robot = pty_robot(&emulator, 0, 9600).expect("answers at 9600");
    let started = Instant::now();
    let reply = robot
        .camera(khepera_protocol::CameraCommand::FullImage)
        .expect("full image");
    let elapsed = started.elapsed();
    let chars = b"T,2,N\n".len() + khepera_protocol::Reply::Camera(reply).encode().len();
    let wire = Duration::from_secs_f64(chars as f64 * 11.0 / 9600.0);
    assert!(
        elapsed >= wire.mul_f64(0.95) && elapsed < wire + Duration::from_millis(150),
        "{elapsed:?} for {chars} characters ({wire:?} on the wire)"
    );
}

#[test]
fn pty_client_can_close_and_reopen() {
    let emulator = fast_emulator(FaultConfig::default());
    let first = pty_robot(&emulator, 0, 115_200).expect("first open");
    drop(first);
    let mut again = pty_robot(&emulator, 0, 115_200).expect("second open");
    again.read_encoders().expect("answers after a reopen");
}

#[test]
fn pty_close_fault_is_a_typed_error() {
    let faults = FaultConfig {
        close_after_replies: Some(1),
        ..FaultConfig::default()
    };
    let emulator = fast_emulator(faults);
    let mut robot = pty_robot(&emulator, 0, 115_200).expect("the first reply comes");
    let result = robot.read_encoders();
    assert!(
        matches!(
            result,
            Err(KheperaError::Disconnected | KheperaError::Timeout { .. })
        ),
        "{result:?}"
    );
}

#[test]
fn emulator_rejects_a_bad_configuration() {
    let bad = |config: EmulatorConfig| Emulator::start(paper_world(1), config).is_err();
    assert!(bad(EmulatorConfig {
        baud: 0,
        ..EmulatorConfig::default()
    }));
    assert!(bad(EmulatorConfig {
        truth_period_s: 0.0,
        ..EmulatorConfig::default()
    }));
    assert!(bad(EmulatorConfig {
        faults: FaultConfig {
            stall_probability: -0.1,
            ..FaultConfig::default()
        },
        ..EmulatorConfig::default()
    }));
}

#[test]
fn memory_a_radio_send_whose_reply_is_lost_is_not_sent_again() {
    // The robot sends as the command arrives: a lost reply followed a frame that went
    // out, and a repeat would reach the teammate as a duplicate it must read.
    for fault in [Fault::Drop, Fault::Garble, Fault::Partial] {
        let world = shared_world();
        // Reply 0 answers connect's B, 1 the send.
        let mut first = memory_robot(
            &world,
            0,
            FaultConfig::scripted(vec![(1, fault.clone())]),
            CameraRead::Full,
        );
        let mut second = memory_robot(&world, 1, FaultConfig::default(), CameraRead::Full);
        first
            .send_radio(&[7; 16])
            .expect("a lost reply is not an error");
        assert_eq!(first.link_stats().retries, 0, "{fault:?}: sent again");
        assert_eq!(first.radio_sends_unconfirmed(), 1, "{fault:?}");
        world
            .lock()
            .expect("world lock")
            .advance_to(Time::from_millis(50));
        let received = second.receive_radio().expect("a read");
        assert_eq!(received.map(|p| p.payload), Some([7; 16]), "{fault:?}");
        assert_eq!(
            second.receive_radio().expect("a read"),
            None,
            "{fault:?}: twice"
        );
    }
    // A command the robot did not understand sent nothing: it is sent again.
    let world = shared_world();
    let mut first = memory_robot(
        &world,
        0,
        FaultConfig::scripted(vec![(1, Fault::CommandNotFound)]),
        CameraRead::Full,
    );
    let mut second = memory_robot(&world, 1, FaultConfig::default(), CameraRead::Full);
    let before = first.link_stats().transactions;
    first.send_radio(&[9; 16]).expect("sent on the retry");
    assert_eq!(first.link_stats().transactions - before, 2, "sent twice");
    assert_eq!(first.link_stats().not_found, 1);
    assert_eq!(first.radio_sends_unconfirmed(), 0);
    world
        .lock()
        .expect("world lock")
        .advance_to(Time::from_millis(50));
    let received = second.receive_radio().expect("a read");
    assert_eq!(received.map(|p| p.payload), Some([9; 16]));
    assert_eq!(second.receive_radio().expect("a read"), None, "once");
}

#[test]
fn memory_a_garbled_radio_read_is_a_counted_loss_not_a_retry() {
    // Reading the radio buffer empties it, so the driver must not retry T,4,R: the retry
    // would read the next message (or none) in the lost one's place.
    let world = shared_world();
    let mut first = memory_robot(&world, 0, FaultConfig::default(), CameraRead::Full);
    // Reply 0 answers connect's B, 1 the status F, 2 the read R.
    let mut second = memory_robot(
        &world,
        1,
        FaultConfig::scripted(vec![(2, Fault::Garble)]),
        CameraRead::Full,
    );
    first.send_radio(&[7; 16]).expect("sent");
    world
        .lock()
        .expect("world lock")
        .advance_to(Time::from_millis(50));
    assert_eq!(second.receive_radio().expect("no error"), None);
    assert_eq!(second.radio_messages_lost(), 1);
    assert_eq!(second.link_stats().retries, 0, "T,4,R was retried");
    assert_eq!(
        second.receive_radio().expect("status"),
        None,
        "the buffer is empty"
    );
}

#[test]
fn memory_in_a_team_of_three_a_cycle_reads_a_frame_per_teammate_before_it_asks() {
    let team = Team::built_in("team-3").expect("built-in scenario");
    let world = Arc::new(Mutex::new(team.build_world(1).expect("valid world")));
    let mut robots: Vec<_> = (0..3)
        .map(|i| memory_robot(&world, i, FaultConfig::default(), CameraRead::Full))
        .collect();
    // Robot 3's send ends its cycle: the next one expects a frame from each teammate.
    robots[2].send_radio(&[3; 16]).expect("sent");
    robots[0].send_radio(&[1; 16]).expect("sent");
    robots[1].send_radio(&[2; 16]).expect("sent");
    world
        .lock()
        .expect("world lock")
        .advance_to(Time::from_millis(50));
    let reader = &mut robots[2];
    let before = reader.link_stats().transactions;
    let mut payloads: Vec<u8> = (0..2)
        .map(|_| {
            let packet = reader.receive_radio().expect("a read").expect("a frame");
            packet.payload[0]
        })
        .collect();
    payloads.sort_unstable();
    assert_eq!(payloads, [1, 2]);
    assert_eq!(
        reader.link_stats().transactions - before,
        2,
        "two reads and no status"
    );
    assert_eq!(reader.receive_radio().expect("the status"), None);
    assert_eq!(
        reader.link_stats().transactions - before,
        3,
        "then the status"
    );
}

#[test]
fn memory_a_radio_status_lost_on_the_line_leaves_the_message_for_the_next_ask() {
    let world = shared_world();
    let mut first = memory_robot(&world, 0, FaultConfig::default(), CameraRead::Full);
    // Reply 0 answers connect's B, 1 the status F (dropped), 2 the next F, 3 the R.
    let mut second = memory_robot(
        &world,
        1,
        FaultConfig::scripted(vec![(1, Fault::Drop)]),
        CameraRead::Full,
    );
    first.send_radio(&[5; 16]).expect("sent");
    world
        .lock()
        .expect("world lock")
        .advance_to(Time::from_millis(50));
    assert_eq!(second.receive_radio().expect("no error"), None);
    assert_eq!(second.link_stats().retries, 0, "T,4,F was retried");
    assert_eq!(second.radio_messages_lost(), 0);
    let received = second.receive_radio().expect("a read");
    assert_eq!(received.map(|p| p.payload), Some([5; 16]));
}

/// A robot whose banner comes `delay` after the port opens, as when it is switched on
/// with the cable in.
fn powered_up_robot(
    world: &Arc<Mutex<World>>,
    delay: Duration,
    faults: FaultConfig,
) -> KheperaRobot<MemoryPort> {
    let mut port = MemoryPort::new(world, 0, faults);
    let banner = {
        let mut world = world.lock().expect("world lock");
        port.session.power_up(&mut world, 0)
    };
    for output in banner {
        if let Output::Bytes(bytes) = output {
            port.inbox
                .push(as_duration(port.clock.now()) + delay, bytes);
        }
    }
    let config = KheperaConfig {
        link: fast_link(),
        camera_read: CameraRead::Full,
        radio_destinations: vec![2],
        acquisition_period_id: Some(1),
        ..KheperaConfig::default()
    };
    connect_memory(port, config).expect("connects through the banner")
}

#[test]
fn memory_a_banner_before_or_after_the_drain_is_a_power_up() {
    // Past the drain's quiet time, so the banner comes while B waits for its reply.
    let late = Duration::from_millis(3 * fast_link().drain_quiet_ms);
    for delay in [Duration::ZERO, late] {
        let world = shared_world();
        let mut robot = powered_up_robot(&world, delay, FaultConfig::default());
        assert_eq!(robot.versions().expect("B").bios.as_str(), "5.02");
        assert_eq!(robot.resets(), 0, "a banner {delay:?} after opening");
        assert_eq!(
            robot.link_stats().resets,
            0,
            "a banner {delay:?} after opening"
        );
    }
}

/// A powered-up robot whose counters were zeroed and that then drove at 10 pulses per
/// 10 ms for 0.5 s (H reads 500); it resets instead of answering its next command.
fn driven_to_500_then_reset() -> (
    Arc<Mutex<World>>,
    KheperaRobot<MemoryPort>,
    tracker_core::robot::EncoderCounts,
) {
    let world = shared_world();
    // Replies: 0 B, 1 T,2,U, 2 G, 3 D, 4 H, then the reset instead of reply 5.
    let faults = FaultConfig {
        reset_at_reply: Some(5),
        ..FaultConfig::default()
    };
    let mut robot = powered_up_robot(&world, Duration::ZERO, faults);
    robot.set_counters(0, 0).expect("G");
    robot
        .set_wheel_speeds(WheelCommand {
            left: 10,
            right: 10,
        })
        .expect("D");
    world
        .lock()
        .expect("lock")
        .advance_to(Time::from_millis(500));
    let counts = robot.read_encoders().expect("H");
    assert_eq!(counts.left, 500);
    (world, robot, counts)
}

#[test]
fn memory_a_reset_mid_run_is_recovered_and_the_counters_carry_on() {
    let (world, mut robot, before) = driven_to_500_then_reset();
    // The reset zeroes the firmware's counters and stops the wheels; the driver sees
    // the banner, sets the robot up again and sends H once more.
    let after = robot.read_encoders().expect("H after the reset");
    assert_eq!(robot.resets(), 1);
    assert_eq!(robot.link_stats().resets, 1);
    assert_eq!(world.lock().expect("lock").encoders(0).left, 0);
    assert_eq!(
        after, before,
        "odometry would jump back by {} pulses",
        before.left
    );
    assert_eq!(world.lock().expect("lock").command(0), WheelCommand::STOP);
    // Counting on from there.
    robot
        .set_wheel_speeds(WheelCommand {
            left: 10,
            right: 10,
        })
        .expect("D");
    world
        .lock()
        .expect("lock")
        .advance_to(Time::from_millis(700));
    assert_eq!(robot.read_encoders().expect("H").left, 700);
}

#[test]
fn memory_kmatlab_style_move_then_poll_k_and_h() {
    let world = shared_world();
    let mut robot = memory_robot(&world, 0, FaultConfig::default(), CameraRead::Full);
    robot.set_counters(0, 0).expect("G,0,0");
    robot
        .move_to(tracker_core::robot::EncoderCounts {
            left: 600,
            right: -600,
        })
        .expect("C,600,-600");
    let mut polls = 0;
    loop {
        let (left, right) = robot.motion_status().expect("K");
        assert!(left.position_mode && right.position_mode);
        if left.on_target && right.on_target {
            break;
        }
        world
            .lock()
            .expect("lock")
            .advance_to(Time::from_millis(50 * i64::from(polls + 1)));
        polls += 1;
        assert!(polls < 100, "never on target");
    }
    // The default profile: about 1 s for 600 pulses.
    assert!((18..=22).contains(&polls), "{polls} polls of 50 ms");
    let counts = robot.read_encoders().expect("H");
    assert_eq!((counts.left, counts.right), (600, -600));
    // On the spot: the robot turned, it did not drive.
    let pose = world.lock().expect("lock").true_pose(0);
    let start = paper_world(1).true_pose(0);
    assert!((pose.position - start.position).norm() < 1e-9);
    assert!((pose.heading - start.heading).abs() > 0.1);
}

#[test]
fn memory_out_of_range_arguments_never_reach_the_wire() {
    let world = shared_world();
    let mut robot = memory_robot(&world, 0, FaultConfig::default(), CameraRead::Full);
    let sent = robot.link_stats().bytes_sent;
    let error = robot
        .move_to(tracker_core::robot::EncoderCounts {
            left: 1 << 23,
            right: 0,
        })
        .expect_err("past the C range");
    assert!(
        matches!(error, KheperaError::InvalidCommand { .. }),
        "{error}"
    );
    assert!(error.to_string().contains("C,8388608,0"), "{error}");
    assert_eq!(robot.link_stats().bytes_sent, sent);
}

#[test]
fn pty_move_by_waits_for_the_firmware_and_the_counters_agree() {
    let emulator = fast_emulator(FaultConfig::default());
    let mut robot = pty_robot(&emulator, 0, 115_200).expect("robot 1 answers");
    robot.set_counters(0, 0).expect("G");
    let started = Instant::now();
    robot
        .move_by(300, -300, Span::from_secs(5))
        .expect("the move ends");
    // A 300-pulse triangle profile takes about 0.7 s of world time.
    let took = started.elapsed();
    assert!(took > Duration::from_millis(500), "{took:?}");
    let counts = robot.read_encoders().expect("H");
    assert_eq!((counts.left, counts.right), (300, -300));
}

#[test]
fn memory_restart_resets_the_robot_and_returns_its_banner() {
    let world = shared_world();
    let mut robot = memory_robot(&world, 0, FaultConfig::default(), CameraRead::Full);
    robot.set_counters(500, 500).expect("G");
    robot
        .set_wheel_speeds(WheelCommand { left: 5, right: 5 })
        .expect("D");
    let banner = robot.restart().expect("restart");
    assert!(
        banner[0].starts_with("ROM of minirobot KHEPERA"),
        "{banner:?}"
    );
    assert_eq!(banner.len(), 2);
    // As asked: the counters start again from zero and the wheels are stopped.
    assert_eq!(robot.read_encoders().expect("H").left, 0);
    assert_eq!(world.lock().expect("lock").command(0), WheelCommand::STOP);
    assert_eq!(robot.resets(), 0, "a restart asked for is not a reset");
}

#[test]
fn memory_a_reset_during_c_moves_the_wheels_to_the_target_asked_for() {
    // The reset comes instead of C's reply.
    let (world, mut robot, _) = driven_to_500_then_reset();
    let target = tracker_core::robot::EncoderCounts {
        left: 600,
        right: 600,
    };
    robot
        .move_to(target)
        .expect("C, sent again after the reset");
    assert_eq!(robot.resets(), 1);
    world
        .lock()
        .expect("lock")
        .advance_to(Time::from_millis(2000));
    // The firmware counts from 0 again; the target is where the caller asked.
    assert_eq!(robot.read_encoders().expect("H"), target);
    assert_eq!(world.lock().expect("lock").encoders(0).left, 100);
}

#[test]
fn pty_a_reset_while_waiting_on_a_move_sends_the_move_again() {
    // Replies: 0 B, 1 G, 2 H (move_by reads the counters), 3 J, 4 C, 5 K, then the
    // reset instead of the second K's reply.
    let faults = FaultConfig {
        reset_at_reply: Some(6),
        ..FaultConfig::default()
    };
    let emulator = fast_emulator(faults);
    let mut robot = pty_robot(&emulator, 0, 115_200).expect("robot 1 answers");
    robot.set_counters(0, 0).expect("G");
    let counts = robot.read_encoders().expect("H");
    robot.set_profile(40, 128).expect("J");
    robot
        .move_to(tracker_core::robot::EncoderCounts {
            left: counts.left + 300,
            right: counts.right - 300,
        })
        .expect("C");
    robot
        .wait_on_target(Span::from_secs(5))
        .expect("the move ends despite the reset");
    assert_eq!(robot.resets(), 1);
    let counts = robot.read_encoders().expect("H");
    assert_eq!((counts.left, counts.right), (300, -300));
}

#[test]
fn memory_a_move_that_never_arrives_times_out_on_the_line_s_clock() {
    // The test never steps this world, so the wheels never reach the target: the
    // wait gives up after its time-out as the line's clock counts it (a simulated
    // clock that only the driver's waits move), polling K meanwhile, and stops them.
    let world = shared_world();
    let mut robot = memory_robot(&world, 0, FaultConfig::default(), CameraRead::Full);
    robot.set_profile(40, 128).expect("J");
    robot
        .move_to(tracker_core::robot::EncoderCounts {
            left: 300,
            right: -300,
        })
        .expect("C");
    let before = robot.link_clock();
    let polls = replies(&robot);
    let error = robot
        .wait_on_target(Span::from_secs(2))
        .expect_err("the world stands still");
    assert!(
        matches!(
            error,
            hal_khepera::KheperaError::MoveTimeout {
                timeout_ms: 2000,
                ..
            }
        ),
        "{error}"
    );
    let waited = robot.link_clock() - before;
    assert!(
        waited >= Span::from_secs(2) && waited < Span::from_millis(2100),
        "{waited:?} on the line's clock"
    );
    // A K and an H per poll period (K never said on target), and the stop after them.
    let asked = replies(&robot) - polls;
    let period = hal_khepera::robot::ON_TARGET_POLL;
    let polled = 2000 / period.as_millis() as u64;
    assert!(
        asked >= 2 * polled && asked <= 2 * polled + 3,
        "{asked} replies in 2 s of {period:?} polls"
    );
    assert_eq!(
        world.lock().expect("world lock").command(0),
        WheelCommand::STOP
    );
}

/// The robot in memory with its replies counted: what reached the wire.
fn replies(robot: &KheperaRobot<MemoryPort>) -> u64 {
    robot.link_stats().replies_received
}

#[test]
fn memory_an_unchanged_wheel_command_is_not_sent_again_until_its_refresh() {
    let world = shared_world();
    let mut robot = memory_robot(&world, 0, FaultConfig::default(), CameraRead::Full);
    let turn = WheelCommand { left: 4, right: 6 };
    robot.set_wheel_speeds(turn).expect("D");
    let sent = replies(&robot);
    robot.set_wheel_speeds(turn).expect("the same D");
    assert_eq!(
        replies(&robot),
        sent,
        "the firmware keeps the speed: no transaction"
    );
    assert_eq!(robot.wheel_commands_skipped(), 1);
    assert_eq!(robot.measured_speeds().expect("E"), (4, 6));
    let sent = replies(&robot);
    robot
        .set_wheel_speeds(WheelCommand { left: 6, right: 6 })
        .expect("a new D");
    assert_eq!(replies(&robot), sent + 1);
    assert_eq!(world.lock().expect("lock").command(0).left, 6);
    // A stop is always sent, even to wheels believed to stand.
    robot.stop().expect("D,0,0");
    let sent = replies(&robot);
    robot.stop().expect("D,0,0 again");
    assert_eq!(replies(&robot), sent + 1);
    assert_eq!(robot.wheel_commands_skipped(), 1);
}

#[test]
fn memory_a_zero_refresh_sends_every_wheel_command() {
    let world = shared_world();
    let config = KheperaConfig {
        link: fast_link(),
        radio_destinations: vec![2],
        wheels_refresh: Span::ZERO,
        ..KheperaConfig::default()
    };
    let port = MemoryPort::new(&world, 0, FaultConfig::default());
    let mut robot = connect_memory(port, config).expect("connects");
    let turn = WheelCommand { left: 4, right: 6 };
    robot.set_wheel_speeds(turn).expect("D");
    let sent = replies(&robot);
    robot.set_wheel_speeds(turn).expect("the same D");
    assert_eq!(replies(&robot), sent + 1);
    assert_eq!(robot.wheel_commands_skipped(), 0);
}

#[test]
fn memory_after_a_failed_wheel_command_the_standing_one_is_sent_again() {
    let world = shared_world();
    // Replies: 0 B, 1 the first D, then a run of dropped replies (commands carried
    // out, answers lost) that outlasts the second D's attempts.
    let faults = FaultConfig {
        script: (2..=12).map(|n| (n, Fault::Drop)).collect(),
        ..FaultConfig::default()
    };
    let mut robot = memory_robot(&world, 0, faults, CameraRead::Full);
    let turn = WheelCommand { left: 4, right: 6 };
    robot.set_wheel_speeds(turn).expect("D");
    let other = WheelCommand { left: 6, right: 4 };
    assert!(
        robot.set_wheel_speeds(other).is_err(),
        "its answers dropped"
    );
    assert_eq!(
        world.lock().expect("lock").command(0),
        other,
        "yet carried out"
    );
    // The robot may run at either command now: the first one is not taken as standing.
    let mut tries = 0;
    while robot.set_wheel_speeds(turn).is_err() {
        tries += 1;
        assert!(tries < 20, "the drops ended long ago");
    }
    assert_eq!(world.lock().expect("lock").command(0), turn);
    assert_eq!(robot.wheel_commands_skipped(), 0);
}

#[test]
fn memory_a_resync_whose_stop_is_not_confirmed_leaves_no_standing_command() {
    let world = shared_world();
    // Replies: 0 B, 1 the first D, 2 the resync's B, 3 its D,0,0: carried out, its
    // answer dropped.
    let faults = FaultConfig {
        script: vec![(3, Fault::Drop)],
        ..FaultConfig::default()
    };
    let mut robot = memory_robot(&world, 0, faults, CameraRead::Full);
    let turn = WheelCommand { left: 4, right: 6 };
    robot.set_wheel_speeds(turn).expect("D");
    assert!(robot.resync().is_err(), "the stop's answer was dropped");
    assert_eq!(world.lock().expect("lock").command(0), WheelCommand::STOP);
    robot.set_wheel_speeds(turn).expect("D again");
    assert_eq!(world.lock().expect("lock").command(0), turn);
}

#[test]
fn memory_a_standing_command_is_sent_again_once_its_refresh_has_passed() {
    let world = shared_world();
    // Replies: 0 B, 1 D, 2 the H whose answer stalls past every attempt: its
    // time-outs move the link's clock past the refresh.
    let faults = FaultConfig {
        script: vec![(2, Fault::Stall(Duration::from_secs(2)))],
        ..FaultConfig::default()
    };
    let config = KheperaConfig {
        link: fast_link(),
        radio_destinations: vec![2],
        wheels_refresh: Span::from_millis(100),
        ..KheperaConfig::default()
    };
    let port = MemoryPort::new(&world, 0, faults);
    let mut robot = connect_memory(port, config).expect("connects");
    let turn = WheelCommand { left: 4, right: 6 };
    robot.set_wheel_speeds(turn).expect("D");
    let confirmed = robot.link_clock();
    let _ = robot.read_encoders();
    assert!(robot.link_clock() - confirmed > Span::from_millis(100));
    // Sent, not skipped (whether the stalled line answers it in time or not).
    let transactions = robot.link_stats().transactions;
    let _ = robot.set_wheel_speeds(turn);
    assert_eq!(robot.link_stats().transactions, transactions + 1);
    assert_eq!(robot.wheel_commands_skipped(), 0);
}

/// Connects to a robot whose first `lost` answers are dropped.
fn connect_losing(lost: u64) -> Result<KheperaRobot<MemoryPort>, KheperaError> {
    let world = shared_world();
    let faults = FaultConfig::scripted((0..lost).map(|n| (n, Fault::Drop)).collect());
    let config = KheperaConfig {
        link: fast_link(),
        acquisition_period_id: None,
        ..KheperaConfig::default()
    };
    connect_memory(MemoryPort::new(&world, 0, faults), config)
}

#[test]
fn memory_connecting_waits_once_for_a_robot_whose_first_answers_are_lost() {
    // Four answers lost: the connect's four short asks go unanswered, then one wait
    // as long as a stall hears the robot.
    let robot = connect_losing(4).expect("the long wait hears the robot");
    assert_eq!(robot.link_stats().transactions, 5);
    // One more lost and nothing answers: the port has no robot on it, said within
    // seconds rather than after every retry's wait.
    let result = connect_losing(5);
    assert!(
        matches!(result, Err(KheperaError::NoAnswer { .. })),
        "{:?}",
        result.map(|_| ())
    );
}

#[test]
fn memory_a_retry_is_answered_by_its_own_reply_when_a_stall_holds_the_markers_back() {
    // The first `H`'s reply stalls 2 s, longer than the link waits for its markers'
    // answers: its markers and the retry queue behind it. The retry's settle must not
    // take the first markers' `b` for its own, or the next retry is answered by the
    // one before (counters seconds old, dated now).
    let world = shared_world();
    let faults = FaultConfig::scripted(vec![(1, Fault::Stall(Duration::from_secs(2)))]);
    let config = KheperaConfig {
        link: LinkConfig {
            baud: 115_200,
            reply_slack_ms: 20,
            drain_quiet_ms: 5,
            stall_wait_ms: 1200,
            ..LinkConfig::default()
        },
        acquisition_period_id: None,
        ..KheperaConfig::default()
    };
    let mut robot = connect_memory(MemoryPort::new(&world, 0, faults), config).expect("connects");
    robot
        .read_encoders()
        .expect("the counters, after the stall");
    let stale = robot.link_stats().stale_lines;
    robot.read_encoders().expect("the counters");
    assert_eq!(
        robot.link_stats().stale_lines,
        stale,
        "a reply left over from the first read came during the second: the first took an older attempt's answer"
    );
}
