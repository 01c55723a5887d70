//! The desired formation: each robot at its own slot behind the target, an offset
//! across the heading and a distance back from the target, for a team of any size.
//! Side by side (line abreast, the paper's) every slot is at the formation's
//! `target_distance_m`; an arc gives each robot its own distance.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::geometry::{Point2, left_normal, unit};

/// A robot's place in the formation. In a team file: `role = "left"`, `role = "right"`,
/// `role = { offset_m = 0.0 }` (metres to the left of the formation's midline, at the
/// formation's distance; the older `{ offset = 0.0 }` is read too) or
/// `role = { offset_m = 0.0, distance_m = 0.3 }` (its own distance behind the target).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Role {
    /// Left of the heading (robot 1 in the paper): offset +p/2.
    Left,
    /// Right of the heading (robot 2 in the paper): offset -p/2.
    Right,
    /// Any other lateral offset in metres, positive to the left, for larger teams.
    Offset(f64),
    /// An offset and its own distance behind the target along the heading, metres: a
    /// slot of an arc.
    Slot { offset_m: f64, distance_m: f64 },
}

/// Where a robot stands relative to the formation's midpoint, in the formation's
/// frame: `offset_m` to the left of the heading, `forward_m` ahead of the midpoint
/// (the midpoint is `target_distance_m` behind the target, so the slot is
/// `target_distance_m - forward_m` behind it).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Slot {
    pub offset_m: f64,
    pub forward_m: f64,
}

impl Slot {
    /// A slot on the formation's line: side by side.
    pub const fn abreast(offset_m: f64) -> Self {
        Self {
            offset_m,
            forward_m: 0.0,
        }
    }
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
    #[serde(default, skip_serializing_if = "Option::is_none")]
    distance_m: Option<f64>,
}

const ROLE_FORMS: &str = r#"a role is "left", "right", { offset_m = <metres to the left of the midline> } or { offset_m = ..., distance_m = <metres behind the target> }"#;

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
            RoleText::Offset(OffsetText {
                offset_m,
                distance_m: None,
            }) => Ok(Role::Offset(offset_m)),
            RoleText::Offset(OffsetText {
                offset_m,
                distance_m: Some(distance_m),
            }) => Ok(Role::Slot {
                offset_m,
                distance_m,
            }),
        }
    }
}

impl Serialize for Role {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match *self {
            Role::Left => RoleText::Name("left".into()),
            Role::Right => RoleText::Name("right".into()),
            Role::Offset(offset_m) => RoleText::Offset(OffsetText {
                offset_m,
                distance_m: None,
            }),
            Role::Slot {
                offset_m,
                distance_m,
            } => RoleText::Offset(OffsetText {
                offset_m,
                distance_m: Some(distance_m),
            }),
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
    #[error(
        "robots {} and {} stand {gap_m:.3} m apart (offsets {:+.3} and {:+.3} m, {:.3} and {:.3} m behind the target), less than the {min_m:.3} m two 70 mm bodies need; move their offset_m or distance_m apart",
        robots.0, robots.1, slots_m.0.0, slots_m.1.0, slots_m.0.1, slots_m.1.1
    )]
    TooClose {
        robots: (u8, u8),
        /// (offset, distance behind the target) of each.
        slots_m: ((f64, f64), (f64, f64)),
        gap_m: f64,
        min_m: f64,
    },
    #[error(
        "robot {by} would stand {clearance_m:.3} m from robot {robot}'s line of sight to the target, less than the {min_m:.3} m its 70 mm body needs to leave the target in view: move one of them across the heading"
    )]
    Hidden {
        robot: u8,
        by: u8,
        clearance_m: f64,
        min_m: f64,
    },
    #[error(
        "robot {robot}'s role has offset_m = {offset_m:.3} and distance_m = {distance_m:.3}: a slot needs a finite offset and a positive distance behind the target"
    )]
    BadSlot {
        robot: u8,
        offset_m: f64,
        distance_m: f64,
    },
    #[error("formation.{field} = {value} must be a positive finite number")]
    NotPositive { field: &'static str, value: f64 },
}

/// Closest two robot centres may be: two 70 mm bodies plus a centimetre of clearance.
pub const MIN_SEPARATION_M: f64 = 0.08;

/// Closest a robot's centre may be to a teammate's line of sight to the target: its
/// 35 mm radius, the target light's 5 mm and a centimetre of clearance.
pub const LINE_OF_SIGHT_CLEARANCE_M: f64 = 0.05;

impl Role {
    /// Lateral offset from the formation midpoint, positive to the left.
    pub fn lateral_offset_m(&self, formation: &FormationConfig) -> f64 {
        match *self {
            Role::Left => 0.5 * formation.separation_m,
            Role::Right => -0.5 * formation.separation_m,
            Role::Offset(offset) => offset,
            Role::Slot { offset_m, .. } => offset_m,
        }
    }

    /// The robot's slot in the formation's frame.
    pub fn slot(&self, formation: &FormationConfig) -> Slot {
        let offset_m = self.lateral_offset_m(formation);
        match *self {
            Role::Slot { distance_m, .. } => Slot {
                offset_m,
                forward_m: formation.target_distance_m - distance_m,
            },
            _ => Slot::abreast(offset_m),
        }
    }
}

impl From<f64> for Slot {
    /// A lateral offset alone is a slot on the formation's line.
    fn from(offset_m: f64) -> Self {
        Slot::abreast(offset_m)
    }
}

impl FormationConfig {
    /// Position of the robot at `slot` when the formation midpoint is at `midpoint`
    /// with heading `heading`.
    pub fn slot_position(
        midpoint: Point2<f64>,
        heading: f64,
        slot: impl Into<Slot>,
    ) -> Point2<f64> {
        let slot = slot.into();
        midpoint + slot.offset_m * left_normal(heading) + slot.forward_m * unit(heading)
    }

    /// Where the target sits for a formation at `midpoint` with `heading`.
    pub fn target_position(&self, midpoint: Point2<f64>, heading: f64) -> Point2<f64> {
        midpoint + self.target_distance_m * unit(heading)
    }

    /// How far behind the target, along the heading, the robot at `slot` stands.
    pub fn distance_behind(&self, slot: Slot) -> f64 {
        self.target_distance_m - slot.forward_m
    }

    /// Desired relative bearing alpha of the robot at `slot` while the formation goes
    /// straight: -atan(offset / distance), so the left robot looks right of its heading.
    pub fn desired_bearing(&self, slot: impl Into<Slot>) -> f64 {
        let slot = slot.into();
        (-slot.offset_m).atan2(self.distance_behind(slot))
    }

    /// Desired distance from the robot at `slot` to the target.
    pub fn desired_range(&self, slot: impl Into<Slot>) -> f64 {
        let slot = slot.into();
        self.distance_behind(slot).hypot(slot.offset_m)
    }

    /// Crossing angle of the two bearing lines: 2 atan(p / (2 d_m)).
    pub fn crossing_angle(&self) -> f64 {
        2.0 * (0.5 * self.separation_m).atan2(self.target_distance_m)
    }

    /// Checks that every robot of `robots` (radio id, slot or lateral offset) sees the
    /// target with `margin_rad` to spare from `alpha_max_rad`, within the camera range,
    /// that the bodies fit, and that no robot stands on a teammate's line of sight to
    /// the target. (Side by side the gaps keep every body off the others' lines.)
    pub fn check_feasible<S: Copy + Into<Slot>>(
        &self,
        robots: &[(u8, S)],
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
        let slots: Vec<(u8, Slot)> = robots.iter().map(|&(id, s)| (id, s.into())).collect();
        if let Some(&(robot, slot)) = slots.iter().find(|(_, slot)| {
            !(slot.offset_m.is_finite() && self.distance_behind(*slot).is_finite())
                || self.distance_behind(*slot) <= 0.0
        }) {
            return Err(FeasibilityError::BadSlot {
                robot,
                offset_m: slot.offset_m,
                distance_m: self.distance_behind(slot),
            });
        }
        if slots
            .iter()
            .all(|(_, slot)| slot.forward_m == slots[0].1.forward_m)
        {
            Self::check_gaps_across(&slots)?;
        } else {
            self.check_gaps_around(&slots)?;
        }
        for &(robot, slot) in &slots {
            let offset_m = slot.offset_m;
            let bearing = self.desired_bearing(slot).abs();
            if bearing + margin_rad >= alpha_max_rad {
                return Err(FeasibilityError::OutOfView {
                    robot,
                    offset_m,
                    bearing_deg: bearing.to_degrees(),
                    margin_deg: margin_rad.to_degrees(),
                    alpha_max_deg: alpha_max_rad.to_degrees(),
                });
            }
            let range = self.desired_range(slot);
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
        self.check_lines_of_sight(&slots)
    }

    /// Side by side: neighbours across the heading at least a body and its clearance
    /// apart.
    fn check_gaps_across(slots: &[(u8, Slot)]) -> Result<(), FeasibilityError> {
        let mut across: Vec<(u8, f64)> = slots.iter().map(|(id, s)| (*id, s.offset_m)).collect();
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
        Ok(())
    }

    /// Slots at different distances: every two at least a body and its clearance
    /// apart, the closest pair named.
    fn check_gaps_around(&self, slots: &[(u8, Slot)]) -> Result<(), FeasibilityError> {
        let mut closest: Option<(f64, usize, usize)> = None;
        for i in 0..slots.len() {
            for j in i + 1..slots.len() {
                let gap = self.slot_gap_m(slots[i].1, slots[j].1);
                if closest.is_none_or(|(g, _, _)| gap < g) {
                    closest = Some((gap, i, j));
                }
            }
        }
        let Some((gap_m, i, j)) = closest else {
            return Ok(());
        };
        let ((a, sa), (b, sb)) = (slots[i], slots[j]);
        if gap_m == 0.0 {
            return Err(FeasibilityError::SameSlot {
                robots: (a.min(b), a.max(b)),
                offset_m: sa.offset_m,
            });
        }
        if gap_m < MIN_SEPARATION_M - 1e-9 {
            return Err(FeasibilityError::TooClose {
                robots: (a, b),
                slots_m: (
                    (sa.offset_m, self.distance_behind(sa)),
                    (sb.offset_m, self.distance_behind(sb)),
                ),
                gap_m,
                min_m: MIN_SEPARATION_M,
            });
        }
        Ok(())
    }

    fn slot_gap_m(&self, a: Slot, b: Slot) -> f64 {
        let at = |s: Slot| Self::slot_position(Point2::origin(), 0.0, s);
        (at(a) - at(b)).norm()
    }

    /// No robot's body within [`LINE_OF_SIGHT_CLEARANCE_M`] of a teammate's line of
    /// sight to the target (the simulated camera hides the target behind a body).
    fn check_lines_of_sight(&self, slots: &[(u8, Slot)]) -> Result<(), FeasibilityError> {
        let target = self.target_position(Point2::origin(), 0.0);
        for &(robot, slot) in slots {
            let from = Self::slot_position(Point2::origin(), 0.0, slot);
            let line = target - from;
            let length = line.norm();
            if length <= 0.0 {
                continue;
            }
            for &(by, other) in slots {
                if by == robot {
                    continue;
                }
                let at = Self::slot_position(Point2::origin(), 0.0, other);
                let along = (at - from).dot(&line) / length;
                if along <= 0.0 || along >= length {
                    continue;
                }
                let clearance_m = ((at - from) - along * line / length).norm();
                if clearance_m < LINE_OF_SIGHT_CLEARANCE_M {
                    return Err(FeasibilityError::Hidden {
                        robot,
                        by,
                        clearance_m,
                        min_m: LINE_OF_SIGHT_CLEARANCE_M,
                    });
                }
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
        // Side by side, and a slot of an arc 0.1 m farther back.
        let arc = Role::Slot {
            offset_m: 0.06,
            distance_m: 0.30,
        }
        .slot(&formation);
        for slot in [Slot::abreast(0.045), Slot::abreast(-0.045), arc] {
            let robot = FormationConfig::slot_position(midpoint, heading, slot);
            let pose = crate::geometry::Pose {
                position: robot,
                heading,
            };
            assert_relative_eq!(
                pose.relative_bearing_to(&target),
                formation.desired_bearing(slot),
                epsilon = 1e-12
            );
            assert_relative_eq!(
                (target - robot).norm(),
                formation.desired_range(slot),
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

    #[test]
    fn a_slot_s_distance_sets_its_bearing_range_and_place() {
        let formation = FormationConfig::default();
        let role = Role::Slot {
            offset_m: 0.06,
            distance_m: 0.30,
        };
        let slot = role.slot(&formation);
        assert_relative_eq!(slot.forward_m, -0.10, epsilon = 1e-12);
        assert_relative_eq!(formation.distance_behind(slot), 0.30, epsilon = 1e-12);
        assert_relative_eq!(formation.desired_range(slot), 0.30f64.hypot(0.06));
        // Its bearing and range from its place: `desired_bearings_point_at_the_target`.
        // The other roles stand on the formation's line.
        assert_eq!(Role::Left.slot(&formation), Slot::abreast(0.045));
        assert_eq!(Role::Offset(-0.1).slot(&formation), Slot::abreast(-0.1));
    }

    #[test]
    fn slots_off_the_line_need_room_in_the_plane_and_a_clear_line_of_sight() {
        let formation = FormationConfig::default();
        let check = |robots: &[(u8, Slot)]| {
            formation.check_feasible(robots, 18f64.to_radians(), 0.0, (0.03, 0.5))
        };
        let at = |offset_m: f64, distance_m: f64| {
            Role::Slot {
                offset_m,
                distance_m,
            }
            .slot(&formation)
        };
        // A pair and a third robot behind the middle: clear of both lines of sight
        // (0.06 m), but not behind a narrower pair (0.045 m from each line).
        assert_eq!(
            check(&[(1, at(0.06, 0.2)), (2, at(-0.06, 0.2)), (3, at(0.0, 0.3))]),
            Ok(())
        );
        assert!(matches!(
            check(&[(1, at(0.045, 0.2)), (2, at(-0.045, 0.2)), (3, at(0.0, 0.3))]),
            Err(FeasibilityError::Hidden { robot: 3, .. })
        ));
        // 0.06 m across and 0.05 m back: 0.078 m apart, less than two bodies.
        assert_eq!(
            check(&[(1, at(0.045, 0.2)), (2, at(-0.015, 0.25))]),
            Err(FeasibilityError::TooClose {
                robots: (1, 2),
                slots_m: ((0.045, 0.2), (-0.015, 0.25)),
                gap_m: 0.06f64.hypot(0.05),
                min_m: MIN_SEPARATION_M,
            })
        );
        // Exactly two bodies apart in the plane (a 3-4-5 triangle) is allowed.
        assert_eq!(
            check(&[(1, at(0.048, 0.2)), (2, at(-0.016, 0.248))]),
            Ok(())
        );
        // Of several pairs too close, the closest is named: 3 and 4 (0.07 m), not
        // 1 and 2 (0.078 m), which come first.
        let Err(FeasibilityError::TooClose { robots, gap_m, .. }) = check(&[
            (1, at(0.045, 0.2)),
            (2, at(-0.015, 0.25)),
            (3, at(-0.1, 0.3)),
            (4, at(-0.17, 0.3)),
        ]) else {
            panic!("robots too close");
        };
        assert_eq!(robots, (3, 4));
        assert_relative_eq!(gap_m, 0.07, epsilon = 1e-12);
        // Straight behind robot 1: hidden by it, whichever comes first in the file.
        for robots in [
            [(1, at(0.045, 0.2)), (3, at(0.09, 0.4))],
            [(3, at(0.09, 0.4)), (1, at(0.045, 0.2))],
        ] {
            let Err(FeasibilityError::Hidden {
                robot,
                by,
                clearance_m,
                ..
            }) = check(&robots)
            else {
                panic!("robot 3 stands behind robot 1");
            };
            assert_eq!((robot, by), (3, 1));
            assert!(clearance_m < 1e-9, "{clearance_m}");
        }
        // Just clear of it: 0.05 m from the line, on the midline's side.
        let line_clear = {
            let origin = Point2::origin();
            let from = FormationConfig::slot_position(origin, 0.0, at(0.09, 0.4));
            let towards = (formation.target_position(origin, 0.0) - from).normalize();
            let normal = crate::geometry::Vector2::new(-towards.y, towards.x);
            let blocker = from + 0.12 * towards - (LINE_OF_SIGHT_CLEARANCE_M + 1e-6) * normal;
            // Heading 0: x ahead of the midpoint, y to the left.
            (blocker.y, formation.target_distance_m - blocker.x)
        };
        assert_eq!(
            check(&[(3, at(0.09, 0.4)), (1, at(line_clear.0, line_clear.1))]),
            Ok(())
        );
        assert!(matches!(
            check(&[(1, at(0.0, 0.0))]),
            Err(FeasibilityError::BadSlot { robot: 1, .. })
        ));
        assert!(matches!(
            check(&[(1, at(f64::NAN, 0.2))]),
            Err(FeasibilityError::BadSlot { robot: 1, .. })
        ));
    }
}
