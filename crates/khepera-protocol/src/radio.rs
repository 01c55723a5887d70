//! The radio turret (turret id [`RADIO_TURRET_ID`](crate::RADIO_TURRET_ID)): send, status and receive.
//!
//! A command is `T,4,<sub-command>` and its reply `t,4,<sub-reply>`. One message
//! carries at most [`RADIO_DATA_LEN`] data bytes; the base station is id 0.

use std::ops::RangeInclusive;

use crate::line::{TurretLine, Writer};
use crate::version::Version;
use crate::{ParseError, RADIO_DATA_LEN};

/// The bits of the `f` status value that have a meaning (kMatlab reads bits 1 to 3,
/// counted from 1, with `bitget`). Other bits are ignored, as kMatlab ignores them.
pub const RADIO_STATUS_MASK: u8 = 0b111;

/// Where each value sits among the fields of a `t,4,r,...` reply (counted from the
/// first field after `r`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReceivedLayout {
    /// The sender's radio id.
    pub sender: usize,
    /// How many of the data bytes are the message.
    pub length: usize,
    /// The first of [`RADIO_DATA_LEN`] consecutive data bytes.
    pub data: usize,
}

/// One source (KiKS's `demos/battle.m`, for simulated and real robots):
/// `t,4,r,<sender>,<length>,<b1>,...,<b16>`, the data sliced by the length.
pub const RECEIVED_LAYOUT: ReceivedLayout = ReceivedLayout {
    sender: 0,
    length: 1,
    data: 2,
};

/// Fields after `r` in a `t,4,r,...` reply: sender, length and the data bytes.
pub const RECEIVED_FIELDS: usize = 2 + RADIO_DATA_LEN;

/// Fields after `S` in a `T,4,S,...` command: destination, length and the data bytes.
pub const SEND_FIELDS: usize = 2 + RADIO_DATA_LEN;

const BYTE: RangeInclusive<u8> = 0..=u8::MAX;
// usize, as a length; i32 always converts.
const SEND_LEN: RangeInclusive<usize> = 0..=RADIO_DATA_LEN;
const RECEIVED_LEN: RangeInclusive<usize> = 0..=RADIO_DATA_LEN;

/// A radio turret sub-command, sent as `T,4,<letter>[,<args>]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RadioCommand {
    /// `S,<destination>,<len>,<b1>,...,<b16>`: send `data` (0 to 16 bytes) to radio id
    /// `destination` (0 is the base station). Always 16 byte fields, padded with 0.
    Send { destination: u8, data: Vec<u8> },
    /// `F`: read the status bits.
    Status,
    /// `R`: read the reception buffer.
    Read,
    /// `B`: the turret's version.
    Version,
}

impl RadioCommand {
    /// The sub-command letter, upper case.
    pub fn letter(&self) -> u8 {
        match self {
            RadioCommand::Send { .. } => b'S',
            RadioCommand::Status => b'F',
            RadioCommand::Read => b'R',
            RadioCommand::Version => b'B',
        }
    }

    /// Appends `,<letter>[,<args>]` to a `T,4` line.
    pub(crate) fn write(&self, line: Writer) -> Writer {
        let line = line.field(char::from(self.letter()));
        match self {
            RadioCommand::Send { destination, data } => line
                .field(destination)
                .field(data.len())
                .fields(padded(data)),
            RadioCommand::Status | RadioCommand::Read | RadioCommand::Version => line,
        }
    }

    /// Parses the text after `T,4,`.
    pub(crate) fn parse(turret: &TurretLine<'_>) -> Result<Self, ParseError> {
        let fields = || turret.sub_fields();
        match turret.sub_letter() {
            Some(b'S') => {
                let fields = fields()?;
                fields.count(SEND_FIELDS, "radio S")?;
                let destination = fields.get(0, BYTE, "radio destination")?;
                let len = fields.get(1, SEND_LEN, "radio send length")?;
                // The padding bytes are checked but not kept.
                let bytes: [u8; RADIO_DATA_LEN] = fields.array(2, BYTE, "radio data byte")?;
                let data = bytes.iter().copied().take(len).collect();
                Ok(RadioCommand::Send { destination, data })
            }
            Some(b'F') => fields()?.count(0, "radio F").map(|()| RadioCommand::Status),
            Some(b'R') => fields()?.count(0, "radio R").map(|()| RadioCommand::Read),
            Some(b'B') => fields()?
                .count(0, "radio B")
                .map(|()| RadioCommand::Version),
            _ => Err(turret.unknown()),
        }
    }
}

/// The data bytes, then zeros up to [`RADIO_DATA_LEN`] fields.
fn padded(data: &[u8]) -> impl Iterator<Item = u8> + '_ {
    let fields = data.len().max(RADIO_DATA_LEN);
    data.iter()
        .copied()
        .chain(std::iter::repeat(0))
        .take(fields)
}

/// The radio turret's status bits, from `t,4,f,<bits>`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RadioStatus {
    /// Bit 0: the turret can take a message to send.
    pub ready_to_send: bool,
    /// Bit 1: a received message waits to be read with `R`.
    pub message_waiting: bool,
    /// Bit 2: the last message sent was not acknowledged.
    pub last_send_failed: bool,
}

impl RadioStatus {
    /// Bit 0, [`RadioStatus::ready_to_send`].
    pub const READY_TO_SEND: u8 = 1 << 0;
    /// Bit 1, [`RadioStatus::message_waiting`].
    pub const MESSAGE_WAITING: u8 = 1 << 1;
    /// Bit 2, [`RadioStatus::last_send_failed`].
    pub const LAST_SEND_FAILED: u8 = 1 << 2;

    /// The status these bits say; bits outside [`RADIO_STATUS_MASK`] are ignored.
    pub fn from_bits(bits: u8) -> Self {
        RadioStatus {
            ready_to_send: bits & Self::READY_TO_SEND != 0,
            message_waiting: bits & Self::MESSAGE_WAITING != 0,
            last_send_failed: bits & Self::LAST_SEND_FAILED != 0,
        }
    }

    /// The bit field as sent.
    pub fn bits(self) -> u8 {
        let bit = |set: bool, mask: u8| if set { mask } else { 0 };
        bit(self.ready_to_send, Self::READY_TO_SEND)
            | bit(self.message_waiting, Self::MESSAGE_WAITING)
            | bit(self.last_send_failed, Self::LAST_SEND_FAILED)
    }
}

/// A radio turret reply, received as `t,4,<letter>[,<values>]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RadioReply {
    /// `s`: the message was taken for sending.
    Sent,
    /// `f,<bits>`.
    Status(RadioStatus),
    /// `r,<sender>,<length>,<b1>,...,<b16>` (see [`RECEIVED_LAYOUT`]): the first
    /// `length` (0 to 16) data bytes are the message; the rest are padding, sent as 0.
    Received { sender: u8, data: Vec<u8> },
    /// `b,<version>,<revision>` (`b,1,0` in KiKS).
    Version { version: Version, revision: Version },
}

impl RadioReply {
    /// The sub-reply letter, lower case.
    pub fn letter(&self) -> u8 {
        match self {
            RadioReply::Sent => b's',
            RadioReply::Status(_) => b'f',
            RadioReply::Received { .. } => b'r',
            RadioReply::Version { .. } => b'b',
        }
    }

    /// Appends `,<letter>[,<values>]` to a `t,4` line.
    pub(crate) fn write(&self, line: Writer) -> Writer {
        let line = line.field(char::from(self.letter()));
        match self {
            RadioReply::Sent => line,
            RadioReply::Status(status) => line.field(status.bits()),
            RadioReply::Received { sender, data } => line.fields(received_fields(*sender, data)),
            RadioReply::Version { version, revision } => line.field(version).field(revision),
        }
    }

    /// Parses the text after `t,4,`.
    pub(crate) fn parse(turret: &TurretLine<'_>) -> Result<Self, ParseError> {
        let fields = || turret.sub_fields();
        match turret.sub_letter() {
            Some(b's') => fields()?
                .count(0, "radio s reply")
                .map(|()| RadioReply::Sent),
            Some(b'f') => {
                let bits = fields()?.one(BYTE, "radio status bits")?;
                Ok(RadioReply::Status(RadioStatus::from_bits(bits)))
            }
            Some(b'r') => {
                let fields = fields()?;
                fields.count(RECEIVED_FIELDS, "radio r reply")?;
                let layout = RECEIVED_LAYOUT;
                let sender = fields.get(layout.sender, BYTE, "radio sender")?;
                let len = fields.get(layout.length, RECEIVED_LEN, "radio received length")?;
                let bytes: [u8; RADIO_DATA_LEN] =
                    fields.array(layout.data, BYTE, "radio data byte")?;
                let data = bytes.iter().copied().take(len).collect();
                Ok(RadioReply::Received { sender, data })
            }
            Some(b'b') => {
                let fields = fields()?;
                fields.count(2, "radio b reply")?;
                Ok(RadioReply::Version {
                    version: fields.version(0, "radio turret version")?,
                    revision: fields.version(1, "radio turret revision")?,
                })
            }
            _ => Err(turret.unknown()),
        }
    }
}

/// The fields of a `r` reply in [`RECEIVED_LAYOUT`] order, data padded with 0.
fn received_fields(sender: u8, data: &[u8]) -> [usize; RECEIVED_FIELDS] {
    let mut fields = [0; RECEIVED_FIELDS];
    let mut put = |index: usize, value: usize| {
        if let Some(slot) = fields.get_mut(index) {
            *slot = value;
        }
    };
    put(RECEIVED_LAYOUT.sender, usize::from(sender));
    put(RECEIVED_LAYOUT.length, data.len());
    for (k, &byte) in data.iter().enumerate() {
        put(RECEIVED_LAYOUT.data + k, usize::from(byte));
    }
    fields
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_bits_round_trip_and_ignore_unknown_bits() {
        for bits in 0..=RADIO_STATUS_MASK {
            assert_eq!(RadioStatus::from_bits(bits).bits(), bits);
        }
        let waiting = RadioStatus::from_bits(0b010);
        assert_eq!(
            waiting,
            RadioStatus {
                ready_to_send: false,
                message_waiting: true,
                last_send_failed: false
            }
        );
        // Undefined bits are ignored, as kMatlab's bitget reads of bits 1 to 3 do.
        assert_eq!(RadioStatus::from_bits(0b1111_1010), waiting);
    }

    #[test]
    fn received_layout_covers_every_field_once() {
        let mut used = [false; RECEIVED_FIELDS];
        let layout = RECEIVED_LAYOUT;
        let indices = [layout.sender, layout.length]
            .into_iter()
            .chain(layout.data..layout.data + RADIO_DATA_LEN);
        for i in indices {
            assert!(!used[i], "field {i} used twice");
            used[i] = true;
        }
        assert!(used.iter().all(|&u| u));
    }
}
