//! Planar geometry on nalgebra: poses, unit vectors and angle wrapping.
//!
//! World frame in metres and radians, angles counter-clockwise and wrapped to (-pi, pi].

use std::f64::consts::PI;

pub use nalgebra::{Isometry2, Point2, Vector2};

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(angle: f64) -> f64 {
    let wrapped = (angle + PI).rem_euclid(2.0 * PI) - PI;
    // rem_euclid maps +pi to -pi; the convention keeps +pi and drops -pi.
    if wrapped <= -PI {
        wrapped + 2.0 * PI
    } else {
        wrapped
    }
}

/// Unit vector at angle `phi`: e(phi) = (cos phi, sin phi).
pub fn unit(phi: f64) -> Vector2<f64> {
    Vector2::new(phi.cos(), phi.sin())
}

/// Left normal at angle `phi`: n(phi) = (-sin phi, cos phi).
pub fn left_normal(phi: f64) -> Vector2<f64> {
    Vector2::new(-phi.sin(), phi.cos())
}

/// Direction of a vector, in (-pi, pi].
pub fn direction(v: &Vector2<f64>) -> f64 {
    v.y.atan2(v.x)
}

/// A robot pose: position and heading. Kept as a plain struct because every formula in
/// the algorithm note is written in (x, y, theta); `to_isometry` converts for callers
/// that compose frames.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    pub position: Point2<f64>,
    /// Heading theta, wrapped to (-pi, pi].
    pub heading: f64,
}

impl Pose {
    pub fn new(x: f64, y: f64, heading: f64) -> Self {
        Self {
            position: Point2::new(x, y),
            heading: wrap_angle(heading),
        }
    }

    pub fn x(&self) -> f64 {
        self.position.x
    }

    pub fn y(&self) -> f64 {
        self.position.y
    }

    /// Unit vector along the heading.
    pub fn forward(&self) -> Vector2<f64> {
        unit(self.heading)
    }

    /// Global bearing beta from this pose to `point`.
    pub fn bearing_to(&self, point: &Point2<f64>) -> f64 {
        direction(&(point - self.position))
    }

    /// Relative bearing alpha = beta - theta to `point`, wrapped.
    pub fn relative_bearing_to(&self, point: &Point2<f64>) -> f64 {
        wrap_angle(self.bearing_to(point) - self.heading)
    }

    pub fn to_isometry(&self) -> Isometry2<f64> {
        Isometry2::new(self.position.coords, self.heading)
    }

    pub fn from_isometry(iso: &Isometry2<f64>) -> Self {
        Self::new(iso.translation.x, iso.translation.y, iso.rotation.angle())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn wrap_keeps_pi_and_maps_minus_pi_to_pi() {
        assert_relative_eq!(wrap_angle(PI), PI);
        assert_relative_eq!(wrap_angle(-PI), PI);
        assert_relative_eq!(wrap_angle(3.0 * PI / 2.0), -PI / 2.0, epsilon = 1e-12);
        assert_relative_eq!(wrap_angle(-5.0 * PI), PI, epsilon = 1e-12);
        assert_relative_eq!(wrap_angle(0.3), 0.3);
    }

    #[test]
    fn relative_bearing_is_positive_on_the_left() {
        let pose = Pose::new(0.0, 0.0, 0.0);
        assert!(pose.relative_bearing_to(&Point2::new(1.0, 0.1)) > 0.0);
        assert!(pose.relative_bearing_to(&Point2::new(1.0, -0.1)) < 0.0);
        let facing_up = Pose::new(1.0, 1.0, PI / 2.0);
        assert_relative_eq!(
            facing_up.relative_bearing_to(&Point2::new(0.0, 2.0)),
            PI / 4.0,
            epsilon = 1e-12
        );
    }

    #[test]
    fn isometry_round_trip() {
        let pose = Pose::new(0.3, -0.2, 2.5);
        let back = Pose::from_isometry(&pose.to_isometry());
        assert_relative_eq!(back.x(), pose.x(), epsilon = 1e-12);
        assert_relative_eq!(back.heading, pose.heading, epsilon = 1e-12);
    }
}
