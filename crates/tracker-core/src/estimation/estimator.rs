//! What every target estimator offers the tracker ([`TargetEstimator`]) and the data it
//! speaks in. The estimators (`motion`, `quadratic`, `filter`) implement it, and this
//! module names none of them: `config` above them builds one.

use nalgebra::Matrix2;

use super::triangulation::BearingRay;
use crate::geometry::{Point2, Vector2};
use crate::time::{Span, Time};

/// A target state at `time`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetEstimate {
    pub time: Time,
    pub position: Point2<f64>,
    pub velocity: Vector2<f64>,
    /// The position's covariance (m^2), where the estimator has one (the filter).
    pub position_covariance: Option<Matrix2<f64>>,
    /// The velocity's covariance (m^2/s^2), where the estimator has one (the filter).
    pub velocity_covariance: Option<Matrix2<f64>>,
}

/// What is known of a target's range along a single bearing: a camera that sees it
/// sees it between its least and greatest range, most likely near the formation's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangePrior {
    pub mean_m: f64,
    pub sigma_m: f64,
}

/// Fixes and bearings in, a state estimate at any time out. Estimators built on fixes
/// ignore the bearings; the recursive filter starts from a fix and then fuses bearings.
/// Times are passed in; nothing reads a clock.
pub trait TargetEstimator: Send {
    fn observe_fix(&mut self, time: Time, position: Point2<f64>);
    /// A fix with the rays it was triangulated from.
    fn observe_fix_rays(&mut self, time: Time, position: Point2<f64>, _rays: &[BearingRay]) {
        self.observe_fix(time, position);
    }
    /// Starts an estimator that has not started from two rays taken `apart` in time
    /// (a faulty link left no pair taken together): the target moved meanwhile, so
    /// the fix is looser than its rays say. Fix-based estimators ignore it, since
    /// their fixes are the snapshots compared with the bound. Returns whether it
    /// started.
    fn start_from_rays_apart(
        &mut self,
        _time: Time,
        _position: Point2<f64>,
        _rays: &[BearingRay],
        _apart: Span,
    ) -> bool {
        false
    }
    /// Starts an estimator that has not started from one ray and a prior on the
    /// target's range along it (no teammate's bearing came to cross it with). Fix-based
    /// estimators ignore it. Returns whether it started.
    fn start_from_one_ray(&mut self, _time: Time, _ray: &BearingRay, _range: RangePrior) -> bool {
        false
    }
    /// The cameras' range: a bearing's target lies at most `max_m` from its origin.
    /// Estimators built on fixes ignore it (the tracker gates their fixes).
    fn set_camera_range(&mut self, _max_m: f64) {}
    /// One bearing, as it arrives (own or a teammate's, in any time order).
    fn observe_bearing(&mut self, _time: Time, _ray: BearingRay) -> BearingOutcome {
        BearingOutcome::Ignored
    }
    /// What a filter took and refused; None for the fix-based estimators.
    fn filter_counters(&self) -> Option<FilterCounters> {
        None
    }
    /// The estimate predicted (extrapolated) to `time`; None before the first fix.
    fn estimate_at(&self, time: Time) -> Option<TargetEstimate>;
    /// Whether [`TargetEstimator::estimate_at`] gives an estimate at `time`; an
    /// estimator that can tell without making the estimate says so more cheaply.
    fn has_estimate_at(&self, time: Time) -> bool {
        self.estimate_at(time).is_some()
    }
    /// Time of the newest fix used.
    fn last_fix_time(&self) -> Option<Time>;
    fn reset(&mut self);
}

/// What the filter did with a bearing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum BearingOutcome {
    /// Fused (or held to be fused in order).
    Taken,
    /// The estimator works on fixes only.
    Ignored,
    /// Before the first fix: a bearing alone cannot start the filter.
    NotStarted,
    /// Its innovation was outside the gate.
    Gated,
    /// Older than the unfolded window.
    TooLate,
    /// Not finite, or its sigma not positive.
    Invalid,
}

/// What an estimator refused, for the summary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FilterCounters {
    pub bearings_taken: u64,
    pub bearings_gated: u64,
    pub bearings_too_late: u64,
    /// Times the filter started again after a run of refusals or a long silence.
    pub restarts: u64,
    /// Starts from two bearings taken apart in time, not from a fix.
    pub starts_apart: u64,
    /// Starts from one bearing and a range prior, not from a fix.
    pub starts_alone: u64,
    /// Bearings fused into the models' states (a bearing in order costs one; a late
    /// one re-fuses the window's bearings newer than itself): the filter's work.
    pub fuses: u64,
}
