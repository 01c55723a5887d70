//! Reply encoding, parsing and matching, line by line.

use crate::camera::{CameraCommand, CameraReply};
use crate::command::{Command, LedAction};
use crate::radio::{RadioCommand, RadioReply, RadioStatus};
use crate::reply::{AxisStatus, Reply, Version};
use crate::{EncodeError, MAX_LINE_LEN, ParseError};

const FULL_IMAGE: &str = "t,2,n,0,4,8,12,16,20,24,28,32,36,40,44,48,52,56,60,64,68,72,76,80,\
    84,88,92,96,100,104,108,112,116,120,124,128,132,136,140,144,148,152,156,160,164,168,172,\
    176,180,184,188,192,196,200,204,208,212,216,220,224,228,232,236,240,244,248,252\r\n";

fn ramp<const N: usize>(step: u8) -> [u8; N] {
    std::array::from_fn(|i| i as u8 * step)
}

fn version(text: &str) -> Version {
    Version::parse(text).expect("a version")
}

#[test]
fn versions_keep_their_text_and_numbers() {
    let bios = version("5.02");
    assert_eq!((bios.major(), bios.minor()), (5, Some(2)));
    assert_eq!(bios.to_string(), "5.02");
    assert_ne!(version("5.1"), version("5.10"));
    assert_eq!(version("6").minor(), None);
    assert_eq!(version("2.2.0").minor(), Some(2));
    for bad in ["", ".", "5.", ".5", "a", "5,0", "-1", "1234567"] {
        assert!(Version::parse(bad).is_none(), "{bad:?}");
    }
}

fn descending<const N: usize>() -> [u8; N] {
    std::array::from_fn(|i| 255 - i as u8)
}

/// Each reply with its exact line.
fn examples() -> Vec<(Reply, &'static str)> {
    use CameraReply as Cam;
    vec![
        (
            Reply::Versions {
                bios: version("5.02"),
                protocol: version("5.01"),
            },
            "b,5.02,5.01\r\n",
        ),
        (
            Reply::Versions {
                bios: version("6"),
                protocol: version("1"),
            },
            "b,6,1\r\n",
        ),
        (Reply::Ack(b'd'), "d\r\n"),
        (Reply::Ack(b'g'), "g\r\n"),
        (Reply::Ack(b'l'), "l\r\n"),
        (Reply::Ack(b'c'), "c\r\n"),
        (Reply::Ack(b'j'), "j\r\n"),
        (Reply::Ack(b'a'), "a\r\n"),
        (Reply::Ack(b'f'), "f\r\n"),
        (Reply::Ack(b'p'), "p\r\n"),
        (Reply::Ack(b'w'), "w\r\n"),
        (Reply::Speed { left: 3, right: -3 }, "e,3,-3\r\n"),
        (
            Reply::Position {
                left: i32::MIN,
                right: i32::MAX,
            },
            "h,-2147483648,2147483647\r\n",
        ),
        (
            Reply::MotionStatus {
                left: AxisStatus {
                    on_target: true,
                    position_mode: false,
                    error: -12,
                },
                right: AxisStatus {
                    on_target: false,
                    position_mode: true,
                    error: 300,
                },
            },
            "k,1,0,-12,0,1,300\r\n",
        ),
        (
            Reply::Proximity([0, 1, 2, 3, 1020, 1021, 1022, 1023]),
            "n,0,1,2,3,1020,1021,1022,1023\r\n",
        ),
        (
            Reply::Ambient([1023, 500, 450, 400, 20, 10, 5, 0]),
            "o,1023,500,450,400,20,10,5,0\r\n",
        ),
        (Reply::Adc(512), "i,512\r\n"),
        (Reply::Bus(-7), "r,-7\r\n"),
        (
            Reply::Camera(Cam::Version {
                version: 1,
                revision: 3,
            }),
            "t,2,b,1,3\r\n",
        ),
        (Reply::Camera(Cam::FullImage(ramp(4))), FULL_IMAGE),
        (
            Reply::Camera(Cam::Image4Bit(ramp(8))),
            "t,2,m,0,8,16,24,32,40,48,56,64,72,80,88,96,104,112,120,128,136,144,152,160,168,\
             176,184,192,200,208,216,224,232,240,248\r\n",
        ),
        (
            Reply::Camera(Cam::Subsampled2(ramp(8))),
            "t,2,s,0,8,16,24,32,40,48,56,64,72,80,88,96,104,112,120,128,136,144,152,160,168,\
             176,184,192,200,208,216,224,232,240,248\r\n",
        ),
        (
            Reply::Camera(Cam::Subsampled4(descending())),
            "t,2,t,255,254,253,252,251,250,249,248,247,246,245,244,243,242,241,240\r\n",
        ),
        (
            Reply::Camera(Cam::Window8 {
                values: [9, 8, 7, 6, 5, 4, 3, 2],
            }),
            "t,2,q,9,8,7,6,5,4,3,2\r\n",
        ),
        (
            Reply::Camera(Cam::Window16 {
                values: descending(),
            }),
            "t,2,r,255,254,253,252,251,250,249,248,247,246,245,244,243,242,241,240\r\n",
        ),
        (Reply::Camera(Cam::BrightestPixel(63)), "t,2,o,63\r\n"),
        (Reply::Camera(Cam::DarkestPixel(0)), "t,2,p,0\r\n"),
        (Reply::Camera(Cam::LightLevel(0x1234)), "t,2,l,18,52\r\n"),
        (
            Reply::Camera(Cam::LightLevel(u16::MAX)),
            "t,2,l,255,255\r\n",
        ),
        (Reply::Camera(Cam::AcquisitionPeriodSet), "t,2,u\r\n"),
        (Reply::Radio(RadioReply::Sent), "t,4,s\r\n"),
        (
            Reply::Radio(RadioReply::Status(RadioStatus {
                ready_to_send: true,
                message_waiting: false,
                last_send_failed: true,
            })),
            "t,4,f,5\r\n",
        ),
        (
            Reply::Radio(RadioReply::Received {
                sender: 3,
                data: vec![1, 2, 255],
            }),
            "t,4,r,3,3,1,2,255,0,0,0,0,0,0,0,0,0,0,0,0,0\r\n",
        ),
        (
            Reply::Radio(RadioReply::Received {
                sender: 0,
                data: Vec::new(),
            }),
            "t,4,r,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0\r\n",
        ),
        (
            Reply::Turret {
                id: 1,
                text: "abc,1".into(),
            },
            "t,1,abc,1\r\n",
        ),
        (Reply::CommandNotFound, "Command not found\r\n"),
        (
            Reply::Error("Protocol error".into()),
            "z,Protocol error\r\n",
        ),
        (Reply::Error(String::new()), "z,\r\n"),
    ]
}

#[test]
fn every_reply_has_its_exact_line() {
    for (reply, line) in examples() {
        assert_eq!(String::from_utf8_lossy(&reply.encode()), line, "{reply:?}");
        assert_eq!(Reply::parse(line.as_bytes()), Ok(reply.clone()), "{line:?}");
        assert_eq!(reply.try_encode(), Ok(line.as_bytes().to_vec()));
    }
}

#[test]
fn error_lines() {
    assert_eq!(
        Reply::parse(b"Command not found"),
        Ok(Reply::CommandNotFound)
    );
    assert_eq!(
        Reply::parse(b"z,Protocol error\n"),
        Ok(Reply::Error("Protocol error".into()))
    );
    // The text after "z," is kept whole, commas included.
    assert_eq!(
        Reply::parse(b"z,bad,args"),
        Ok(Reply::Error("bad,args".into()))
    );
    // Only the exact text is the unknown-command line.
    assert_eq!(
        Reply::parse(b"Command not found."),
        Err(ParseError::UnknownReply(b'C'))
    );
    // Lower case, it is a `c` acknowledgement gone wrong.
    assert_eq!(
        Reply::parse(b"command not found"),
        Err(ParseError::ExpectedComma { position: 1 })
    );
}

#[test]
fn kiks_bare_u_is_the_acquisition_reply_and_answers_only_u() {
    let set = Reply::Camera(CameraReply::AcquisitionPeriodSet);
    for line in ["u", "u\r\n", "u\n"] {
        assert_eq!(Reply::parse(line.as_bytes()), Ok(set.clone()), "{line:?}");
    }
    let u = Command::Camera(CameraCommand::AcquisitionPeriod { id: 1 });
    assert!(set.answers(&u));
    assert!(!set.answers(&Command::Versions));
    // Written the way NIC expects it, never bare.
    assert_eq!(set.encode(), b"t,2,u\r\n");
    // Only the whole line: a `u` with fields is no reply.
    assert!(Reply::parse(b"u,1").is_err());
}

#[test]
fn any_terminator_or_none() {
    let position = Ok(Reply::Position { left: 1, right: -1 });
    for line in ["h,1,-1", "h,1,-1\n", "h,1,-1\r", "h,1,-1\r\n"] {
        assert_eq!(Reply::parse(line.as_bytes()), position, "{line:?}");
    }
    assert_eq!(
        Reply::parse(b"h,1,-1\r\r\n"),
        Err(ParseError::EmbeddedTerminator { position: 6 })
    );
    assert_eq!(
        Reply::parse(b"d\r\nd\r\n"),
        Err(ParseError::EmbeddedTerminator { position: 1 })
    );
    assert_eq!(Reply::parse(b"\r\n"), Err(ParseError::Empty));
}

#[test]
fn long_lines() {
    let white = format!("t,2,n{}\r\n", ",255".repeat(64));
    assert!(white.len() > 260);
    assert_eq!(
        Reply::parse(white.as_bytes()),
        Ok(Reply::Camera(CameraReply::FullImage([255; 64])))
    );
    let text = "y".repeat(MAX_LINE_LEN - 6);
    let longest = format!("t,1,{text}\r\n");
    assert_eq!(longest.len(), MAX_LINE_LEN);
    assert_eq!(
        Reply::parse(longest.as_bytes()),
        Ok(Reply::Turret { id: 1, text })
    );
    // Without a terminator the content may still not exceed MAX_LINE_LEN - 2.
    let unterminated = format!("t,1,{}y", "y".repeat(MAX_LINE_LEN - 6));
    assert_eq!(
        Reply::parse(unterminated.as_bytes()),
        Err(ParseError::TooLong {
            len: MAX_LINE_LEN - 1
        })
    );
    let too_long = format!("z,{}", "x".repeat(MAX_LINE_LEN));
    assert_eq!(
        Reply::parse(too_long.as_bytes()),
        Err(ParseError::TooLong {
            len: MAX_LINE_LEN + 2
        })
    );
    // A value whose line would be too long is not valid to send.
    let error = Reply::Error("x".repeat(MAX_LINE_LEN));
    assert!(matches!(error.try_encode(), Err(EncodeError::Invalid(_))));
}

#[test]
fn malformed_replies_are_rejected() {
    let sensors_out = "n,0,0,0,0,0,0,0,1024";
    let received_17 = "t,4,r,1,17,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0";
    let cases: &[(&str, ParseError)] = &[
        ("x", ParseError::UnknownReply(b'x')),
        ("D", ParseError::UnknownReply(b'D')),
        ("dd", ParseError::ExpectedComma { position: 1 }),
        (
            "d,1",
            ParseError::FieldCount {
                expected: 0,
                found: 1,
                what: "acknowledgement",
            },
        ),
        (
            "h,1,2147483648",
            ParseError::Overflow {
                field: 2,
                text: "2147483648".into(),
            },
        ),
        (
            "e,1,0x10",
            ParseError::BadNumber {
                field: 2,
                text: "0x10".into(),
            },
        ),
        (
            sensors_out,
            ParseError::OutOfRange {
                field: 8,
                value: 1024,
                what: "proximity value",
            },
        ),
        (
            "o,0,0,0,0,0,0,-1,0",
            ParseError::OutOfRange {
                field: 7,
                value: -1,
                what: "ambient light value",
            },
        ),
        (
            "k,1,2,0,0,0,0",
            ParseError::OutOfRange {
                field: 2,
                value: 2,
                what: "position-mode flag",
            },
        ),
        (
            "k,1,0,0,0,0",
            ParseError::FieldCount {
                expected: 6,
                found: 5,
                what: "k (motion status) reply",
            },
        ),
        (
            "t,2,q,1,2,3",
            ParseError::FieldCount {
                expected: 8,
                found: 3,
                what: "camera q pixel",
            },
        ),
        (
            "t,2,q,0,0,0,0,0,0,0,256",
            ParseError::OutOfRange {
                field: 10,
                value: 256,
                what: "camera q pixel",
            },
        ),
        (
            "t,2,o,64",
            ParseError::OutOfRange {
                field: 3,
                value: 64,
                what: "camera o pixel index",
            },
        ),
        (
            "t,2,l,1,256",
            ParseError::OutOfRange {
                field: 4,
                value: 256,
                what: "camera l light level byte",
            },
        ),
        (
            "t,2,N",
            ParseError::UnknownTurretCommand {
                turret: 2,
                text: "N".into(),
            },
        ),
        (
            "t,4,f,256",
            ParseError::OutOfRange {
                field: 3,
                value: 256,
                what: "radio status bits",
            },
        ),
        (
            "b,5.02",
            ParseError::FieldCount {
                expected: 2,
                found: 1,
                what: "b (versions) reply",
            },
        ),
        (
            "b,5.02,5.",
            ParseError::BadVersion {
                field: 2,
                text: "5.".into(),
                what: "protocol version",
            },
        ),
        (
            "b,-5,1",
            ParseError::BadVersion {
                field: 1,
                text: "-5".into(),
                what: "BIOS version",
            },
        ),
        (
            "b,5..2,1",
            ParseError::BadVersion {
                field: 1,
                text: "5..2".into(),
                what: "BIOS version",
            },
        ),
        (
            "b,1.2.3.4.5,1",
            ParseError::BadVersion {
                field: 1,
                text: "1.2.3.4.5".into(),
                what: "BIOS version",
            },
        ),
        (
            received_17,
            ParseError::OutOfRange {
                field: 4,
                value: 17,
                what: "radio received length",
            },
        ),
        (
            "t,4,x",
            ParseError::UnknownTurretCommand {
                turret: 4,
                text: "x".into(),
            },
        ),
        (
            "t,-1,x",
            ParseError::OutOfRange {
                field: 1,
                value: -1,
                what: "turret id",
            },
        ),
        ("h,1,\u{b0}", ParseError::NotAscii),
    ];
    for (line, error) in cases {
        assert_eq!(
            Reply::parse(line.as_bytes()),
            Err(error.clone()),
            "{line:?}"
        );
    }
}

#[test]
fn received_padding_is_checked_but_not_kept() {
    let line = b"t,4,r,7,2,10,20,1,1,1,1,1,1,1,1,1,1,1,1,1,1\r\n";
    assert_eq!(
        Reply::parse(line),
        Ok(Reply::Radio(RadioReply::Received {
            sender: 7,
            data: vec![10, 20]
        }))
    );
}

#[test]
fn invalid_values_do_not_try_encode() {
    let bad_ack = Reply::Ack(b'e');
    assert!(matches!(bad_ack.try_encode(), Err(EncodeError::Invalid(_))));
    let bad_index = Reply::Camera(CameraReply::BrightestPixel(64));
    assert!(matches!(
        bad_index.try_encode(),
        Err(EncodeError::Invalid(_))
    ));
    let radio_as_text = Reply::Turret {
        id: crate::RADIO_TURRET_ID,
        text: "s".into(),
    };
    assert_eq!(radio_as_text.try_encode(), Err(EncodeError::NotCanonical));
}

/// One command per reply key, each with the reply that answers it.
fn pairs() -> Vec<(Command, Reply)> {
    use CameraCommand as CamC;
    use CameraReply as CamR;
    let axis = AxisStatus {
        on_target: true,
        position_mode: true,
        error: 0,
    };
    vec![
        (
            Command::Versions,
            Reply::Versions {
                bios: version("5.01"),
                protocol: version("5.00"),
            },
        ),
        (Command::SetSpeed { left: 1, right: 1 }, Reply::Ack(b'd')),
        (Command::ReadSpeed, Reply::Speed { left: 0, right: 0 }),
        (
            Command::SetPositionCounters { left: 0, right: 0 },
            Reply::Ack(b'g'),
        ),
        (Command::ReadPosition, Reply::Position { left: 5, right: 6 }),
        (
            Command::MotionStatus,
            Reply::MotionStatus {
                left: axis,
                right: axis,
            },
        ),
        (
            Command::Led {
                led: 0,
                action: LedAction::On,
            },
            Reply::Ack(b'l'),
        ),
        (Command::ReadProximity, Reply::Proximity([0; 8])),
        (Command::ReadAmbient, Reply::Ambient([0; 8])),
        (Command::MoveTo { left: 0, right: 0 }, Reply::Ack(b'c')),
        (
            Command::SetProfile {
                max_speed_left: 20,
                acc_left: 64,
                max_speed_right: 20,
                acc_right: 64,
            },
            Reply::Ack(b'j'),
        ),
        (
            Command::SetSpeedPid {
                kp: 1,
                ki: 2,
                kd: 3,
            },
            Reply::Ack(b'a'),
        ),
        (
            Command::SetPositionPid {
                kp: 1,
                ki: 2,
                kd: 3,
            },
            Reply::Ack(b'f'),
        ),
        (Command::SetPwm { left: 0, right: 0 }, Reply::Ack(b'p')),
        (Command::ReadAdc { channel: 1 }, Reply::Adc(9)),
        (Command::ReadBus { address: 1 }, Reply::Bus(9)),
        (
            Command::WriteBus {
                data: 2,
                address: 1,
            },
            Reply::Ack(b'w'),
        ),
        (
            Command::Camera(CamC::Version),
            Reply::Camera(CamR::Version {
                version: 1,
                revision: 0,
            }),
        ),
        (
            Command::Camera(CamC::FullImage),
            Reply::Camera(CamR::FullImage([0; 64])),
        ),
        (
            Command::Camera(CamC::Image4Bit),
            Reply::Camera(CamR::Image4Bit([0; 32])),
        ),
        (
            Command::Camera(CamC::Subsampled2),
            Reply::Camera(CamR::Subsampled2([0; 32])),
        ),
        (
            Command::Camera(CamC::Subsampled4),
            Reply::Camera(CamR::Subsampled4([0; 16])),
        ),
        (
            Command::Camera(CamC::Window8 { start: 3 }),
            Reply::Camera(CamR::Window8 { values: [0; 8] }),
        ),
        (
            Command::Camera(CamC::Window16 { start: 3 }),
            Reply::Camera(CamR::Window16 { values: [0; 16] }),
        ),
        (
            Command::Camera(CamC::BrightestPixel),
            Reply::Camera(CamR::BrightestPixel(1)),
        ),
        (
            Command::Camera(CamC::DarkestPixel),
            Reply::Camera(CamR::DarkestPixel(1)),
        ),
        (
            Command::Camera(CamC::LightLevel),
            Reply::Camera(CamR::LightLevel(1)),
        ),
        (
            Command::Camera(CamC::AcquisitionPeriod { id: 5 }),
            Reply::Camera(CamR::AcquisitionPeriodSet),
        ),
        (
            Command::Radio(RadioCommand::Send {
                destination: 1,
                data: vec![1],
            }),
            Reply::Radio(RadioReply::Sent),
        ),
        (
            Command::Radio(RadioCommand::Status),
            Reply::Radio(RadioReply::Status(RadioStatus::default())),
        ),
        (
            Command::Radio(RadioCommand::Read),
            Reply::Radio(RadioReply::Received {
                sender: 1,
                data: vec![],
            }),
        ),
        (
            Command::Turret {
                id: 1,
                text: "X".into(),
            },
            Reply::Turret {
                id: 1,
                text: "x".into(),
            },
        ),
    ]
}

#[test]
fn each_reply_answers_its_own_command_only() {
    let pairs = pairs();
    for (i, (command, _)) in pairs.iter().enumerate() {
        for (j, (_, reply)) in pairs.iter().enumerate() {
            assert_eq!(
                reply.answers(command),
                i == j,
                "{reply:?} answers {command:?}"
            );
        }
    }
}

#[test]
fn answers_examples() {
    let position = Reply::parse(b"h,10,-10\r\n");
    let position = position.as_ref().ok();
    assert!(position.is_some_and(|r| r.answers(&Command::ReadPosition)));
    assert!(!position.is_some_and(|r| r.answers(&Command::ReadSpeed)));

    let image = Reply::parse(FULL_IMAGE.as_bytes());
    let image = image.as_ref().ok();
    assert!(image.is_some_and(|r| r.answers(&Command::Camera(CameraCommand::FullImage))));
    assert!(!image.is_some_and(|r| r.answers(&Command::Camera(CameraCommand::Subsampled2))));
    assert!(!image.is_some_and(|r| r.answers(&Command::Radio(RadioCommand::Read))));

    // The window reply does not echo its start, so it answers any start.
    let window = Reply::Camera(CameraReply::Window8 { values: [0; 8] });
    assert!(window.answers(&Command::Camera(CameraCommand::Window8 { start: 0 })));
    assert!(window.answers(&Command::Camera(CameraCommand::Window8 { start: 56 })));
    // Camera `r` (window of 16) and radio `r` (read) are told apart by turret id.
    let received = Reply::Radio(RadioReply::Received {
        sender: 2,
        data: vec![1],
    });
    assert!(!received.answers(&Command::Camera(CameraCommand::Window16 { start: 0 })));
    assert!(!received.answers(&Command::ReadBus { address: 0 }));
    // A generic turret reply answers only its own turret id.
    let other = Reply::Turret {
        id: 1,
        text: String::new(),
    };
    assert!(!other.answers(&Command::Turret {
        id: 3,
        text: String::new()
    }));
}

#[test]
fn error_replies_answer_nothing() {
    for (command, _) in pairs() {
        assert!(!Reply::CommandNotFound.answers(&command));
        assert!(!Reply::Error("Protocol error".into()).answers(&command));
    }
}
