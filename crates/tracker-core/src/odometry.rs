//! Dead reckoning from the wheel encoder counters.
//!
//! The same conversion runs on simulated and real counters, so the drift a run shows
//! comes from the same quantisation and slip a real robot has.

use serde::{Deserialize, Serialize};

use crate::geometry::{Pose, wrap_angle};
use crate::robot::{EncoderCounts, WheelCommand};

/// Khepera II wheel geometry.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct WheelGeometry {
    /// Encoder pulses per millimetre of wheel travel (12 on a Khepera II).
    pub pulses_per_mm: f64,
    /// Distance between the wheel contact points (53 mm nominal; calibrate per robot).
    pub wheel_base_m: f64,
    /// Duration of one speed unit's pulse count: speeds are pulses per 10 ms.
    pub speed_unit_period_s: f64,
    /// Largest speed command magnitude the firmware is sent.
    pub max_speed_units: i16,
}

impl Default for WheelGeometry {
    fn default() -> Self {
        Self {
            pulses_per_mm: 12.0,
            wheel_base_m: 0.053,
            speed_unit_period_s: 0.01,
            max_speed_units: 127,
        }
    }
}

impl WheelGeometry {
    /// Metres of wheel travel per encoder pulse.
    pub fn metres_per_pulse(&self) -> f64 {
        1e-3 / self.pulses_per_mm
    }

    /// Wheel speed in m/s of one speed unit (1 pulse per 10 ms = 8.33 mm/s).
    pub fn speed_unit_mps(&self) -> f64 {
        self.metres_per_pulse() / self.speed_unit_period_s
    }

    /// Left and right wheel speeds (m/s) of a unicycle command.
    pub fn wheel_speeds(&self, v_mps: f64, omega_rad_s: f64) -> (f64, f64) {
        let half = 0.5 * omega_rad_s * self.wheel_base_m;
        (v_mps - half, v_mps + half)
    }

    /// Unicycle (v, omega) of a wheel command, as the robot will execute it.
    pub fn unicycle(&self, command: WheelCommand) -> (f64, f64) {
        let unit = self.speed_unit_mps();
        let left = f64::from(command.left) * unit;
        let right = f64::from(command.right) * unit;
        (0.5 * (left + right), (right - left) / self.wheel_base_m)
    }
}

/// Integrates encoder counters into a pose in the shared world frame.
#[derive(Debug, Clone)]
pub struct Odometry {
    geometry: WheelGeometry,
    pose: Pose,
    last: Option<EncoderCounts>,
}

impl Odometry {
    /// Starts at `start`, the pose the scenario or configuration gives for this robot.
    pub fn new(geometry: WheelGeometry, start: Pose) -> Self {
        Self {
            geometry,
            pose: start,
            last: None,
        }
    }

    pub fn pose(&self) -> Pose {
        self.pose
    }

    /// Carries on from `pose`, which the robot had when its counters read `counts`
    /// (a restarted process resuming from its journal): the next reading advances the
    /// pose by what the wheels turned since.
    pub fn resume(&mut self, pose: Pose, counts: EncoderCounts) {
        self.pose = pose;
        self.last = Some(counts);
    }

    /// Advances the pose by the counters' change since the previous reading. The first
    /// reading only sets the reference, so counters need not start at zero.
    pub fn update(&mut self, counts: EncoderCounts) -> Pose {
        if let Some(last) = self.last {
            // Counters are 32-bit and wrap; the wrapping difference is right as long as
            // a wheel moves less than 2^31 pulses between readings.
            let d_left = f64::from(counts.left.wrapping_sub(last.left));
            let d_right = f64::from(counts.right.wrapping_sub(last.right));
            let metres = self.geometry.metres_per_pulse();
            self.pose = advance(
                self.pose,
                0.5 * (d_left + d_right) * metres,
                (d_right - d_left) * metres / self.geometry.wheel_base_m,
            );
        }
        self.last = Some(counts);
        self.pose
    }
}

/// Moves a pose along the arc of length `distance` that turns by `turn`: exact for a
/// constant-curvature step, and the straight line in the limit.
pub fn advance(pose: Pose, distance: f64, turn: f64) -> Pose {
    // Travelling along the chord at the mean heading is the exact arc displacement scaled
    // by sinc(turn / 2).
    let half = 0.5 * turn;
    let chord = if half.abs() < 1e-9 {
        distance
    } else {
        distance * half.sin() / half
    };
    let mid_heading = pose.heading + half;
    Pose::new(
        pose.x() + chord * mid_heading.cos(),
        pose.y() + chord * mid_heading.sin(),
        wrap_angle(pose.heading + turn),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use std::f64::consts::PI;

    #[test]
    fn a_resumed_odometry_goes_on_from_the_journal_pose_and_counts() {
        let geometry = WheelGeometry::default();
        let mut odometry = Odometry::new(geometry, Pose::new(0.0, 0.0, 0.0));
        odometry.resume(Pose::new(0.4, 0.1, 0.0), counts(5000, 5000));
        // Both wheels 1000 pulses on: straight ahead from the resumed pose.
        let pose = odometry.update(counts(6000, 6000));
        assert_relative_eq!(
            pose.x(),
            0.4 + 1000.0 * geometry.metres_per_pulse(),
            epsilon = 1e-12
        );
        assert_relative_eq!(pose.y(), 0.1, epsilon = 1e-12);
    }

    fn counts(left: i32, right: i32) -> EncoderCounts {
        EncoderCounts { left, right }
    }

    #[test]
    fn straight_line_is_twelve_pulses_per_mm() {
        let mut odo = Odometry::new(WheelGeometry::default(), Pose::new(0.0, 0.0, 0.0));
        odo.update(counts(100, 100));
        let pose = odo.update(counts(100 + 1200, 100 + 1200));
        assert_relative_eq!(pose.x(), 0.1, epsilon = 1e-12);
        assert_relative_eq!(pose.y(), 0.0, epsilon = 1e-12);
    }

    #[test]
    fn turning_on_the_spot_by_half_a_turn() {
        // Half a turn moves each wheel pi * b / 2 = 83.25 mm: 999 pulses at 12 per mm.
        let geometry = WheelGeometry::default();
        let pulses = (PI * geometry.wheel_base_m / 2.0 * 1e3 * 12.0).round() as i32;
        let mut odo = Odometry::new(geometry, Pose::new(0.0, 0.0, 0.0));
        odo.update(counts(0, 0));
        let pose = odo.update(counts(-pulses, pulses));
        assert_relative_eq!(pose.heading.abs(), PI, epsilon = 2e-3);
        assert_relative_eq!(pose.x(), 0.0, epsilon = 1e-12);
    }

    #[test]
    fn quarter_circle_arc_ends_where_the_geometry_says() {
        // Left wheel on radius R - b/2, right on R + b/2, a quarter turn about (0, R).
        let geometry = WheelGeometry::default();
        let radius = 0.2;
        let quarter = PI / 2.0;
        let to_pulses = |metres: f64| (metres * 1e3 * geometry.pulses_per_mm).round() as i32;
        let left = to_pulses((radius - geometry.wheel_base_m / 2.0) * quarter);
        let right = to_pulses((radius + geometry.wheel_base_m / 2.0) * quarter);
        let mut odo = Odometry::new(geometry, Pose::new(0.0, 0.0, 0.0));
        odo.update(counts(0, 0));
        // In many small steps, as a robot reads them.
        let steps = 100;
        let mut pose = Pose::default();
        for k in 1..=steps {
            pose = odo.update(counts(left * k / steps, right * k / steps));
        }
        assert_relative_eq!(pose.x(), radius, epsilon = 1e-3);
        assert_relative_eq!(pose.y(), radius, epsilon = 1e-3);
        assert_relative_eq!(pose.heading, quarter, epsilon = 2e-3);
    }

    #[test]
    fn counters_wrapping_around_32_bits_are_a_small_step() {
        let mut odo = Odometry::new(WheelGeometry::default(), Pose::new(0.0, 0.0, 0.0));
        odo.update(counts(i32::MAX - 5, i32::MAX - 5));
        let pose = odo.update(counts(i32::MIN + 6, i32::MIN + 6));
        // 12 pulses forward is one millimetre.
        assert_relative_eq!(pose.x(), 1e-3, epsilon = 1e-12);
    }

    #[test]
    fn unicycle_and_wheel_speeds_are_inverse() {
        let geometry = WheelGeometry::default();
        let command = WheelCommand { left: 3, right: 5 };
        let (v, omega) = geometry.unicycle(command);
        let (left, right) = geometry.wheel_speeds(v, omega);
        let unit = geometry.speed_unit_mps();
        assert_relative_eq!(left / unit, 3.0, epsilon = 1e-9);
        assert_relative_eq!(right / unit, 5.0, epsilon = 1e-9);
        assert_relative_eq!(unit, 1.0 / 120.0, epsilon = 1e-15);
    }
}
