//! Position moves (`C`, `K`, `J`): starting a move, and waiting for it to end on the
//! motion controller's word or, where `K` never says so, on the counters.

use khepera_protocol::{AxisStatus, Command, Reply};
use tracker_core::robot::{EncoderCounts, Wheels};
use tracker_core::time::{Span, Time};

use super::{KheperaRobot, profile_command};
use crate::error::KheperaError;
use crate::transport::Transport;

/// How often [`KheperaRobot::wait_on_target`] asks the motion controller (`K`).
pub const ON_TARGET_POLL: Span = Span::from_millis(20);

/// Assumed: how far (in pulses, each wheel) the counters may be from a `C` target for
/// [`KheperaRobot::wait_on_target`] to take the move as done when `K` does not say so.
/// A position controller holding its target may dither by a pulse or so.
pub const ON_TARGET_TOLERANCE_PULSES: i32 = 2;

/// Assumed: how much (in pulses, each wheel) the counters may move over
/// [`ON_TARGET_SETTLE`] and still count as stopped.
pub const STOPPED_PULSES: i32 = 1;

/// Assumed: how long the counters must stand at the targets before the move counts
/// as done without `K`. Longer than `K` takes to report the end of a profile, so a
/// robot whose `K` works is never cut short by the counters (a wheel creeping the
/// last pulse in stands within the tolerance already).
pub const ON_TARGET_SETTLE: Span = Span::from_millis(100);

impl<T: Transport> KheperaRobot<T> {
    /// The motion controller's status per wheel (K): on target, position mode, error.
    pub fn motion_status(&mut self) -> Result<(AxisStatus, AxisStatus), KheperaError> {
        let command = Command::MotionStatus;
        match self.transact(&command)? {
            Reply::MotionStatus { left, right } => Ok((left, right)),
            other => Err(Self::unexpected(&command, &other)),
        }
    }

    /// Starts a position move (`C`) to these counter values, as [`Robot::read_encoders`]
    /// reports them; the firmware moves each wheel along its `J` profile. A target
    /// outside what `C` takes (+-(2^23 - 2) pulses on the firmware's counters) is
    /// refused before anything is sent: zero the counters first for long moves.
    pub fn move_to(&mut self, target: EncoderCounts) -> Result<(), KheperaError> {
        let command = |robot: &Self| Command::MoveTo {
            left: target.left.wrapping_sub(robot.counter_offset.left),
            right: target.right.wrapping_sub(robot.counter_offset.right),
        };
        // A position move leaves speed mode whatever its reply says.
        self.standing_wheels = None;
        match self.transact_built(command)? {
            Reply::Ack(b'c') => {
                self.move_target = Some(target);
                Ok(())
            }
            other => Err(Self::unexpected(&command(self), &other)),
        }
    }

    /// Polls `K` until both wheels are on target, or fails after `timeout` (the
    /// wheels are then stopped). While `K` does not say so, the counters (`H`) are
    /// read too: within [`ON_TARGET_TOLERANCE_PULSES`] of the move's targets and
    /// stopped there (moved by at most [`STOPPED_PULSES`] over [`ON_TARGET_SETTLE`]),
    /// the move is done. No source shows a real `K` after a finished move but one kMatlab
    /// session; a flag that never comes must not cost a calibration. A robot that
    /// reset on the way is sent its target again; one that left position mode
    /// without a banner (a reset whose banner was lost) is an error at once.
    pub fn wait_on_target(&mut self, timeout: Span) -> Result<(), KheperaError> {
        let deadline = self.link.now() + timeout;
        let mut resets = self.resets;
        // Counters at the targets, and since when they have stood there.
        let mut standing: Option<(EncoderCounts, Time)> = None;
        loop {
            let (left, right) = self.motion_status()?;
            if self.resets != resets {
                resets = self.resets;
                standing = None;
                if let Some(target) = self.move_target {
                    self.move_to(target)?;
                }
                continue;
            }
            if left.on_target && right.on_target {
                self.move_target = None;
                return Ok(());
            }
            if !(left.position_mode && right.position_mode) {
                self.stop()?;
                return Err(KheperaError::Unexpected {
                    command: "K".into(),
                    reply: "speed mode during a position move: did the robot reset?".into(),
                });
            }
            if let Some(target) = self.move_target {
                let counts = self.read_encoders()?;
                if self.resets != resets {
                    // Handled at the top: the counters just read are the reset's.
                    continue;
                }
                let now = self.link.now();
                standing = match standing {
                    _ if !at_target(counts, target) => None,
                    Some((first, since)) if stopped(first, counts) => {
                        if now - since >= ON_TARGET_SETTLE {
                            self.move_done_by_counters(target);
                            return Ok(());
                        }
                        Some((first, since))
                    }
                    _ => Some((counts, now)),
                };
            }
            if self.link.now() >= deadline {
                self.stop()?;
                return Err(KheperaError::MoveTimeout {
                    command: "C".into(),
                    timeout_ms: timeout.as_millis().max(0) as u64,
                });
            }
            self.link.pause(ON_TARGET_POLL)?;
        }
    }

    /// The counters say the move to `target` is done though `K` does not.
    fn move_done_by_counters(&mut self, target: EncoderCounts) {
        self.move_target = None;
        self.moves_done_by_counters += 1;
        if self.moves_done_by_counters == 1 {
            tracing::warn!(
                left = target.left,
                right = target.right,
                "K did not report the wheels on target, but H reads them there and still: the move is taken as done (later ones too, without this warning)"
            );
        }
    }

    /// Moves that `K` never reported on target and the counters showed done
    /// ([`KheperaRobot::wait_on_target`]).
    pub fn moves_done_by_counters(&self) -> u64 {
        self.moves_done_by_counters
    }

    /// Radio messages read that were shorter than the team's 16-byte frame: not the
    /// team's, thrown away (the first is warned about).
    pub fn radio_foreign_messages(&self) -> u64 {
        self.radio_foreign_messages
    }

    /// Waits `span` on the link's clock before the next command (a settle, a gap
    /// between samples): no command is sent meanwhile.
    pub fn pause(&mut self, span: Span) -> Result<(), KheperaError> {
        self.link.pause(span)
    }

    /// Moves each wheel by these pulses from where it is, and waits until it is there.
    pub fn move_by(&mut self, left: i32, right: i32, timeout: Span) -> Result<(), KheperaError> {
        let now = self.read_encoders()?;
        self.move_to(EncoderCounts {
            left: now.left.wrapping_add(left),
            right: now.right.wrapping_add(right),
        })?;
        self.wait_on_target(timeout)
    }

    /// Sets the position move profile (`J`): maximum speed in pulses per 10 ms and
    /// acceleration, the same for both wheels.
    pub fn set_profile(&mut self, max_speed: i32, acceleration: i32) -> Result<(), KheperaError> {
        self.ack(profile_command(max_speed, acceleration))?;
        self.profile = Some((max_speed, acceleration));
        Ok(())
    }
}

/// Whether both wheels are within `pulses` of each other's reading. The counters
/// roll over: distances in wrapping arithmetic, never negated.
fn within(a: EncoderCounts, b: EncoderCounts, pulses: i32) -> bool {
    let close = |x: i32, y: i32| x.wrapping_sub(y).unsigned_abs() <= pulses.unsigned_abs();
    close(a.left, b.left) && close(a.right, b.right)
}

/// Both wheels within [`ON_TARGET_TOLERANCE_PULSES`] of their targets.
fn at_target(counts: EncoderCounts, target: EncoderCounts) -> bool {
    within(counts, target, ON_TARGET_TOLERANCE_PULSES)
}

/// Both wheels within [`STOPPED_PULSES`] of where they first stood.
fn stopped(first: EncoderCounts, counts: EncoderCounts) -> bool {
    within(first, counts, STOPPED_PULSES)
}
