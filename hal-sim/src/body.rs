//! A differential-drive Khepera II body: integer speed commands in, integer encoder
//! counters out, with optional wheel slip so odometry drifts as on a real floor.

use tracker_core::geometry::Pose;
use tracker_core::odometry::{WheelGeometry, advance};
use tracker_core::robot::{EncoderCounts, WheelCommand};

use crate::motor::{AxisMove, Profile};

/// A Khepera II is a cylinder 70 mm across: what a teammate's camera cannot see
/// through.
pub const BODY_RADIUS_M: f64 = 0.035;

/// How the floor lets the wheels slip is the scenario file's (`team_file::world`).
pub use team_file::world::SlipConfig;

#[derive(Debug, Clone)]
pub struct Body {
    pub pose: Pose,
    /// The speed command, used in speed mode (no position move).
    pub command: WheelCommand,
    /// A position move (`C`) in progress or finished; `None` in speed mode.
    pub position_move: Option<[AxisMove; 2]>,
    /// Wheel rotation in pulses, kept exact so sub-pulse motion is not lost between steps.
    rotation: [f64; 2],
    counter_offset: i64,
}

impl Body {
    pub fn new(pose: Pose, counter_start: i32) -> Self {
        Self {
            pose,
            command: WheelCommand::STOP,
            position_move: None,
            rotation: [0.0; 2],
            counter_offset: i64::from(counter_start),
        }
    }

    /// The firmware's 32-bit counters, which wrap.
    pub fn encoders(&self) -> EncoderCounts {
        let count = |wheel: usize| {
            // Truncating to 32 bits is exactly the wrap a real counter does.
            (self.counter_offset + self.rotation[wheel].floor() as i64) as i32
        };
        EncoderCounts {
            left: count(0),
            right: count(1),
        }
    }

    /// Sets the counters, as the firmware's G command does.
    pub fn set_encoders(&mut self, counts: EncoderCounts) {
        // One offset for both wheels is not enough: fold each wheel's difference into
        // its rotation instead, keeping the sub-pulse fraction.
        for (wheel, value) in [(0, counts.left), (1, counts.right)] {
            let current = self.counter_offset + self.rotation[wheel].floor() as i64;
            self.rotation[wheel] += (i64::from(value) - current) as f64;
        }
    }

    /// Sets speed mode with this command, ending any position move.
    pub fn set_speed(&mut self, command: WheelCommand) {
        self.command = command;
        self.position_move = None;
    }

    /// Starts a position move of both wheels to these counter values.
    pub fn move_to(&mut self, targets: [i32; 2], profiles: [Profile; 2]) {
        self.position_move = Some([
            AxisMove::new(targets[0], profiles[0]),
            AxisMove::new(targets[1], profiles[1]),
        ]);
    }

    /// Each wheel's counter with the fraction of a pulse turned since.
    fn counter_position(&self, wheel: usize) -> f64 {
        self.counter_offset as f64 + self.rotation[wheel]
    }

    /// The wheel speeds in pulses per 10 ms, as the firmware measures them (`E`).
    pub fn wheel_speeds(&self) -> [f64; 2] {
        match &self.position_move {
            Some(axes) => [axes[0].speed, axes[1].speed],
            None => [f64::from(self.command.left), f64::from(self.command.right)],
        }
    }

    /// Pulses from each wheel's counter to its position target, in position mode.
    pub fn position_errors(&self) -> Option<[f64; 2]> {
        let axes = self.position_move.as_ref()?;
        Some([
            axes[0].remaining(self.counter_position(0)),
            axes[1].remaining(self.counter_position(1)),
        ])
    }

    /// Advances by `dt_s` with the current command; `slip` holds each wheel's fraction of
    /// travel lost this step.
    pub fn advance(&mut self, geometry: &WheelGeometry, dt_s: f64, slip: [f64; 2]) {
        let pulses_per_step = dt_s / geometry.speed_unit_period_s;
        let positions = [self.counter_position(0), self.counter_position(1)];
        let turned = match &mut self.position_move {
            Some([left, right]) => {
                let period = geometry.speed_unit_period_s;
                [
                    left.step(positions[0], dt_s, period),
                    right.step(positions[1], dt_s, period),
                ]
            }
            None => [
                f64::from(self.command.left) * pulses_per_step,
                f64::from(self.command.right) * pulses_per_step,
            ],
        };
        self.rotation[0] += turned[0];
        self.rotation[1] += turned[1];
        let metres = geometry.metres_per_pulse();
        let left = turned[0] * metres * (1.0 - slip[0]);
        let right = turned[1] * metres * (1.0 - slip[1]);
        self.pose = advance(
            self.pose,
            0.5 * (left + right),
            (right - left) / geometry.wheel_base_m,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tracker_core::odometry::Odometry;

    #[test]
    fn odometry_of_a_slip_free_body_matches_its_true_pose() {
        let geometry = WheelGeometry::default();
        let start = Pose::new(0.1, 0.2, 0.3);
        let mut body = Body::new(start, 0);
        let mut odometry = Odometry::new(geometry, start);
        odometry.update(body.encoders());
        body.command = WheelCommand { left: 3, right: 5 };
        for _ in 0..500 {
            body.advance(&geometry, 0.01, [0.0, 0.0]);
            odometry.update(body.encoders());
        }
        let error = (odometry.pose().position - body.pose.position).norm();
        assert!(error < 1e-9, "odometry off by {error} m");
    }

    #[test]
    fn counters_wrap_like_the_firmware() {
        let geometry = WheelGeometry::default();
        let mut body = Body::new(Pose::default(), i32::MAX - 10);
        body.command = WheelCommand {
            left: 20,
            right: 20,
        };
        body.advance(&geometry, 0.01, [0.0, 0.0]);
        assert_eq!(body.encoders().left, i32::MIN + 9);
    }

    #[test]
    fn set_encoders_sets_both_counters_and_they_count_on() {
        let geometry = WheelGeometry::default();
        let mut body = Body::new(Pose::default(), 0);
        body.command = WheelCommand { left: 3, right: -2 };
        body.advance(&geometry, 0.015, [0.0, 0.0]);
        body.set_encoders(EncoderCounts {
            left: 0,
            right: 1000,
        });
        assert_eq!(
            body.encoders(),
            EncoderCounts {
                left: 0,
                right: 1000
            }
        );
        body.advance(&geometry, 0.01, [0.0, 0.0]);
        assert_eq!(
            body.encoders(),
            EncoderCounts {
                left: 3,
                right: 998
            }
        );
    }

    #[test]
    fn a_position_move_turns_on_the_spot_to_the_counter_targets() {
        let geometry = WheelGeometry::default();
        let mut body = Body::new(Pose::default(), 1000);
        let profile = Profile::from_units(20, 64);
        // Half a turn on the spot: each wheel travels pi * b / 2.
        let pulses = (std::f64::consts::PI * geometry.wheel_base_m / 2.0 * 12_000.0).round() as i32;
        body.move_to([1000 - pulses, 1000 + pulses], [profile; 2]);
        for _ in 0..1000 {
            body.advance(&geometry, 0.01, [0.0, 0.0]);
        }
        assert_eq!(
            body.encoders(),
            EncoderCounts {
                left: 1000 - pulses,
                right: 1000 + pulses
            }
        );
        assert_eq!(body.position_errors(), Some([0.0, 0.0]));
        assert_eq!(body.wheel_speeds(), [0.0, 0.0]);
        let turned = tracker_core::geometry::wrap_angle(body.pose.heading - std::f64::consts::PI);
        assert!(turned.abs() < 1e-3, "heading off by {turned} rad");
        assert!(body.pose.position.coords.norm() < 1e-9);
        body.set_speed(WheelCommand { left: 2, right: 2 });
        assert_eq!(body.position_errors(), None);
    }

    #[test]
    fn slip_moves_the_body_less_than_the_encoders_say() {
        let geometry = WheelGeometry::default();
        let mut body = Body::new(Pose::default(), 0);
        body.command = WheelCommand {
            left: 10,
            right: 10,
        };
        body.advance(&geometry, 0.01, [0.1, 0.1]);
        assert_eq!(body.encoders().left, 10);
        let travelled = body.pose.x();
        assert!((travelled - 0.9 * 10.0 / 12_000.0).abs() < 1e-12);
    }
}
