//! The `Robot` trait over a Khepera II serial link.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use tracker_core::time::{ReadClock, Span, Time};

use crate::transport::HostClock;

use khepera_protocol::boot::is_banner_start;
use khepera_protocol::{
    CameraCommand, Command, RadioCommand, RadioReply, Reply, TextCommand, Version,
};
use serde::{Deserialize, Serialize};
use tracker_core::robot::{EncoderCounts, Error as _, ErrorKind, TeamRadio, Wheels};

use crate::camera::CameraRead;
use crate::error::KheperaError;
use crate::link::{Link, LinkConfig, LinkStats, describe};
use crate::transport::Transport;

mod capabilities;
mod moves;

pub use moves::{ON_TARGET_POLL, ON_TARGET_SETTLE, ON_TARGET_TOLERANCE_PULSES, STOPPED_PULSES};

pub use capabilities::FINAL_STOP_BUDGET;

/// Speed commands are clamped to the protocol crate's assumed firmware limit.
pub const MAX_SPEED_UNITS: i16 = khepera_protocol::command::SPEED_LIMIT as i16;

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct KheperaConfig {
    pub link: LinkConfig,
    pub camera_read: CameraRead,
    /// Radio ids of the teammates: `send_radio` sends one message to each.
    pub radio_destinations: Vec<u8>,
    /// K213 acquisition period id to set on connecting (`T,2,U,<id>`: 1 = 50 ms,
    /// 4 = 250 ms, 5 = 500 ms, 6 = 1 s, 7 = 5 s; docs/protocol.md); None leaves the
    /// turret's own.
    pub acquisition_period_id: Option<u8>,
    /// A wheel command equal to the one the robot confirmed less than this long ago
    /// is not sent again: the firmware keeps a speed until told otherwise, and on a
    /// faulty line every transaction is another chance of a stall. Zero sends every
    /// command. Keep it below the supervisor's watchdog, whose stop the loop does not
    /// see: a command older than the watchdog is always sent.
    pub wheels_refresh: Span,
}

/// Short asks for the versions before the long wait for a stalled robot, on
/// connecting: each costs a reply's time-out (a quarter second at 9600 baud).
const FIRST_CONTACT_ATTEMPTS: u32 = 4;

/// How long an unchanged wheel command stands unsent unless configured.
pub const DEFAULT_WHEELS_REFRESH: Span = Span::from_secs(1);

impl Default for KheperaConfig {
    fn default() -> Self {
        Self {
            link: LinkConfig::default(),
            camera_read: CameraRead::Full,
            radio_destinations: Vec::new(),
            acquisition_period_id: None,
            wheels_refresh: DEFAULT_WHEELS_REFRESH,
        }
    }
}

/// A wheel command the robot confirmed with its `d`, and when the `d` came.
#[derive(Debug, Clone, Copy)]
struct StandingWheels {
    left: i32,
    right: i32,
    /// On the link's clock.
    confirmed_at: Time,
}

/// Versions the robot reports, for the probe and the log: `b,5.02,5.01`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Versions {
    pub bios: Version,
    pub protocol: Version,
}

/// Most messages that are not the team's (shorter than a frame) one radio read
/// throws away before it gives up for this call.
const FOREIGN_READS_PER_CALL: usize = 4;

/// How a cycle reads the radio turret: a cycle's radio reads come before its send,
/// which starts the next plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum RadioReads {
    /// Read this many more without asking: a teammate sends one frame a cycle, and an
    /// empty buffer answers zeros (KiKS), so asking the status first would cost a
    /// second transaction per message.
    Direct(usize),
    /// The expected frames are in: ask the status, which is shorter than an empty
    /// read's 18 zeros, and carries the "last send failed" bit.
    Ask,
    /// The status said more wait (a backlog after a stall): read until empty.
    Drain,
}

/// Longest wait for the banner after `restart`.
const RESTART_WAIT: Span = Span::from_secs(3);

pub struct KheperaRobot<T: Transport> {
    link: Link<T>,
    config: KheperaConfig,
    radio_messages_lost: u64,
    radio_reads_failed: u64,
    radio_sends_failed: u64,
    radio_sends_unconfirmed: u64,
    radio_reads: RadioReads,
    /// Radio messages shorter than the team's frame: not ours, thrown away.
    radio_foreign_messages: u64,
    /// Moves `K` never reported on target that the counters showed done.
    moves_done_by_counters: u64,
    /// The robot's answer to `T,2,U` when it did not take the acquisition period.
    acquisition_period_refused: Option<String>,
    /// Added to the firmware's counters so that they go on from where they were when
    /// the robot reset (which zeroes them): odometry sees no jump.
    counter_offset: EncoderCounts,
    /// The counters as last reported.
    last_counts: Option<EncoderCounts>,
    resets: u64,
    /// The `J` profile last set, restored after a reset.
    profile: Option<(i32, i32)>,
    /// The target of the position move in progress, sent again after a reset.
    move_target: Option<EncoderCounts>,
    /// A boot banner came while connecting: the robot was just switched on or reset,
    /// so its counters are zero whatever a journal says.
    booted_at_connect: bool,
    /// Whether dropping the robot stops its wheels (not once the loop's guard took the
    /// port over: the link is then dead or frozen, and the guard stopped them).
    stop_on_drop: bool,
    /// The speeds the wheels are known to run at; None after anything that may have
    /// changed them unseen (a failed command, a reset, a resync, a position move).
    standing_wheels: Option<StandingWheels>,
    wheel_commands_skipped: u64,
    /// When the last scan's image was taken, on the link's clock.
    scan_taken_at: Option<Time>,
}

impl<T: Transport> KheperaRobot<T> {
    /// Drains the boot banner, then checks that the robot answers.
    /// Connects over `transport` (a serial port), its time-outs on the host's clock.
    pub fn connect(transport: T, config: KheperaConfig) -> Result<Self, KheperaError> {
        Self::connect_on(transport, HostClock, config)
    }

    /// Connects over `transport`, its time-outs on `clock` (a simulated line's, which
    /// only the line's waits move).
    pub fn connect_on(
        transport: T,
        clock: impl ReadClock + 'static,
        config: KheperaConfig,
    ) -> Result<Self, KheperaError> {
        Self::connect_cancellable(transport, clock, config, None)
    }

    /// [`KheperaRobot::connect_on`], with every wait from the first (the connection's
    /// own) ended soon after `cancel` is set ([`KheperaRobot::set_cancel`]).
    pub fn connect_cancellable(
        transport: T,
        clock: impl ReadClock + 'static,
        config: KheperaConfig,
        cancel: Option<Arc<AtomicBool>>,
    ) -> Result<Self, KheperaError> {
        if config.link.baud == 0 {
            return Err(KheperaError::InvalidArgument("baud rate 0".into()));
        }
        if let Some(bad) = config.radio_destinations.iter().find(|&&id| id == 0) {
            return Err(KheperaError::InvalidArgument(format!(
                "radio destination {bad}: 0 is the base station, not a robot"
            )));
        }
        let mut robot = Self {
            link: Link::new(transport, clock, config.link),
            config,
            radio_messages_lost: 0,
            radio_reads_failed: 0,
            radio_sends_failed: 0,
            radio_sends_unconfirmed: 0,

            // The first read asks the status: a turret that cannot send shows at once.
            radio_reads: RadioReads::Ask,
            radio_foreign_messages: 0,
            moves_done_by_counters: 0,
            acquisition_period_refused: None,
            counter_offset: EncoderCounts { left: 0, right: 0 },
            last_counts: None,
            resets: 0,
            profile: None,
            move_target: None,
            booted_at_connect: false,
            stop_on_drop: true,
            standing_wheels: None,
            wheel_commands_skipped: 0,
            scan_taken_at: None,
        };
        robot.link.set_cancel(cancel);
        let (drained, banner) = robot.link.drain_boot(Span::from_millis(
            i64::try_from(robot.config.link.boot_drain_ms).unwrap_or(i64::MAX),
        ))?;
        robot.booted_at_connect = banner;
        tracing::debug!(drained, banner, "boot banner drained");
        // A robot switched on as the port opened prints its banner after the drain:
        // that is a power-up, not a reset during the run, so it is not counted.
        let command = Command::Versions;
        let started = robot.link.now();
        let reply = match robot.first_contact(&command) {
            Err(KheperaError::RobotReset { .. }) => {
                robot.link.stats.resets = 0;
                robot.booted_at_connect = true;
                robot.link.transact(&command)?
            }
            // Short attempts miss a robot that stalls just then: wait for it once as
            // long as a stall lasts before saying that nothing answers. A port with
            // nothing on it fails here, within about two and a half seconds.
            Err(KheperaError::Timeout { .. }) => match robot.link.await_robot() {
                Err(KheperaError::Timeout { .. }) => return Err(robot.silence_since(started)),
                other => other?,
            },
            other => other?,
        };
        let Reply::Versions { bios, protocol } = reply else {
            return Err(Self::unexpected(&command, &reply));
        };
        let versions = Versions { bios, protocol };
        tracing::info!(
            bios = %versions.bios,
            protocol = %versions.protocol,
            "robot answers"
        );
        robot.apply_settings()?;
        Ok(robot)
    }

    /// What the driver sets up on connecting, and again after the robot reset: the
    /// camera's acquisition period and the `J` profile. A reset while doing so is an
    /// error, not a reason to start again.
    fn apply_settings(&mut self) -> Result<(), KheperaError> {
        if let Some(id) = self.config.acquisition_period_id {
            self.set_acquisition_period(id)?;
        }
        if let Some((max_speed, acceleration)) = self.profile {
            let command = profile_command(max_speed, acceleration);
            match self.link.transact(&command)? {
                Reply::Ack(_) => {}
                other => return Err(Self::unexpected(&command, &other)),
            }
        }
        Ok(())
    }

    /// `T,2,U,<id>`. Only one source (KiKS, a simulator) shows an answer other than
    /// `t,2,u` (a bare `u`, which the codec takes as the same), and no source shows a
    /// real turret refusing an id: a refusal is worth a warning, not a run, since the
    /// camera then simply keeps its own period.
    fn set_acquisition_period(&mut self, id: u8) -> Result<(), KheperaError> {
        let command = Command::Camera(CameraCommand::AcquisitionPeriod { id });
        let answer = match self.link.transact(&command) {
            Ok(Reply::Camera(khepera_protocol::CameraReply::AcquisitionPeriodSet)) => {
                self.acquisition_period_refused = None;
                return Ok(());
            }
            Ok(other) => return Err(Self::unexpected(&command, &other)),
            Err(KheperaError::Rejected { message, .. }) => {
                format!("{}{message}", khepera_protocol::ERROR_REPLY_PREFIX)
            }
            Err(KheperaError::CommandNotFound { .. }) => {
                khepera_protocol::COMMAND_NOT_FOUND.to_string()
            }
            Err(error) => return Err(error),
        };
        tracing::warn!(
            command = %describe(&command),
            answer = %answer,
            "the robot did not take the camera's acquisition period (it answered {answer:?}): the camera keeps its own period; carrying on"
        );
        self.acquisition_period_refused = Some(answer);
        Ok(())
    }

    /// The robot's answer to the last `T,2,U` if it did not take the acquisition
    /// period (`z,...` or `Command not found`): the camera then keeps its own.
    pub fn acquisition_period_refused(&self) -> Option<&str> {
        self.acquisition_period_refused.as_deref()
    }

    /// One command and its reply. A robot that reset while the command waited is set
    /// up again, its counters carried on from their last value, and the command sent
    /// once more; a second reset in a row is an error.
    fn transact(&mut self, command: &Command) -> Result<Reply, KheperaError> {
        self.transact_built(|_| command.clone())
    }

    /// As [`Self::transact`], for a command that depends on the robot's state (a `C`
    /// target on the firmware's counters): it is built again after a reset.
    fn transact_built(&mut self, build: impl Fn(&Self) -> Command) -> Result<Reply, KheperaError> {
        match self.link.transact(&build(self)) {
            Err(KheperaError::RobotReset { .. }) => {
                self.recover_from_reset()?;
                self.link.transact(&build(self))
            }
            other => other,
        }
    }

    fn recover_from_reset(&mut self) -> Result<(), KheperaError> {
        self.resets += 1;
        self.standing_wheels = None;
        // The counters restart at zero: carry on from the last reported value. What
        // the wheels turned between that read and the reset is lost.
        self.counter_offset = self.last_counts.unwrap_or(self.counter_offset);
        tracing::warn!(
            resets = self.resets,
            "the robot reset (boot banner seen): its wheels stopped and its counters were zeroed; setting it up again"
        );
        self.apply_settings()
    }

    /// Brings the link back after a failed transaction: throws away what is still in
    /// flight, checks that the robot answers (`B`) and commands its wheels to stop
    /// (`D,0,0`, confirmed by its `d`). A robot that reset meanwhile is set up again,
    /// its counters carried on. The caller backs off and tries again on an error.
    pub fn resync(&mut self) -> Result<(), KheperaError> {
        self.standing_wheels = None;
        if self.link.discard_in_flight()? {
            self.link.stats.resets += 1;
            self.recover_from_reset()?;
        }
        // One `B`, waited for as long as a stall lasts (more would queue up behind
        // a busy robot), then one `D,0,0`: a resync stays within the outage budget.
        let versions = Command::Versions;
        match self.link.await_robot() {
            Ok(Reply::Versions { .. }) => {}
            Err(KheperaError::RobotReset { .. }) => self.recover_from_reset()?,
            Ok(other) => return Err(Self::unexpected(&versions, &other)),
            Err(error) => return Err(error),
        }
        let stop = Command::SetSpeed { left: 0, right: 0 };
        match self.link.transact_once(&stop)? {
            Reply::Ack(b'd') => {
                self.wheels_confirmed(0, 0);
                Ok(())
            }
            other => Err(Self::unexpected(&stop, &other)),
        }
    }

    /// Whether the robot printed its boot banner while connecting (just switched on or
    /// reset: its counters are zero).
    pub fn booted_at_connect(&self) -> bool {
        self.booted_at_connect
    }

    /// Makes every wait of the link end within [`crate::link::CANCEL_SLICE`] of
    /// `cancel` being set ([`KheperaError::Cancelled`]): Ctrl-C ends a run at once
    /// however long the team file's time-outs are.
    pub fn set_cancel(&mut self, cancel: Arc<AtomicBool>) {
        self.link.set_cancel(Some(cancel));
    }

    /// Stops the wheels within `budget` on the link's clock (a cancel no longer
    /// applies: this is the stop a cancelled run still owes).
    pub fn stop_within(&mut self, budget: Span) -> Result<(), KheperaError> {
        self.link.set_cancel(None);
        self.link.set_deadline(Some(self.link.now() + budget));
        let stopped = self.stop();
        self.link.set_deadline(None);
        stopped
    }

    /// Drops the robot without the stop a drop sends: for a loop whose guard already
    /// stopped the wheels on a port of its own, the link being dead or frozen.
    pub fn release_without_stop(mut self) {
        self.stop_on_drop = false;
    }

    /// Reads and throws away the radio messages waiting in the turret (at most
    /// `at_most`): frames queued before this process started are stale. Returns how
    /// many there were.
    pub fn drain_radio(&mut self, at_most: usize) -> Result<usize, KheperaError> {
        let mut drained = 0;
        while drained < at_most && self.receive_radio()?.is_some() {
            drained += 1;
        }
        Ok(drained)
    }

    /// Times the robot reset during the session (a boot banner after connecting).
    pub fn resets(&self) -> u64 {
        self.resets
    }

    pub fn config(&self) -> &KheperaConfig {
        &self.config
    }

    /// The time on the link's clock (the transport's), which its time-outs run on.
    pub fn link_clock(&self) -> Time {
        self.link.now()
    }

    pub fn link_stats(&self) -> LinkStats {
        self.link.stats
    }

    /// Radio messages whose read failed on the serial line after the turret's status
    /// said one was waiting (each is logged): certainly lost.
    pub fn radio_messages_lost(&self) -> u64 {
        self.radio_messages_lost
    }

    /// Radio reads sent without asking the status first that failed on the serial
    /// line: a message may have been lost with each, or the buffer was empty.
    pub fn radio_reads_failed(&self) -> u64 {
        self.radio_reads_failed
    }

    /// Times the radio turret reported that its last send failed (after its own
    /// retransmissions): the teammate missed that frame.
    pub fn radio_sends_failed(&self) -> u64 {
        self.radio_sends_failed
    }

    /// Radio sends whose reply was lost or damaged on the serial line, not sent again
    /// (the robot most likely sent the frame).
    pub fn radio_sends_unconfirmed(&self) -> u64 {
        self.radio_sends_unconfirmed
    }

    /// Wheel commands not sent because the robot already runs at them
    /// ([`KheperaConfig::wheels_refresh`]).
    pub fn wheel_commands_skipped(&self) -> u64 {
        self.wheel_commands_skipped
    }

    /// The first ask for the versions: [`FIRST_CONTACT_ATTEMPTS`] short attempts, none
    /// waiting out a stall, so that silence is found out in a second or so. Once
    /// anything has come back (something is on the port), the link's own retries
    /// sort it out.
    fn first_contact(&mut self, command: &Command) -> Result<Reply, KheperaError> {
        let mut silence = None;
        for _ in 0..FIRST_CONTACT_ATTEMPTS {
            match self.link.transact_once(command) {
                // Silence so far: ask again, briefly.
                Err(timeout @ KheperaError::Timeout { .. })
                    if self.link.stats.bytes_received == 0 =>
                {
                    silence = Some(timeout);
                }
                // A power-up's banner: the caller's to count as no reset.
                reset @ Err(KheperaError::RobotReset { .. }) => return reset,
                // Something answers, if badly: the link's retries are worth their time.
                Err(KheperaError::Timeout { .. }) => return self.link.transact(command),
                Err(error) if error.kind() == ErrorKind::Protocol => {
                    return self.link.transact(command);
                }
                other => return other,
            }
        }
        match silence {
            Some(timeout) => Err(timeout),
            None => self.link.transact(command),
        }
    }

    /// Why a first contact got no reply since `started`: nothing at all came back, or
    /// bytes that made no reply (another rate).
    fn silence_since(&self, started: Time) -> KheperaError {
        let stats = &self.link.stats;
        let baud = self.config.link.baud;
        if stats.bytes_received == 0 {
            let waited = (self.link.now() - started).as_millis().max(0);
            KheperaError::NoAnswer {
                baud,
                waited_ms: u64::try_from(waited).unwrap_or(0),
            }
        } else {
            KheperaError::NoReply {
                baud,
                bytes: stats.bytes_received,
            }
        }
    }

    fn unexpected(command: &Command, reply: &Reply) -> KheperaError {
        KheperaError::Unexpected {
            command: describe(command),
            reply: format!("{reply:?}"),
        }
    }

    pub fn versions(&mut self) -> Result<Versions, KheperaError> {
        let command = Command::Versions;
        match self.transact(&command)? {
            Reply::Versions { bios, protocol } => Ok(Versions { bios, protocol }),
            other => Err(Self::unexpected(&command, &other)),
        }
    }

    pub fn proximity(&mut self) -> Result<[u16; 8], KheperaError> {
        let command = Command::ReadProximity;
        match self.transact(&command)? {
            Reply::Proximity(values) => Ok(values),
            other => Err(Self::unexpected(&command, &other)),
        }
    }

    pub fn ambient(&mut self) -> Result<[u16; 8], KheperaError> {
        let command = Command::ReadAmbient;
        match self.transact(&command)? {
            Reply::Ambient(values) => Ok(values),
            other => Err(Self::unexpected(&command, &other)),
        }
    }

    pub fn measured_speeds(&mut self) -> Result<(i32, i32), KheperaError> {
        let command = Command::ReadSpeed;
        match self.transact(&command)? {
            Reply::Speed { left, right } => Ok((left, right)),
            other => Err(Self::unexpected(&command, &other)),
        }
    }

    /// The radio turret's version (`T,4,B`).
    pub fn radio_version(&mut self) -> Result<(Version, Version), KheperaError> {
        let command = Command::Radio(RadioCommand::Version);
        match self.transact(&command)? {
            Reply::Radio(RadioReply::Version { version, revision }) => Ok((version, revision)),
            other => Err(Self::unexpected(&command, &other)),
        }
    }

    /// Resets the robot with the text command `restart` and waits for its banner; the
    /// driver then sets the robot up again. Returns the banner's lines.
    pub fn restart(&mut self) -> Result<Vec<String>, KheperaError> {
        let quiet = Span::from_millis(
            i64::try_from(self.config.link.drain_quiet_ms.max(1) * 4).unwrap_or(i64::MAX),
        );
        let lines = self
            .link
            .send_text(&TextCommand::Restart.encode(), quiet, RESTART_WAIT)?;
        if !lines.iter().any(|line| is_banner_start(line.as_bytes())) {
            return Err(KheperaError::Unexpected {
                command: "restart".into(),
                reply: format!("{lines:?} (no boot banner)"),
            });
        }
        // Counters are zero again, as the user asked; the wheels stopped.
        self.standing_wheels = None;
        self.counter_offset = EncoderCounts { left: 0, right: 0 };
        self.last_counts = None;
        self.apply_settings()?;
        Ok(lines)
    }

    /// A camera sub-command's reply.
    pub fn camera(
        &mut self,
        camera: CameraCommand,
    ) -> Result<khepera_protocol::CameraReply, KheperaError> {
        let command = Command::Camera(camera);
        match self.transact(&command)? {
            Reply::Camera(reply) => Ok(reply),
            other => Err(Self::unexpected(&command, &other)),
        }
    }

    pub fn radio_status(&mut self) -> Result<khepera_protocol::RadioStatus, KheperaError> {
        let command = Command::Radio(RadioCommand::Status);
        match self.transact(&command)? {
            Reply::Radio(RadioReply::Status(status)) => Ok(status),
            other => Err(Self::unexpected(&command, &other)),
        }
    }

    /// Sets both position counters (usually to zero).
    pub fn set_counters(&mut self, left: i32, right: i32) -> Result<(), KheperaError> {
        self.ack(Command::SetPositionCounters { left, right })?;
        self.counter_offset = EncoderCounts { left: 0, right: 0 };
        self.last_counts = Some(EncoderCounts { left, right });
        Ok(())
    }

    /// `D`, and what the wheels are then known to do.
    fn send_wheel_speeds(&mut self, left: i32, right: i32) -> Result<(), KheperaError> {
        self.standing_wheels = None;
        self.ack(Command::SetSpeed { left, right })?;
        self.wheels_confirmed(left, right);
        Ok(())
    }

    fn wheels_confirmed(&mut self, left: i32, right: i32) {
        self.standing_wheels = Some(StandingWheels {
            left,
            right,
            confirmed_at: self.link.now(),
        });
    }

    /// Sends a command that acts as it arrives (a radio send), once: a reply lost or
    /// damaged on the line most likely followed a command that acted, and sending it
    /// again costs another transaction that may stall (and, for a radio send, a
    /// duplicate the teammate must read). None then. Sent again only when the robot
    /// says it did not take it, or after it reset.
    /// One attempt of `command`, for a caller that copes with a reply lost on the line:
    /// the outer error ends the link (a port gone, or a reset the robot could not be
    /// set up again after), the inner one is the line's (after a reset the robot is
    /// set up again and the reset returned, the command lost).
    fn transact_once_on_the_line(
        &mut self,
        command: &Command,
    ) -> Result<Result<Reply, KheperaError>, KheperaError> {
        match self.link.transact_once(command) {
            Err(error @ (KheperaError::Disconnected | KheperaError::Io(_))) => Err(error),
            Err(reset @ KheperaError::RobotReset { .. }) => {
                self.recover_from_reset()?;
                Ok(Err(reset))
            }
            other => Ok(other),
        }
    }

    fn transact_acting(&mut self, command: &Command) -> Result<Option<Reply>, KheperaError> {
        let reply = match self.link.transact_once(command) {
            Err(KheperaError::CommandNotFound { .. } | KheperaError::Rejected { .. }) => {
                self.transact(command)
            }
            Err(KheperaError::RobotReset { .. }) => {
                self.recover_from_reset()?;
                self.transact(command)
            }
            other => other,
        };
        match reply {
            Ok(reply) => Ok(Some(reply)),
            Err(error @ (KheperaError::Disconnected | KheperaError::Io(_))) => Err(error),
            Err(KheperaError::RobotReset { .. }) => {
                self.recover_from_reset()?;
                Ok(None)
            }
            Err(error) => {
                let command = crate::link::describe(command);
                tracing::debug!(%error, "{command} may have acted: its reply was lost");
                Ok(None)
            }
        }
    }

    fn ack(&mut self, command: Command) -> Result<(), KheperaError> {
        match self.transact(&command)? {
            Reply::Ack(_) => Ok(()),
            other => Err(Self::unexpected(&command, &other)),
        }
    }
}

/// `J` with the same profile for both wheels.
pub(super) fn profile_command(max_speed: i32, acceleration: i32) -> Command {
    Command::SetProfile {
        max_speed_left: max_speed,
        acc_left: acceleration,
        max_speed_right: max_speed,
        acc_right: acceleration,
    }
}

#[cfg(test)]
mod tests;
