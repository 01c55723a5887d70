//! Target motion from successive fixes (algorithm note, section 2).
//!
//! Fixes arrive every control period; the planner asks for the target at the next event.
//! Every time is passed in by the caller, so nothing here reads a clock.

use std::collections::VecDeque;

pub use super::estimator::{RangePrior, TargetEstimate, TargetEstimator};
use crate::geometry::{Point2, Vector2};
use crate::time::{Span, Time};

/// Bound on stored fixes, so a burst of fixes cannot grow memory without limit. At the
/// 50 ms control period the estimators below need about a dozen (two-fix, 0.5 s) or
/// twenty (line fit, 1 s); past the cap the oldest fix goes first.
const MAX_FIXES: usize = 1024;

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
}
