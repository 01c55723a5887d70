//! The Khepera II serial protocol, the K213 linear camera turret and the radio turret,
//! as a pure codec: typed commands and replies, and the exact bytes of each.
//!
//! No I/O, no threads, no clock. The driver (`hal-khepera`) encodes [`Command`]s and
//! parses [`Reply`]s; the emulator does the opposite. For every valid value
//! `Command::parse(&c.encode()) == Ok(c)` and `Reply::parse(&r.encode()) == Ok(r)`;
//! [`Command::try_encode`] and [`Reply::try_encode`] check that a value is valid.
//! Parsing never panics, whatever the bytes, and never clamps: a value outside its
//! documented range is a [`ParseError`].
//!
//! Syntax: a command is one uppercase letter then optional comma-separated signed
//! decimal integers, no spaces, ended by one [`TERMINATOR`]; a reply is the same letter
//! in lower case then optional comma-separated fields, ended by [`REPLY_TERMINATOR`].
//! Turret commands `T,<id>,<text>` are answered by `t,<id>,<text>`.
//!
//! Every fact is in the project's protocol note, `docs/protocol.md`, with its sources
//! and a tag (sure, one source, assumed). Facts tagged **assumed** or resting on one
//! source are named constants whose docs say so, so they can be corrected against a
//! real robot: among them [`ERROR_REPLY_PREFIX`], [`PROTOCOL_ERROR_TEXT`],
//! [`ABSENT_TURRET_TEXT`], [`command::SPEED_LIMIT`], [`command::POSITION_TARGET_RANGE`],
//! [`reply::MOTION_STATUS_FIELDS`], [`camera::WINDOW8_START`],
//! [`camera::WINDOW16_START`], [`camera::SHORT_ACQUISITION_PERIODS_MS`],
//! [`camera::SUBSAMPLE_LAYOUT`], [`camera::FOUR_BIT_SCALE`], [`radio::RECEIVED_LAYOUT`]
//! and [`boot::BANNER_LINES`]. The exchanges public sources show are a test corpus in
//! `tests/transcripts/`, in the [`transcript`] format.

pub mod baud;
pub mod boot;
pub mod camera;
pub mod command;
pub mod error;
mod line;
pub mod radio;
pub mod reply;
pub mod transcript;
mod version;

#[cfg(test)]
mod command_tests;
#[cfg(test)]
mod proptests;
#[cfg(test)]
mod reply_tests;

pub use baud::{BAUD_RATES, BaudError, parse_baud};
pub use boot::TextCommand;
pub use camera::{CameraCommand, CameraReply, unpack_4bit};
pub use command::{Command, LedAction};
pub use error::{EncodeError, ParseError};
pub use radio::{RadioCommand, RadioReply, RadioStatus};
pub use reply::{AxisStatus, Reply, Version};

/// Bits on the wire per character: a start bit, 8 data bits and 2 stop bits (8N2).
pub const BITS_PER_CHAR: u32 = 11;

/// Ends every command the driver sends: exactly one per command, LF as every public
/// client sends (the FAQ types CR; the robot takes both). The parser also accepts CR,
/// CR LF or nothing.
pub const TERMINATOR: u8 = b'\n';

/// Ends every reply the robot sends.
pub const REPLY_TERMINATOR: &[u8] = b"\r\n";

/// The longest line, terminator included, that is encoded or accepted. A full K213
/// image reply is about 260 characters; the robot's own buffers are 512 bytes or more.
pub const MAX_LINE_LEN: usize = 1024;

/// The longest line without its terminator that is accepted: room is kept for a
/// CR LF, so every value that parses encodes within [`MAX_LINE_LEN`].
pub const MAX_CONTENT_LEN: usize = MAX_LINE_LEN - REPLY_TERMINATOR.len();

/// Turret id of the K213 linear vision turret.
pub const CAMERA_TURRET_ID: u8 = 2;

/// Turret id of the radio turret.
pub const RADIO_TURRET_ID: u8 = 4;

/// Pixels in one K213 scan, pixel 0 at the left of the view.
pub const SCAN_PIXELS: usize = 64;

/// Most data bytes one radio message carries.
pub const RADIO_DATA_LEN: usize = 16;

/// The whole reply line to an unknown command (one source): it has no reply letter.
pub const COMMAND_NOT_FOUND: &str = "Command not found";

/// Assumed: a line starting with this is an error reply to a command with wrong
/// arguments (e.g. `z,Protocol error`), whatever follows.
pub const ERROR_REPLY_PREFIX: &str = "z,";

/// Assumed (one source, KiKS, a simulator): the text after [`ERROR_REPLY_PREFIX`] for
/// wrong arguments and for a turret sub-command the turret does not have.
pub const PROTOCOL_ERROR_TEXT: &str = "Protocol error";

/// Assumed (one source, KiKS): the text after [`ERROR_REPLY_PREFIX`] for a command to
/// a turret that is not fitted.
pub const ABSENT_TURRET_TEXT: &str = "Turret order not supported";
