//! A fake robot's variants: the ways a real Khepera II may answer where the public
//! sources are thin or disagree, so that the driver can be tested against each of
//! them. All are off by default; the emulator's robots have none. A [`Session`]
//! built with [`Session::with_quirks`] applies them on its way out.
//!
//! [`Session`]: crate::Session
//! [`Session::with_quirks`]: crate::Session::with_quirks

use std::collections::VecDeque;

use khepera_protocol::boot::{FOUR_LINE_BANNER_LINES, encode_lines};
use khepera_protocol::camera::BARE_ACQUISITION_REPLY;
use khepera_protocol::{
    CameraCommand, CameraReply, Command, PROTOCOL_ERROR_TEXT, RADIO_DATA_LEN, RadioCommand,
    RadioReply, Reply,
};

use crate::firmware::banner;

/// How the robot answers `T,2,U,<id>`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AcquisitionReply {
    /// `t,2,u`, as NIC expects.
    #[default]
    Turret,
    /// A bare `u`, as KiKS answers.
    Bare,
    /// `z,Protocol error`: a turret that does not take the id.
    ProtocolError,
    /// `Command not found`: a turret without the command.
    CommandNotFound,
}

/// What ends every line the robot sends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LineEnd {
    /// CR LF, as NIC and Player read it.
    #[default]
    CrLf,
    /// LF alone.
    Lf,
}

/// The boot banner's shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Banner {
    /// The FAQ's two lines ([`khepera_protocol::boot::BANNER_LINES`]).
    #[default]
    TwoLines,
    /// The FAQ's first line split in three ([`FOUR_LINE_BANNER_LINES`]).
    FourLines,
}

/// One fake robot's variants (see the module's docs).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Quirks {
    pub acquisition_reply: AcquisitionReply,
    pub line_end: LineEnd,
    pub banner: Banner,
    /// `T,4,R` reports every message as 16 bytes, padded with zeros (the emulator's
    /// behaviour before it kept the sent length).
    pub radio_read_padded: bool,
    /// `K` never reports a wheel on target, even once it is there.
    pub never_on_target: bool,
    /// Messages (sender, data of 0 to 16 bytes) waiting in the radio turret before
    /// any from the world: `T,4,F` says one waits and `T,4,R` reads them in order.
    pub waiting_messages: VecDeque<(u8, Vec<u8>)>,
}

impl Quirks {
    /// What the robot answers in the firmware's place, if a quirk decides it.
    pub(crate) fn answer_instead(&mut self, command: &Command) -> Option<Reply> {
        match command {
            Command::Camera(CameraCommand::AcquisitionPeriod { .. }) => {
                match self.acquisition_reply {
                    AcquisitionReply::ProtocolError => {
                        Some(Reply::Error(PROTOCOL_ERROR_TEXT.to_string()))
                    }
                    AcquisitionReply::CommandNotFound => Some(Reply::CommandNotFound),
                    AcquisitionReply::Turret | AcquisitionReply::Bare => None,
                }
            }
            Command::Radio(RadioCommand::Read) => {
                let (sender, data) = self.waiting_messages.pop_front()?;
                Some(Reply::Radio(RadioReply::Received { sender, data }))
            }
            _ => None,
        }
    }

    /// The reply as this robot gives it.
    pub(crate) fn adjust(&self, reply: Reply) -> Reply {
        match reply {
            Reply::MotionStatus {
                mut left,
                mut right,
            } if self.never_on_target => {
                left.on_target = false;
                right.on_target = false;
                Reply::MotionStatus { left, right }
            }
            Reply::Radio(RadioReply::Status(mut status)) => {
                status.message_waiting |= !self.waiting_messages.is_empty();
                Reply::Radio(RadioReply::Status(status))
            }
            Reply::Radio(RadioReply::Received { sender, mut data })
                if self.radio_read_padded && !data.is_empty() =>
            {
                data.resize(RADIO_DATA_LEN, 0);
                Reply::Radio(RadioReply::Received { sender, data })
            }
            other => other,
        }
    }

    /// The bytes of `reply`, line end included.
    pub(crate) fn encode(&self, reply: &Reply) -> Vec<u8> {
        let bare = self.acquisition_reply == AcquisitionReply::Bare
            && *reply == Reply::Camera(CameraReply::AcquisitionPeriodSet);
        if bare {
            let mut bytes = BARE_ACQUISITION_REPLY.as_bytes().to_vec();
            bytes.extend_from_slice(b"\r\n");
            return self.line_ends(bytes);
        }
        self.line_ends(reply.encode())
    }

    /// Text the robot prints (a banner, a text command's lines) as this robot prints
    /// it: its banner in its own shape, its own line ends.
    pub(crate) fn text(&self, bytes: Vec<u8>) -> Vec<u8> {
        let bytes = if self.banner == Banner::FourLines && bytes == banner() {
            encode_lines(&FOUR_LINE_BANNER_LINES)
        } else {
            bytes
        };
        self.line_ends(bytes)
    }

    /// Every CR LF made this robot's line end.
    pub(crate) fn line_ends(&self, bytes: Vec<u8>) -> Vec<u8> {
        match self.line_end {
            LineEnd::CrLf => bytes,
            LineEnd::Lf => {
                let mut out = Vec::with_capacity(bytes.len());
                let mut iter = bytes.iter().copied().peekable();
                while let Some(byte) = iter.next() {
                    if byte == b'\r' && iter.peek() == Some(&b'\n') {
                        continue;
                    }
                    out.push(byte);
                }
                out
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use khepera_protocol::AxisStatus;

    #[test]
    fn no_quirk_changes_nothing() {
        let quirks = Quirks::default();
        let set = Reply::Camera(CameraReply::AcquisitionPeriodSet);
        assert_eq!(quirks.encode(&set), b"t,2,u\r\n");
        assert_eq!(quirks.text(banner()), banner());
        let received = Reply::Radio(RadioReply::Received {
            sender: 3,
            data: vec![1, 2],
        });
        assert_eq!(quirks.adjust(received.clone()), received);
    }

    #[test]
    fn each_quirk_shapes_its_reply() {
        let lf = Quirks {
            line_end: LineEnd::Lf,
            ..Quirks::default()
        };
        assert_eq!(lf.encode(&Reply::Ack(b'd')), b"d\n");
        assert_eq!(lf.line_ends(b"a\r\nb\rc\r\n".to_vec()), b"a\nb\rc\n");
        let bare = Quirks {
            acquisition_reply: AcquisitionReply::Bare,
            ..Quirks::default()
        };
        let set = Reply::Camera(CameraReply::AcquisitionPeriodSet);
        assert_eq!(bare.encode(&set), b"u\r\n");
        let four = Quirks {
            banner: Banner::FourLines,
            ..Quirks::default()
        };
        let text = String::from_utf8(four.text(banner())).expect("text");
        assert_eq!(text.lines().count(), 4);
        let moving = AxisStatus {
            on_target: true,
            position_mode: true,
            error: 0,
        };
        let stuck = Quirks {
            never_on_target: true,
            ..Quirks::default()
        };
        let Reply::MotionStatus { left, right } = stuck.adjust(Reply::MotionStatus {
            left: moving,
            right: moving,
        }) else {
            panic!("a motion status stays one");
        };
        assert!(!left.on_target && !right.on_target && left.position_mode);
        let padded = Quirks {
            radio_read_padded: true,
            ..Quirks::default()
        };
        let Reply::Radio(RadioReply::Received { data, .. }) =
            padded.adjust(Reply::Radio(RadioReply::Received {
                sender: 3,
                data: vec![1, 2],
            }))
        else {
            panic!("a received message stays one");
        };
        assert_eq!(data.len(), RADIO_DATA_LEN);
    }

    #[test]
    fn waiting_messages_are_read_in_order_and_flagged() {
        let mut quirks = Quirks {
            waiting_messages: VecDeque::from([(3, vec![72, 105]), (2, vec![1; 16])]),
            ..Quirks::default()
        };
        let status = Reply::Radio(RadioReply::Status(Default::default()));
        let Reply::Radio(RadioReply::Status(status)) = quirks.adjust(status) else {
            panic!("a status stays one");
        };
        assert!(status.message_waiting);
        let read = Command::Radio(RadioCommand::Read);
        let first = quirks.answer_instead(&read);
        assert_eq!(
            first,
            Some(Reply::Radio(RadioReply::Received {
                sender: 3,
                data: vec![72, 105]
            }))
        );
        assert!(quirks.answer_instead(&read).is_some());
        assert_eq!(quirks.answer_instead(&read), None);
    }
}
