//! The desired formation: robots side by side across the heading, the target straight
//! ahead of their midpoint, for a team of any size.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::geometry::{Point2, left_normal, unit};

/// A robot's place in the formation. In a team file: `role = "left"`, `role = "right"`
/// or `role = { offset_m = 0.0 }` (metres to the left of the formation's midline; the
/// older `{ offset = 0.0 }` is read too).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Role {
    /// Left of the heading (robot 1 in the paper): offset +p/2.
    Left,
    /// Right of the heading (robot 2 in the paper): offset -p/2.
    Right,
    /// Any other lateral offset in metres, positive to the left, for larger teams.
    Offset(f64),
}

/// What a role says, how a team file writes it.
#[derive(Deserialize, Serialize)]
#[serde(untagged)]
enum RoleText {
    Name(String),
    Offset(OffsetText),
}

#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct OffsetText {
    #[serde(alias = "offset")]
    offset_m: f64,
}

const ROLE_FORMS: &str =
    r#"a role is "left", "right" or { offset_m = <metres to the left of the midline> }"#;

impl<'de> Deserialize<'de> for Role {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        use serde::de::Error as _;
        let text = RoleText::deserialize(deserializer)
            .map_err(|_| D::Error::custom(format!("not a role: {ROLE_FORMS}")))?;
        match text {
            RoleText::Name(name) => match name.as_str() {
                "left" => Ok(Role::Left),
                "right" => Ok(Role::Right),
                "offset" => Err(D::Error::custom(format!(
                    r#"role "offset" needs its offset: write role = {{ offset_m = 0.0 }}; {ROLE_FORMS}"#
                ))),
                other => Err(D::Error::custom(format!(
                    "role {other:?} is not known: {ROLE_FORMS}"
                ))),
            },
            RoleText::Offset(OffsetText { offset_m }) => Ok(Role::Offset(offset_m)),
        }
    }
}

impl Serialize for Role {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match *self {
            Role::Left => RoleText::Name("left".into()),
            Role::Right => RoleText::Name("right".into()),
            Role::Offset(offset_m) => RoleText::Offset(OffsetText { offset_m }),
        }
        .serialize(serializer)
    }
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

/// Why a formation cannot work with the given camera, naming the robots it is about
/// (by radio id) and the constraint that fails.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FeasibilityError {
    #[error(
        "robots {} and {} stand {gap_m:.3} m apart across the heading (offsets {:+.3} and {:+.3} m), less than the {min_m:.3} m two 70 mm bodies need; widen formation.separation_m or their offset_m",
        robots.0, robots.1, offsets_m.0, offsets_m.1
    )]
    TooNarrow {
        robots: (u8, u8),
        offsets_m: (f64, f64),
        gap_m: f64,
        min_m: f64,
    },
    #[error(
        "robots {} and {} have the same place in the formation (offset {offset_m:+.3} m): give each robot its own role, \"left\", \"right\" or {{ offset_m = ... }}",
        robots.0, robots.1
    )]
    SameSlot { robots: (u8, u8), offset_m: f64 },
    #[error(
        "robot {robot} (offset {offset_m:+.3} m) would see the target {bearing_deg:.1} deg off its camera axis; with the {margin_deg:.1} deg margin that passes the {alpha_max_deg:.1} deg half view: bring it nearer the midline or the target farther (formation.target_distance_m)"
    )]
    OutOfView {
        robot: u8,
        offset_m: f64,
        bearing_deg: f64,
        margin_deg: f64,
        alpha_max_deg: f64,
    },
    #[error(
        "robot {robot} (offset {offset_m:+.3} m) would be {range_m:.3} m from the target, outside the camera's {min_m:.3}..{max_m:.3} m range (tracker.camera.min_range_m, max_range_m)"
    )]
    OutOfRange {
        robot: u8,
        offset_m: f64,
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

    /// Checks that every robot of `robots` (radio id, lateral offset) sees the target
    /// with `margin_rad` to spare from `alpha_max_rad`, within the camera range, and
    /// that the bodies fit. (Side by side, no robot can stand on a teammate's line of
    /// sight once these hold: the gaps keep it a body's width off.)
    pub fn check_feasible(
        &self,
        robots: &[(u8, f64)],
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
        let mut across: Vec<(u8, f64)> = robots.to_vec();
        across.sort_by(|a, b| a.1.total_cmp(&b.1));
        for pair in across.windows(2) {
            let ((left_id, left), (right_id, right)) = (pair[1], pair[0]);
            let gap_m = left - right;
            if gap_m == 0.0 {
                return Err(FeasibilityError::SameSlot {
                    robots: (left_id.min(right_id), left_id.max(right_id)),
                    offset_m: left,
                });
            }
            // A nanometre of slack: offsets written as 0.04 and 0.12 differ by a hair
            // less than 0.08 in binary.
            if gap_m < MIN_SEPARATION_M - 1e-9 {
                return Err(FeasibilityError::TooNarrow {
                    robots: (left_id, right_id),
                    offsets_m: (left, right),
                    gap_m,
                    min_m: MIN_SEPARATION_M,
                });
            }
        }
        for &(robot, offset_m) in robots {
            let bearing = self.desired_bearing(offset_m).abs();
            if bearing + margin_rad >= alpha_max_rad {
                return Err(FeasibilityError::OutOfView {
                    robot,
                    offset_m,
                    bearing_deg: bearing.to_degrees(),
                    margin_deg: margin_rad.to_degrees(),
                    alpha_max_deg: alpha_max_rad.to_degrees(),
                });
            }
            let range = self.desired_range(offset_m);
            if range < range_m.0 || range > range_m.1 {
                return Err(FeasibilityError::OutOfRange {
                    robot,
                    offset_m,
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
                .check_feasible(
                    &[(1, 0.045), (2, -0.045)],
                    alpha_max,
                    3f64.to_radians(),
                    range
                )
                .is_ok()
        );
        let wide = FormationConfig {
            separation_m: 0.16,
            target_distance_m: 0.20,
        };
        assert!(matches!(
            wide.check_feasible(
                &[(1, 0.08), (2, -0.08)],
                alpha_max,
                3f64.to_radians(),
                range
            ),
            Err(FeasibilityError::OutOfView { .. })
        ));
        let far = FormationConfig {
            separation_m: 0.09,
            target_distance_m: 0.30,
        };
        assert!(matches!(
            far.check_feasible(&[(1, 0.045), (2, -0.045)], alpha_max, 0.0, range),
            Err(FeasibilityError::OutOfRange { .. })
        ));
        assert!(matches!(
            formation.check_feasible(&[(1, 0.03), (2, -0.03)], alpha_max, 0.0, range),
            Err(FeasibilityError::TooNarrow { .. })
        ));
        let negative = FormationConfig {
            separation_m: -0.09,
            target_distance_m: 0.2,
        };
        assert!(matches!(
            negative.check_feasible(&[(1, 0.045), (2, -0.045)], alpha_max, 0.0, range),
            Err(FeasibilityError::NotPositive { .. })
        ));
    }

    #[test]
    fn feasibility_names_the_robots_it_is_about() {
        let formation = FormationConfig::default();
        let alpha_max = 18f64.to_radians();
        let range = (0.03, 0.25);
        let check = |robots: &[(u8, f64)]| formation.check_feasible(robots, alpha_max, 0.0, range);
        // Robot 7 between 1 and 2: 0.045 m from each; the first gap found is 7 over 2.
        assert_eq!(
            check(&[(1, 0.045), (2, -0.045), (7, 0.0)]),
            Err(FeasibilityError::TooNarrow {
                robots: (7, 2),
                offsets_m: (0.0, -0.045),
                gap_m: 0.045,
                min_m: MIN_SEPARATION_M,
            })
        );
        assert_eq!(
            check(&[(3, 0.045), (2, -0.045), (1, 0.045)]),
            Err(FeasibilityError::SameSlot {
                robots: (1, 3),
                offset_m: 0.045,
            })
        );
        let Err(FeasibilityError::OutOfView {
            robot, offset_m, ..
        }) = check(&[(1, 0.045), (2, -0.045), (5, -0.2)])
        else {
            panic!("robot 5 cannot see the target");
        };
        assert_eq!((robot, offset_m), (5, -0.2));
        let far = FormationConfig {
            separation_m: 0.09,
            target_distance_m: 0.245,
        };
        // Robot 1 is 0.249 m from the target, robot 4 0.252 m.
        let Err(FeasibilityError::OutOfRange { robot, range_m, .. }) =
            far.check_feasible(&[(1, 0.045), (4, -0.06)], alpha_max, 0.0, range)
        else {
            panic!("robot 4 is beyond the range");
        };
        assert_eq!(robot, 4);
        assert!((range_m - 0.245f64.hypot(0.06)).abs() < 1e-12);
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
                formation.check_feasible(&[(1, 0.045), (2, -0.045)], alpha_max, 0.0, (0.03, 0.25)),
                Err(FeasibilityError::NotPositive { .. })
            ));
        }
    }

    #[test]
    fn robots_exactly_the_minimum_apart_fit() {
        // 0.04 - (-0.04) is exactly the f64 nearest 0.08: the minimum itself is allowed.
        let formation = FormationConfig::default();
        let feasible = formation.check_feasible(
            &[(1, 0.04), (2, -0.04)],
            18f64.to_radians(),
            0.0,
            (0.03, 0.25),
        );
        assert_eq!(feasible, Ok(()));
    }

    #[test]
    fn the_margin_narrows_the_view() {
        // The default robots see the target 12.68 deg off axis: with 18 deg of half view a
        // 5 deg margin fits, a 6 deg margin does not.
        let formation = FormationConfig::default();
        let check = |margin_deg: f64| {
            formation.check_feasible(
                &[(1, 0.045), (2, -0.045)],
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
        let offsets = [(1, 0.045), (2, -0.045)];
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
