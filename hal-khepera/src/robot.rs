//! The `Robot` trait over a Khepera II serial link.

use std::time::Duration;

use khepera_protocol::{CameraCommand, Command, RadioCommand, RadioReply, Reply};
use serde::{Deserialize, Serialize};
use tracker_core::radio::RADIO_PAYLOAD_LEN;
use tracker_core::robot::{EncoderCounts, RadioPacket, Robot, Scan, WheelCommand};

use crate::camera::{CameraRead, scan_from_reply};
use crate::error::KheperaError;
use crate::link::{Link, LinkConfig, LinkStats, describe};
use crate::transport::Transport;

/// Speed commands are clamped to the protocol crate's assumed firmware limit.
pub const MAX_SPEED_UNITS: i16 = khepera_protocol::command::SPEED_LIMIT as i16;

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct KheperaConfig {
    pub link: LinkConfig,
    pub camera_read: CameraRead,
    /// Radio ids of the teammates: `send_radio` sends one message to each.
    pub radio_destinations: Vec<u8>,
    /// K213 acquisition period id to set on connecting (`T,2,U,<id>`: 4 = 250 ms,
    /// 5 = 500 ms, 6 = 1 s, 7 = 5 s; 0-3 shorter, assumed); None leaves the turret's.
    pub acquisition_period_id: Option<u8>,
}

impl Default for KheperaConfig {
    fn default() -> Self {
        Self {
            link: LinkConfig::default(),
            camera_read: CameraRead::Full,
            radio_destinations: Vec::new(),
            acquisition_period_id: None,
        }
    }
}

/// Versions the robot reports, for the probe and the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Versions {
    pub bios: i32,
    pub protocol: i32,
}

pub struct KheperaRobot<T: Transport> {
    link: Link<T>,
    config: KheperaConfig,
    radio_messages_lost: u64,
    radio_sends_failed: u64,
}

impl<T: Transport> KheperaRobot<T> {
    /// Drains the boot banner, then checks that the robot answers.
    pub fn connect(transport: T, config: KheperaConfig) -> Result<Self, KheperaError> {
        if config.link.baud == 0 {
            return Err(KheperaError::InvalidArgument("baud rate 0".into()));
        }
        if let Some(bad) = config.radio_destinations.iter().find(|&&id| id == 0) {
            return Err(KheperaError::InvalidArgument(format!(
                "radio destination {bad}: 0 is the base station, not a robot"
            )));
        }
        let mut robot = Self {
            link: Link::new(transport, config.link),
            config,
            radio_messages_lost: 0,
            radio_sends_failed: 0,
        };
        let drained = robot
            .link
            .drain(Duration::from_millis(robot.config.link.boot_drain_ms))?;
        tracing::debug!(drained, "boot banner drained");
        let versions = robot.versions()?;
        tracing::info!(
            bios = versions.bios,
            protocol = versions.protocol,
            "robot answers"
        );
        if let Some(id) = robot.config.acquisition_period_id {
            let command = CameraCommand::AcquisitionPeriod { id };
            match robot.camera(command)? {
                khepera_protocol::CameraReply::AcquisitionPeriodSet => {}
                other => {
                    return Err(Self::unexpected(
                        &Command::Camera(command),
                        &Reply::Camera(other),
                    ));
                }
            }
        }
        Ok(robot)
    }

    pub fn config(&self) -> &KheperaConfig {
        &self.config
    }

    pub fn link_stats(&self) -> LinkStats {
        self.link.stats
    }

    /// Radio messages whose read failed on the serial line (each is logged).
    pub fn radio_messages_lost(&self) -> u64 {
        self.radio_messages_lost
    }

    /// Times the radio turret reported that its last send failed (after its own
    /// retransmissions): the teammate missed that frame.
    pub fn radio_sends_failed(&self) -> u64 {
        self.radio_sends_failed
    }

    fn unexpected(command: &Command, reply: &Reply) -> KheperaError {
        KheperaError::Unexpected {
            command: describe(command),
            reply: format!("{reply:?}"),
        }
    }

    pub fn versions(&mut self) -> Result<Versions, KheperaError> {
        let command = Command::Versions;
        match self.link.transact(&command)? {
            Reply::Versions { bios, protocol } => Ok(Versions { bios, protocol }),
            other => Err(Self::unexpected(&command, &other)),
        }
    }

    pub fn proximity(&mut self) -> Result<[u16; 8], KheperaError> {
        let command = Command::ReadProximity;
        match self.link.transact(&command)? {
            Reply::Proximity(values) => Ok(values),
            other => Err(Self::unexpected(&command, &other)),
        }
    }

    pub fn ambient(&mut self) -> Result<[u16; 8], KheperaError> {
        let command = Command::ReadAmbient;
        match self.link.transact(&command)? {
            Reply::Ambient(values) => Ok(values),
            other => Err(Self::unexpected(&command, &other)),
        }
    }

    pub fn measured_speeds(&mut self) -> Result<(i32, i32), KheperaError> {
        let command = Command::ReadSpeed;
        match self.link.transact(&command)? {
            Reply::Speed { left, right } => Ok((left, right)),
            other => Err(Self::unexpected(&command, &other)),
        }
    }

    /// The motion controller's status per wheel (K): on target, position mode, error.
    pub fn motion_status(
        &mut self,
    ) -> Result<(khepera_protocol::AxisStatus, khepera_protocol::AxisStatus), KheperaError> {
        let command = Command::MotionStatus;
        match self.link.transact(&command)? {
            Reply::MotionStatus { left, right } => Ok((left, right)),
            other => Err(Self::unexpected(&command, &other)),
        }
    }

    /// A camera sub-command's reply.
    pub fn camera(
        &mut self,
        camera: CameraCommand,
    ) -> Result<khepera_protocol::CameraReply, KheperaError> {
        let command = Command::Camera(camera);
        match self.link.transact(&command)? {
            Reply::Camera(reply) => Ok(reply),
            other => Err(Self::unexpected(&command, &other)),
        }
    }

    pub fn radio_status(&mut self) -> Result<khepera_protocol::RadioStatus, KheperaError> {
        let command = Command::Radio(RadioCommand::Status);
        match self.link.transact(&command)? {
            Reply::Radio(RadioReply::Status(status)) => Ok(status),
            other => Err(Self::unexpected(&command, &other)),
        }
    }

    /// Sets both position counters (usually to zero).
    pub fn set_counters(&mut self, left: i32, right: i32) -> Result<(), KheperaError> {
        self.ack(Command::SetPositionCounters { left, right })
    }

    fn ack(&mut self, command: Command) -> Result<(), KheperaError> {
        match self.link.transact(&command)? {
            Reply::Ack(_) => Ok(()),
            other => Err(Self::unexpected(&command, &other)),
        }
    }
}

impl<T: Transport> Robot for KheperaRobot<T> {
    type Error = KheperaError;

    fn read_encoders(&mut self) -> Result<EncoderCounts, KheperaError> {
        let command = Command::ReadPosition;
        match self.link.transact(&command)? {
            Reply::Position { left, right } => Ok(EncoderCounts { left, right }),
            other => Err(Self::unexpected(&command, &other)),
        }
    }

    fn read_scan(&mut self) -> Result<Scan, KheperaError> {
        let camera = self.config.camera_read.command();
        let reply = self.camera(camera)?;
        scan_from_reply(&reply)
            .ok_or_else(|| Self::unexpected(&Command::Camera(camera), &Reply::Camera(reply)))
    }

    fn set_wheel_speeds(&mut self, command: WheelCommand) -> Result<(), KheperaError> {
        let clamp = |units: i16| i32::from(units.clamp(-MAX_SPEED_UNITS, MAX_SPEED_UNITS));
        self.ack(Command::SetSpeed {
            left: clamp(command.left),
            right: clamp(command.right),
        })
    }

    fn send_radio(&mut self, payload: &[u8; RADIO_PAYLOAD_LEN]) -> Result<(), KheperaError> {
        for destination in self.config.radio_destinations.clone() {
            let command = Command::Radio(RadioCommand::Send {
                destination,
                data: payload.to_vec(),
            });
            match self.link.transact(&command)? {
                Reply::Radio(RadioReply::Sent) => {}
                other => return Err(Self::unexpected(&command, &other)),
            }
        }
        Ok(())
    }

    fn receive_radio(&mut self) -> Result<Option<RadioPacket>, KheperaError> {
        let status = self.radio_status()?;
        if status.last_send_failed {
            self.radio_sends_failed += 1;
            tracing::debug!("the radio turret reports a failed send");
        }
        if !status.message_waiting {
            return Ok(None);
        }
        let command = Command::Radio(RadioCommand::Read);
        // Reading empties the turret's buffer, so a retry would lose this message and
        // read the next one (or none) in its place: read once, and say so if it fails.
        let reply = match self.link.transact_once(&command) {
            Ok(reply) => reply,
            Err(error @ (KheperaError::Disconnected | KheperaError::Io(_))) => return Err(error),
            Err(error) => {
                tracing::warn!(%error, "a radio message was lost on the serial line");
                self.radio_messages_lost += 1;
                return Ok(None);
            }
        };
        match reply {
            // The assumed answer when nothing is waiting (status said otherwise, so the
            // message went between the two reads).
            Reply::Radio(RadioReply::Received { data, .. }) if data.is_empty() => Ok(None),
            Reply::Radio(RadioReply::Received { sender, data }) => {
                // Shorter messages are not ours; padded, they fail the frame's check sum
                // and are counted as rejected rather than lost without a word.
                let mut payload = [0u8; RADIO_PAYLOAD_LEN];
                let n = data.len().min(RADIO_PAYLOAD_LEN);
                payload[..n].copy_from_slice(&data[..n]);
                Ok(Some(RadioPacket {
                    from: sender,
                    payload,
                }))
            }
            other => Err(Self::unexpected(&command, &other)),
        }
    }
}

impl<T: Transport> Drop for KheperaRobot<T> {
    fn drop(&mut self) {
        // Whatever ended the program, the wheels must not keep turning.
        if let Err(error) = self.stop() {
            tracing::warn!(%error, "could not stop the wheels on shutdown");
        }
    }
}
