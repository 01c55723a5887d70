//! One planner event: re-anchor the formation and choose (v_m, omega_m) until the next.

use serde::{Deserialize, Serialize};

use super::arc::ReferenceArc;
use super::formation::{FormationConfig, Slot};
use crate::estimation::TargetEstimate;
use crate::geometry::{Point2, Pose, direction, left_normal, unit, wrap_angle};
use crate::time::{Span, Time};

/// How the formation's start points are chosen at an event (paper section III.A).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Reanchoring {
    /// Strategy 1 (the paper's): keep the robots' actual midpoint, turn the formation
    /// to face the target estimate.
    #[default]
    TowardsTarget,
    /// Strategy 2: heading along the target's estimated motion, midpoint d_m behind it.
    BehindTarget,
}

/// How (v_m, omega_m) are chosen for the interval (algorithm note section 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum StepReading {
    /// (a) Formation-keeping velocities with the estimated target velocity, plus a term
    /// that closes part of the distance error over the interval.
    #[default]
    FeedForward,
    /// (b) The constant-curvature arc from the start point through the desired midpoint
    /// at the next event.
    WaypointArc,
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    pub reanchoring: Reanchoring,
    pub reading: StepReading,
    /// k_d in (0, 1]: the share of the distance error closed per interval.
    pub distance_gain: f64,
    /// Below this estimated target speed strategy 2 has no heading and falls back to 1.
    pub min_heading_speed_mps: f64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            reanchoring: Reanchoring::TowardsTarget,
            reading: StepReading::FeedForward,
            distance_gain: 0.5,
            min_heading_speed_mps: 0.005,
        }
    }
}

/// A robot's position at the event and its slot in the formation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TeammatePosition {
    pub position: Point2<f64>,
    pub slot: Slot,
}

/// The formation's plan for one interval, shared by all robots.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EventPlan {
    /// t_k.
    pub time: Time,
    /// t_{k+1} - t_k.
    pub period: Span,
    /// (x_m^f, y_m^f, theta^f): the re-anchored formation midpoint.
    pub midpoint_start: Pose,
    pub midpoint_speed_mps: f64,
    pub midpoint_turn_rate_rad_s: f64,
    /// The target estimate the plan used, at the event time.
    pub target: TargetEstimate,
    /// The target extrapolated to the next event.
    pub predicted_target: Point2<f64>,
}

impl EventPlan {
    /// The reference arc of the robot at `slot` ([`slot_arc`]).
    pub fn arc_for(&self, slot: impl Into<Slot>) -> ReferenceArc {
        slot_arc(
            self.midpoint_start,
            self.midpoint_speed_mps,
            self.midpoint_turn_rate_rad_s,
            (self.time, self.period),
            slot.into(),
        )
    }

    /// How far the path of the robot at `slot` heads off the formation's heading
    /// ([`heading_offset`]).
    pub fn heading_offset_for(&self, slot: Slot) -> f64 {
        heading_offset(self.midpoint_speed_mps, self.midpoint_turn_rate_rad_s, slot)
    }
}

/// The path the robot at `slot` takes while the formation's midpoint starts at
/// `midpoint_start` and moves at `speed_mps` and `turn_rate_rad_s` over `interval`
/// (start, length): its slot's path with the formation turning as one body. Side by
/// side that is paper (6), v_i = v_m - omega_m * offset, omega_i = omega_m, heading the
/// formation's heading. A slot ahead of the midpoint by f also moves sideways at
/// omega_m * f, so its path heads [`heading_offset`] off the formation's heading.
pub fn slot_arc(
    midpoint_start: Pose,
    speed_mps: f64,
    turn_rate_rad_s: f64,
    interval: (Time, Span),
    slot: Slot,
) -> ReferenceArc {
    let heading = midpoint_start.heading;
    let along = speed_mps - turn_rate_rad_s * slot.offset_m;
    let offset = heading_offset(speed_mps, turn_rate_rad_s, slot);
    ReferenceArc {
        start: Pose {
            position: FormationConfig::slot_position(midpoint_start.position, heading, slot),
            heading: wrap_angle(heading + offset),
        },
        speed_mps: along / offset.cos(),
        turn_rate_rad_s,
        start_time: interval.0,
        duration: interval.1,
    }
}

/// How far the path of the robot at `slot` heads off the formation's heading, rad,
/// while the midpoint moves at `speed_mps` and turns at `turn_rate_rad_s`: its bearing
/// to the target is that much less than its desired bearing on a straight plan. Zero
/// side by side; kept within 60 degrees either way (a slot that would go sideways
/// faster than forwards turns with the formation instead).
pub fn heading_offset(speed_mps: f64, turn_rate_rad_s: f64, slot: Slot) -> f64 {
    let along = speed_mps - turn_rate_rad_s * slot.offset_m;
    let sideways = turn_rate_rad_s * slot.forward_m;
    if sideways == 0.0 || along == 0.0 {
        return 0.0;
    }
    (sideways / along)
        .atan()
        .clamp(-MAX_HEADING_OFFSET_RAD, MAX_HEADING_OFFSET_RAD)
}

/// See [`heading_offset`].
const MAX_HEADING_OFFSET_RAD: f64 = std::f64::consts::FRAC_PI_3;

/// Plans the interval [time, time + period] from the target estimate at `time`
/// and the robots' positions (every robot of the formation that is known, own included).
pub fn plan_event(
    config: &PlannerConfig,
    formation: &FormationConfig,
    target: &TargetEstimate,
    robots: &[TeammatePosition],
    time: Time,
    period: Span,
) -> EventPlan {
    let period_s = period.as_secs_f64();
    let midpoint_start = reanchor(config, formation, target, robots);
    let (speed, turn_rate) = match config.reading {
        StepReading::FeedForward => {
            feed_forward(config, formation, target, &midpoint_start, period_s)
        }
        StepReading::WaypointArc => waypoint_arc(formation, target, &midpoint_start, period_s),
    };
    EventPlan {
        time,
        period,
        midpoint_start,
        midpoint_speed_mps: speed,
        midpoint_turn_rate_rad_s: turn_rate,
        target: *target,
        predicted_target: target.position + target.velocity * period_s,
    }
}

/// The formation midpoint and heading the interval starts from.
fn reanchor(
    config: &PlannerConfig,
    formation: &FormationConfig,
    target: &TargetEstimate,
    robots: &[TeammatePosition],
) -> Pose {
    let speed = target.velocity.norm();
    if config.reanchoring == Reanchoring::BehindTarget && speed >= config.min_heading_speed_mps {
        let heading = direction(&target.velocity);
        return Pose {
            position: target.position - formation.target_distance_m * unit(heading),
            heading,
        };
    }
    // Strategy 1. With no robot known (cannot happen in the tracker, which always knows
    // itself) the formation would sit d_m behind the target.
    let count = robots.len().max(1) as f64;
    let centroid = robots
        .iter()
        .fold(Point2::origin(), |sum, r| sum + r.position.coords / count);
    let mean_offset = robots.iter().map(|r| r.slot.offset_m).sum::<f64>() / count;
    let mean_forward = robots.iter().map(|r| r.slot.forward_m).sum::<f64>() / count;
    let heading = direction(&(target.position - centroid));
    // Slots need not be symmetric: the midpoint is where the slot (0, 0) would stand.
    Pose {
        position: centroid - mean_offset * left_normal(heading) - mean_forward * unit(heading),
        heading,
    }
}

/// Reading (a): the formation-keeping velocities of the algorithm note, section 3.
fn feed_forward(
    config: &PlannerConfig,
    formation: &FormationConfig,
    target: &TargetEstimate,
    midpoint: &Pose,
    period_s: f64,
) -> (f64, f64) {
    let to_target = target.position - midpoint.position;
    let distance = to_target.norm();
    if distance < 1e-3 {
        return (0.0, 0.0);
    }
    let beta_m = direction(&to_target);
    // Strategy 1 makes alpha_m zero; strategy 2 can leave it anywhere, and 1/cos alpha_m
    // must stay bounded.
    let alpha_m = wrap_angle(beta_m - midpoint.heading).clamp(-1.2, 1.2);
    let velocity = target.velocity;
    let mut speed = velocity.dot(&unit(beta_m)) / alpha_m.cos();
    let turn_rate = (speed * alpha_m.sin() + velocity.dot(&left_normal(beta_m))) / distance;
    speed += config.distance_gain * (distance - formation.target_distance_m) / period_s;
    (speed, turn_rate)
}

/// Reading (b): the constant-curvature arc through the desired midpoint at t_{k+1}.
fn waypoint_arc(
    formation: &FormationConfig,
    target: &TargetEstimate,
    midpoint: &Pose,
    period_s: f64,
) -> (f64, f64) {
    let predicted = target.position + target.velocity * period_s;
    let goal_heading = direction(&(predicted - midpoint.position));
    let goal = predicted - formation.target_distance_m * unit(goal_heading);
    let chord = goal - midpoint.position;
    let length = chord.norm();
    if length < 1e-6 {
        return (0.0, 0.0);
    }
    // An arc turning by 2 phi has chord direction theta + phi and length 2R sin(phi).
    let mut phi = wrap_angle(direction(&chord) - midpoint.heading);
    let mut sign = 1.0;
    if phi.cos() < 0.0 {
        // The goal is behind: reverse along the arc instead of turning more than pi.
        phi = wrap_angle(phi - std::f64::consts::PI);
        sign = -1.0;
    }
    let arc_length = if phi.abs() < 1e-9 {
        length
    } else {
        length * phi / phi.sin()
    };
    (sign * arc_length / period_s, 2.0 * phi / period_s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Vector2;
    use approx::assert_relative_eq;

    fn estimate(x: f64, y: f64, vx: f64, vy: f64) -> TargetEstimate {
        TargetEstimate {
            time: Time::ZERO,
            position: Point2::new(x, y),
            velocity: Vector2::new(vx, vy),
            position_covariance: None,
            velocity_covariance: None,
        }
    }

    fn pair(left: Point2<f64>, right: Point2<f64>) -> [TeammatePosition; 2] {
        [
            TeammatePosition {
                position: left,
                slot: Slot::abreast(0.045),
            },
            TeammatePosition {
                position: right,
                slot: Slot::abreast(-0.045),
            },
        ]
    }

    #[test]
    fn strategy_one_faces_the_target_from_the_actual_midpoint() {
        let config = PlannerConfig::default();
        let formation = FormationConfig::default();
        // Robots at (0, 0.05) and (0, -0.03): midpoint (0, 0.01); target (0.2, 0.21).
        let robots = pair(Point2::new(0.0, 0.05), Point2::new(0.0, -0.03));
        let plan = plan_event(
            &config,
            &formation,
            &estimate(0.2, 0.21, 0.0, 0.0),
            &robots,
            Time::from_millis(1000),
            Span::from_millis(500),
        );
        assert_relative_eq!(plan.midpoint_start.x(), 0.0, epsilon = 1e-12);
        assert_relative_eq!(plan.midpoint_start.y(), 0.01, epsilon = 1e-12);
        assert_relative_eq!(
            plan.midpoint_start.heading,
            std::f64::consts::FRAC_PI_4,
            epsilon = 1e-12
        );
        // Start points at +/- p/2 across the heading (the corrected offsets).
        let left = plan.arc_for(0.045).start.position;
        let expected = Point2::new(-0.045 / 2f64.sqrt(), 0.01 + 0.045 / 2f64.sqrt());
        assert_relative_eq!(left.x, expected.x, epsilon = 1e-12);
        assert_relative_eq!(left.y, expected.y, epsilon = 1e-12);
    }

    #[test]
    fn feed_forward_by_hand() {
        // Midpoint at the origin heading +x, target 0.25 m ahead moving (0.03, 0.02):
        // alpha_m = 0, v_m = 0.03 + 0.5 * (0.25 - 0.20) / 0.5 = 0.08,
        // omega_m = 0.02 / 0.25 = 0.08; left robot v = 0.08 - 0.08 * 0.045 = 0.0764.
        let config = PlannerConfig::default();
        let formation = FormationConfig::default();
        let robots = pair(Point2::new(0.0, 0.045), Point2::new(0.0, -0.045));
        let plan = plan_event(
            &config,
            &formation,
            &estimate(0.25, 0.0, 0.03, 0.02),
            &robots,
            Time::ZERO,
            Span::from_millis(500),
        );
        assert_relative_eq!(plan.midpoint_speed_mps, 0.08, epsilon = 1e-12);
        assert_relative_eq!(plan.midpoint_turn_rate_rad_s, 0.08, epsilon = 1e-12);
        assert_relative_eq!(plan.arc_for(0.045).speed_mps, 0.0764, epsilon = 1e-12);
        assert_relative_eq!(plan.arc_for(-0.045).speed_mps, 0.0836, epsilon = 1e-12);
    }

    #[test]
    fn formation_keeping_velocities_hold_the_formation() {
        // Integrate the rigid formation under (v_m, omega_m) recomputed continuously
        // with k_d = 0 and check that d_m and alpha_m stay constant for a target on a
        // circle.
        let formation = FormationConfig::default();
        let config = PlannerConfig {
            distance_gain: 0.0,
            ..PlannerConfig::default()
        };
        let target_at = |t: f64| {
            let omega = 0.03 / 0.4;
            (
                Point2::new(0.4 * (omega * t).cos(), 0.4 * (omega * t).sin()),
                Vector2::new(-0.03 * (omega * t).sin(), 0.03 * (omega * t).cos()),
            )
        };
        let (t0, v0) = target_at(0.0);
        // Start in formation, target straight ahead (alpha_m = 0) at d_m.
        let mut midpoint = Pose {
            position: t0 - 0.2 * unit(0.3),
            heading: 0.3,
        };
        let _ = v0;
        let dt = 1e-3;
        for step in 0..20_000 {
            let t = step as f64 * dt;
            let (position, velocity) = target_at(t);
            let target = TargetEstimate {
                time: Time::from_secs_f64(t).expect("test time"),
                position,
                velocity,
                position_covariance: None,
                velocity_covariance: None,
            };
            let (v, omega) = feed_forward(&config, &formation, &target, &midpoint, 0.5);
            midpoint = crate::odometry::advance(midpoint, v * dt, omega * dt);
        }
        let (position, _) = target_at(20.0);
        assert_relative_eq!((position - midpoint.position).norm(), 0.2, epsilon = 1e-4);
        assert_relative_eq!(
            wrap_angle(midpoint.bearing_to(&position) - midpoint.heading),
            0.0,
            epsilon = 1e-3
        );
    }

    #[test]
    fn asymmetric_offsets_put_the_midpoint_where_offset_zero_stands() {
        // A left robot at +0.09 and a centre robot at 0, target straight ahead of their
        // centroid (0, 0.045): the midpoint is the centre robot itself.
        let robots = [
            TeammatePosition {
                position: Point2::new(0.0, 0.09),
                slot: Slot::abreast(0.09),
            },
            TeammatePosition {
                position: Point2::new(0.0, 0.0),
                slot: Slot::abreast(0.0),
            },
        ];
        let plan = plan_event(
            &PlannerConfig::default(),
            &FormationConfig::default(),
            &estimate(0.5, 0.045, 0.0, 0.0),
            &robots,
            Time::ZERO,
            Span::from_millis(500),
        );
        assert_relative_eq!(plan.midpoint_start.heading, 0.0, epsilon = 1e-12);
        assert_relative_eq!(
            plan.midpoint_start.position,
            Point2::new(0.0, 0.0),
            epsilon = 1e-12
        );
        assert_relative_eq!(
            plan.arc_for(0.09).start.position,
            Point2::new(0.0, 0.09),
            epsilon = 1e-12
        );
    }

    #[test]
    fn the_predicted_target_is_the_estimate_one_period_on() {
        let robots = pair(Point2::new(0.0, 0.045), Point2::new(0.0, -0.045));
        let plan = plan_event(
            &PlannerConfig::default(),
            &FormationConfig::default(),
            &estimate(0.25, 0.1, 0.03, -0.02),
            &robots,
            Time::ZERO,
            Span::from_millis(500),
        );
        assert_relative_eq!(
            plan.predicted_target,
            Point2::new(0.265, 0.09),
            epsilon = 1e-12
        );
    }

    #[test]
    fn feed_forward_holds_distance_and_bearing_with_the_target_off_the_axis() {
        // alpha_m = pi/4, so the 1/cos alpha_m and sin alpha_m terms matter. With k_d = 0
        // the velocities keep d and alpha_m still: their rates vanish to first order.
        let config = PlannerConfig {
            distance_gain: 0.0,
            ..PlannerConfig::default()
        };
        let midpoint = Pose::new(0.1, -0.2, 0.3);
        let at = midpoint.position + 0.25 * unit(0.3 + std::f64::consts::FRAC_PI_4);
        let target = estimate(at.x, at.y, 0.01, 0.03);
        let (v, omega) = feed_forward(
            &config,
            &FormationConfig::default(),
            &target,
            &midpoint,
            0.5,
        );
        let distance_alpha = |m: &Pose, t: Point2<f64>| {
            (
                (t - m.position).norm(),
                wrap_angle(m.bearing_to(&t) - m.heading),
            )
        };
        let (d0, a0) = distance_alpha(&midpoint, target.position);
        assert_relative_eq!(a0, std::f64::consts::FRAC_PI_4, epsilon = 1e-12);
        let dt = 1e-6;
        let moved = crate::odometry::advance(midpoint, v * dt, omega * dt);
        let (d1, a1) = distance_alpha(&moved, target.position + target.velocity * dt);
        assert!(
            ((d1 - d0) / dt).abs() < 1e-5,
            "distance rate {}",
            (d1 - d0) / dt
        );
        assert!(
            ((a1 - a0) / dt).abs() < 1e-5,
            "bearing rate {}",
            (a1 - a0) / dt
        );
    }

    #[test]
    fn feed_forward_stands_still_on_the_target() {
        // The target at the robots' midpoint: no direction to face, so no motion (and
        // nothing divides by the zero distance).
        let robots = pair(Point2::new(0.3, 0.045), Point2::new(0.3, -0.045));
        let plan = plan_event(
            &PlannerConfig::default(),
            &FormationConfig::default(),
            &estimate(0.3, 0.0, 0.0, 0.0),
            &robots,
            Time::ZERO,
            Span::from_millis(500),
        );
        assert_eq!(plan.midpoint_speed_mps, 0.0);
        assert_eq!(plan.midpoint_turn_rate_rad_s, 0.0);
    }

    #[test]
    fn strategy_two_sits_behind_the_target() {
        let config = PlannerConfig {
            reanchoring: Reanchoring::BehindTarget,
            ..PlannerConfig::default()
        };
        let formation = FormationConfig::default();
        let robots = pair(Point2::new(0.0, 0.045), Point2::new(0.0, -0.045));
        let plan = plan_event(
            &config,
            &formation,
            &estimate(0.3, 0.3, 0.0, 0.03),
            &robots,
            Time::ZERO,
            Span::from_millis(500),
        );
        assert_relative_eq!(
            plan.midpoint_start.heading,
            std::f64::consts::FRAC_PI_2,
            epsilon = 1e-12
        );
        assert_relative_eq!(plan.midpoint_start.x(), 0.3, epsilon = 1e-12);
        assert_relative_eq!(plan.midpoint_start.y(), 0.1, epsilon = 1e-12);
        // A still target has no heading: strategy 1 instead.
        let still = plan_event(
            &config,
            &formation,
            &estimate(0.3, 0.0, 0.0, 0.0),
            &robots,
            Time::ZERO,
            Span::from_millis(500),
        );
        assert_relative_eq!(still.midpoint_start.heading, 0.0, epsilon = 1e-12);
    }

    #[test]
    fn waypoint_arc_reaches_the_goal() {
        let config = PlannerConfig {
            reading: StepReading::WaypointArc,
            ..PlannerConfig::default()
        };
        let formation = FormationConfig::default();
        let robots = pair(Point2::new(0.0, 0.045), Point2::new(0.0, -0.045));
        let target = estimate(0.25, 0.05, 0.02, 0.03);
        let plan = plan_event(
            &config,
            &formation,
            &target,
            &robots,
            Time::ZERO,
            Span::from_millis(500),
        );
        let predicted = Point2::new(0.26, 0.065);
        let reached = plan.arc_for(0.0).position_at(0.5);
        // The goal is d_m short of the prediction, on the line from the start midpoint.
        assert_relative_eq!((predicted - reached).norm(), 0.2, epsilon = 1e-9);
        let start_to_goal = reached - plan.midpoint_start.position;
        let start_to_prediction = predicted - plan.midpoint_start.position;
        assert_relative_eq!(
            direction(&start_to_goal),
            direction(&start_to_prediction),
            epsilon = 1e-9
        );
    }

    fn waypoint_plan(target: &TargetEstimate, robots: &[TeammatePosition]) -> EventPlan {
        let config = PlannerConfig {
            reading: StepReading::WaypointArc,
            ..PlannerConfig::default()
        };
        plan_event(
            &config,
            &FormationConfig::default(),
            target,
            robots,
            Time::ZERO,
            Span::from_millis(500),
        )
    }

    #[test]
    fn waypoint_arc_away_from_the_origin_stops_d_m_short_of_the_prediction() {
        let robots = pair(Point2::new(1.0, -0.455), Point2::new(1.0, -0.545));
        let target = estimate(1.3, -0.3, -0.02, 0.04);
        let plan = waypoint_plan(&target, &robots);
        let start = plan.midpoint_start.position;
        let predicted = Point2::new(1.29, -0.28);
        let towards = (predicted - start).normalize();
        let goal = predicted - 0.2 * towards;
        assert_relative_eq!(plan.arc_for(0.0).position_at(0.5), goal, epsilon = 1e-9);
        // Forwards, turning by twice the angle from the heading to the chord (the goal is
        // ahead: no reversing along a wider arc that also ends there).
        let chord_angle = wrap_angle(direction(&(goal - start)) - plan.midpoint_start.heading);
        assert!(plan.midpoint_speed_mps > 0.0);
        assert_relative_eq!(
            plan.midpoint_turn_rate_rad_s * 0.5,
            2.0 * chord_angle,
            epsilon = 1e-9
        );
    }

    #[test]
    fn waypoint_arc_reverses_straight_to_a_goal_behind() {
        // A still target 0.1 m ahead, closer than d_m = 0.2: the goal is 0.1 m straight
        // behind, reached backwards in 0.5 s without turning.
        let robots = pair(Point2::new(1.0, 1.045), Point2::new(1.0, 0.955));
        let plan = waypoint_plan(&estimate(1.1, 1.0, 0.0, 0.0), &robots);
        assert_relative_eq!(plan.midpoint_speed_mps, -0.2, epsilon = 1e-12);
        assert_relative_eq!(plan.midpoint_turn_rate_rad_s, 0.0, epsilon = 1e-12);
        assert_relative_eq!(
            plan.arc_for(0.0).position_at(0.5),
            Point2::new(0.9, 1.0),
            epsilon = 1e-12
        );
    }

    #[test]
    fn waypoint_arc_stands_still_at_the_goal() {
        // A still target exactly d_m ahead along a heading of 0.7 rad: already in place.
        let centre = Point2::new(1.0, 2.0);
        let robots = pair(
            FormationConfig::slot_position(centre, 0.7, 0.045),
            FormationConfig::slot_position(centre, 0.7, -0.045),
        );
        let at = centre + 0.2 * unit(0.7);
        let plan = waypoint_plan(&estimate(at.x, at.y, 0.0, 0.0), &robots);
        assert_eq!(plan.midpoint_speed_mps, 0.0);
        assert_eq!(plan.midpoint_turn_rate_rad_s, 0.0);
    }

    #[test]
    fn a_slot_off_the_line_moves_with_the_formation_as_one_body() {
        let start = Pose::new(0.3, -0.2, 0.8);
        let (speed, turn) = (0.03, 0.12);
        let interval = (Time::from_millis(1000), Span::from_millis(500));
        let midpoint = slot_arc(start, speed, turn, interval, Slot::abreast(0.0));
        for slot in [
            Slot {
                offset_m: 0.05,
                forward_m: -0.1,
            },
            Slot {
                offset_m: -0.08,
                forward_m: 0.06,
            },
        ] {
            let arc = slot_arc(start, speed, turn, interval, slot);
            for tau in [0.0, 0.2, 0.5, 2.0] {
                // Where the slot is on the turning formation: the midpoint's pose,
                // the slot's offsets turned with it.
                let frame = midpoint.pose_at(tau);
                let wanted = frame.position
                    + slot.forward_m * unit(frame.heading)
                    + slot.offset_m * left_normal(frame.heading);
                assert_relative_eq!(arc.position_at(tau), wanted, epsilon = 1e-12);
            }
            let offset = heading_offset(speed, turn, slot);
            assert_relative_eq!(
                offset,
                (turn * slot.forward_m / (speed - turn * slot.offset_m)).atan(),
                epsilon = 1e-15
            );
            assert_relative_eq!(arc.start.heading, wrap_angle(start.heading + offset));
            assert!(
                offset.abs() > 0.1,
                "{offset}: the test must exercise the offset"
            );
        }
        // Side by side, or going straight, the path heads the formation's way.
        assert_eq!(heading_offset(speed, turn, Slot::abreast(0.05)), 0.0);
        let straight = Slot {
            offset_m: 0.05,
            forward_m: -0.1,
        };
        assert_eq!(heading_offset(speed, 0.0, straight), 0.0);
        let arc = slot_arc(start, speed, 0.0, interval, straight);
        assert_relative_eq!(arc.speed_mps, speed);
    }

    #[test]
    fn strategy_one_finds_the_midpoint_of_slots_at_their_own_distances() {
        let formation = FormationConfig::default();
        let midpoint = Point2::new(0.3, -0.1);
        let heading = 0.6;
        // Offsets that sum to zero, so the centroid lies on the midline, ahead of
        // and behind the midpoint.
        let slots = [
            Slot {
                offset_m: 0.05,
                forward_m: -0.1,
            },
            Slot {
                offset_m: -0.05,
                forward_m: 0.04,
            },
            Slot {
                offset_m: 0.0,
                forward_m: -0.03,
            },
        ];
        let robots: Vec<TeammatePosition> = slots
            .iter()
            .map(|&slot| TeammatePosition {
                position: FormationConfig::slot_position(midpoint, heading, slot),
                slot,
            })
            .collect();
        let target = formation.target_position(midpoint, heading);
        let plan = plan_event(
            &PlannerConfig::default(),
            &formation,
            &estimate(target.x, target.y, 0.0, 0.0),
            &robots,
            Time::from_millis(0),
            Span::from_millis(500),
        );
        assert_relative_eq!(plan.midpoint_start.position, midpoint, epsilon = 1e-12);
        assert_relative_eq!(plan.midpoint_start.heading, heading, epsilon = 1e-12);
        for robot in &robots {
            assert_relative_eq!(
                plan.arc_for(robot.slot).start.position,
                robot.position,
                epsilon = 1e-12
            );
        }
    }

    #[test]
    fn a_plan_s_heading_offset_is_its_slot_s() {
        let plan = plan_event(
            &PlannerConfig::default(),
            &FormationConfig::default(),
            &estimate(0.2, 0.0, 0.0, 0.03),
            &pair(Point2::new(0.0, 0.05), Point2::new(0.0, -0.04)),
            Time::from_millis(0),
            Span::from_millis(500),
        );
        assert!(plan.midpoint_turn_rate_rad_s.abs() > 1e-3, "{plan:?}");
        let slot = Slot {
            offset_m: 0.02,
            forward_m: -0.12,
        };
        let offset = plan.heading_offset_for(slot);
        assert_eq!(
            offset,
            heading_offset(plan.midpoint_speed_mps, plan.midpoint_turn_rate_rad_s, slot)
        );
        assert!(offset.abs() > 1e-3, "{offset}");
        // A slot that moves only sideways keeps the formation's heading.
        let sideways = Slot {
            offset_m: 0.3,
            forward_m: 0.1,
        };
        assert_eq!(heading_offset(0.03, 0.1, sideways), 0.0);
        assert!(heading_offset(0.0301, 0.1, sideways) > 1.0);
    }
}
