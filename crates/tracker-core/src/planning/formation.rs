//! The desired formation: robots side by side across the heading, the target straight
//! ahead of their midpoint.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::geometry::{Point2, left_normal, unit};

/// A robot's place in the formation.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Role {
    /// Left of the heading (robot 1 in the paper): offset +p/2.
    Left,
    /// Right of the heading (robot 2 in the paper): offset -p/2.
    Right,
    /// Any other lateral offset in metres, positive to the left, for larger teams.
    Offset(f64),
}

/// Formation shape, in the algorithm note's symbols.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct FormationConfig {
    /// p: separation between the two robots.
    pub separation_m: f64,
    /// d_m: distance from the midpoint to the target.
    pub target_distance_m: f64,
}

impl Default for FormationConfig {
    fn default() -> Self {
        Self {
            separation_m: 0.09,
            target_distance_m: 0.20,
        }
    }
}

/// Why a formation cannot work with the given camera.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FeasibilityError {
    #[error(
        "formation.separation_m = {separation_m} m leaves less than {min_m} m between robot centres (bodies are 70 mm wide)"
    )]
    TooNarrow { separation_m: f64, min_m: f64 },
    #[error(
        "formation puts the target {bearing_deg:.1} deg off a camera axis; with a {margin_deg:.1} deg margin that exceeds the {alpha_max_deg:.1} deg half view"
    )]
    OutOfView {
        bearing_deg: f64,
        margin_deg: f64,
        alpha_max_deg: f64,
    },
    #[error(
        "formation puts the target {range_m:.3} m from a robot, outside the camera's {min_m:.3}..{max_m:.3} m range"
    )]
    OutOfRange {
        range_m: f64,
        min_m: f64,
        max_m: f64,
    },
    #[error("formation.{field} = {value} must be a positive finite number")]
    NotPositive { field: &'static str, value: f64 },
}

/// Closest two robot centres may be: two 70 mm bodies plus a centimetre of clearance.
pub const MIN_SEPARATION_M: f64 = 0.08;

impl Role {
    /// Lateral offset from the formation midpoint, positive to the left.
    pub fn lateral_offset_m(&self, formation: &FormationConfig) -> f64 {
        match *self {
            Role::Left => 0.5 * formation.separation_m,
            Role::Right => -0.5 * formation.separation_m,
            Role::Offset(offset) => offset,
        }
    }
}

impl FormationConfig {
    /// Position of the robot with lateral offset `offset_m` when the formation midpoint
    /// is at `midpoint` with heading `heading`.
    pub fn slot_position(midpoint: Point2<f64>, heading: f64, offset_m: f64) -> Point2<f64> {
        midpoint + offset_m * left_normal(heading)
    }

    /// Where the target sits for a formation at `midpoint` with `heading`.
    pub fn target_position(&self, midpoint: Point2<f64>, heading: f64) -> Point2<f64> {
        midpoint + self.target_distance_m * unit(heading)
    }

    /// Desired relative bearing alpha of the robot at lateral offset `offset_m`:
    /// -atan(offset / d_m), so the left robot looks right of its heading.
    pub fn desired_bearing(&self, offset_m: f64) -> f64 {
        (-offset_m).atan2(self.target_distance_m)
    }

    /// Desired distance from the robot at `offset_m` to the target.
    pub fn desired_range(&self, offset_m: f64) -> f64 {
        self.target_distance_m.hypot(offset_m)
    }

    /// Crossing angle of the two bearing lines: 2 atan(p / (2 d_m)).
    pub fn crossing_angle(&self) -> f64 {
        2.0 * (0.5 * self.separation_m).atan2(self.target_distance_m)
    }

    /// Checks that every robot in `offsets_m` sees the target with `margin_rad` to spare
    /// from `alpha_max_rad`, within the camera range, and that the robots fit.
    pub fn check_feasible(
        &self,
        offsets_m: &[f64],
        alpha_max_rad: f64,
        margin_rad: f64,
        range_m: (f64, f64),
    ) -> Result<(), FeasibilityError> {
        for (field, value) in [
            ("separation_m", self.separation_m),
            ("target_distance_m", self.target_distance_m),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(FeasibilityError::NotPositive { field, value });
            }
        }
        let mut sorted: Vec<f64> = offsets_m.to_vec();
        sorted.sort_by(f64::total_cmp);
        for pair in sorted.windows(2) {
            let gap = pair[1] - pair[0];
            if gap < MIN_SEPARATION_M {
                return Err(FeasibilityError::TooNarrow {
                    separation_m: gap,
                    min_m: MIN_SEPARATION_M,
                });
            }
        }
        for &offset in offsets_m {
            let bearing = self.desired_bearing(offset).abs();
            if bearing + margin_rad >= alpha_max_rad {
                return Err(FeasibilityError::OutOfView {
                    bearing_deg: bearing.to_degrees(),
                    margin_deg: margin_rad.to_degrees(),
                    alpha_max_deg: alpha_max_rad.to_degrees(),
                });
            }
            let range = self.desired_range(offset);
            if range < range_m.0 || range > range_m.1 {
                return Err(FeasibilityError::OutOfRange {
                    range_m: range,
                    min_m: range_m.0,
                    max_m: range_m.1,
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn default_formation_matches_the_note() {
        // p = 0.09, d_m = 0.20: alpha = atan(0.045 / 0.2) = 12.68 deg, crossing 25.4 deg.
        let formation = FormationConfig::default();
        let left = Role::Left.lateral_offset_m(&formation);
        assert_relative_eq!(
            formation.desired_bearing(left).to_degrees(),
            -12.680,
            epsilon = 1e-3
        );
        assert_relative_eq!(
            formation.desired_bearing(-left).to_degrees(),
            12.680,
            epsilon = 1e-3
        );
        assert_relative_eq!(
            formation.crossing_angle().to_degrees(),
            25.361,
            epsilon = 1e-3
        );
        assert_relative_eq!(formation.desired_range(left), 0.205, epsilon = 1e-3);
    }

    #[test]
    fn slots_are_perpendicular_to_the_heading() {
        // Erratum: the paper's offset (p cos theta, -p sin theta) is not perpendicular.
        let midpoint = Point2::new(1.0, 2.0);
        let heading = 0.7;
        let left = FormationConfig::slot_position(midpoint, heading, 0.045);
        let right = FormationConfig::slot_position(midpoint, heading, -0.045);
        let across = left - right;
        assert_relative_eq!(across.norm(), 0.09, epsilon = 1e-12);
        assert_relative_eq!(across.dot(&unit(heading)), 0.0, epsilon = 1e-12);
        // Left of the heading: positive cross product.
        let forward = unit(heading);
        assert!(forward.x * across.y - forward.y * across.x > 0.0);
    }

    #[test]
    fn desired_bearings_point_at_the_target() {
        let formation = FormationConfig::default();
        let midpoint = Point2::new(0.0, 0.0);
        let heading = -1.1;
        let target = formation.target_position(midpoint, heading);
        for offset in [0.045, -0.045] {
            let robot = FormationConfig::slot_position(midpoint, heading, offset);
            let pose = crate::geometry::Pose {
                position: robot,
                heading,
            };
            assert_relative_eq!(
                pose.relative_bearing_to(&target),
                formation.desired_bearing(offset),
                epsilon = 1e-12
            );
        }
    }

    #[test]
    fn feasibility_rejects_what_the_camera_cannot_see() {
        let alpha_max = 18f64.to_radians();
        let range = (0.03, 0.25);
        let formation = FormationConfig::default();
        assert!(
            formation
                .check_feasible(&[0.045, -0.045], alpha_max, 3f64.to_radians(), range)
                .is_ok()
        );
        let wide = FormationConfig {
            separation_m: 0.16,
            target_distance_m: 0.20,
        };
        assert!(matches!(
            wide.check_feasible(&[0.08, -0.08], alpha_max, 3f64.to_radians(), range),
            Err(FeasibilityError::OutOfView { .. })
        ));
        let far = FormationConfig {
            separation_m: 0.09,
            target_distance_m: 0.30,
        };
        assert!(matches!(
            far.check_feasible(&[0.045, -0.045], alpha_max, 0.0, range),
            Err(FeasibilityError::OutOfRange { .. })
        ));
        assert!(matches!(
            formation.check_feasible(&[0.03, -0.03], alpha_max, 0.0, range),
            Err(FeasibilityError::TooNarrow { .. })
        ));
        let negative = FormationConfig {
            separation_m: -0.09,
            target_distance_m: 0.2,
        };
        assert!(matches!(
            negative.check_feasible(&[0.045, -0.045], alpha_max, 0.0, range),
            Err(FeasibilityError::NotPositive { .. })
        ));
    }

    #[test]
    fn feasibility_refuses_a_zero_dimension() {
        let alpha_max = 18f64.to_radians();
        for (separation_m, target_distance_m) in [(0.0, 0.2), (0.09, 0.0)] {
            let formation = FormationConfig {
                separation_m,
                target_distance_m,
            };
            assert!(matches!(
                formation.check_feasible(&[0.045, -0.045], alpha_max, 0.0, (0.03, 0.25)),
                Err(FeasibilityError::NotPositive { .. })
            ));
        }
    }

    #[test]
    fn robots_exactly_the_minimum_apart_fit() {
        // 0.04 - (-0.04) is exactly the f64 nearest 0.08: the minimum itself is allowed.
        let formation = FormationConfig::default();
        let feasible =
            formation.check_feasible(&[0.04, -0.04], 18f64.to_radians(), 0.0, (0.03, 0.25));
        assert_eq!(feasible, Ok(()));
    }

    #[test]
    fn the_margin_narrows_the_view() {
        // The default robots see the target 12.68 deg off axis: with 18 deg of half view a
        // 5 deg margin fits, a 6 deg margin does not.
        let formation = FormationConfig::default();
        let check = |margin_deg: f64| {
            formation.check_feasible(
                &[0.045, -0.045],
                18f64.to_radians(),
                margin_deg.to_radians(),
                (0.03, 0.25),
            )
        };
        assert_eq!(check(5.0), Ok(()));
        assert!(matches!(
            check(6.0),
            Err(FeasibilityError::OutOfView { .. })
        ));
    }

    #[test]
    fn feasibility_rejects_a_target_too_close_and_accepts_the_range_limits() {
        let formation = FormationConfig::default();
        let alpha_max = 18f64.to_radians();
        let offsets = [0.045, -0.045];
        // Both robots are hypot(0.2, 0.045) = 0.205 m from the target.
        assert!(matches!(
            formation.check_feasible(&offsets, alpha_max, 0.0, (0.21, 0.5)),
            Err(FeasibilityError::OutOfRange { .. })
        ));
        let range = formation.desired_range(0.045);
        assert_eq!(
            formation.check_feasible(&offsets, alpha_max, 0.0, (range, range)),
            Ok(())
        );
    }
}
