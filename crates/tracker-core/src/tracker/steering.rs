//! What drives the wheels: the search's command or the plan's arc followed (steering
//! on the camera's bearing, or on the prediction while the target is lost), made into
//! a wheel command that a stalling link may hold.

use super::RobotTracker;
use super::events::TrackerEvent;
use crate::bearing::NoTarget;
use crate::control::{ControlInput, ControlOutput, VirtualVehicle, WheelQuantizer};
use crate::estimation::TargetEstimate;
use crate::geometry::{Pose, direction, unit, wrap_angle};
use crate::robot::WheelCommand;
use crate::time::{Span, Time};

/// Past this many control periods of hold (a stalling link), wheel commands are
/// rounded to stand on their own rather than dithered over cycles that may not come.
const LONG_HOLD_PERIODS: f64 = 2.0;
/// A command held on a stalling link may stand for its own hold and, when a stall
/// falls inside the next cycle (after its readings, before its command), one more.
/// Its turn keeps a seen target in view for one: sized for two, no turn outwards fits
/// in one wheel unit, the formation narrows until a teammate's body hides the target,
/// and rehearsed on the harsh mix one hold keeps the target in both views 2 to 5
/// points more of the time (seeds 1 to 7200; half a hold loses it by angle instead).
const KEEP_IN_VIEW_HOLDS: f64 = 1.0;
/// ... short of the view's edge by this much, rad (1 degree: the bearing noise).
const KEEP_IN_VIEW_SLACK_RAD: f64 = 0.0175;

/// The arc follower and the wheel quantiser, which carry state from cycle to cycle.
#[derive(Debug, Default)]
pub(super) struct Drive {
    pub(super) vehicle: VirtualVehicle,
    quantizer: WheelQuantizer,
}

impl RobotTracker {
    /// Speed and turn rate: the search's while it searches (or sees the target before
    /// a plan), else the plan's arc's; None with neither.
    pub(super) fn control(
        &mut self,
        now: Time,
        dt: Span,
        pose: &Pose,
        bearing: &Result<f64, NoTarget>,
        estimate: Option<&TargetEstimate>,
        events: &mut Vec<TrackerEvent>,
    ) -> Option<ControlOutput> {
        let search = self.search_turn(now, pose, bearing, estimate, events);
        let control = search.map(|(speed_mps, turn_rate_rad_s)| ControlOutput {
            speed_mps,
            turn_rate_rad_s,
            reference: pose.position,
            tracking_error_m: 0.0,
        });
        control.or_else(|| self.follow_arc(now, dt, pose, bearing, estimate))
    }

    /// The plan's (or hold's) arc followed, steering on the bearing error.
    fn follow_arc(
        &mut self,
        now: Time,
        dt: Span,
        pose: &Pose,
        bearing: &Result<f64, NoTarget>,
        estimate: Option<&TargetEstimate>,
    ) -> Option<ControlOutput> {
        let arc = self.plan.arc?;
        let bearing_error = self.bearing_error(now, pose, bearing, estimate);
        Some(self.drive.vehicle.step(
            &self.config.controller,
            &arc,
            &ControlInput {
                pose: *pose,
                dt_s: dt.as_secs_f64(),
                period_s: self.cycles.hold.seconds(),
                bearing_error_rad: bearing_error,
                target_heading: estimate.map(|e| direction(&e.velocity)),
            },
        ))
    }

    /// The wheel command for `control`. Without a plan the commands are few and slow,
    /// and on a stalling link they stand long: each must then stand on its own, its
    /// turn one that keeps a seen target in view.
    pub(super) fn wheel_command(
        &mut self,
        pose: &Pose,
        bearing: &Result<f64, NoTarget>,
        control: Option<ControlOutput>,
        estimate: Option<&TargetEstimate>,
    ) -> WheelCommand {
        let Some(out) = control else {
            return WheelCommand::STOP;
        };
        let held_long = self.plan.holding
            || self.cycles.hold.seconds()
                > LONG_HOLD_PERIODS * self.timing.control_period.as_secs_f64();
        if held_long {
            let keeps_in_view = bearing
                .as_ref()
                .ok()
                .map(|&alpha| self.turns_keeping(pose, alpha, out.speed_mps, estimate));
            self.drive.quantizer.command_to_hold_within(
                &self.config.wheels,
                out.speed_mps,
                out.turn_rate_rad_s,
                keeps_in_view,
            )
        } else {
            self.drive
                .quantizer
                .command(&self.config.wheels, out.speed_mps, out.turn_rate_rad_s)
        }
    }

    /// The turn rates (rad/s, lowest first) that, held for [`KEEP_IN_VIEW_HOLDS`]
    /// holds with the robot driving at `speed_mps`, leave a target seen at `alpha`
    /// inside the view with [`KEEP_IN_VIEW_SLACK_RAD`] to spare. The bearing drifts at
    /// `(v sin alpha + u_across) / r - g w`: the robot's own drive swings it outwards,
    /// the target's motion across the line of sight (the estimate's) carries it, and
    /// the turn takes it back (`g` counts a lens ahead of the axis). Without an
    /// estimate the target is taken to stand at the formation's distance.
    fn turns_keeping(
        &self,
        pose: &Pose,
        alpha: f64,
        speed_mps: f64,
        estimate: Option<&TargetEstimate>,
    ) -> (f64, f64) {
        let edge = 0.5 * self.config.camera.field_of_view_rad - KEEP_IN_VIEW_SLACK_RAD;
        let hold_s = KEEP_IN_VIEW_HOLDS * self.cycles.hold.seconds();
        let sight = unit(pose.heading + alpha);
        let lens = pose.position + self.config.camera.mount_offset_m * pose.forward();
        let (range_m, across_mps) = estimate.map_or((self.formation_range_m(), 0.0), |e| {
            (
                (e.position - lens)
                    .norm()
                    .max(self.config.camera.min_range_m),
                sight.perp(&e.velocity),
            )
        });
        // Driving at the target shortens the range over the hold, which speeds the
        // drift up: the mean of 1 / r over a range falling linearly.
        let final_range_m =
            (range_m - speed_mps * hold_s * alpha.cos()).max(self.config.camera.min_range_m);
        let mean_inverse_range = if (range_m - final_range_m).abs() < 1e-6 {
            1.0 / range_m
        } else {
            (range_m / final_range_m).ln() / (range_m - final_range_m)
        };
        let drift = (speed_mps * alpha.sin() + across_mps) * mean_inverse_range;
        // The drive's swing grows with the bearing it swings (d/dt (v sin b / r) =
        // k (db/dt), k = v cos b / r), so a bearing error grows as e^{k t}: what the
        // turn must undo over the hold takes (e^{k H} - 1) / k seconds, not H.
        let growth = speed_mps * alpha.cos() * mean_inverse_range;
        let effective_s = if growth.abs() < 1e-9 {
            hold_s
        } else {
            (growth * hold_s).exp_m1() / growth
        };
        // A lens ahead of the axis swings sideways as the robot turns, which turns
        // the bearing further: by `1 + offset cos(alpha) / r` per unit of turn.
        let turn_gain = 1.0 + self.config.camera.mount_offset_m * alpha.cos() * mean_inverse_range;
        (
            ((alpha - edge) / effective_s + drift) / turn_gain,
            ((alpha + edge) / effective_s + drift) / turn_gain,
        )
    }

    /// The bearing the plan keeps the target at: the desired one, less how far the
    /// plan's path heads off the formation's heading.
    fn steering_bearing_rad(&self) -> f64 {
        wrap_angle(self.desired_bearing_rad - self.plan.heading_offset_rad)
    }

    /// alpha - alpha_desired from the camera, or while the target is lost, from where the
    /// prediction (pulled onto a teammate's bearing line when one sees it) says it is.
    pub(super) fn bearing_error(
        &self,
        now: Time,
        pose: &Pose,
        bearing: &Result<f64, NoTarget>,
        estimate: Option<&TargetEstimate>,
    ) -> Option<f64> {
        if let Ok(alpha) = bearing {
            return Some(wrap_angle(alpha - self.steering_bearing_rad()));
        }
        let mut predicted = estimate?.position;
        let seen_by_teammate = self
            .teammates
            .recent(
                now,
                self.timing.control_period.times(2) + self.timing.pairing_tolerance,
            )
            .filter_map(|r| r.frame.bearing.map(|alpha| (r.frame.pose, alpha)))
            .next();
        if let Some((mate, alpha)) = seen_by_teammate {
            let direction = unit(mate.heading + alpha);
            let along = (predicted - mate.position).dot(&direction);
            if along > 0.0 {
                predicted = mate.position + along * direction;
            }
        }
        let limit = self.config.lost_bearing_error_limit_rad;
        Some(
            wrap_angle(pose.relative_bearing_to(&predicted) - self.steering_bearing_rad())
                .clamp(-limit, limit),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::super::search::{CREEP_DISTANCE_M, CREEP_SHARE};
    use super::super::{StepInput, TrackerConfig};
    use super::*;
    use crate::geometry::Point2;
    use crate::nalgebra::Vector2;
    use crate::planning::Role;
    use crate::robot::EncoderCounts;
    use crate::tracker::test_support::*;
    use approx::assert_relative_eq;

    #[test]
    fn lost_robot_steers_towards_the_predicted_target() {
        let (mut left, _) = pair();
        // Teach the left robot an estimate straight ahead and to the left of it by
        // observing a fix directly, then blind it.
        left.estimator
            .observe_fix(Time::ZERO, Point2::new(0.3, 0.15));
        let pose = Pose::new(-0.045, 0.0, 0.0);
        let error = left
            .bearing_error(
                Time::ZERO,
                &pose,
                &Err(NoTarget::Saturated),
                left.estimator.estimate_at(Time::ZERO).as_ref(),
            )
            .expect("a bearing error from the prediction");
        let expected = pose.relative_bearing_to(&Point2::new(0.3, 0.15)) - left.desired_bearing();
        assert_relative_eq!(error, expected.min(0.3), epsilon = 1e-12);
        assert!(
            error > 0.0,
            "the target is left of where it should be: turn left"
        );
    }

    #[test]
    fn before_a_plan_each_command_stands_on_its_own() {
        // Seen a little right of the middle before any fix: a creep forward and a turn
        // too small for one wheel unit. Dithered over cycles, the turn would come out
        // as an occasional one-unit difference (9 deg/s if a stall holds it); rounded
        // to stand on its own it is no turn at all, every cycle.
        let (mut left, _) = pair();
        let scan = scan_at(-0.03);
        let period = left.timing().control_period.as_secs_f64();
        let creep = CREEP_SHARE * left.config().search.approach_speed_mps;
        let mut commands = Vec::new();
        // The encoders count what each command drove: a unit of speed is a pulse
        // every 10 ms.
        let pulses_per_unit = period / 0.01;
        let mut counts = EncoderCounts::default();
        let start = Point2::new(-0.045, 0.0);
        let cycles = (4.0 / period).round() as u32;
        for k in 0..cycles {
            let time = period * f64::from(k);
            let out = left
                .step(StepInput {
                    time: Time::from_secs_f64(time).expect("a test time"),
                    encoders: counts,
                    scan: &scan,
                    radio: &[],
                })
                .expect("step");
            let control = out.control.expect("a command");
            assert!(control.turn_rate_rad_s < 0.0 && control.turn_rate_rad_s > -0.05);
            // The odometry's pose of this step, which the creep is decided on.
            let driven = (out.pose.position - start).norm();
            if driven < CREEP_DISTANCE_M {
                assert_eq!(control.speed_mps, creep, "creeping in at {time} s");
                commands.push(out.wheels);
            } else {
                // Only so far: with no fix the range is unknown.
                assert_eq!(control.speed_mps, 0.0, "still creeping at {time} s");
                assert_eq!(out.wheels, WheelCommand::STOP);
            }
            counts.left += (f64::from(out.wheels.left) * pulses_per_unit).round() as i32;
            counts.right += (f64::from(out.wheels.right) * pulses_per_unit).round() as i32;
        }
        // 8 cm at 5 units (40 mm/s) is 2 s of creep, give or take a cycle.
        let creeping = commands.len() as f64 * period;
        assert!((creeping - 2.0).abs() <= period + 1e-9, "{creeping} s");
        assert!(
            commands.iter().all(|w| w.left == w.right && w.left > 0),
            "{commands:?}"
        );
        // While the wheels do not turn (a world that waits for the team), the creep
        // is not used up.
        let (mut waiting, _) = pair();
        for k in 0..cycles {
            let out = step(&mut waiting, period * f64::from(k), &scan, &[]);
            assert_eq!(out.control.expect("a command").speed_mps, creep);
        }
    }

    /// Where a target seen at `alpha` and `range_m` from the lens is seen after `hold_s`
    /// of driving at `speed_mps` and turning at `turn_rad_s` while it moves at
    /// `velocity`, integrated in small steps.
    fn bearing_after(
        tracker: &RobotTracker,
        alpha: f64,
        range_m: f64,
        (speed_mps, turn_rad_s): (f64, f64),
        velocity: Vector2<f64>,
        hold_s: f64,
    ) -> f64 {
        let offset = tracker.config.camera.mount_offset_m;
        let mut pose = Pose::new(0.0, 0.0, 0.0);
        let mut target = pose.position + offset * pose.forward() + range_m * unit(alpha);
        let steps = 2000;
        let dt = hold_s / f64::from(steps);
        for _ in 0..steps {
            let heading = pose.heading + 0.5 * turn_rad_s * dt;
            let moved = pose.position + speed_mps * dt * unit(heading);
            pose = Pose::new(moved.x, moved.y, pose.heading + turn_rad_s * dt);
            target += velocity * dt;
        }
        let lens = pose.position + offset * pose.forward();
        wrap_angle(direction(&(target - lens)) - pose.heading)
    }

    #[test]
    fn a_held_turn_within_the_bound_keeps_a_seen_target_in_view() {
        // A camera ahead of the wheels' axis, so that where the lens is counts.
        let mut config = TrackerConfig::default();
        config.camera.mount_offset_m = 0.03;
        let start = Pose::new(0.0, 0.0, 0.0);
        let mut robot = tracker_with(config, 1, Role::Left, start, (2, Role::Right));
        // A link that stalled for 0.8 s: each command may stand that long.
        robot.cycles.hold.observe(Span::from_millis(800));
        assert_relative_eq!(robot.cycles.hold.seconds(), 0.8, epsilon = 1e-12);
        let hold_s = KEEP_IN_VIEW_HOLDS * robot.cycles.hold.seconds();
        let half_view = 0.5 * robot.config.camera.field_of_view_rad;
        let edge = half_view - KEEP_IN_VIEW_SLACK_RAD;
        // Anywhere, heading anywhere: the bound is the robot's own.
        let pose = Pose::new(0.3, -0.2, 1.0);
        let lens = pose.position + robot.config.camera.mount_offset_m * pose.forward();
        for alpha in [-0.25, -0.1, 0.0, 0.15, 0.28] {
            for speed_mps in [0.0, 0.03] {
                for across in [-0.02, 0.0, 0.02] {
                    let range_m = 0.2;
                    let across_sight = |direction: f64| {
                        let sight = unit(direction);
                        Vector2::new(-sight.y, sight.x) * across
                    };
                    let estimate = TargetEstimate {
                        time: Time::ZERO,
                        position: lens + range_m * unit(pose.heading + alpha),
                        velocity: across_sight(pose.heading + alpha),
                        position_covariance: None,
                        velocity_covariance: None,
                    };
                    let (lowest, highest) =
                        robot.turns_keeping(&pose, alpha, speed_mps, Some(&estimate));
                    assert!(lowest < highest);
                    // In the robot's own frame, where `bearing_after` integrates.
                    let after = |turn: f64| {
                        bearing_after(
                            &robot,
                            alpha,
                            range_m,
                            (speed_mps, turn),
                            across_sight(alpha),
                            hold_s,
                        )
                    };
                    let case = format!("alpha {alpha}, speed {speed_mps}, across {across}");
                    // Held at either end of the range (or between), the target stays in
                    // view, close to the slack from the edge at that end (to first
                    // order: the drive and the target's motion change the geometry).
                    for turn in [lowest, 0.5 * (lowest + highest), highest] {
                        assert!(after(turn).abs() < half_view, "{case}: turn {turn}");
                    }
                    let (at_highest, at_lowest) = (after(highest), after(lowest));
                    assert!((at_highest + edge).abs() < 0.01, "{case}: {at_highest}");
                    assert!((at_lowest - edge).abs() < 0.01, "{case}: {at_lowest}");
                    // A tenth of a radian a second past either end carries it out.
                    assert!(after(highest + 0.1).abs() > half_view, "{case}");
                    assert!(after(lowest - 0.1).abs() > half_view, "{case}");
                }
            }
        }
        // Without an estimate, the target is taken to stand at the formation's range.
        let (lowest, highest) = robot.turns_keeping(&pose, 0.1, 0.0, None);
        let gain = 1.0 + 0.03 * 0.1f64.cos() / 0.2f64.hypot(0.045);
        assert_relative_eq!(lowest, (0.1 - edge) / hold_s / gain, epsilon = 1e-12);
        assert_relative_eq!(highest, (0.1 + edge) / hold_s / gain, epsilon = 1e-12);
    }
}
