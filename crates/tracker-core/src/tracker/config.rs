//! Everything a robot's tracker is tuned by, with the algorithm note's defaults.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::bearing::{BearingConfig, CalibrationError, PixelCalibration};
use crate::control::ControllerConfig;
use crate::estimation::{EstimatorConfig, FilterConfig, MAX_ESTIMATOR_WINDOW_S};
use crate::geometry::Pose;
use crate::odometry::WheelGeometry;
use crate::planning::{FeasibilityError, FormationConfig, PlannerConfig, Role, SearchConfig, Slot};
use crate::time::Span;

/// Shortest and longest control period accepted, in seconds.
pub const CONTROL_PERIOD_RANGE_S: (f64, f64) = (0.001, 10.0);
/// Longest event period, time-out, window or tolerance accepted, in seconds.
pub const MAX_TIME_SETTING_S: f64 = 3600.0;

/// The configuration's times as integer spans, converted once when a tracker is built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Timing {
    pub control_period: Span,
    pub event_period: Span,
    pub pairing_tolerance: Span,
    pub interpolation_gap: Span,
    pub start_pairing_gap: Span,
    pub start_alone_after: Span,
    pub teammate_timeout: Span,
    pub estimate_timeout: Span,
    pub max_clock_skew: Span,
    pub max_frame_age: Span,
    pub replay_window: Span,
    pub restart_silence: Span,
    /// The estimator's window (`estimator.window_s`, or the filter's `lag_s`).
    pub estimator_window: Span,
}

/// The camera as the tracker knows it: calibration and usable range.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Full view; with no table the pixel-to-angle map is linear over it.
    pub field_of_view_rad: f64,
    /// Optional calibration table of [pixel centre, alpha rad] points.
    pub calibration_table: Option<Vec<[f64; 2]>>,
    pub min_range_m: f64,
    pub max_range_m: f64,
    /// How far ahead of the wheels' turning axis the lens sits, along the heading:
    /// bearings are rays from there (`tracker-app calibrate camera` measures it).
    pub mount_offset_m: f64,
}

/// Largest camera mount offset accepted: the body's radius.
pub const MAX_MOUNT_OFFSET_M: f64 = 0.035;

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            field_of_view_rad: 36f64.to_radians(),
            calibration_table: None,
            min_range_m: 0.05,
            max_range_m: 0.25,
            mount_offset_m: 0.0,
        }
    }
}

impl CameraConfig {
    pub fn calibration(&self) -> Result<PixelCalibration, CalibrationError> {
        match &self.calibration_table {
            None => Ok(PixelCalibration::linear(self.field_of_view_rad)),
            Some(table) => {
                PixelCalibration::from_table(table.iter().map(|p| (p[0], p[1])).collect())
            }
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerConfig {
    /// How often the control loop runs.
    pub control_period_s: f64,
    /// t_{k+1} - t_k: how often the formation is re-planned.
    pub event_period_s: f64,
    /// Bearing noise sigma assumed for weighting fixes (U(-0.02, 0.02) has 0.02/sqrt 3).
    pub bearing_sigma_rad: f64,
    /// Smallest |sin(beta_1 - beta_2)| that still gives a fix.
    pub min_crossing_sin: f64,
    /// Own and teammate bearings pair into one fix when their times differ by less.
    pub pairing_tolerance_s: f64,
    /// When no own bearing was taken within the pairing tolerance of a teammate's
    /// (a faulty link makes the two robots' cycles run late at different slots), the
    /// own bearings just before and after it are interpolated to its time, if they are
    /// at most this far apart. 0 pairs only bearings taken together.
    pub interpolation_gap_s: f64,
    /// Before the estimate has started, a teammate's bearing that pairs with no own
    /// one (a faulty link can leave a robot no pair for seconds, and it then creeps
    /// blind) starts it with this robot's bearing nearest in time, if at most this far
    /// apart; the start is widened by how far the target may have moved. Such a start
    /// is not a fix: fixes stay snapshots, compared with the bound. 0 starts only from
    /// fixes.
    pub start_pairing_gap_s: f64,
    /// Once the target has been seen (by this robot or a teammate) for this long and
    /// no pair, near or apart, has started the estimate, the newest bearing starts it
    /// alone, its range the formation's distance spread over the camera's range: a
    /// robot whose teammate never saw the target, or whose teammate's link stalled at
    /// the start, would otherwise sit without an estimate while the target walks out
    /// of range. Not a fix. 0 never starts from one bearing.
    pub start_alone_after_s: f64,
    /// A teammate heard from longer ago than this is left out of the formation midpoint.
    pub teammate_timeout_s: f64,
    /// With no fix for this long the estimate is too old to plan on; the robots hold.
    pub estimate_timeout_s: f64,
    /// Required spare angle between the desired bearings and the edge of the view.
    pub view_margin_rad: f64,
    /// A fix farther than this times `camera.max_range_m` from a robot whose bearing
    /// made it is refused and counted: no camera saw a target there.
    pub range_gate_factor: f64,
    /// While the target is lost, the bearing error steered on is clamped to this.
    pub lost_bearing_error_limit_rad: f64,
    /// A teammate frame stamped further ahead of this robot's clock than this is
    /// implausible (clocks are assumed synchronised to well within it) and rejected.
    pub max_clock_skew_s: f64,
    /// A teammate frame stamped longer ago than this is dropped: after a link outage
    /// or a restart the radio turret still holds frames seconds old, and a bearing
    /// that old pairs with nothing.
    pub max_frame_age_s: f64,
    /// A teammate's sequence number seen again within this long is a replay.
    pub replay_window_s: f64,
    /// A teammate silent this long is admitted afresh (it may have restarted).
    pub restart_silence_s: f64,
    /// A teammate frame that moves it faster than this is implausible.
    pub max_teammate_speed_mps: f64,
    pub formation: FormationConfig,
    pub planner: PlannerConfig,
    pub controller: ControllerConfig,
    pub estimator: EstimatorConfig,
    pub search: SearchConfig,
    pub bearing: BearingConfig,
    pub camera: CameraConfig,
    pub wheels: WheelGeometry,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            control_period_s: 0.05,
            event_period_s: 0.5,
            bearing_sigma_rad: 0.02 / 3f64.sqrt(),
            min_crossing_sin: 5f64.to_radians().sin(),
            pairing_tolerance_s: 0.02,
            interpolation_gap_s: 0.5,
            start_pairing_gap_s: 1.0,
            start_alone_after_s: 1.0,
            teammate_timeout_s: 1.0,
            estimate_timeout_s: 3.0,
            view_margin_rad: 3f64.to_radians(),
            range_gate_factor: 1.2,
            lost_bearing_error_limit_rad: 0.3,
            max_clock_skew_s: 1.0,
            max_frame_age_s: 4.0,
            replay_window_s: 2.0,
            restart_silence_s: 3.0,
            max_teammate_speed_mps: 1.0,
            formation: FormationConfig::default(),
            planner: PlannerConfig::default(),
            controller: ControllerConfig::default(),
            estimator: EstimatorConfig::BearingFilter(Default::default()),
            search: SearchConfig::default(),
            bearing: BearingConfig::default(),
            camera: CameraConfig::default(),
            wheels: WheelGeometry::default(),
        }
    }
}

/// Who this robot is: its radio id, its place in the formation and where it starts.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotIdentity {
    pub id: u8,
    pub role: Role,
    /// Start pose in the shared frame (from the scenario or configuration).
    pub start: Pose,
    /// The other robots of the formation: radio id and role.
    pub teammates: Vec<(u8, Role)>,
}

/// A configuration value that cannot work, named by its path in the file.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ConfigError {
    #[error("tracker.{field} = {value}: {reason}")]
    Invalid {
        field: &'static str,
        value: f64,
        reason: &'static str,
    },
    #[error("tracker.camera.calibration_table: {0}")]
    Calibration(#[from] CalibrationError),
    #[error("tracker.formation: {0}")]
    Formation(#[from] FeasibilityError),
    #[error("robot ids: {0}")]
    Identity(String),
}

impl TrackerConfig {
    /// The times of the configuration as spans, each checked against its range.
    pub fn timing(&self) -> Result<Timing, ConfigError> {
        let span = |field: &'static str, value: f64, min_s: f64, max_s: f64| {
            if !(value.is_finite() && value >= min_s && value <= max_s) {
                return Err(ConfigError::Invalid {
                    field,
                    value,
                    reason: if field == "control_period_s" {
                        "must be between 0.001 s and 10 s"
                    } else if min_s == 0.0 {
                        "must be between 0 and 3600 s"
                    } else {
                        "must be positive and at most 3600 s"
                    },
                });
            }
            Span::from_secs_f64(value).map_err(|_| ConfigError::Invalid {
                field,
                value,
                reason: "is not a time",
            })
        };
        let (min_period, max_period) = CONTROL_PERIOD_RANGE_S;
        let long = |field, value| span(field, value, 1e-6, MAX_TIME_SETTING_S);
        Ok(Timing {
            control_period: span(
                "control_period_s",
                self.control_period_s,
                min_period,
                max_period,
            )?,
            event_period: long("event_period_s", self.event_period_s)?,
            pairing_tolerance: long("pairing_tolerance_s", self.pairing_tolerance_s)?,
            interpolation_gap: span(
                "interpolation_gap_s",
                self.interpolation_gap_s,
                0.0,
                MAX_TIME_SETTING_S,
            )?,
            start_pairing_gap: span(
                "start_pairing_gap_s",
                self.start_pairing_gap_s,
                0.0,
                MAX_TIME_SETTING_S,
            )?,
            start_alone_after: span(
                "start_alone_after_s",
                self.start_alone_after_s,
                0.0,
                MAX_TIME_SETTING_S,
            )?,
            teammate_timeout: long("teammate_timeout_s", self.teammate_timeout_s)?,
            estimate_timeout: long("estimate_timeout_s", self.estimate_timeout_s)?,
            max_clock_skew: long("max_clock_skew_s", self.max_clock_skew_s)?,
            max_frame_age: long("max_frame_age_s", self.max_frame_age_s)?,
            replay_window: long("replay_window_s", self.replay_window_s)?,
            restart_silence: long("restart_silence_s", self.restart_silence_s)?,
            estimator_window: {
                let (field, value) = self.estimator.window_s();
                span(field, value, 0.0, MAX_ESTIMATOR_WINDOW_S)?
            },
        })
    }

    /// Checks every value before anything moves.
    /// `robots` are the team's (radio id, slot or lateral offset) pairs.
    /// Stops at the first bad value, checking the sections in the order below.
    pub fn validate<S: Copy + Into<Slot>>(&self, robots: &[(u8, S)]) -> Result<(), ConfigError> {
        self.timing()?;
        validate_estimator_window(&self.estimator)?;
        self.validate_signs()?;
        validate_bearing(&self.bearing)?;
        validate_slots(&self.formation, robots)?;
        self.validate_periods()?;
        self.camera.validate_placement()?;
        validate_planner(&self.planner)?;
        self.validate_crossing()?;
        let half_view = self.camera.checked_half_view()?;
        self.formation.check_feasible(
            robots,
            half_view,
            self.view_margin_rad,
            (self.camera.min_range_m, self.camera.max_range_m),
        )?;
        Ok(())
    }

    /// Every section's values that must be positive, then those that must not be
    /// negative.
    fn validate_signs(&self) -> Result<(), ConfigError> {
        let own = self.own_signs();
        let steering = self.steering_signs();
        let search = search_signs(&self.search);
        let camera = self.camera.signs();
        let controller = controller_signs(&self.controller);
        let wheels = wheel_signs(&self.wheels);
        let planner = planner_signs(&self.planner);
        let filter = match &self.estimator {
            EstimatorConfig::BearingFilter(filter) => Some(filter_signs(filter)),
            _ => None,
        };
        // The order decides which of several bad values is reported: kept as it was
        // before the check was split per section (it differs between the two kinds).
        require_positive(
            own.positive
                .into_iter()
                .chain(search.positive)
                .chain(steering.positive)
                .chain(camera.positive)
                .chain(controller.positive)
                .chain(wheels.positive)
                .chain(filter.iter().flat_map(|filter| filter.positive)),
        )?;
        require_non_negative(
            search
                .non_negative
                .into_iter()
                .chain(filter.iter().flat_map(|filter| filter.non_negative))
                .chain(steering.non_negative)
                .chain(camera.non_negative)
                .chain(controller.non_negative)
                .chain(planner.non_negative),
        )
    }

    /// The tracker's own periods, tolerances, noise and limits.
    fn own_signs(&self) -> Signs<13, 0> {
        Signs {
            positive: [
                ("control_period_s", self.control_period_s),
                ("event_period_s", self.event_period_s),
                ("bearing_sigma_rad", self.bearing_sigma_rad),
                ("min_crossing_sin", self.min_crossing_sin),
                ("pairing_tolerance_s", self.pairing_tolerance_s),
                ("teammate_timeout_s", self.teammate_timeout_s),
                ("estimate_timeout_s", self.estimate_timeout_s),
                ("max_clock_skew_s", self.max_clock_skew_s),
                ("max_frame_age_s", self.max_frame_age_s),
                ("replay_window_s", self.replay_window_s),
                ("restart_silence_s", self.restart_silence_s),
                ("max_teammate_speed_mps", self.max_teammate_speed_mps),
                ("range_gate_factor", self.range_gate_factor),
            ],
            non_negative: [],
        }
    }

    /// The bearing steered on: its margin to the view's edge, and its error's limit
    /// while the target is lost.
    fn steering_signs(&self) -> Signs<1, 1> {
        Signs {
            positive: [(
                "lost_bearing_error_limit_rad",
                self.lost_bearing_error_limit_rad,
            )],
            non_negative: [("view_margin_rad", self.view_margin_rad)],
        }
    }

    /// The replay window and the event period, both counted in control periods.
    fn validate_periods(&self) -> Result<(), ConfigError> {
        if self.replay_window_s >= 200.0 * self.control_period_s {
            return Err(ConfigError::Invalid {
                field: "replay_window_s",
                value: self.replay_window_s,
                reason: "must stay well below 256 control periods, or a wrapped sequence number looks like a replay",
            });
        }
        if self.event_period_s < self.control_period_s {
            return Err(ConfigError::Invalid {
                field: "event_period_s",
                value: self.event_period_s,
                reason: "must be at least control_period_s",
            });
        }
        Ok(())
    }

    fn validate_crossing(&self) -> Result<(), ConfigError> {
        if self.min_crossing_sin >= 1.0 {
            return Err(ConfigError::Invalid {
                field: "min_crossing_sin",
                value: self.min_crossing_sin,
                reason: "must be below 1",
            });
        }
        Ok(())
    }
}

impl CameraConfig {
    fn signs(&self) -> Signs<2, 1> {
        Signs {
            positive: [
                ("camera.field_of_view_rad", self.field_of_view_rad),
                ("camera.max_range_m", self.max_range_m),
            ],
            non_negative: [("camera.min_range_m", self.min_range_m)],
        }
    }

    /// The lens within the body, and a range that is not empty.
    fn validate_placement(&self) -> Result<(), ConfigError> {
        let offset = self.mount_offset_m;
        if !(offset.is_finite() && offset.abs() <= MAX_MOUNT_OFFSET_M) {
            return Err(ConfigError::Invalid {
                field: "camera.mount_offset_m",
                value: offset,
                reason: "must be within the body's radius, 0.035 m, of the turning axis",
            });
        }
        if self.min_range_m >= self.max_range_m {
            return Err(ConfigError::Invalid {
                field: "camera.min_range_m",
                value: self.min_range_m,
                reason: "must be below camera.max_range_m",
            });
        }
        Ok(())
    }

    /// Half the calibrated field of view, which the radio frame's bearings must fit.
    fn checked_half_view(&self) -> Result<f64, ConfigError> {
        let half_view = self.calibration()?.half_field_of_view();
        if half_view >= std::f64::consts::FRAC_PI_2 {
            return Err(ConfigError::Invalid {
                field: "camera",
                value: half_view,
                reason: "half field of view must be below pi/2 rad (the radio frame carries bearings inside it)",
            });
        }
        Ok(half_view)
    }
}

/// One section's values that must be positive and those that must not be negative,
/// each under its path in the file.
struct Signs<const POSITIVE: usize, const NON_NEGATIVE: usize> {
    positive: [(&'static str, f64); POSITIVE],
    non_negative: [(&'static str, f64); NON_NEGATIVE],
}

fn require_positive(
    values: impl IntoIterator<Item = (&'static str, f64)>,
) -> Result<(), ConfigError> {
    for (field, value) in values {
        if !(value.is_finite() && value > 0.0) {
            return Err(ConfigError::Invalid {
                field,
                value,
                reason: "must be a positive finite number",
            });
        }
    }
    Ok(())
}

fn require_non_negative(
    values: impl IntoIterator<Item = (&'static str, f64)>,
) -> Result<(), ConfigError> {
    for (field, value) in values {
        if !(value.is_finite() && value >= 0.0) {
            return Err(ConfigError::Invalid {
                field,
                value,
                reason: "must be a non-negative finite number",
            });
        }
    }
    Ok(())
}

fn search_signs(search: &SearchConfig) -> Signs<4, 2> {
    Signs {
        positive: [
            ("search.turn_rate_rad_s", search.turn_rate_rad_s),
            ("search.plan_below_sigma_m", search.plan_below_sigma_m),
            (
                "search.plan_below_speed_sigma_mps",
                search.plan_below_speed_sigma_mps,
            ),
            ("search.max_sigma_m", search.max_sigma_m),
        ],
        non_negative: [
            ("search.widening_rad_per_s", search.widening_rad_per_s),
            ("search.approach_speed_mps", search.approach_speed_mps),
        ],
    }
}

fn controller_signs(controller: &ControllerConfig) -> Signs<4, 3> {
    Signs {
        positive: [
            ("controller.look_ahead_m", controller.look_ahead_m),
            ("controller.max_speed_mps", controller.max_speed_mps),
            (
                "controller.max_turn_rate_rad_s",
                controller.max_turn_rate_rad_s,
            ),
            (
                "controller.max_gain_period_product",
                controller.max_gain_period_product,
            ),
        ],
        non_negative: [
            ("controller.position_gain", controller.position_gain),
            (
                "controller.progress_gain_per_m",
                controller.progress_gain_per_m,
            ),
            ("controller.bearing_gain", controller.bearing_gain),
        ],
    }
}

fn wheel_signs(wheels: &WheelGeometry) -> Signs<4, 0> {
    Signs {
        positive: [
            ("wheels.wheel_base_m", wheels.wheel_base_m),
            ("wheels.pulses_per_mm", wheels.pulses_per_mm),
            ("wheels.speed_unit_period_s", wheels.speed_unit_period_s),
            ("wheels.max_speed_units", f64::from(wheels.max_speed_units)),
        ],
        non_negative: [],
    }
}

fn planner_signs(planner: &PlannerConfig) -> Signs<0, 1> {
    Signs {
        positive: [],
        non_negative: [(
            "planner.min_heading_speed_mps",
            planner.min_heading_speed_mps,
        )],
    }
}

/// The bearing filter's densities, rates and gate (the fix-based estimators have only
/// their window).
fn filter_signs(filter: &FilterConfig) -> Signs<4, 3> {
    Signs {
        positive: [
            (
                "estimator.acceleration_density",
                filter.acceleration_density,
            ),
            (
                "estimator.initial_speed_sigma_mps",
                filter.initial_speed_sigma_mps,
            ),
            ("estimator.gate_sigmas", filter.gate_sigmas),
            (
                "estimator.initial_covariance_scale",
                filter.initial_covariance_scale,
            ),
        ],
        non_negative: [
            (
                "estimator.manoeuvre_acceleration_density",
                filter.manoeuvre_acceleration_density,
            ),
            (
                "estimator.mode_switch_rate_per_s",
                filter.mode_switch_rate_per_s,
            ),
            ("estimator.turn_rate_rad_s", filter.turn_rate_rad_s),
        ],
    }
}

/// Any estimator's window (or baseline).
fn validate_estimator_window(estimator: &EstimatorConfig) -> Result<(), ConfigError> {
    let (field, window_s) = estimator.window_s();
    if !(window_s.is_finite() && (0.0..=MAX_ESTIMATOR_WINDOW_S).contains(&window_s)) {
        return Err(ConfigError::Invalid {
            field,
            value: window_s,
            reason: "must be between 0 and 60 s",
        });
    }
    Ok(())
}

fn validate_bearing(bearing: &BearingConfig) -> Result<(), ConfigError> {
    let blob_fraction = bearing.blob_fraction;
    if !(0.0..=1.0).contains(&blob_fraction) {
        return Err(ConfigError::Invalid {
            field: "bearing.blob_fraction",
            value: blob_fraction,
            reason: "must be in [0, 1]: a share of the target's contrast",
        });
    }
    Ok(())
}

/// Each robot's slot: a finite lateral offset and a finite distance behind the target.
fn validate_slots<S: Copy + Into<Slot>>(
    formation: &FormationConfig,
    robots: &[(u8, S)],
) -> Result<(), ConfigError> {
    let slots: Vec<Slot> = robots.iter().map(|&(_, slot)| slot.into()).collect();
    if let Some(slot) = slots.iter().find(|s| !s.offset_m.is_finite()) {
        return Err(ConfigError::Invalid {
            field: "role.offset_m",
            value: slot.offset_m,
            reason: "must be a finite lateral offset in metres",
        });
    }
    if let Some(slot) = slots.iter().find(|s| !s.forward_m.is_finite()) {
        return Err(ConfigError::Invalid {
            field: "role.distance_m",
            value: formation.distance_behind(*slot),
            reason: "must be a finite distance behind the target in metres",
        });
    }
    Ok(())
}

fn validate_planner(planner: &PlannerConfig) -> Result<(), ConfigError> {
    if !(planner.distance_gain > 0.0 && planner.distance_gain <= 1.0) {
        return Err(ConfigError::Invalid {
            field: "planner.distance_gain",
            value: planner.distance_gain,
            reason: "k_d must be in (0, 1]",
        });
    }
    Ok(())
}

/// A tracker configuration checked together with one robot's identity. It is what
/// [`crate::tracker::RobotTracker::new`] takes, so a configuration is checked once,
/// where it is loaded, and a tracker cannot be built from an unchecked one.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedConfig {
    config: TrackerConfig,
    identity: RobotIdentity,
    timing: Timing,
    calibration: PixelCalibration,
}

impl CheckedConfig {
    pub fn config(&self) -> &TrackerConfig {
        &self.config
    }

    pub fn identity(&self) -> &RobotIdentity {
        &self.identity
    }

    pub fn timing(&self) -> Timing {
        self.timing
    }

    pub(crate) fn into_parts(self) -> (TrackerConfig, RobotIdentity, Timing, PixelCalibration) {
        (self.config, self.identity, self.timing, self.calibration)
    }
}

impl TrackerConfig {
    /// Checks this configuration for the robot `identity` describes: the identity, every
    /// value, the times and the camera calibration.
    pub fn check(self, identity: RobotIdentity) -> Result<CheckedConfig, ConfigError> {
        identity.validate()?;
        self.validate(&identity.slots(&self.formation))?;
        let timing = self.timing()?;
        let calibration = self.camera.calibration()?;
        Ok(CheckedConfig {
            config: self,
            identity,
            timing,
            calibration,
        })
    }
}

impl RobotIdentity {
    /// Ids are radio ids 1..=15 and must be distinct.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let mut ids: Vec<u8> = self.teammates.iter().map(|(id, _)| *id).collect();
        ids.push(self.id);
        if let Some(bad) = ids.iter().find(|id| !(1..=15).contains(*id)) {
            return Err(ConfigError::Identity(format!(
                "{bad} is not a radio id in 1..=15"
            )));
        }
        ids.sort_unstable();
        if let Some(pair) = ids.windows(2).find(|pair| pair[0] == pair[1]) {
            return Err(ConfigError::Identity(format!("{} is used twice", pair[0])));
        }
        Ok(())
    }

    /// Every robot's (radio id, slot), this one first.
    pub fn slots(&self, formation: &FormationConfig) -> Vec<(u8, Slot)> {
        std::iter::once((self.id, self.role))
            .chain(self.teammates.iter().copied())
            .map(|(id, role)| (id, role.slot(formation)))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose;
    use crate::planning::Role;

    fn left() -> RobotIdentity {
        RobotIdentity {
            id: 1,
            role: Role::Left,
            start: Pose::new(0.0, 0.0, 0.0),
            teammates: vec![(2, Role::Right)],
        }
    }

    #[test]
    fn check_keeps_what_it_checked() {
        let checked = TrackerConfig::default()
            .check(left())
            .expect("defaults are valid");
        assert_eq!(checked.identity(), &left());
        assert_eq!(checked.config(), &TrackerConfig::default());
        assert_eq!(
            checked.timing().control_period,
            Span::from_secs_f64(TrackerConfig::default().control_period_s).expect("span")
        );
    }

    #[test]
    fn each_bad_value_is_refused_by_name() {
        type Change = fn(&mut TrackerConfig);
        let cases: [(&str, Change); 5] = [
            ("planner.min_heading_speed_mps", |c| {
                c.planner.min_heading_speed_mps = -0.01
            }),
            ("planner.min_heading_speed_mps", |c| {
                c.planner.min_heading_speed_mps = f64::NAN
            }),
            ("bearing.blob_fraction", |c| c.bearing.blob_fraction = 1.5),
            ("bearing.blob_fraction", |c| c.bearing.blob_fraction = -0.1),
            ("control_period_s", |c| c.control_period_s = 0.0),
        ];
        for (field, change) in cases {
            let mut config = TrackerConfig::default();
            change(&mut config);
            let error = config.check(left()).expect_err(field).to_string();
            assert!(error.contains(field), "{field}: {error}");
        }
        let mut edge = TrackerConfig::default();
        edge.bearing.blob_fraction = 1.0;
        edge.planner.min_heading_speed_mps = 0.0;
        edge.check(left())
            .expect("the bounds themselves are allowed");
        let twice = RobotIdentity {
            teammates: vec![(1, Role::Right)],
            ..left()
        };
        assert!(TrackerConfig::default().check(twice).is_err());
    }
}
