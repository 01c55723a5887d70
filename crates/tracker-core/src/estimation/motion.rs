//! Target motion from successive fixes (algorithm note, section 2).
//!
//! Fixes arrive every control period; the planner asks for the target at the next event.
//! Every time is passed in by the caller, so nothing here reads a clock.

use std::collections::VecDeque;

use nalgebra::Matrix2;

use super::filter::{BearingFilter, BearingOutcome, FilterConfig, FilterCounters};
use super::triangulation::BearingRay;
use crate::geometry::{Point2, Vector2};
use crate::time::{Span, Time};

/// Bound on stored fixes, so a burst of fixes cannot grow memory without limit. At the
/// 50 ms control period the estimators below need about a dozen (two-fix, 0.5 s) or
/// twenty (line fit, 1 s); past the cap the oldest fix goes first.
const MAX_FIXES: usize = 1024;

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

#[derive(Debug, Clone, Copy, PartialEq)]
struct Fix {
    time: Time,
    position: Point2<f64>,
}

/// Time-ordered fixes, oldest first. Rejects fixes that are not finite or not newer than
/// the newest one: a late radio message must not rewind the estimate.
#[derive(Debug, Clone, Default)]
struct FixHistory {
    fixes: VecDeque<Fix>,
}

impl FixHistory {
    /// Returns whether the fix was kept.
    fn push(&mut self, time: Time, position: Point2<f64>) -> bool {
        let finite = position.x.is_finite() && position.y.is_finite();
        let in_order = self.newest().is_none_or(|newest| time > newest.time);
        if !(finite && in_order) {
            return false;
        }
        self.fixes.push_back(Fix { time, position });
        if self.fixes.len() > MAX_FIXES {
            self.fixes.pop_front();
        }
        true
    }

    fn newest(&self) -> Option<&Fix> {
        self.fixes.back()
    }

    fn newest_time(&self) -> Option<Time> {
        self.newest().map(|fix| fix.time)
    }

    fn clear(&mut self) {
        self.fixes.clear();
    }
}

fn estimate(time: Time, anchor: &Fix, velocity: Vector2<f64>) -> TargetEstimate {
    TargetEstimate {
        time,
        position: anchor.position + velocity * (time - anchor.time).as_secs_f64(),
        velocity,
        position_covariance: None,
        velocity_covariance: None,
    }
}

/// The paper's estimator: speed and heading from the last two fixes at least
/// `min_baseline` apart (the newest fix and the newest older fix that is at least
/// `min_baseline` before it), then linear extrapolation from the newest fix. Velocity is
/// zero until two such fixes exist. Fixes out of time order (or at the newest fix's time)
/// and non-finite fixes are ignored.
///
/// Fixes arrive every control period while the baseline is the event period, so a small
/// ring of recent fixes is kept: everything from the baseline partner onwards.
#[derive(Debug, Clone)]
pub struct TwoFixEstimator {
    min_baseline: Span,
    history: FixHistory,
}

impl TwoFixEstimator {
    /// A negative baseline is taken as zero (the two newest fixes).
    pub fn new(min_baseline: Span) -> Self {
        Self {
            min_baseline: min_baseline.max(Span::ZERO),
            history: FixHistory::default(),
        }
    }

    fn far_enough_before(&self, fix: &Fix, newest: &Fix) -> bool {
        newest.time - fix.time >= self.min_baseline
    }

    /// The newest fix older than `newest` that is at least the baseline before it.
    fn partner(&self, newest: &Fix) -> Option<&Fix> {
        self.history
            .fixes
            .iter()
            .rev()
            .skip(1)
            .find(|fix| self.far_enough_before(fix, newest))
    }

    /// Drops fixes that can never be a partner again: newer fixes only loosen the
    /// baseline test, so once the second-oldest older fix qualifies the oldest is stale.
    fn prune(&mut self) {
        while let Some(newest) = self.history.newest().copied() {
            let fixes = &self.history.fixes;
            if fixes.len() > 2 && self.far_enough_before(&fixes[1], &newest) {
                self.history.fixes.pop_front();
            } else {
                break;
            }
        }
    }

    fn velocity(&self, newest: &Fix) -> Vector2<f64> {
        self.partner(newest).map_or_else(Vector2::zeros, |old| {
            (newest.position - old.position) / (newest.time - old.time).as_secs_f64()
        })
    }
}

impl TargetEstimator for TwoFixEstimator {
    fn observe_fix(&mut self, time: Time, position: Point2<f64>) {
        if self.history.push(time, position) {
            self.prune();
        }
    }

    fn estimate_at(&self, time: Time) -> Option<TargetEstimate> {
        let newest = self.history.newest()?;
        Some(estimate(time, newest, self.velocity(newest)))
    }

    fn last_fix_time(&self) -> Option<Time> {
        self.history.newest_time()
    }

    fn reset(&mut self) {
        self.history.clear();
    }
}

/// A smoother alternative: least-squares straight-line fit x(t), y(t) over the fixes of
/// the last `window` before the newest fix, evaluated at the requested time.
/// A velocity needs at least two fixes spanning at least a tenth of the window; until then
/// the estimate is the newest fix with zero velocity. Fixes out of time order (or at the
/// newest fix's time) and non-finite fixes are ignored.
#[derive(Debug, Clone)]
pub struct LineFitEstimator {
    window: Span,
    history: FixHistory,
}

impl LineFitEstimator {
    /// A negative window is taken as zero (only the newest fix, never a velocity).
    pub fn new(window: Span) -> Self {
        Self {
            window: window.max(Span::ZERO),
            history: FixHistory::default(),
        }
    }

    fn prune(&mut self) {
        let Some(newest) = self.history.newest_time() else {
            return;
        };
        let oldest_kept = newest - self.window;
        while self
            .history
            .fixes
            .front()
            .is_some_and(|fix| fix.time < oldest_kept)
        {
            self.history.fixes.pop_front();
        }
    }

    fn spans_enough(&self) -> bool {
        let fixes = &self.history.fixes;
        match (fixes.front(), fixes.back()) {
            (Some(first), Some(last)) if fixes.len() >= 2 => {
                let span = last.time - first.time;
                // A tenth of the window, rounded up to the microsecond.
                let tenth = Span::from_micros((self.window.as_micros() + 9) / 10);
                span > Span::ZERO && span >= tenth
            }
            _ => false,
        }
    }

    /// Least squares about the mean time, which keeps large absolute times well scaled;
    /// returns the fitted line at the newest fix and its velocity.
    fn fit(&self) -> (Fix, Vector2<f64>) {
        let fixes = &self.history.fixes;
        let count = fixes.len() as f64;
        let origin = fixes.back().map_or(Time::ZERO, |f| f.time);
        let offset = |f: &Fix| (f.time - origin).as_secs_f64();
        let mean_t = fixes.iter().map(offset).sum::<f64>() / count;
        let mean_p = fixes
            .iter()
            .map(|f| f.position.coords)
            .sum::<Vector2<f64>>()
            / count;
        let (s_tt, s_tp) = fixes
            .iter()
            .fold((0.0, Vector2::zeros()), |(s_tt, s_tp), f| {
                let dt = offset(f) - mean_t;
                (s_tt + dt * dt, s_tp + dt * (f.position.coords - mean_p))
            });
        let velocity = s_tp / s_tt;
        // The fitted line at the newest fix's time.
        let anchor = Fix {
            time: origin,
            position: Point2::from(mean_p - velocity * mean_t),
        };
        (anchor, velocity)
    }
}

impl TargetEstimator for LineFitEstimator {
    fn observe_fix(&mut self, time: Time, position: Point2<f64>) {
        if self.history.push(time, position) {
            self.prune();
        }
    }

    fn estimate_at(&self, time: Time) -> Option<TargetEstimate> {
        let newest = self.history.newest()?;
        if !self.spans_enough() {
            return Some(estimate(time, newest, Vector2::zeros()));
        }
        let (anchor, velocity) = self.fit();
        Some(estimate(time, &anchor, velocity))
    }

    fn last_fix_time(&self) -> Option<Time> {
        self.history.newest_time()
    }

    fn reset(&mut self) {
        self.history.clear();
    }
}

/// Which estimator a scenario asks for: `{ kind = "bearing_filter" }` (the recursive
/// filter, its keys in [`FilterConfig`]), `{ kind = "two_fix", min_baseline_s = 0.5 }`,
/// `{ kind = "line_fit", window_s = 1.0 }` or `{ kind = "quadratic_fit", window_s = 2.0 }`.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum EstimatorConfig {
    TwoFix { min_baseline_s: f64 },
    LineFit { window_s: f64 },
    QuadraticFit { window_s: f64 },
    BearingFilter(FilterConfig),
}

/// Longest estimator window or baseline accepted.
pub const MAX_ESTIMATOR_WINDOW_S: f64 = 60.0;

impl EstimatorConfig {
    /// The window (or baseline) in seconds, under its name in the file.
    pub fn window_s(&self) -> (&'static str, f64) {
        match *self {
            Self::TwoFix { min_baseline_s } => ("estimator.min_baseline_s", min_baseline_s),
            Self::LineFit { window_s } | Self::QuadraticFit { window_s } => {
                ("estimator.window_s", window_s)
            }
            Self::BearingFilter(filter) => ("estimator.lag_s", filter.lag_s),
        }
    }

    /// Builds the estimator; a window the configuration check would refuse (not
    /// finite, negative) is taken as zero.
    pub fn build(&self) -> Box<dyn TargetEstimator> {
        let window = Span::from_secs_f64(self.window_s().1)
            .unwrap_or(Span::ZERO)
            .max(Span::ZERO);
        match self {
            Self::TwoFix { .. } => Box::new(TwoFixEstimator::new(window)),
            Self::LineFit { .. } => Box::new(LineFitEstimator::new(window)),
            Self::QuadraticFit { .. } => {
                Box::new(super::quadratic::QuadraticFitEstimator::new(window))
            }
            Self::BearingFilter(filter) => Box::new(BearingFilter::new(*filter)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    const PERIOD_S: f64 = 0.05;

    fn at(seconds: f64) -> Time {
        Time::from_secs_f64(seconds).expect("a test time")
    }

    fn span(seconds: f64) -> Span {
        Span::from_secs_f64(seconds).expect("a test span")
    }

    #[test]
    fn two_fix_hand_case() {
        let mut est = TwoFixEstimator::new(span(0.5));
        assert_eq!(est.estimate_at(at(0.0)), None);
        assert_eq!(est.last_fix_time(), None);
        est.observe_fix(at(0.0), Point2::new(0.0, 0.0));
        let first = est.estimate_at(at(0.3)).expect("one fix");
        assert_eq!(first.velocity, Vector2::zeros());
        assert_eq!(first.position, Point2::new(0.0, 0.0));
        est.observe_fix(at(0.5), Point2::new(0.015, 0.0));
        let ahead = est.estimate_at(at(1.0)).expect("two fixes");
        assert_relative_eq!(ahead.velocity, Vector2::new(0.03, 0.0), epsilon = 1e-15);
        assert_relative_eq!(ahead.position, Point2::new(0.03, 0.0), epsilon = 1e-15);
        assert_eq!(ahead.time, at(1.0));
        assert_eq!(est.last_fix_time(), Some(at(0.5)));
    }

    #[test]
    fn two_fix_respects_baseline_at_control_rate() {
        // x = t^2: the velocity from fixes 0.5 s apart ending at t is 2t - 0.5, different
        // from that of any closer pair, so it shows which partner was used.
        let mut est = TwoFixEstimator::new(span(0.5));
        for k in 0..60 {
            let t = k as f64 * PERIOD_S;
            est.observe_fix(at(t), Point2::new(t * t, 0.0));
            let v = est.estimate_at(at(t)).expect("has fixes").velocity;
            if k < 10 {
                assert_eq!(v, Vector2::zeros(), "k = {k}");
            } else {
                assert_relative_eq!(v.x, 2.0 * t - 0.5, epsilon = 1e-9);
            }
            assert!(
                est.history.fixes.len() <= 12,
                "ring grew to {}",
                est.history.fixes.len()
            );
        }
    }

    #[test]
    fn two_fix_with_zero_baseline_uses_the_two_newest() {
        let mut est = TwoFixEstimator::new(span(0.0));
        est.observe_fix(at(0.0), Point2::new(0.0, 0.0));
        est.observe_fix(at(0.1), Point2::new(0.0, 0.01));
        est.observe_fix(at(0.2), Point2::new(0.0, 0.03));
        let v = est.estimate_at(at(0.2)).expect("fixes").velocity;
        assert_relative_eq!(v, Vector2::new(0.0, 0.2), epsilon = 1e-12);
    }

    #[test]
    fn late_and_bad_fixes_are_ignored() {
        let estimators: [Box<dyn TargetEstimator>; 2] = [
            Box::new(TwoFixEstimator::new(span(0.5))),
            Box::new(LineFitEstimator::new(span(1.0))),
        ];
        for mut est in estimators {
            est.observe_fix(at(1.0), Point2::new(0.1, 0.1));
            est.observe_fix(at(0.5), Point2::new(9.0, 9.0));
            est.observe_fix(at(1.0), Point2::new(9.0, 9.0));
            est.observe_fix(at(2.0), Point2::new(f64::INFINITY, 0.0));
            assert_eq!(est.last_fix_time(), Some(at(1.0)));
            let now = est.estimate_at(at(1.0)).expect("one fix");
            assert_eq!(now.position, Point2::new(0.1, 0.1));
            est.reset();
            assert_eq!(est.estimate_at(at(1.0)), None);
            assert_eq!(est.last_fix_time(), None);
        }
    }

    #[test]
    fn the_history_keeps_at_most_its_cap_of_fixes() {
        let mut est = LineFitEstimator::new(span(1e3));
        for k in 0..(MAX_FIXES as i64 + 10) {
            est.observe_fix(Time::from_millis(k), Point2::new(0.0, 0.0));
        }
        assert_eq!(est.history.fixes.len(), MAX_FIXES);
        assert_eq!(
            est.history.fixes.front().map(|f| f.time),
            Some(Time::from_millis(10)),
            "the oldest went first"
        );
    }

    #[test]
    fn a_velocity_needs_a_tenth_of_the_window_to_the_microsecond() {
        // A window of 1 000 001 us: a tenth rounds up to 100 001 us.
        let window = Span::from_micros(1_000_001);
        for (spanned, has_velocity) in [(100_000, false), (100_001, true)] {
            let mut est = LineFitEstimator::new(window);
            est.observe_fix(Time::ZERO, Point2::new(0.0, 0.0));
            est.observe_fix(Time::from_micros(spanned), Point2::new(0.01, 0.0));
            let v = est.estimate_at(Time::ZERO).expect("fixes").velocity;
            assert_eq!(v.x != 0.0, has_velocity, "{spanned} us");
        }
    }

    #[test]
    fn line_fit_recovers_a_noise_free_line() {
        let line = |t: f64| Point2::new(0.1 + 0.03 * t, -0.2 - 0.01 * t);
        let mut est = LineFitEstimator::new(span(1.0));
        for k in 0..=60 {
            let t = k as f64 * PERIOD_S;
            est.observe_fix(at(t), line(t));
        }
        let ahead = est.estimate_at(at(3.5)).expect("fixes");
        assert_relative_eq!(ahead.velocity, Vector2::new(0.03, -0.01), epsilon = 1e-12);
        assert_relative_eq!(ahead.position, line(3.5), epsilon = 1e-12);
        // Only the last second of fixes is kept: 21 fixes at 50 ms.
        assert_eq!(est.history.fixes.len(), 21);
    }

    #[test]
    fn line_fit_needs_a_tenth_of_the_window() {
        let mut est = LineFitEstimator::new(span(1.0));
        est.observe_fix(at(0.0), Point2::new(0.0, 0.0));
        est.observe_fix(at(PERIOD_S), Point2::new(0.01, 0.0));
        let short = est.estimate_at(at(1.0)).expect("fixes");
        assert_eq!(short.velocity, Vector2::zeros());
        assert_eq!(short.position, Point2::new(0.01, 0.0));
        est.observe_fix(at(2.0 * PERIOD_S), Point2::new(0.02, 0.0));
        let long = est.estimate_at(at(0.1)).expect("fixes");
        assert_relative_eq!(long.velocity, Vector2::new(0.2, 0.0), epsilon = 1e-12);
    }

    #[test]
    fn line_fit_is_smoother_than_two_fix() {
        // A straight path with alternating +/- 5 mm fix errors: the line fit averages them.
        let mut two_fix = TwoFixEstimator::new(span(0.5));
        let mut line_fit = LineFitEstimator::new(span(1.0));
        for k in 0..=40 {
            let t = k as f64 * PERIOD_S;
            let wobble = if k % 2 == 0 { 0.005 } else { -0.005 };
            let fix = Point2::new(0.03 * t, wobble);
            two_fix.observe_fix(at(t), fix);
            line_fit.observe_fix(at(t), fix);
        }
        let truth = Point2::new(0.03 * 2.5, 0.0);
        let err = |e: &dyn TargetEstimator| {
            (e.estimate_at(at(2.5)).expect("fixes").position - truth).norm()
        };
        assert!(err(&line_fit) < err(&two_fix));
    }

    mod config {
        use super::super::*;
        use super::at;
        use serde::Deserialize;
        use serde::de::value::{Error, MapDeserializer};
        use serde::de::{self, IntoDeserializer, Visitor};

        /// A scalar of a scenario file; enough of a data format to check the serde
        /// attributes without a format crate.
        enum Scalar {
            Str(&'static str),
            Num(f64),
        }

        impl<'de> de::Deserializer<'de> for Scalar {
            type Error = Error;

            fn deserialize_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
                match self {
                    Scalar::Str(s) => visitor.visit_borrowed_str(s),
                    Scalar::Num(x) => visitor.visit_f64(x),
                }
            }

            serde::forward_to_deserialize_any! {
                bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes
                byte_buf option unit unit_struct newtype_struct seq tuple tuple_struct map
                struct enum identifier ignored_any
            }
        }

        impl<'de> IntoDeserializer<'de, Error> for Scalar {
            type Deserializer = Self;
            fn into_deserializer(self) -> Self {
                self
            }
        }

        fn parse(entries: Vec<(&'static str, Scalar)>) -> Result<EstimatorConfig, Error> {
            EstimatorConfig::deserialize(MapDeserializer::new(entries.into_iter()))
        }

        #[test]
        fn deserialises_both_kinds() {
            let two_fix = parse(vec![
                ("kind", Scalar::Str("two_fix")),
                ("min_baseline_s", Scalar::Num(0.5)),
            ]);
            assert_eq!(
                two_fix,
                Ok(EstimatorConfig::TwoFix {
                    min_baseline_s: 0.5
                })
            );
            let line_fit = parse(vec![
                ("kind", Scalar::Str("line_fit")),
                ("window_s", Scalar::Num(1.0)),
            ]);
            assert_eq!(line_fit, Ok(EstimatorConfig::LineFit { window_s: 1.0 }));
            assert!(
                parse(vec![
                    ("kind", Scalar::Str("kalman")),
                    ("window_s", Scalar::Num(1.0))
                ])
                .is_err()
            );
            assert!(parse(vec![("kind", Scalar::Str("line_fit"))]).is_err());
        }

        #[test]
        fn builds_the_configured_estimator() {
            let mut est = EstimatorConfig::TwoFix {
                min_baseline_s: 0.5,
            }
            .build();
            est.observe_fix(at(0.0), Point2::new(0.0, 0.0));
            est.observe_fix(at(0.5), Point2::new(0.015, 0.0));
            let ahead = est.estimate_at(at(1.0)).expect("fixes");
            assert!((ahead.position - Point2::new(0.03, 0.0)).norm() < 1e-15);
            let mut fit = EstimatorConfig::LineFit { window_s: 1.0 }.build();
            for k in 0..5 {
                let t = k as f64 * 0.1;
                fit.observe_fix(at(t), Point2::new(0.0, 2.0 * t));
            }
            let v = fit.estimate_at(at(0.4)).expect("fixes").velocity;
            assert!((v - Vector2::new(0.0, 2.0)).norm() < 1e-12);
        }
    }
}
