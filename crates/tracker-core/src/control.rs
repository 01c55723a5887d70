//! Low-level tracking: the virtual-vehicle controller and the wheel-command quantiser.

use serde::{Deserialize, Serialize};

use crate::geometry::{Point2, Pose, left_normal, unit};
use crate::odometry::WheelGeometry;
use crate::planning::ReferenceArc;
use crate::robot::WheelCommand;

/// Which heading the controller's feed-forward uses (algorithm note section 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ReferenceHeading {
    /// The plan's own heading at tau: keeps the convergence argument.
    #[default]
    Plan,
    /// The estimated target heading, as the paper's (8) suggests.
    Target,
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// L: distance of the look-ahead point ahead of the wheel axis.
    pub look_ahead_m: f64,
    /// k: position gain on the look-ahead error.
    pub position_gain: f64,
    /// a: plan time advances at g = exp(-a e), e the look-ahead error.
    pub progress_gain_per_m: f64,
    /// k_alpha: turn-rate gain on the robot's own bearing error (the one quantity it
    /// measures directly).
    pub bearing_gain: f64,
    pub max_speed_mps: f64,
    pub max_turn_rate_rad_s: f64,
    pub reference_heading: ReferenceHeading,
    /// Largest (position_gain + bearing_gain) * period: a command is held for a whole
    /// control period, so a heading loop with gain K corrects K * T of its error per
    /// cycle and overshoots once K * T passes 1. Long periods (a 9600 baud link) scale
    /// both gains down to keep K * T at this value.
    pub max_gain_period_product: f64,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            look_ahead_m: 0.05,
            position_gain: 1.0,
            progress_gain_per_m: 20.0,
            bearing_gain: 2.0,
            max_speed_mps: 0.15,
            max_turn_rate_rad_s: 1.5,
            reference_heading: ReferenceHeading::Plan,
            max_gain_period_product: 0.5,
        }
    }
}

/// A unicycle command and what the controller aimed at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    pub speed_mps: f64,
    pub turn_rate_rad_s: f64,
    /// The point on the plan the robot itself should be at now (r without the look-ahead).
    pub reference: Point2<f64>,
    /// |P - r|: the look-ahead point's distance from its reference.
    pub tracking_error_m: f64,
}

/// What the controller is given each cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlInput {
    /// The robot's pose (odometry).
    pub pose: Pose,
    /// Time since the previous step.
    pub dt_s: f64,
    /// How long the command may stand: the control period, or longer on a link that
    /// stalls (see `tracker::HoldEstimate`).
    pub period_s: f64,
    /// alpha_measured - alpha_desired, when the robot has one.
    pub bearing_error_rad: Option<f64>,
    /// Estimated target heading, used only with [`ReferenceHeading::Target`].
    pub target_heading: Option<f64>,
}

/// The virtual vehicle: a reference point that moves along the arc at a pace slowed by
/// the tracking error, and a look-ahead point steered onto it.
#[derive(Debug, Clone, Default)]
pub struct VirtualVehicle {
    /// Plan time tau on the current arc.
    tau: f64,
}

impl VirtualVehicle {
    /// Starts following a new arc from its beginning.
    pub fn restart(&mut self) {
        self.tau = 0.0;
    }

    pub fn plan_time(&self) -> f64 {
        self.tau
    }

    /// Gains for a command held `period_s`: (position, bearing), scaled together so
    /// their sum times the period stays within `max_gain_period_product`.
    pub fn gains_for_period(config: &ControllerConfig, period_s: f64) -> (f64, f64) {
        let total = (config.position_gain + config.bearing_gain) * period_s;
        let scale = if total > config.max_gain_period_product && total > 0.0 {
            config.max_gain_period_product / total
        } else {
            1.0
        };
        (config.position_gain * scale, config.bearing_gain * scale)
    }

    /// The position gain along the robot's heading, for a command held `period_s`:
    /// the speed answers the position error alone, so only that gain times the period
    /// is held to `max_gain_period_product`. Scaled with the turn's gains, a robot
    /// left behind by a stall would catch up at a sixth of the pace it needs.
    pub fn along_gain_for_period(config: &ControllerConfig, period_s: f64) -> f64 {
        let product = config.position_gain * period_s;
        if product > config.max_gain_period_product && product > 0.0 {
            config.max_gain_period_product / period_s
        } else {
            config.position_gain
        }
    }

    /// One control step. `bearing_error_rad`
    /// is alpha_measured - alpha_desired when the robot has one; `target_heading` is
    /// used only with [`ReferenceHeading::Target`].
    pub fn step(
        &mut self,
        config: &ControllerConfig,
        arc: &ReferenceArc,
        input: &ControlInput,
    ) -> ControlOutput {
        let ControlInput {
            pose,
            dt_s,
            period_s,
            bearing_error_rad,
            target_heading,
        } = *input;
        let (position_gain, bearing_gain) = Self::gains_for_period(config, period_s);
        let along_gain = Self::along_gain_for_period(config, period_s);
        let look_ahead = config.look_ahead_m;
        let point = pose.position + look_ahead * pose.forward();
        let (reference, mut reference_velocity) = arc.look_ahead_at(self.tau, look_ahead);
        if let (ReferenceHeading::Target, Some(heading)) =
            (config.reference_heading, target_heading)
        {
            // The paper's variant: the reference's speed along the target's heading.
            reference_velocity = arc.speed_mps * unit(heading);
        }
        let error = (reference - point).norm();
        let pace = (-config.progress_gain_per_m * error).exp();
        // u = g V_r + k (r - P); v and omega make the look-ahead point move with u.
        let feed_forward = pace * reference_velocity;
        let error_vector = reference - point;
        let speed = pose
            .forward()
            .dot(&(feed_forward + along_gain * error_vector));
        let u = feed_forward + position_gain * error_vector;
        let mut turn_rate = left_normal(pose.heading).dot(&u) / look_ahead;
        if let Some(bearing_error) = bearing_error_rad {
            turn_rate += bearing_gain * bearing_error;
        }
        let planned = arc.position_at(self.tau);
        self.tau += pace * dt_s.max(0.0);
        // Limits are validated positive; abs() keeps a bad one from panicking clamp.
        let max_speed = config.max_speed_mps.abs();
        let max_turn = config.max_turn_rate_rad_s.abs();
        ControlOutput {
            speed_mps: speed.clamp(-max_speed, max_speed),
            turn_rate_rad_s: turn_rate.clamp(-max_turn, max_turn),
            reference: planned,
            tracking_error_m: error,
        }
    }
}

/// Turns unicycle commands into integer wheel speeds, carrying each wheel's rounding
/// remainder into the next command: at 3 cm/s a wheel needs about 4 units, so plain
/// rounding would be a 10% speed error and would lose most turn differences.
#[derive(Debug, Clone, Default)]
pub struct WheelQuantizer {
    remainder: [f64; 2],
}

impl WheelQuantizer {
    pub fn command(
        &mut self,
        geometry: &WheelGeometry,
        speed_mps: f64,
        turn_rate: f64,
    ) -> WheelCommand {
        let (left, right) = geometry.wheel_speeds(speed_mps, turn_rate);
        let unit = geometry.speed_unit_mps();
        let limit = f64::from(geometry.max_speed_units);
        let mut quantise = |wheel: usize, mps: f64| -> i16 {
            let wanted = mps / unit + self.remainder[wheel];
            let rounded = wanted.round().clamp(-limit, limit);
            // A saturated wheel must not wind up a remainder it can never pay back.
            self.remainder[wheel] = (wanted - rounded).clamp(-0.5, 0.5);
            if !rounded.is_finite() {
                self.remainder[wheel] = 0.0;
                return 0;
            }
            rounded as i16
        };
        WheelCommand {
            left: quantise(0, left),
            right: quantise(1, right),
        }
    }

    /// The wheel command for a step whose command may stand much longer than a
    /// period (a stalling link). No remainder is carried: a dithered command held for
    /// a second is up to a unit off for all of it. The wheels' difference (the turn)
    /// is rounded first: one unit of it turns the robot about 9 degrees a second, more
    /// than the view's margin, while one unit of speed moves it 8 mm a second.
    pub fn command_to_hold(
        &mut self,
        geometry: &WheelGeometry,
        speed_mps: f64,
        turn_rate: f64,
    ) -> WheelCommand {
        self.command_to_hold_within(geometry, speed_mps, turn_rate, None)
    }

    /// [`Self::command_to_hold`], its rounded turn kept inside `turn_range` (rad/s,
    /// lowest first) when a whole unit of the wheels' difference fits in it; when none
    /// does, the nearest to the range.
    pub fn command_to_hold_within(
        &mut self,
        geometry: &WheelGeometry,
        speed_mps: f64,
        turn_rate: f64,
        turn_range: Option<(f64, f64)>,
    ) -> WheelCommand {
        self.reset();
        let (left, right) = geometry.wheel_speeds(speed_mps, turn_rate);
        let unit = geometry.speed_unit_mps();
        let (left, right) = (left / unit, right / unit);
        if !(left.is_finite() && right.is_finite()) {
            return WheelCommand::STOP;
        }
        let difference_units = |turn: f64| {
            let (left, right) = geometry.wheel_speeds(0.0, turn);
            (right - left) / unit
        };
        let mut difference = (right - left).round();
        if let Some((lowest, highest)) = turn_range {
            let (low, high) = (difference_units(lowest), difference_units(highest));
            if low.is_finite() && high.is_finite() && low <= high {
                let (floor, ceiling) = (low.ceil(), high.floor());
                difference = if floor <= ceiling {
                    difference.clamp(floor, ceiling)
                } else {
                    // No whole unit inside: the one nearer the range.
                    (0.5 * (low + high)).round()
                };
            }
        }
        // left + right must have the parity of their difference.
        let sum = right + left;
        let odd = difference.rem_euclid(2.0);
        let sum = 2.0 * ((sum - odd) / 2.0).round() + odd;
        let limit = f64::from(geometry.max_speed_units);
        let to_units = |value: f64| value.clamp(-limit, limit) as i16;
        WheelCommand {
            left: to_units(0.5 * (sum - difference)),
            right: to_units(0.5 * (sum + difference)),
        }
    }

    pub fn reset(&mut self) {
        self.remainder = [0.0; 2];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::odometry::advance;
    use approx::assert_relative_eq;

    fn straight_arc(speed: f64) -> ReferenceArc {
        ReferenceArc {
            start: Pose::new(0.0, 0.0, 0.0),
            speed_mps: speed,
            turn_rate_rad_s: 0.0,
            start_time: crate::time::Time::ZERO,
            duration: crate::time::Span::from_millis(10_000),
        }
    }

    #[test]
    fn on_the_plan_the_command_is_the_feed_forward() {
        // Robot exactly on the arc: e = 0, g = 1, u = V_r, so v = v_ref and omega = omega_ref.
        let arc = ReferenceArc {
            turn_rate_rad_s: 0.3,
            ..straight_arc(0.04)
        };
        let mut vehicle = VirtualVehicle::default();
        let out = vehicle.step(
            &ControllerConfig::default(),
            &arc,
            &ControlInput {
                pose: arc.start,
                dt_s: 0.05,
                period_s: 0.05,
                bearing_error_rad: None,
                target_heading: None,
            },
        );
        assert_relative_eq!(out.speed_mps, 0.04, epsilon = 1e-12);
        assert_relative_eq!(out.turn_rate_rad_s, 0.3, epsilon = 1e-12);
        assert_relative_eq!(vehicle.plan_time(), 0.05, epsilon = 1e-12);
    }

    #[test]
    fn matches_the_papers_equation_eight_for_a_straight_plan() {
        // Paper (8) with theta_r = plan heading and V_r = v0 e(theta_r):
        // v = k (rho cos dphi - L) + v0 g cos(theta_r - theta),
        // omega = (k rho / L) sin dphi + (v0 / L) g sin(theta_r - theta),
        // rho, dphi measured from the robot to r.
        let config = ControllerConfig {
            bearing_gain: 0.0,
            max_speed_mps: 10.0,
            max_turn_rate_rad_s: 100.0,
            ..ControllerConfig::default()
        };
        let arc = straight_arc(0.03);
        let pose = Pose::new(-0.01, 0.02, 0.2);
        let mut vehicle = VirtualVehicle::default();
        let out = vehicle.step(
            &config,
            &arc,
            &ControlInput {
                pose,
                dt_s: 0.05,
                period_s: 0.05,
                bearing_error_rad: None,
                target_heading: None,
            },
        );
        let r = arc.look_ahead_at(0.0, config.look_ahead_m).0;
        let to_r = r - pose.position;
        let rho = to_r.norm();
        let dphi = crate::geometry::direction(&to_r) - pose.heading;
        let point = pose.position + config.look_ahead_m * pose.forward();
        let g = (-config.progress_gain_per_m * (r - point).norm()).exp();
        let k = config.position_gain;
        let l = config.look_ahead_m;
        let v = k * (rho * dphi.cos() - l) + 0.03 * g * (0.0 - pose.heading).cos();
        let omega = k * rho / l * dphi.sin() + 0.03 / l * g * (0.0 - pose.heading).sin();
        assert_relative_eq!(out.speed_mps, v, epsilon = 1e-12);
        assert_relative_eq!(out.turn_rate_rad_s, omega, epsilon = 1e-12);
    }

    #[test]
    fn converges_onto_a_turning_plan_without_sideways_lag() {
        let config = ControllerConfig {
            bearing_gain: 0.0,
            ..ControllerConfig::default()
        };
        let arc = ReferenceArc {
            turn_rate_rad_s: 0.15,
            ..straight_arc(0.03)
        };
        let mut pose = Pose::new(-0.01, 0.01, 0.1);
        let mut vehicle = VirtualVehicle::default();
        let dt = 0.01;
        let mut out = vehicle.step(
            &config,
            &arc,
            &ControlInput {
                pose,
                dt_s: 0.0,
                period_s: 0.05,
                bearing_error_rad: None,
                target_heading: None,
            },
        );
        for _ in 0..3000 {
            out = vehicle.step(
                &config,
                &arc,
                &ControlInput {
                    pose,
                    dt_s: dt,
                    period_s: 0.05,
                    bearing_error_rad: None,
                    target_heading: None,
                },
            );
            pose = advance(pose, out.speed_mps * dt, out.turn_rate_rad_s * dt);
        }
        let planned = arc.pose_at(vehicle.plan_time());
        assert!((planned.position - pose.position).norm() < 1e-3);
        assert!(out.tracking_error_m < 1e-3);
    }

    #[test]
    fn bearing_term_turns_towards_the_target_and_output_saturates() {
        let config = ControllerConfig::default();
        let arc = straight_arc(0.0);
        let mut vehicle = VirtualVehicle::default();
        // Target further left than desired: positive error, turn left.
        let out = vehicle.step(
            &config,
            &arc,
            &ControlInput {
                pose: arc.start,
                dt_s: 0.05,
                period_s: 0.05,
                bearing_error_rad: Some(0.1),
                target_heading: None,
            },
        );
        assert_relative_eq!(out.turn_rate_rad_s, 0.2, epsilon = 1e-12);
        let far = Pose::new(-5.0, 3.0, 0.0);
        let out = vehicle.step(
            &config,
            &arc,
            &ControlInput {
                pose: far,
                dt_s: 0.05,
                period_s: 0.05,
                bearing_error_rad: Some(10.0),
                target_heading: None,
            },
        );
        assert!(out.speed_mps.abs() <= config.max_speed_mps);
        assert_relative_eq!(out.turn_rate_rad_s.abs(), config.max_turn_rate_rad_s);
    }

    #[test]
    fn long_periods_scale_the_gains_down() {
        let config = ControllerConfig::default();
        // k + k_alpha = 3 /s: at 50 ms K T = 0.15, untouched; at 0.5 s K T = 1.5, scaled
        // by a third to 0.5.
        assert_eq!(VirtualVehicle::gains_for_period(&config, 0.05), (1.0, 2.0));
        let (k, k_alpha) = VirtualVehicle::gains_for_period(&config, 0.5);
        assert_relative_eq!(k, 1.0 / 3.0, epsilon = 1e-12);
        assert_relative_eq!(k_alpha, 2.0 / 3.0, epsilon = 1e-12);
    }

    /// The unicycle command whose exact wheel speeds are `left` and `right` units.
    fn unicycle_of_units(geometry: &WheelGeometry, left: f64, right: f64) -> (f64, f64) {
        let unit = geometry.speed_unit_mps();
        (
            0.5 * unit * (left + right),
            unit * (right - left) / geometry.wheel_base_m,
        )
    }

    #[test]
    fn a_command_to_hold_keeps_its_turn_within_the_range_asked() {
        let geometry = WheelGeometry::default();
        // The turn rate of a wheels' difference of `units`.
        let turn_of = |units: f64| unicycle_of_units(&geometry, 0.0, units).1;
        let mut held = WheelQuantizer::default();
        // 4.0 and 5.7: the difference 1.7 rounds to 2 units of left turn.
        let (v, w) = unicycle_of_units(&geometry, 4.0, 5.7);
        let free = held.command_to_hold(&geometry, v, w);
        assert_eq!(free.right - free.left, 2);
        assert_eq!(held.command_to_hold_within(&geometry, v, w, None), free);
        // At most 1.5 units: one unit, the sum kept at its odd value nearest 9.7.
        let capped =
            held.command_to_hold_within(&geometry, v, w, Some((turn_of(-3.0), turn_of(1.5))));
        assert_eq!(capped, WheelCommand { left: 4, right: 5 });
        // At least 2.5 units: three.
        let raised =
            held.command_to_hold_within(&geometry, v, w, Some((turn_of(2.5), turn_of(6.0))));
        assert_eq!(raised.right - raised.left, 3);
        // A range inside which no whole unit lies, 0.2 to 0.6: the unit nearest it, 0;
        // 1.3 to 1.9: 2.
        let narrow =
            held.command_to_hold_within(&geometry, v, w, Some((turn_of(0.2), turn_of(0.6))));
        assert_eq!(narrow.right - narrow.left, 0);
        let narrow =
            held.command_to_hold_within(&geometry, v, w, Some((turn_of(1.3), turn_of(1.9))));
        assert_eq!(narrow.right - narrow.left, 2);
        // An empty or broken range leaves the turn as rounded.
        for range in [(turn_of(1.0), turn_of(-1.0)), (f64::NAN, 1.0)] {
            assert_eq!(
                held.command_to_hold_within(&geometry, v, w, Some(range)),
                free
            );
        }
    }

    #[test]
    fn a_command_to_hold_rounds_the_turn_first_and_carries_nothing() {
        let geometry = WheelGeometry::default();
        // 4.4 and 4.6 units: a slight left turn. Dithered, the second command turns
        // right by a whole unit (5, 4), about 9 deg/s for as long as a stall holds it.
        let (v, w) = unicycle_of_units(&geometry, 4.4, 4.6);
        let mut dithered = WheelQuantizer::default();
        let first = dithered.command(&geometry, v, w);
        let second = dithered.command(&geometry, v, w);
        assert!(second.right < second.left, "{first:?} then {second:?}");
        // Held, every command goes straight (difference 0.2 rounds to 0) at 5 units.
        let mut held = WheelQuantizer::default();
        for _ in 0..3 {
            assert_eq!(
                held.command_to_hold(&geometry, v, w),
                WheelCommand { left: 5, right: 5 }
            );
        }
        // 3.8 and 4.5: the difference 0.7 rounds to a unit of left turn, the sum to the
        // nearest odd value, 9.
        let (v, w) = unicycle_of_units(&geometry, 3.8, 4.5);
        assert_eq!(
            held.command_to_hold(&geometry, v, w),
            WheelCommand { left: 4, right: 5 }
        );
        // Backwards and turning right, -2.2 and -3.1: the difference -0.9 rounds to -1,
        // the sum -5.3 to the nearest odd value, -5.
        let (v, w) = unicycle_of_units(&geometry, -2.2, -3.1);
        assert_eq!(
            held.command_to_hold(&geometry, v, w),
            WheelCommand {
                left: -2,
                right: -3
            }
        );
        // A held command leaves no remainder behind: the next dithered command is a
        // fresh quantiser's.
        let mut after = WheelQuantizer::default();
        after.command(&geometry, 0.0337, 0.01);
        after.command_to_hold(&geometry, 0.02, 0.0);
        assert_eq!(
            after.command(&geometry, 0.0337, 0.01),
            WheelQuantizer::default().command(&geometry, 0.0337, 0.01)
        );
        // Saturated and not a number.
        let fast = held.command_to_hold(&geometry, 10.0, 0.0);
        assert_eq!(fast.left, geometry.max_speed_units);
        assert_eq!(
            held.command_to_hold(&geometry, f64::NAN, 0.0),
            WheelCommand::STOP
        );
    }

    #[test]
    fn the_speed_keeps_more_of_its_gain_than_the_turn_on_a_long_hold() {
        let config = ControllerConfig::default();
        // k = 1 /s alone: untouched up to 0.5 s, then 0.5 / T. The turn's gains scale
        // together: at 1 s, k is a sixth.
        assert_eq!(VirtualVehicle::along_gain_for_period(&config, 0.125), 1.0);
        assert_eq!(VirtualVehicle::along_gain_for_period(&config, 0.5), 1.0);
        assert_relative_eq!(VirtualVehicle::along_gain_for_period(&config, 1.0), 0.5);
        assert_relative_eq!(VirtualVehicle::along_gain_for_period(&config, 2.0), 0.25);
        let (turn_k, _) = VirtualVehicle::gains_for_period(&config, 1.0);
        assert_relative_eq!(turn_k, 1.0 / 6.0, epsilon = 1e-12);
        // A robot 4 cm behind its reference on a straight plan, the command held 1 s:
        // it speeds up by the along gain times the error, on top of the paced
        // feed-forward.
        let arc = straight_arc(0.03);
        let behind = Pose::new(-0.04, 0.0, 0.0);
        let out = VirtualVehicle::default().step(
            &config,
            &arc,
            &ControlInput {
                pose: behind,
                dt_s: 1.0,
                period_s: 1.0,
                bearing_error_rad: None,
                target_heading: None,
            },
        );
        let pace = (-config.progress_gain_per_m * 0.04f64).exp();
        assert_relative_eq!(out.speed_mps, pace * 0.03 + 0.5 * 0.04, epsilon = 1e-9);
    }

    #[test]
    fn quantiser_carries_the_remainder() {
        let geometry = WheelGeometry::default();
        let mut quantiser = WheelQuantizer::default();
        // 0.03 m/s is 3.6 units: the average over many commands must be 3.6, not 4.
        let total: i32 = (0..100)
            .map(|_| i32::from(quantiser.command(&geometry, 0.03, 0.0).left))
            .sum();
        assert_eq!(total, 360);
        // Saturation clamps and does not wind up.
        let big = quantiser.command(&geometry, 10.0, 0.0);
        assert_eq!(big.left, geometry.max_speed_units);
        let after = quantiser.command(&geometry, 0.0, 0.0);
        assert!(after.left.abs() <= 1);
        let nan = quantiser.command(&geometry, f64::NAN, 0.0);
        assert_eq!(nan, WheelCommand::STOP);
    }
}
