//! Constant-(v, omega) reference arcs, parameterised by plan time tau.

use crate::geometry::{Point2, Pose, Vector2, left_normal, unit, wrap_angle};
use crate::time::{Span, Time};

/// Below this |omega * tau| the arc is evaluated as a straight line, so a tiny omega
/// never divides anything.
const STRAIGHT_LIMIT_RAD: f64 = 1e-7;

/// The path one robot should drive between two events.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceArc {
    /// (x^f, y^f, theta^f): the re-anchored start point.
    pub start: Pose,
    /// v_i: linear speed along the arc (may be negative for an inner robot in a sharp turn).
    pub speed_mps: f64,
    /// omega_i: turn rate.
    pub turn_rate_rad_s: f64,
    /// Event time t_k at which tau = 0.
    pub start_time: Time,
    /// Planned length t_{k+1} - t_k; evaluation past it simply continues the arc.
    pub duration: Span,
}

impl ReferenceArc {
    /// An arc that stays at `pose`.
    pub fn hold(pose: Pose, start_time: Time, duration: Span) -> Self {
        Self {
            start: pose,
            speed_mps: 0.0,
            turn_rate_rad_s: 0.0,
            start_time,
            duration,
        }
    }

    /// Heading of the plan at plan time `tau`.
    pub fn heading_at(&self, tau: f64) -> f64 {
        wrap_angle(self.start.heading + self.turn_rate_rad_s * tau)
    }

    /// Position at plan time `tau` (the paper's arc equations).
    pub fn position_at(&self, tau: f64) -> Point2<f64> {
        let theta = self.start.heading;
        let turn = self.turn_rate_rad_s * tau;
        let offset = if turn.abs() < STRAIGHT_LIMIT_RAD {
            self.speed_mps * tau * unit(theta)
        } else {
            let radius = self.speed_mps / self.turn_rate_rad_s;
            Vector2::new(
                radius * ((theta + turn).sin() - theta.sin()),
                -radius * ((theta + turn).cos() - theta.cos()),
            )
        };
        self.start.position + offset
    }

    pub fn pose_at(&self, tau: f64) -> Pose {
        Pose {
            position: self.position_at(tau),
            heading: self.heading_at(tau),
        }
    }

    /// Velocity of the plan's position at `tau`: d/dtau of `position_at`.
    pub fn velocity_at(&self, tau: f64) -> Vector2<f64> {
        self.speed_mps * unit(self.heading_at(tau))
    }

    /// The point `look_ahead_m` ahead of the plan along its heading, and that point's
    /// velocity v e(theta) + L omega n(theta): what the controller's look-ahead point
    /// must follow for the robot itself to sit on the plan.
    pub fn look_ahead_at(&self, tau: f64, look_ahead_m: f64) -> (Point2<f64>, Vector2<f64>) {
        let heading = self.heading_at(tau);
        let point = self.position_at(tau) + look_ahead_m * unit(heading);
        let velocity =
            self.velocity_at(tau) + look_ahead_m * self.turn_rate_rad_s * left_normal(heading);
        (point, velocity)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::odometry::advance;
    use approx::assert_relative_eq;
    use std::f64::consts::PI;

    fn arc(v: f64, omega: f64) -> ReferenceArc {
        ReferenceArc {
            start: Pose::new(0.1, -0.2, 0.3),
            speed_mps: v,
            turn_rate_rad_s: omega,
            start_time: Time::ZERO,
            duration: Span::from_millis(500),
        }
    }

    #[test]
    fn quarter_turn_by_hand() {
        // v = 0.1, omega = pi/2 from the origin heading +x: radius 0.0637, a quarter turn
        // in one second ends at (R, R) heading +y.
        let a = ReferenceArc {
            start: Pose::new(0.0, 0.0, 0.0),
            speed_mps: 0.1,
            turn_rate_rad_s: PI / 2.0,
            start_time: Time::ZERO,
            duration: Span::from_millis(1000),
        };
        let radius = 0.1 / (PI / 2.0);
        let end = a.pose_at(1.0);
        assert_relative_eq!(end.x(), radius, epsilon = 1e-12);
        assert_relative_eq!(end.y(), radius, epsilon = 1e-12);
        assert_relative_eq!(end.heading, PI / 2.0, epsilon = 1e-12);
    }

    #[test]
    fn tiny_turn_rate_is_the_straight_line_limit() {
        let straight = arc(0.03, 0.0).position_at(0.5);
        let nearly = arc(0.03, 1e-9).position_at(0.5);
        assert_relative_eq!(straight.x, nearly.x, epsilon = 1e-12);
        assert_relative_eq!(straight.y, nearly.y, epsilon = 1e-12);
        assert!(straight.x.is_finite() && nearly.y.is_finite());
        let expected = Pose::new(0.1, -0.2, 0.3).position + 0.015 * unit(0.3);
        assert_relative_eq!(straight.x, expected.x, epsilon = 1e-12);
    }

    #[test]
    fn arc_agrees_with_the_odometry_step() {
        for &(v, omega) in &[(0.03, 0.2), (-0.01, 0.8), (0.05, -1.3)] {
            let a = arc(v, omega);
            let tau = 0.37;
            let by_arc = a.pose_at(tau);
            let by_step = advance(a.start, v * tau, omega * tau);
            assert_relative_eq!(by_arc.x(), by_step.x(), epsilon = 1e-12);
            assert_relative_eq!(by_arc.y(), by_step.y(), epsilon = 1e-12);
            assert_relative_eq!(by_arc.heading, by_step.heading, epsilon = 1e-12);
        }
    }

    #[test]
    fn velocities_are_derivatives() {
        let a = arc(0.04, 0.9);
        let tau = 0.2;
        let h = 1e-6;
        let numeric = (a.position_at(tau + h) - a.position_at(tau - h)) / (2.0 * h);
        let analytic = a.velocity_at(tau);
        assert_relative_eq!(numeric.x, analytic.x, epsilon = 1e-8);
        assert_relative_eq!(numeric.y, analytic.y, epsilon = 1e-8);
        let look = 0.05;
        let (_, look_velocity) = a.look_ahead_at(tau, look);
        let numeric_look =
            (a.look_ahead_at(tau + h, look).0 - a.look_ahead_at(tau - h, look).0) / (2.0 * h);
        assert_relative_eq!(numeric_look.x, look_velocity.x, epsilon = 1e-8);
        assert_relative_eq!(numeric_look.y, look_velocity.y, epsilon = 1e-8);
    }
}
