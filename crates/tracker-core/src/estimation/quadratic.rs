//! A least-squares quadratic fit of the recent fixes: a straight-line fit over a turning
//! target's fixes returns the chord's direction, which lags the target's heading by half
//! the window's turn; the quadratic term takes that lag out.

use std::collections::VecDeque;

use nalgebra::{Matrix3, Vector3};

use super::estimator::{TargetEstimate, TargetEstimator};
use crate::geometry::{Point2, Vector2};
use crate::time::{Span, Time};

/// Fewest fixes for a quadratic; with fewer, a straight line; with one, no velocity.
const MIN_QUADRATIC_FIXES: usize = 5;

#[derive(Debug, Clone)]
pub struct QuadraticFitEstimator {
    window: Span,
    fixes: VecDeque<(Time, Point2<f64>)>,
}

impl QuadraticFitEstimator {
    pub fn new(window: Span) -> Self {
        Self {
            window: window.max(Span::ZERO),
            fixes: VecDeque::new(),
        }
    }

    /// Position and velocity of the fit at the newest fix's time.
    fn fit_at_newest(&self) -> Option<(Time, Point2<f64>, Vector2<f64>)> {
        let &(newest, last) = self.fixes.back()?;
        if self.fixes.len() < 2 {
            return Some((newest, last, Vector2::zeros()));
        }
        // Times relative to the newest fix keep the normal equations well scaled.
        let order = if self.fixes.len() >= MIN_QUADRATIC_FIXES {
            3
        } else {
            2
        };
        let mut normal = Matrix3::<f64>::zeros();
        let mut rhs_x = Vector3::<f64>::zeros();
        let mut rhs_y = Vector3::<f64>::zeros();
        for &(t, p) in &self.fixes {
            let dt = (t - newest).as_secs_f64();
            let basis = Vector3::new(1.0, dt, if order == 3 { dt * dt } else { 0.0 });
            normal += basis * basis.transpose();
            rhs_x += basis * p.x;
            rhs_y += basis * p.y;
        }
        if order == 2 {
            // Unused quadratic row: pin its coefficient to zero.
            normal[(2, 2)] = 1.0;
        }
        let inverse = normal.try_inverse()?;
        let cx = inverse * rhs_x;
        let cy = inverse * rhs_y;
        // At dt = 0: position a, velocity b.
        let position = Point2::new(cx[0], cy[0]);
        let velocity = Vector2::new(cx[1], cy[1]);
        (position
            .coords
            .iter()
            .chain(velocity.iter())
            .all(|v| v.is_finite()))
        .then_some((newest, position, velocity))
    }
}

impl TargetEstimator for QuadraticFitEstimator {
    fn observe_fix(&mut self, time: Time, position: Point2<f64>) {
        let valid = position.x.is_finite() && position.y.is_finite();
        if !valid || self.fixes.back().is_some_and(|&(t, _)| time <= t) {
            return;
        }
        self.fixes.push_back((time, position));
        while self
            .fixes
            .front()
            .is_some_and(|&(t, _)| t < time - self.window)
        {
            self.fixes.pop_front();
        }
    }

    fn estimate_at(&self, time: Time) -> Option<TargetEstimate> {
        let (anchor, position, velocity) = self.fit_at_newest()?;
        // Beyond the newest fix, extrapolate straight: a parabola runs away.
        Some(TargetEstimate {
            time,
            position: position + velocity * (time - anchor).as_secs_f64(),
            velocity,
            position_covariance: None,
            velocity_covariance: None,
        })
    }

    fn last_fix_time(&self) -> Option<Time> {
        self.fixes.back().map(|&(t, _)| t)
    }

    fn reset(&mut self) {
        self.fixes.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn at(seconds: f64) -> Time {
        Time::from_secs_f64(seconds).expect("a test time")
    }

    fn span(seconds: f64) -> Span {
        Span::from_secs_f64(seconds).expect("a test span")
    }

    #[test]
    fn recovers_a_noise_free_parabola_exactly() {
        let mut estimator = QuadraticFitEstimator::new(span(2.0));
        for k in 0..=40 {
            let t = 10.0 + f64::from(k) * 0.05;
            estimator.observe_fix(at(t), Point2::new(0.1 * t * t, 0.03 * t));
        }
        let estimate = estimator.estimate_at(at(12.0)).expect("estimate");
        assert_relative_eq!(estimate.velocity.x, 0.2 * 12.0, epsilon = 1e-6);
        assert_relative_eq!(estimate.velocity.y, 0.03, epsilon = 1e-9);
        assert_relative_eq!(estimate.position.x, 0.1 * 144.0, epsilon = 1e-6);
    }

    #[test]
    fn heading_on_a_circle_does_not_lag_like_a_line_fit() {
        // Target on a 0.4 m circle at 3 cm/s, fixes every 0.5 s over a 3 s window.
        let omega = 0.03 / 0.4;
        let on_circle = |t: f64| Point2::new(0.4 * (omega * t).cos(), 0.4 * (omega * t).sin());
        let mut quadratic = QuadraticFitEstimator::new(span(3.0));
        let mut line = super::super::motion::LineFitEstimator::new(span(3.0));
        for k in 0..=20 {
            let t = f64::from(k) * 0.5;
            quadratic.observe_fix(at(t), on_circle(t));
            line.observe_fix(at(t), on_circle(t));
        }
        let true_heading = omega * 10.0 + std::f64::consts::FRAC_PI_2;
        let heading = |e: TargetEstimate| e.velocity.y.atan2(e.velocity.x);
        let quadratic_lag =
            (heading(quadratic.estimate_at(at(10.0)).expect("q")) - true_heading).abs();
        let line_lag = (heading(line.estimate_at(at(10.0)).expect("l")) - true_heading).abs();
        assert!(
            line_lag > 0.1,
            "the line fit lags by half the window's turn: {line_lag}"
        );
        assert!(quadratic_lag < 0.005, "quadratic lag {quadratic_lag}");
    }

    #[test]
    fn few_fixes_fall_back_to_a_line_then_to_the_fix() {
        let mut estimator = QuadraticFitEstimator::new(span(2.0));
        assert!(estimator.estimate_at(at(0.0)).is_none());
        estimator.observe_fix(at(0.0), Point2::new(1.0, 2.0));
        let one = estimator.estimate_at(at(1.0)).expect("one fix");
        assert_eq!(one.velocity, Vector2::zeros());
        estimator.observe_fix(at(0.5), Point2::new(1.01, 2.0));
        let two = estimator.estimate_at(at(1.0)).expect("two fixes");
        assert_relative_eq!(two.velocity.x, 0.02, epsilon = 1e-12);
        assert_relative_eq!(two.position.x, 1.02, epsilon = 1e-12);
        estimator.observe_fix(at(0.2), Point2::new(9.0, 9.0));
        assert_eq!(estimator.last_fix_time(), Some(at(0.5)));
    }

    #[test]
    fn non_finite_fixes_are_ignored() {
        let mut estimator = QuadraticFitEstimator::new(span(2.0));
        estimator.observe_fix(at(0.0), Point2::new(0.0, 0.0));
        estimator.observe_fix(at(0.5), Point2::new(0.01, 0.0));
        // Either coordinate alone being non-finite spoils the fix.
        estimator.observe_fix(at(1.0), Point2::new(f64::NAN, 0.0));
        estimator.observe_fix(at(1.5), Point2::new(0.0, f64::INFINITY));
        assert_eq!(estimator.last_fix_time(), Some(at(0.5)));
        let estimate = estimator.estimate_at(at(1.0)).expect("the two good fixes");
        assert_relative_eq!(estimate.velocity.x, 0.02, epsilon = 1e-12);
        assert_relative_eq!(estimate.position.x, 0.02, epsilon = 1e-12);
    }

    #[test]
    fn the_window_reaches_back_exactly_its_length() {
        // Window 1 s: at t = 2 the fix at t = 1 is exactly a window old and still counts,
        // the one at t = 0 (far off the line) is older and gone.
        let mut estimator = QuadraticFitEstimator::new(span(1.0));
        estimator.observe_fix(at(0.0), Point2::new(5.0, 5.0));
        estimator.observe_fix(at(1.0), Point2::new(0.0, 0.0));
        estimator.observe_fix(at(2.0), Point2::new(0.1, 0.0));
        let estimate = estimator.estimate_at(at(2.0)).expect("two fixes");
        assert_relative_eq!(estimate.velocity, Vector2::new(0.1, 0.0), epsilon = 1e-12);
        assert_relative_eq!(estimate.position, Point2::new(0.1, 0.0), epsilon = 1e-12);
    }

    #[test]
    fn reset_forgets_every_fix() {
        let mut estimator = QuadraticFitEstimator::new(span(2.0));
        estimator.observe_fix(at(1.0), Point2::new(1.0, 2.0));
        estimator.observe_fix(at(1.5), Point2::new(1.1, 2.0));
        estimator.reset();
        assert_eq!(estimator.last_fix_time(), None);
        assert!(estimator.estimate_at(at(2.0)).is_none());
        // An earlier time than the forgotten fixes is accepted again.
        estimator.observe_fix(at(0.5), Point2::new(3.0, 4.0));
        assert_eq!(estimator.last_fix_time(), Some(at(0.5)));
    }
}
