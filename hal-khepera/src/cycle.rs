//! What one control cycle puts on the serial line: the commands the driver sends in a
//! cycle and their replies, at the link's rate. A control period shorter than this
//! cannot be kept, whatever the robot does.

use khepera_protocol::camera::{CameraCommand, CameraRead, CameraReply};
use khepera_protocol::{Command, RADIO_DATA_LEN, RadioCommand, RadioReply, Reply};
use tracker_core::time::Span;

use crate::robot::{KheperaConfig, MAX_SPEED_UNITS};

/// One cycle's traffic: characters both ways, and their time on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CycleOnTheWire {
    pub chars: usize,
    pub time: Span,
}

/// A command and a reply of the longest likely length: counters of seven digits and a
/// sign, grey levels of three digits, full radio messages.
fn exchange(command: &Command, reply: &Reply) -> usize {
    command.encode().len() + reply.encode().len()
}

impl KheperaConfig {
    /// One cycle at this configuration's rate and camera read, reading `radio_reads`
    /// messages and sending one to each teammate: the encoder read, the camera read,
    /// the radio reads, the wheel command and the sends. Each character is 11 bits on
    /// the wire (8 data bits, 2 stop bits and the start bit). The robot's own time to
    /// answer comes on top.
    pub fn cycle_on_the_wire(&self, radio_reads: usize) -> CycleOnTheWire {
        let counter = -9_999_999;
        let fast = i32::from(-MAX_SPEED_UNITS);
        let grey = [255u8; 64];
        let mut chars = exchange(
            &Command::ReadPosition,
            &Reply::Position {
                left: counter,
                right: counter,
            },
        );
        let camera = |command: CameraCommand, reply: CameraReply| {
            exchange(&Command::Camera(command), &Reply::Camera(reply))
        };
        let mut half = [0u8; 32];
        half.copy_from_slice(&grey[..32]);
        let mut quarter = [0u8; 16];
        quarter.copy_from_slice(&grey[..16]);
        chars += match self.camera_read {
            CameraRead::Full => camera(CameraCommand::FullImage, CameraReply::FullImage(grey)),
            CameraRead::FourBit => camera(CameraCommand::Image4Bit, CameraReply::Image4Bit(half)),
            CameraRead::Subsampled2 => {
                camera(CameraCommand::Subsampled2, CameraReply::Subsampled2(half))
            }
            CameraRead::Subsampled4 => camera(
                CameraCommand::Subsampled4,
                CameraReply::Subsampled4(quarter),
            ),
            CameraRead::Brightest => {
                camera(
                    CameraCommand::BrightestPixel,
                    CameraReply::BrightestPixel(63),
                ) + camera(
                    CameraCommand::Window16 { start: 48 },
                    CameraReply::Window16 { values: quarter },
                )
            }
        };
        let message = vec![255u8; RADIO_DATA_LEN];
        chars += radio_reads
            * exchange(
                &Command::Radio(RadioCommand::Read),
                &Reply::Radio(RadioReply::Received {
                    sender: 255,
                    data: message.clone(),
                }),
            );
        chars += exchange(
            &Command::SetSpeed {
                left: fast,
                right: fast,
            },
            &Reply::Ack(b'd'),
        );
        chars += self.radio_destinations.len()
            * exchange(
                &Command::Radio(RadioCommand::Send {
                    destination: 255,
                    data: message,
                }),
                &Reply::Radio(RadioReply::Sent),
            );
        CycleOnTheWire {
            chars,
            time: self.link.wire_time(chars),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::LinkConfig;

    fn pair(camera_read: CameraRead, baud: u32) -> CycleOnTheWire {
        KheperaConfig {
            link: LinkConfig {
                baud,
                ..LinkConfig::default()
            },
            camera_read,
            radio_destinations: vec![2],
            ..KheperaConfig::default()
        }
        .cycle_on_the_wire(1)
    }

    #[test]
    fn a_pair_s_cycle_is_what_the_shipped_periods_allow() {
        // The shipped pair files: four-bit images at 38400 baud, a 0.125 s period.
        let four_bit = pair(CameraRead::FourBit, 38_400);
        assert!(
            (Span::from_millis(80)..Span::from_millis(125)).contains(&four_bit.time),
            "{four_bit:?}"
        );
        // The same at 9600 baud needs about 0.4 s; full images about 0.5 s.
        let slow = pair(CameraRead::FourBit, 9600);
        assert!(
            (Span::from_millis(350)..Span::from_millis(450)).contains(&slow.time),
            "{slow:?}"
        );
        let full = pair(CameraRead::Full, 9600);
        assert!(
            (Span::from_millis(450)..Span::from_millis(600)).contains(&full.time),
            "{full:?}"
        );
        // Fewer pixels, fewer characters.
        let sub4 = pair(CameraRead::Subsampled4, 9600);
        assert!(sub4.chars < slow.chars && slow.chars < full.chars);
        assert_eq!(
            four_bit.chars, slow.chars,
            "the rate changes the time, not the count"
        );
    }

    #[test]
    fn each_teammate_adds_a_read_and_a_send() {
        let config = KheperaConfig {
            radio_destinations: vec![2, 3],
            ..KheperaConfig::default()
        };
        let two = config.cycle_on_the_wire(2);
        let one = KheperaConfig {
            radio_destinations: vec![2],
            ..KheperaConfig::default()
        }
        .cycle_on_the_wire(1);
        let read = "T,4,R\n".len()
            + Reply::Radio(RadioReply::Received {
                sender: 255,
                data: vec![255; RADIO_DATA_LEN],
            })
            .encode()
            .len();
        assert!(two.chars > one.chars + read, "{two:?} {one:?}");
    }
}
