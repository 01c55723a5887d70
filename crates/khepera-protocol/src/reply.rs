//! Replies, robot to PC: `<letter>[,<field>]*` then [`REPLY_TERMINATOR`], or one of
//! the two error lines.

use std::ops::RangeInclusive;

use crate::camera::{CameraCommand, CameraReply};
use crate::command::Command;
use crate::line::{self, Fields, Writer};
use crate::radio::{RadioCommand, RadioReply};
pub use crate::version::Version;
use crate::{
    CAMERA_TURRET_ID, COMMAND_NOT_FOUND, ERROR_REPLY_PREFIX, EncodeError, ParseError,
    RADIO_TURRET_ID, REPLY_TERMINATOR,
};

/// Sensors in an `n` or `o` reply: 0 left (90 deg), 1 front-left (45), 2 and 3 front,
/// 4 front-right (-45), 5 right (-90), 6 rear-right, 7 rear-left.
pub const SENSOR_COUNT: usize = 8;

/// The values a proximity (larger is closer) or ambient (larger is darker) sensor
/// reports.
pub const SENSOR_RANGE: RangeInclusive<u16> = 0..=1023;

/// The replies that are a bare letter: to D, G, L, C, J, A, F, P and W.
pub const ACK_LETTERS: &[u8] = b"dglcjafpw";

/// One per-axis value of a `k` reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotionField {
    /// 1 when the axis has reached its target, else 0.
    OnTarget,
    /// 1 in position mode, 0 in speed mode.
    PositionMode,
    /// The controller's error, any `i32`.
    Error,
}

/// Assumed: the meaning and order of the three values per axis in
/// `k,<t_l>,<m_l>,<e_l>,<t_r>,<m_r>,<e_r>`, left axis first. The two flags are 0 or 1;
/// any other value is rejected.
pub const MOTION_STATUS_FIELDS: [MotionField; 3] = [
    MotionField::OnTarget,
    MotionField::PositionMode,
    MotionField::Error,
];

/// One wheel's motion controller status, from a `k` reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AxisStatus {
    /// The axis has reached its position target.
    pub on_target: bool,
    /// The axis is in position mode (`C`), not speed mode (`D`).
    pub position_mode: bool,
    /// The controller's position or speed error.
    pub error: i32,
}

impl AxisStatus {
    fn value(self, field: MotionField) -> i32 {
        match field {
            MotionField::OnTarget => i32::from(self.on_target),
            MotionField::PositionMode => i32::from(self.position_mode),
            MotionField::Error => self.error,
        }
    }

    /// Reads the axis whose values start at field index `start`.
    fn parse(fields: &Fields<'_>, start: usize) -> Result<Self, ParseError> {
        let mut axis = AxisStatus {
            on_target: false,
            position_mode: false,
            error: 0,
        };
        for (k, field) in MOTION_STATUS_FIELDS.into_iter().enumerate() {
            let index = start + k;
            let flag = |what| fields.get(index, 0..=1, what).map(|v: u8| v == 1);
            match field {
                MotionField::OnTarget => axis.on_target = flag("on-target flag")?,
                MotionField::PositionMode => axis.position_mode = flag("position-mode flag")?,
                MotionField::Error => {
                    axis.error = fields.get(index, i32::MIN..=i32::MAX, "motion error")?;
                }
            }
        }
        Ok(axis)
    }
}

/// A reply from the robot. A reply's shape is fixed by its letter, and for `t` by the
/// turret id and sub-letter, so no context is needed to parse it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Reply {
    /// `b,<bios>,<protocol>`, decimal version numbers such as `b,5.02,5.01`.
    Versions { bios: Version, protocol: Version },
    /// A bare reply letter, one of [`ACK_LETTERS`].
    Ack(u8),
    /// `e,<left>,<right>`: measured speeds in pulses per 10 ms.
    Speed { left: i32, right: i32 },
    /// `h,<left>,<right>`: position counters in pulses, 32-bit signed, wrapping.
    Position { left: i32, right: i32 },
    /// `k,<t_l>,<m_l>,<e_l>,<t_r>,<m_r>,<e_r>`; see [`MOTION_STATUS_FIELDS`].
    MotionStatus { left: AxisStatus, right: AxisStatus },
    /// `n,<v0>,...,<v7>`, each in [`SENSOR_RANGE`], larger is closer.
    Proximity([u16; SENSOR_COUNT]),
    /// `o,<v0>,...,<v7>`, each in [`SENSOR_RANGE`], larger is darker.
    Ambient([u16; SENSOR_COUNT]),
    /// `i,<value>`.
    Adc(i32),
    /// `r,<value>`.
    Bus(i32),
    /// `t,2,...`.
    Camera(CameraReply),
    /// `t,4,...`.
    Radio(RadioReply),
    /// `t,<id>,<text>` for any other turret (as for [`Command::Turret`]).
    Turret { id: u8, text: String },
    /// The line [`COMMAND_NOT_FOUND`].
    CommandNotFound,
    /// Any line starting with [`ERROR_REPLY_PREFIX`]; holds the text after it.
    Error(String),
}

/// What a reply answers: equal keys mean "this reply answers that command".
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Key {
    Letter(u8),
    Camera(u8),
    Radio(u8),
    Turret(u8),
}

impl Reply {
    /// The line the robot sends, "\r\n" included.
    ///
    /// Fields are written as they are: for a value outside its documented range the
    /// line is one [`Reply::parse`] rejects. [`Reply::try_encode`] checks first.
    pub fn encode(&self) -> Vec<u8> {
        let text_line = |text: String| {
            let mut bytes = text.into_bytes();
            bytes.extend_from_slice(REPLY_TERMINATOR);
            bytes
        };
        match self {
            Reply::CommandNotFound => text_line(COMMAND_NOT_FOUND.to_string()),
            Reply::Error(text) => text_line(format!("{ERROR_REPLY_PREFIX}{text}")),
            _ => self.write().finish(REPLY_TERMINATOR),
        }
    }

    /// Like [`Reply::encode`], but only for a value that [`Reply::parse`] gives back
    /// exactly from the line.
    pub fn try_encode(&self) -> Result<Vec<u8>, EncodeError> {
        let line = self.encode();
        if Reply::parse(&line)? == *self {
            Ok(line)
        } else {
            Err(EncodeError::NotCanonical)
        }
    }

    fn letter(&self) -> u8 {
        match self {
            Reply::Versions { .. } => b'b',
            Reply::Ack(letter) => *letter,
            Reply::Speed { .. } => b'e',
            Reply::Position { .. } => b'h',
            Reply::MotionStatus { .. } => b'k',
            Reply::Proximity(_) => b'n',
            Reply::Ambient(_) => b'o',
            Reply::Adc(_) => b'i',
            Reply::Bus(_) => b'r',
            Reply::Camera(_) | Reply::Radio(_) | Reply::Turret { .. } => b't',
            Reply::CommandNotFound => b'C',
            Reply::Error(_) => b'z',
        }
    }

    /// Every letter reply (not the two error lines).
    fn write(&self) -> Writer {
        let line = Writer::new(self.letter());
        match self {
            Reply::Versions { bios, protocol } => line.field(bios).field(protocol),
            Reply::Ack(_) | Reply::CommandNotFound | Reply::Error(_) => line,
            Reply::Speed { left, right } | Reply::Position { left, right } => {
                line.field(left).field(right)
            }
            Reply::MotionStatus { left, right } => line.fields(
                [left, right]
                    .into_iter()
                    .flat_map(|axis| MOTION_STATUS_FIELDS.map(|f| axis.value(f))),
            ),
            Reply::Proximity(values) | Reply::Ambient(values) => line.fields(values),
            Reply::Adc(value) | Reply::Bus(value) => line.field(value),
            Reply::Camera(camera) => camera.write(line.field(CAMERA_TURRET_ID)),
            Reply::Radio(radio) => radio.write(line.field(RADIO_TURRET_ID)),
            Reply::Turret { id, text } => line.field(id).field(text),
        }
    }

    /// Parses one reply line (CR LF, LF or none at the end).
    pub fn parse(line: &[u8]) -> Result<Reply, ParseError> {
        let text = line::content(line)?;
        if text == COMMAND_NOT_FOUND {
            return Ok(Reply::CommandNotFound);
        }
        if let Some(message) = text.strip_prefix(ERROR_REPLY_PREFIX) {
            return Ok(Reply::Error(message.to_string()));
        }
        // No base command answers `u` (it is not a reply letter), so KiKS's bare form
        // of the acquisition reply can stand for nothing else.
        if text == crate::camera::BARE_ACQUISITION_REPLY {
            return Ok(Reply::Camera(CameraReply::AcquisitionPeriodSet));
        }
        let (letter, rest) = line::split_letter(text);
        let fields = || Fields::after(rest, 1, 1);
        let sensors = |what| -> Result<[u16; SENSOR_COUNT], ParseError> {
            let fields = fields()?;
            fields.count(SENSOR_COUNT, what)?;
            fields.array(0, SENSOR_RANGE, what)
        };
        Ok(match letter {
            b'b' => {
                let fields = fields()?;
                fields.count(2, "b (versions) reply")?;
                Reply::Versions {
                    bios: fields.version(0, "BIOS version")?,
                    protocol: fields.version(1, "protocol version")?,
                }
            }
            b'e' => {
                let [left, right] = fields()?.ints("e (speed) reply")?;
                Reply::Speed { left, right }
            }
            b'h' => {
                let [left, right] = fields()?.ints("h (position) reply")?;
                Reply::Position { left, right }
            }
            b'k' => {
                let fields = fields()?;
                let per_axis = MOTION_STATUS_FIELDS.len();
                fields.count(2 * per_axis, "k (motion status) reply")?;
                Reply::MotionStatus {
                    left: AxisStatus::parse(&fields, 0)?,
                    right: AxisStatus::parse(&fields, per_axis)?,
                }
            }
            b'n' => Reply::Proximity(sensors("proximity value")?),
            b'o' => Reply::Ambient(sensors("ambient light value")?),
            b'i' => Reply::Adc(fields()?.one(i32::MIN..=i32::MAX, "i (ADC) reply")?),
            b'r' => Reply::Bus(fields()?.one(i32::MIN..=i32::MAX, "r (bus) reply")?),
            b't' => parse_turret(rest)?,
            ack if ACK_LETTERS.contains(&ack) => {
                fields()?.count(0, "acknowledgement")?;
                Reply::Ack(ack)
            }
            other => return Err(ParseError::UnknownReply(other)),
        })
    }

    /// Whether this reply is the answer to `command` (same letter, and for turret
    /// commands the same turret and sub-command). Error replies answer nothing.
    pub fn answers(&self, command: &Command) -> bool {
        self.key().is_some_and(|key| key == expected_key(command))
    }

    fn key(&self) -> Option<Key> {
        match self {
            Reply::CommandNotFound | Reply::Error(_) => None,
            Reply::Ack(letter) if !ACK_LETTERS.contains(letter) => None,
            Reply::Camera(camera) => Some(Key::Camera(camera.letter())),
            Reply::Radio(radio) => Some(Key::Radio(radio.letter())),
            Reply::Turret { id, .. } => Some(Key::Turret(*id)),
            other => Some(Key::Letter(other.letter())),
        }
    }
}

/// The key of the reply a command expects.
fn expected_key(command: &Command) -> Key {
    match command {
        Command::Camera(camera) => Key::Camera(camera_reply_letter(*camera)),
        Command::Radio(radio) => Key::Radio(radio_reply_letter(radio)),
        Command::Turret { id, .. } => Key::Turret(*id),
        other => Key::Letter(other.reply_letter()),
    }
}

fn camera_reply_letter(command: CameraCommand) -> u8 {
    command.letter().to_ascii_lowercase()
}

fn radio_reply_letter(command: &RadioCommand) -> u8 {
    command.letter().to_ascii_lowercase()
}

fn parse_turret(rest: &str) -> Result<Reply, ParseError> {
    let turret = line::turret(rest)?;
    Ok(match turret.id {
        CAMERA_TURRET_ID => Reply::Camera(CameraReply::parse(&turret)?),
        RADIO_TURRET_ID => Reply::Radio(RadioReply::parse(&turret)?),
        id => Reply::Turret {
            id,
            text: turret.text.to_string(),
        },
    })
}
