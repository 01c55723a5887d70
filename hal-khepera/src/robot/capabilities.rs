//! The tracker's capabilities over the serial link: the wheels (speeds, counters, a
//! stop), the camera (a scan in the configured read mode) and the radio turret.

use khepera_protocol::{CameraCommand, Command, RadioCommand, RadioReply, Reply};
use tracker_core::radio::RADIO_PAYLOAD_LEN;
use tracker_core::robot::{
    EncoderCounts, ErrorType, LinearCamera, RadioPacket, Scan, TeamRadio, WheelCommand, Wheels,
};
use tracker_core::time::Span;

use super::{KheperaRobot, MAX_SPEED_UNITS, RadioReads, Transport};
use crate::camera::{CameraRead, scan_from_reply, scan_from_window, window_start};
use crate::error::KheperaError;

impl<T: Transport> KheperaRobot<T> {
    /// `O`, then the `R` window around the pixel it names (see [`CameraRead::Brightest`]).
    fn read_brightest_window(&mut self) -> Result<Scan, KheperaError> {
        let brightest = self.camera(CameraCommand::BrightestPixel);
        self.scan_taken_at = self.link.last_answer_written_at();
        let brightest = match brightest? {
            khepera_protocol::CameraReply::BrightestPixel(index) => index,
            other => {
                return Err(Self::unexpected(
                    &Command::Camera(CameraCommand::BrightestPixel),
                    &Reply::Camera(other),
                ));
            }
        };
        let start = window_start(brightest);
        let window = CameraCommand::Window16 { start };
        match self.camera(window)? {
            khepera_protocol::CameraReply::Window16 { values } => {
                Ok(scan_from_window(start, &values))
            }
            other => Err(Self::unexpected(
                &Command::Camera(window),
                &Reply::Camera(other),
            )),
        }
    }
}

impl<T: Transport> ErrorType for KheperaRobot<T> {
    type Error = KheperaError;
}

impl<T: Transport> Wheels for KheperaRobot<T> {
    fn read_encoders(&mut self) -> Result<EncoderCounts, KheperaError> {
        let command = Command::ReadPosition;
        match self.transact(&command)? {
            Reply::Position { left, right } => {
                let counts = EncoderCounts {
                    left: left.wrapping_add(self.counter_offset.left),
                    right: right.wrapping_add(self.counter_offset.right),
                };
                self.last_counts = Some(counts);
                Ok(counts)
            }
            other => Err(Self::unexpected(&command, &other)),
        }
    }

    fn set_wheel_speeds(&mut self, command: WheelCommand) -> Result<(), KheperaError> {
        let clamp = |units: i16| i32::from(units.clamp(-MAX_SPEED_UNITS, MAX_SPEED_UNITS));
        let (left, right) = (clamp(command.left), clamp(command.right));
        if self.standing_wheels.is_some_and(|standing| {
            standing.left == left
                && standing.right == right
                && self.link.now() - standing.confirmed_at < self.config.wheels_refresh
        }) {
            self.wheel_commands_skipped += 1;
            return Ok(());
        }
        self.send_wheel_speeds(left, right)
    }

    /// Always sent, whatever the wheels are believed to do: a stop is a stop.
    fn stop(&mut self) -> Result<(), KheperaError> {
        self.send_wheel_speeds(0, 0)
    }
}

impl<T: Transport> LinearCamera for KheperaRobot<T> {
    /// The brightest-pixel read's image is its first command's (the index); the
    /// window read after it only shapes the peak.
    fn last_scan_age(&self) -> Option<Span> {
        self.scan_taken_at
            .map(|at| (self.link.now() - at).max(Span::ZERO))
    }

    fn read_scan(&mut self) -> Result<Scan, KheperaError> {
        if self.config.camera_read == CameraRead::Brightest {
            return self.read_brightest_window();
        }
        let camera = self.config.camera_read.command();
        let reply = self.camera(camera);
        self.scan_taken_at = self.link.last_answer_written_at();
        let reply = reply?;
        scan_from_reply(&reply)
            .ok_or_else(|| Self::unexpected(&Command::Camera(camera), &Reply::Camera(reply)))
    }
}

impl<T: Transport> TeamRadio for KheperaRobot<T> {
    fn send_radio(&mut self, payload: &[u8; RADIO_PAYLOAD_LEN]) -> Result<(), KheperaError> {
        // The send ends a cycle: the next one expects a frame from each teammate.
        self.radio_reads = RadioReads::Direct(self.config.radio_destinations.len().max(1));
        for destination in self.config.radio_destinations.clone() {
            let command = Command::Radio(RadioCommand::Send {
                destination,
                data: payload.to_vec(),
            });
            match self.transact_acting(&command)? {
                Some(Reply::Radio(RadioReply::Sent)) => {}
                Some(other) => return Err(Self::unexpected(&command, &other)),
                // A teammate would read a repeat as a duplicate; the next cycle's frame
                // is newer anyway.
                None => self.radio_sends_unconfirmed += 1,
            }
        }
        Ok(())
    }

    fn receive_radio(&mut self) -> Result<Option<RadioPacket>, KheperaError> {
        let asked = match self.radio_reads {
            RadioReads::Direct(_) => false,
            RadioReads::Drain => true,
            RadioReads::Ask => {
                // Asked once: a status lost on the line leaves the messages waiting for
                // the next cycle, which asks again, rather than retry it now.
                let command = Command::Radio(RadioCommand::Status);
                let status = match self.transact_once_on_the_line(&command)? {
                    Ok(Reply::Radio(RadioReply::Status(status))) => status,
                    Ok(other) => return Err(Self::unexpected(&command, &other)),
                    Err(KheperaError::RobotReset { .. }) => return Ok(None),
                    Err(error) => {
                        tracing::debug!(%error, "a radio status was lost on the serial line");
                        return Ok(None);
                    }
                };
                if status.last_send_failed {
                    self.radio_sends_failed += 1;
                    tracing::debug!("the radio turret reports a failed send");
                }
                if !status.message_waiting {
                    return Ok(None);
                }
                self.radio_reads = RadioReads::Drain;
                true
            }
        };
        let packet = self.read_team_message(asked)?;
        self.radio_reads = match (self.radio_reads, &packet) {
            // Found empty: a later call (a test's; a cycle stops here) asks first.
            (_, None) => RadioReads::Ask,
            (RadioReads::Direct(left), Some(_)) if left > 1 => RadioReads::Direct(left - 1),
            (RadioReads::Direct(_), Some(_)) => RadioReads::Ask,
            (reads, Some(_)) => reads,
        };
        Ok(packet)
    }
}

/// What one `T,4,R` found.
enum RadioRead {
    Empty,
    Frame(RadioPacket),
    /// A message shorter than the team's frame (KiKS's demos send text): not ours.
    Foreign {
        sender: u8,
        len: usize,
    },
}

impl<T: Transport> KheperaRobot<T> {
    /// The next message that may be a team frame: messages shorter than a frame are
    /// counted, the first warned about, and read past (a few per call at most).
    fn read_team_message(&mut self, asked: bool) -> Result<Option<RadioPacket>, KheperaError> {
        for _ in 0..=super::FOREIGN_READS_PER_CALL {
            match self.read_radio(asked)? {
                RadioRead::Empty => return Ok(None),
                RadioRead::Frame(packet) => return Ok(Some(packet)),
                RadioRead::Foreign { sender, len } => {
                    self.radio_foreign_messages += 1;
                    if self.radio_foreign_messages == 1 {
                        tracing::warn!(
                            sender,
                            len,
                            "a radio message of {len} bytes from {sender} is not a team frame ({RADIO_PAYLOAD_LEN} bytes): thrown away (later ones are counted, not warned about)"
                        );
                    } else {
                        tracing::debug!(sender, len, "a radio message that is not a team frame");
                    }
                }
            }
        }
        Ok(None)
    }

    /// One `T,4,R`. `asked`: the status said a message waits, so a failed read
    /// certainly lost one.
    fn read_radio(&mut self, asked: bool) -> Result<RadioRead, KheperaError> {
        let command = Command::Radio(RadioCommand::Read);
        // Reading empties the turret's buffer, so a retry would lose this message and
        // read the next one (or none) in its place: read once, and say so if it fails.
        let reply = match self.transact_once_on_the_line(&command)? {
            Ok(reply) => reply,
            // The reset emptied the turret's buffer: nothing to read.
            Err(KheperaError::RobotReset { .. }) => return Ok(RadioRead::Empty),
            Err(error) if asked => {
                tracing::warn!(%error, "a radio message was lost on the serial line");
                self.radio_messages_lost += 1;
                return Ok(RadioRead::Empty);
            }
            Err(error) => {
                tracing::debug!(%error, "a radio read failed on the serial line");
                self.radio_reads_failed += 1;
                return Ok(RadioRead::Empty);
            }
        };
        match reply {
            // The assumed answer when nothing is waiting (status said otherwise, so the
            // message went between the two reads).
            Reply::Radio(RadioReply::Received { data, .. }) if data.is_empty() => {
                Ok(RadioRead::Empty)
            }
            Reply::Radio(RadioReply::Received { sender, data }) => {
                // The reply keeps the sent length (KiKS's battle demo slices by it):
                // only a whole frame can be the team's.
                match <[u8; RADIO_PAYLOAD_LEN]>::try_from(data.as_slice()) {
                    Ok(payload) => Ok(RadioRead::Frame(RadioPacket {
                        from: sender,
                        payload,
                    })),
                    Err(_) => Ok(RadioRead::Foreign {
                        sender,
                        len: data.len(),
                    }),
                }
            }
            other => Err(Self::unexpected(&command, &other)),
        }
    }
}

/// The longest the stop a dropped robot sends may wait for its confirmation.
pub const FINAL_STOP_BUDGET: Span = Span::from_millis(1000);

impl<T: Transport> Drop for KheperaRobot<T> {
    fn drop(&mut self) {
        // Whatever ended the program, the wheels must not keep turning. A robot that
        // never gave one reply (nothing on the port, or another rate) gets the stop
        // without a wait for the confirmation it cannot give.
        if !self.stop_on_drop {
            return;
        }
        if self.link.stats.replies_received == 0 {
            let stop = Command::SetSpeed { left: 0, right: 0 }.encode();
            let _ = self.link.write_raw(&stop);
            return;
        }
        if let Err(error) = self.stop_within(FINAL_STOP_BUDGET) {
            tracing::warn!(%error, "could not stop the wheels on shutdown");
        }
    }
}
