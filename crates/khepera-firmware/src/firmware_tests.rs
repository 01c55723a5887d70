use hal_sim::TeamWorld as _;
use std::ops::Not;

use super::*;
use khepera_protocol::camera::{pack_4bit, subsample2, subsample4};
use team_file::Team;
use tracker_core::time::Time;

/// The paper's two robots, both seeing the target at the start.
fn world() -> World {
    let scenario = Team::built_in("paper-simulation").expect("built-in scenario");
    scenario.build_world(scenario.seed).expect("valid world")
}

fn ask(firmware: &mut Firmware, world: &mut World, index: usize, line: &str) -> Reply {
    firmware.handle_line(world, index, line.as_bytes())
}

fn full_image(firmware: &mut Firmware, world: &mut World) -> [u8; SCAN_PIXELS] {
    match ask(firmware, world, 0, "T,2,N") {
        Reply::Camera(CameraReply::FullImage(pixels)) => pixels,
        other => panic!("not an image: {other:?}"),
    }
}

#[test]
fn every_command_gets_the_reply_that_answers_it() {
    let mut world = world();
    let mut firmware = Firmware::new();
    let lines = [
        "B",
        "D,3,-3",
        "E",
        "G,0,0",
        "H",
        "K",
        "L,1,2",
        "N",
        "O",
        "C,100,100",
        "J,20,64,20,64",
        "A,3800,800,100",
        "F,3000,20,4000",
        "P,10,10",
        "I,2",
        "R,5",
        "W,5,1",
        "T,2,B",
        "T,2,N",
        "T,2,M",
        "T,2,S",
        "T,2,T",
        "T,2,Q,56",
        "T,2,R,0",
        "T,2,O",
        "T,2,P",
        "T,2,L",
        "T,2,U,6",
        "T,4,S,2,16,1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,16",
        "T,4,F",
        "T,4,R",
        "T,4,B",
    ];
    for line in lines {
        let command = Command::parse(line.as_bytes()).expect("a valid command");
        let reply = firmware.handle(&mut world, 0, &command);
        assert!(reply.answers(&command), "{line} answered by {reply:?}");
        // Every reply is one the driver's parser gives back exactly.
        assert!(
            reply.try_encode().is_ok(),
            "{line}: {reply:?} is not canonical"
        );
    }
    assert_eq!(
        ask(&mut firmware, &mut world, 0, "B"),
        Reply::Versions {
            bios: version(BIOS_VERSION),
            protocol: version(PROTOCOL_VERSION)
        }
    );
    // The shape a real Khepera II sends (K-Team FAQ), and the version constants are
    // versions (the fallback to "0" is never taken).
    assert_eq!(
        ask(&mut firmware, &mut world, 0, "B").encode(),
        b"b,5.02,5.01\r\n"
    );
    assert_eq!(
        ask(&mut firmware, &mut world, 0, "T,4,B").encode(),
        b"t,4,b,1,0\r\n"
    );
}

#[test]
fn unknown_commands_are_not_found_and_bad_arguments_are_errors() {
    let mut world = world();
    let mut firmware = Firmware::new();
    for line in ["X", "b", "1,2", "\u{e9}"] {
        let reply = ask(&mut firmware, &mut world, 0, line);
        assert_eq!(reply, Reply::CommandNotFound, "{line}");
    }
    // A turret that is not fitted, as KiKS answers it.
    assert_eq!(
        ask(&mut firmware, &mut world, 0, "T,9,A"),
        Reply::Error(ABSENT_TURRET_TEXT.into())
    );
    for line in [
        "D,1",
        "D,a,b",
        "B,1",
        "L,5,1",
        "L,0,3",
        "T,2,Q,57",
        "T,2,U,8",
        "H,",
        "T,2,Z",
        "T,4,X",
        // Out of the ranges the public clients state.
        "C,8388607,0",
        "P,256,0",
        "I,6",
        "R,64",
        "W,256,1",
        "W,1,64",
    ] {
        let reply = ask(&mut firmware, &mut world, 0, line);
        assert_eq!(reply, Reply::Error(PROTOCOL_ERROR_TEXT.into()), "{line}");
        assert!(reply.encode().starts_with(b"z,"));
    }
}

#[test]
fn wheel_speeds_turn_the_encoders_at_12_pulses_per_mm() {
    let mut world = world();
    let mut firmware = Firmware::new();
    assert_eq!(ask(&mut firmware, &mut world, 0, "G,0,0"), Reply::Ack(b'g'));
    let start = world.true_pose(0).position;
    assert_eq!(
        ask(&mut firmware, &mut world, 0, "D,12,12"),
        Reply::Ack(b'd')
    );
    assert_eq!(
        ask(&mut firmware, &mut world, 0, "E"),
        Reply::Speed {
            left: 12,
            right: 12
        }
    );
    // One second: 12 pulses per 10 ms is 1200 pulses, 100 mm.
    world.advance_to(Time::from_millis(1000));
    assert_eq!(
        ask(&mut firmware, &mut world, 0, "H"),
        Reply::Position {
            left: 1200,
            right: 1200
        }
    );
    let travelled = (world.true_pose(0).position - start).norm();
    assert!((travelled - 0.1).abs() < 1e-6, "travelled {travelled} m");
    assert_eq!(
        ask(&mut firmware, &mut world, 0, "G,5,-7"),
        Reply::Ack(b'g')
    );
    assert_eq!(
        ask(&mut firmware, &mut world, 0, "H"),
        Reply::Position { left: 5, right: -7 }
    );
}

#[test]
fn speeds_past_the_limit_are_clamped() {
    let mut world = world();
    let mut firmware = Firmware::new();
    ask(&mut firmware, &mut world, 1, "D,100000,-200");
    assert_eq!(
        ask(&mut firmware, &mut world, 1, "E"),
        Reply::Speed {
            left: 127,
            right: -127
        }
    );
}

#[test]
fn full_image_is_the_worlds_scan_with_the_target_bright() {
    // Built from the same seed, so its camera stream is the same.
    let mut twin = world();
    let mut world = world();
    let mut firmware = Firmware::new();
    let pixels = full_image(&mut firmware, &mut world);
    assert_eq!(pixels, twin.scan(0).0, "same seed, same scan");
    let background = world.config().camera.background_level;
    let brightest = pixels.iter().copied().max().unwrap_or(0);
    assert!(
        f64::from(brightest) > background + 50.0,
        "brightest {brightest}"
    );
    // Robot 0 sees the target a little to its right: past the middle of the scan.
    let index = first_extreme(&pixels, |a, b| a > b);
    assert!((32..48).contains(&index), "brightest pixel {index}");
}

#[test]
fn every_camera_read_uses_one_acquisition_within_the_period() {
    let mut world = world();
    let mut firmware = Firmware::new();
    assert_eq!(
        ask(&mut firmware, &mut world, 0, "T,2,U,7"),
        Reply::Camera(CameraReply::AcquisitionPeriodSet)
    );
    let pixels = full_image(&mut firmware, &mut world);
    let camera =
        |firmware: &mut Firmware, world: &mut World, line| match ask(firmware, world, 0, line) {
            Reply::Camera(reply) => reply,
            other => panic!("{line}: {other:?}"),
        };
    let expected = [
        ("T,2,M", CameraReply::Image4Bit(pack_4bit(&pixels))),
        ("T,2,S", CameraReply::Subsampled2(subsample2(&pixels))),
        ("T,2,T", CameraReply::Subsampled4(subsample4(&pixels))),
        (
            "T,2,Q,10",
            CameraReply::Window8 {
                values: std::array::from_fn(|k| pixels[10 + k]),
            },
        ),
        (
            "T,2,R,48",
            CameraReply::Window16 {
                values: std::array::from_fn(|k| pixels[48 + k]),
            },
        ),
        (
            "T,2,O",
            CameraReply::BrightestPixel(first_extreme(&pixels, |a, b| a > b)),
        ),
        (
            "T,2,P",
            CameraReply::DarkestPixel(first_extreme(&pixels, |a, b| a < b)),
        ),
        ("T,2,L", CameraReply::LightLevel(CAMERA_LIGHT_LEVEL)),
    ];
    world.advance_to(Time::from_millis(4900));
    for (line, reply) in expected {
        assert_eq!(camera(&mut firmware, &mut world, line), reply, "{line}");
    }
    // Past the 5 s period the image is taken again (the pixel noise changes it).
    world.advance_to(Time::from_millis(5010));
    assert_ne!(full_image(&mut firmware, &mut world), pixels);
}

#[test]
fn acquisition_periods_follow_the_protocol_ids() {
    assert_eq!(
        acquisition_period(DEFAULT_ACQUISITION_PERIOD_ID),
        Some(Span::from_millis(200))
    );
    assert_eq!(acquisition_period(1), Some(Span::from_millis(50)));
    assert_eq!(acquisition_period(4), Some(Span::from_millis(250)));
    assert_eq!(acquisition_period(7), Some(Span::from_millis(5000)));
    let mut world = world();
    let mut firmware = Firmware::new();
    // Reads within one period return the same image, however many there are.
    let first = full_image(&mut firmware, &mut world);
    assert_eq!(full_image(&mut firmware, &mut world), first);
    ask(&mut firmware, &mut world, 0, "T,2,U,4");
    assert_eq!(firmware.acquisition_period_id(), 4);
    // The image is taken on the period's own clock, not at the first read after it.
    world.advance_to(Time::from_millis(260));
    let at_quarter = full_image(&mut firmware, &mut world);
    assert_ne!(at_quarter, first);
    world.advance_to(Time::from_millis(490));
    assert_eq!(full_image(&mut firmware, &mut world), at_quarter);
    world.advance_to(Time::from_millis(500));
    assert_ne!(full_image(&mut firmware, &mut world), at_quarter);
}

#[test]
fn a_position_move_follows_the_profile_and_k_reports_it() {
    let mut world = world();
    let mut firmware = Firmware::new();
    ask(&mut firmware, &mut world, 0, "G,0,0");
    let status = |firmware: &mut Firmware, world: &mut World| match ask(firmware, world, 0, "K") {
        Reply::MotionStatus { left, right } => (left, right),
        other => panic!("{other:?}"),
    };
    // Speed mode: no flags, no error (as KiKS reports it).
    let (left, _) = status(&mut firmware, &mut world);
    assert!(!left.on_target && !left.position_mode && left.error == 0);
    assert_eq!(
        ask(&mut firmware, &mut world, 0, "C,600,-600"),
        Reply::Ack(b'c')
    );
    let (left, right) = status(&mut firmware, &mut world);
    assert!(left.position_mode && right.position_mode);
    assert!(!left.on_target);
    assert_eq!((left.error, right.error), (600, -600));
    // The default profile (20, 64): 600 pulses take about 0.8 s of ramps and 0.2 s
    // at 20 pulses per 10 ms.
    world.advance_to(Time::from_millis(500));
    match ask(&mut firmware, &mut world, 0, "E") {
        Reply::Speed { left, right } => assert!(left > 5 && right < -5, "{left} {right}"),
        other => panic!("{other:?}"),
    }
    assert!(!status(&mut firmware, &mut world).0.on_target);
    world.advance_to(Time::from_millis(1500));
    let (left, right) = status(&mut firmware, &mut world);
    assert!(left.on_target && right.on_target);
    assert_eq!((left.error, right.error), (0, 0));
    assert_eq!(
        ask(&mut firmware, &mut world, 0, "H"),
        Reply::Position {
            left: 600,
            right: -600
        }
    );
    // D returns to speed mode.
    ask(&mut firmware, &mut world, 0, "D,0,0");
    assert!(!status(&mut firmware, &mut world).0.position_mode);
}

#[test]
fn a_slower_profile_makes_a_slower_move() {
    let time_to_target = |profile: &str| {
        let mut world = world();
        let mut firmware = Firmware::new();
        ask(&mut firmware, &mut world, 0, "G,0,0");
        ask(&mut firmware, &mut world, 0, profile);
        ask(&mut firmware, &mut world, 0, "C,6000,6000");
        let mut steps = 0;
        while world.motion_status(0)[0].on_target.not() && steps < 10_000 {
            world.step();
            steps += 1;
        }
        steps
    };
    let default = time_to_target("J,20,64,20,64");
    let slow = time_to_target("J,10,64,10,64");
    // 380 steps (0.8 s ramps, cruise at 20) against 640 (0.4 s ramps, cruise at 10).
    assert!((375..=385).contains(&default), "{default} steps");
    assert!((635..=645).contains(&slow), "{slow} steps");
}

#[test]
fn text_commands_answer_as_the_bios_and_restart_resets() {
    let mut world = world();
    let mut firmware = Firmware::new();
    ask(&mut firmware, &mut world, 0, "G,500,500");
    ask(&mut firmware, &mut world, 0, "D,5,5");
    ask(&mut firmware, &mut world, 0, "T,2,U,6");
    let banner = firmware.text_command(&mut world, 0, TextCommand::Restart);
    assert_eq!(banner, super::banner());
    assert!(String::from_utf8_lossy(&banner).starts_with("ROM of minirobot KHEPERA"));
    assert_eq!(world.encoders(0), EncoderCounts { left: 0, right: 0 });
    assert_eq!(world.command(0), WheelCommand::STOP);
    assert_eq!(
        firmware.acquisition_period_id(),
        DEFAULT_ACQUISITION_PERIOD_ID
    );
    let process = firmware.text_command(&mut world, 0, TextCommand::Process);
    assert!(String::from_utf8_lossy(&process).starts_with("Process N. 00000000"));
    assert_eq!(process.iter().filter(|&&b| b == b'\n').count(), 2);
    let memory = firmware.text_command(&mut world, 0, TextCommand::Memory);
    assert_eq!(memory.iter().filter(|&&b| b == b'\n').count(), 3);
    assert_eq!(
        firmware.text_command(&mut world, 0, TextCommand::List),
        Reply::CommandNotFound.encode()
    );
    // kTeam reads a list, several lines, none of them a banner line.
    let team = firmware.text_command(&mut world, 0, TextCommand::KTeam);
    let team = String::from_utf8_lossy(&team).into_owned();
    let lines: Vec<&str> = team.split_terminator("\r\n").collect();
    assert_eq!(lines, K_TEAM_LINES);
    assert!(lines.len() > 2);
    assert!(
        lines
            .iter()
            .all(|line| !khepera_protocol::boot::is_banner_line(line.as_bytes()))
    );
}

#[test]
fn brightest_and_darkest_take_the_first_of_equals() {
    let mut pixels = [100u8; SCAN_PIXELS];
    pixels[7] = 200;
    pixels[40] = 200;
    pixels[3] = 10;
    pixels[50] = 10;
    assert_eq!(first_extreme(&pixels, |a, b| a > b), 7);
    assert_eq!(first_extreme(&pixels, |a, b| a < b), 3);
    assert_eq!(first_extreme(&[9; SCAN_PIXELS], |a, b| a > b), 0);
}

#[test]
fn radio_message_reaches_the_other_robot_after_the_latency() {
    let mut world = world();
    let mut sender = Firmware::new();
    let mut receiver = Firmware::new();
    let (from_id, to_id) = (world.radio_id(0), world.radio_id(1));
    let data: Vec<u8> = (1..=16).collect();
    let line = format!(
        "T,4,S,{to_id},16,{}",
        data.iter().map(u8::to_string).collect::<Vec<_>>().join(",")
    );
    assert_eq!(
        ask(&mut sender, &mut world, 0, &line),
        Reply::Radio(RadioReply::Sent)
    );
    let status = |firmware: &mut Firmware, world: &mut World, index| match ask(
        firmware, world, index, "T,4,F",
    ) {
        Reply::Radio(RadioReply::Status(status)) => status,
        other => panic!("not a status: {other:?}"),
    };
    assert!(!status(&mut receiver, &mut world, 1).message_waiting);
    world.advance_to(
        world.now() + Span::from_secs_f64(world.config().radio.latency_s + 0.01).expect("a span"),
    );
    let waiting = status(&mut receiver, &mut world, 1);
    assert!(waiting.ready_to_send && waiting.message_waiting && !waiting.last_send_failed);
    assert_eq!(
        ask(&mut receiver, &mut world, 1, "T,4,R"),
        Reply::Radio(RadioReply::Received {
            sender: from_id,
            data
        })
    );
    assert!(!status(&mut receiver, &mut world, 1).message_waiting);
    assert_eq!(
        ask(&mut receiver, &mut world, 1, "T,4,R"),
        Reply::Radio(RadioReply::Received {
            sender: NO_MESSAGE_SENDER,
            data: Vec::new()
        })
    );
}

#[test]
fn short_messages_keep_their_length_and_failed_sends_are_reported() {
    let mut world = world();
    let mut sender = Firmware::new();
    let to_id = world.radio_id(1);
    // To an id nobody has: the send fails, and status bit 2 says so.
    ask(
        &mut sender,
        &mut world,
        0,
        "T,4,S,9,1,5,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0",
    );
    assert!(sender.last_send_failed());
    let bits = Reply::Radio(RadioReply::Status(RadioStatus {
        ready_to_send: true,
        message_waiting: false,
        last_send_failed: true,
    }));
    assert_eq!(ask(&mut sender, &mut world, 0, "T,4,F"), bits);
    let line = format!("T,4,S,{to_id},2,7,8,0,0,0,0,0,0,0,0,0,0,0,0,0,0");
    ask(&mut sender, &mut world, 0, &line);
    assert!(!sender.last_send_failed());
    world.advance_to(Time::from_millis(50));
    // The two bytes sent, and the length 2 with them (KiKS's battle.m slices the
    // data by it), not 16 with zeros.
    assert_eq!(
        Firmware::new().handle(&mut world, 1, &Command::Radio(RadioCommand::Read)),
        Reply::Radio(RadioReply::Received {
            sender: world.radio_id(0),
            data: vec![7, 8]
        })
    );
}

#[test]
fn proximity_sees_the_neighbour_on_the_facing_side_only() {
    let mut world = world();
    let mut firmware = Firmware::new();
    // Robot 0 (left) has robot 1 about 2 cm to its right, and nothing on its left.
    let Reply::Proximity(left_robot) = ask(&mut firmware, &mut world, 0, "N") else {
        panic!("not a proximity reply");
    };
    assert!(left_robot[5] > 100, "right sensor {}", left_robot[5]);
    assert_eq!(left_robot[0], 0);
    assert_eq!(left_robot[2], 0);
    let Reply::Proximity(right_robot) = ask(&mut firmware, &mut world, 1, "N") else {
        panic!("not a proximity reply");
    };
    assert!(right_robot[0] > 100, "left sensor {}", right_robot[0]);
    assert_eq!(right_robot[5], 0);
    assert_eq!(
        ask(&mut firmware, &mut world, 0, "O"),
        Reply::Ambient([AMBIENT_LEVEL; SENSOR_COUNT])
    );
}

#[test]
fn settings_that_are_not_simulated_are_remembered() {
    let mut world = world();
    let mut firmware = Firmware::new();
    assert_eq!(firmware.speed_pid(), DEFAULT_SPEED_PID);
    ask(&mut firmware, &mut world, 0, "A,1,2,3");
    ask(&mut firmware, &mut world, 0, "F,4,5,6");
    ask(&mut firmware, &mut world, 0, "J,1,2,3,4");
    ask(&mut firmware, &mut world, 0, "C,10,-10");
    ask(&mut firmware, &mut world, 0, "P,5,6");
    assert_eq!(firmware.speed_pid(), [1, 2, 3]);
    assert_eq!(firmware.position_pid(), [4, 5, 6]);
    assert_eq!(firmware.profile(), [1, 2, 3, 4]);
    assert_eq!(firmware.position_target(), Some((10, -10)));
    assert_eq!(firmware.pwm(), Some((5, 6)));
    ask(&mut firmware, &mut world, 0, "L,1,1");
    assert_eq!(firmware.leds(), [false, true]);
    ask(&mut firmware, &mut world, 0, "L,1,2");
    ask(&mut firmware, &mut world, 0, "L,0,2");
    assert_eq!(firmware.leds(), [true, false]);
    // P leaves the wheels alone; C, tried above with the profile J,1,2 (max 1 pulse per
    // 10 ms), has started to move them.
    assert_eq!(world.command(0), WheelCommand::STOP);
    assert!(world.motion_status(0)[0].position_mode);
    // The base's channels read a level inside the 10-bit range, each its own; the
    // General I/O turret's are not fitted.
    for (channel, value) in BASE_ADC_VALUES.into_iter().enumerate() {
        assert!((1..1023).contains(&value), "channel {channel}");
        let line = format!("I,{channel}");
        assert_eq!(ask(&mut firmware, &mut world, 0, &line), Reply::Adc(value));
    }
    assert_ne!(BASE_ADC_VALUES[0], BASE_ADC_VALUES[1]);
    assert_ne!(BASE_ADC_VALUES[1], BASE_ADC_VALUES[2]);
    assert_eq!(
        ask(&mut firmware, &mut world, 0, "I,4"),
        Reply::Adc(ADC_VALUE)
    );
    assert_eq!(
        ask(&mut firmware, &mut world, 0, "R,1"),
        Reply::Bus(BUS_VALUE)
    );
}
