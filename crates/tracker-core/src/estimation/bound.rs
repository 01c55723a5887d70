//! The linearised Cramer-Rao bound of a single bearing snapshot (algorithm note, section 1).
//!
//! A bearing error delta_i moves the measured line sideways by about d_i delta_i, so each
//! observer informs only the direction n_i = n(beta_i) across its line, with variance
//! sigma_i^2 d_i^2. With uniform bearing noise this is strictly the covariance of the
//! linearised least-squares fix rather than a Cramer-Rao bound, which a two-bearing fix
//! attains; the Monte Carlo test below measures that.

use crate::geometry::{Point2, direction, left_normal};
use nalgebra::Matrix2;

/// J counts as singular when det J <= SINGULAR_RATIO * (trace J)^2, i.e. a condition
/// number above about 1e12: beyond that the bound is rounding noise.
const SINGULAR_RATIO: f64 = 1e-12;

/// The two-observer form of the same floor: for equal weights det/trace^2 = sin^2(gamma)/4.
const PAIR_MIN_ABS_SIN: f64 = 2e-6;

/// Fisher information J = sum n_i n_i^T / (sigma_i^2 d_i^2) for observers at `origins` with
/// bearing noise `sigmas` looking at `target`. Each element is (position, sigma_rad).
/// An observer on the target makes J non-finite; [`crb_rms`] reports that as `None`.
pub fn fisher_information(observers: &[(Point2<f64>, f64)], target: &Point2<f64>) -> Matrix2<f64> {
    observers
        .iter()
        .fold(Matrix2::zeros(), |acc, (origin, sigma)| {
            let offset = target - origin;
            let n = left_normal(direction(&offset));
            acc + n * n.transpose() / (sigma.powi(2) * offset.norm_squared())
        })
}

/// RMS position bound sqrt(trace(J^-1)); None when J is singular or an observer sits on
/// the target. Also None when J is not finite (a zero sigma, or non-finite inputs).
pub fn crb_rms(observers: &[(Point2<f64>, f64)], target: &Point2<f64>) -> Option<f64> {
    if observers.iter().any(|(origin, _)| origin == target) {
        return None;
    }
    let info = fisher_information(observers, target);
    let (trace, det) = (info.trace(), info.determinant());
    if !trace.is_finite() || !det.is_finite() || det <= SINGULAR_RATIO * trace.powi(2) {
        return None;
    }
    // For a 2x2 matrix trace(J^-1) = trace(J) / det(J).
    finite((trace / det).sqrt())
}

/// Closed form for two observers: sqrt(s1^2 d1^2 + s2^2 d2^2)/|sin gamma|, with s_i the
/// bearing sigmas and gamma = beta_1 - beta_2. None when an observer sits on the target,
/// when |sin gamma| < 2e-6 (the floor of [`crb_rms`] for equal weights) or the result is
/// not finite.
pub fn pair_crb_rms(
    a: (Point2<f64>, f64),
    b: (Point2<f64>, f64),
    target: &Point2<f64>,
) -> Option<f64> {
    let (offset_a, offset_b) = (target - a.0, target - b.0);
    let (d_a, d_b) = (offset_a.norm(), offset_b.norm());
    if d_a == 0.0 || d_b == 0.0 {
        return None;
    }
    let sin_gamma = (direction(&offset_a) - direction(&offset_b)).sin().abs();
    if sin_gamma.is_nan() || sin_gamma < PAIR_MIN_ABS_SIN {
        return None;
    }
    finite((a.1 * d_a).hypot(b.1 * d_b) / sin_gamma)
}

/// sigma of U(-a, a): a / sqrt(3).
pub fn uniform_sigma(half_width: f64) -> f64 {
    half_width / 3f64.sqrt()
}

fn finite(value: f64) -> Option<f64> {
    value.is_finite().then_some(value)
}

#[cfg(test)]
mod tests {
    use super::super::triangulation::{BearingRay, triangulate_pair};
    use super::*;
    use crate::geometry::unit;
    use approx::assert_relative_eq;

    /// The note's example formation: heading +y, separation p, target d_m ahead of the
    /// midpoint at the origin; robot 1 on the left.
    fn formation(p: f64, d_m: f64) -> (Point2<f64>, Point2<f64>, Point2<f64>) {
        (
            Point2::new(-0.5 * p, 0.0),
            Point2::new(0.5 * p, 0.0),
            Point2::new(0.0, d_m),
        )
    }

    #[test]
    fn uniform_sigma_of_unit_interval() {
        assert_relative_eq!(uniform_sigma(3f64.sqrt()), 1.0, epsilon = 1e-15);
        assert_relative_eq!(
            uniform_sigma(0.02),
            0.011_547_005_383_792_516,
            epsilon = 1e-15
        );
    }

    #[test]
    fn pair_closed_form_equals_general_form() {
        let target = Point2::new(0.03, 0.21);
        let cases = [
            ((Point2::new(0.0, 0.0), 0.01), (Point2::new(0.1, 0.0), 0.01)),
            (
                (Point2::new(-0.2, 0.1), 0.005),
                (Point2::new(0.3, -0.05), 0.02),
            ),
            (
                (Point2::new(0.5, 0.5), 0.03),
                (Point2::new(-0.4, 0.3), 0.001),
            ),
        ];
        for (a, b) in cases {
            let general = crb_rms(&[a, b], &target).expect("regular");
            let closed = pair_crb_rms(a, b, &target).expect("regular");
            assert_relative_eq!(general, closed, max_relative = 1e-12);
        }
    }

    #[test]
    fn default_formation_bound_is_about_7_8_mm() {
        let (s1, s2, target) = formation(0.09, 0.20);
        let sigma = uniform_sigma(0.02);
        let bound = crb_rms(&[(s1, sigma), (s2, sigma)], &target).expect("regular");
        // By hand: d = sqrt(0.2^2 + 0.045^2) = 0.205, tan(gamma/2) = 0.225,
        // sin gamma = 2 * 0.225 / (1 + 0.225^2), bound = sqrt(2) sigma d / sin gamma.
        let sin_gamma = 0.45 / (1.0 + 0.225_f64.powi(2));
        let hand = 2f64.sqrt() * sigma * 0.205 / sin_gamma;
        assert_relative_eq!(bound, hand, max_relative = 1e-12);
        assert!((bound - 0.0078).abs() < 0.0002, "bound {bound} m");
    }

    #[test]
    fn singular_geometries_have_no_bound() {
        let target = Point2::new(0.0, 1.0);
        let sigma = 0.01;
        // One observer, or all observers on one line through the target.
        assert_eq!(crb_rms(&[(Point2::new(0.0, 0.0), sigma)], &target), None);
        let collinear = [
            (Point2::new(0.0, 0.0), sigma),
            (Point2::new(0.0, -1.0), sigma),
        ];
        assert_eq!(crb_rms(&collinear, &target), None);
        assert_eq!(pair_crb_rms(collinear[0], collinear[1], &target), None);
        // An observer on the target.
        let on_target = [(target, sigma), (Point2::new(1.0, 0.0), sigma)];
        assert_eq!(crb_rms(&on_target, &target), None);
        assert_eq!(pair_crb_rms(on_target[0], on_target[1], &target), None);
        assert_eq!(crb_rms(&[], &target), None);
    }

    #[test]
    fn a_third_observer_tightens_the_bound() {
        let (s1, s2, target) = formation(0.09, 0.20);
        let sigma = uniform_sigma(0.02);
        let two = crb_rms(&[(s1, sigma), (s2, sigma)], &target).expect("regular");
        let third = (Point2::new(0.2, 0.2), sigma);
        let three = crb_rms(&[(s1, sigma), (s2, sigma), third], &target).expect("regular");
        assert!(three < two);
    }

    /// Two observers at range `d` from `target` whose bearings differ by `gamma`.
    fn fan(target: Point2<f64>, d: f64, gamma: f64) -> [Point2<f64>; 2] {
        let beta = 1.1;
        [target - d * unit(beta), target - d * unit(beta + gamma)]
    }

    #[test]
    fn singular_floor_is_sin_gamma_2e_6_at_any_noise_level() {
        // Equal weights: det J / (trace J)^2 = sin^2(gamma) / 4, which does not depend on
        // sigma or d, so both forms reject |sin gamma| < 2e-6 whatever the noise level
        // and, just above it, agree with sqrt(2) sigma d / sin gamma.
        let (target, d) = (Point2::new(0.2, 0.7), 0.5);
        for sigma in [1e-3, 0.05, 2.0] {
            for gamma in [1e-6, 1.9e-6] {
                let [a, b] = fan(target, d, gamma);
                assert_eq!(crb_rms(&[(a, sigma), (b, sigma)], &target), None);
                assert_eq!(pair_crb_rms((a, sigma), (b, sigma), &target), None);
            }
            for gamma in [2.1e-6, 4e-6] {
                let [a, b] = fan(target, d, gamma);
                let hand = 2f64.sqrt() * sigma * d / gamma.sin();
                let general = crb_rms(&[(a, sigma), (b, sigma)], &target).expect("above floor");
                let closed = pair_crb_rms((a, sigma), (b, sigma), &target).expect("above floor");
                assert_relative_eq!(general, hand, max_relative = 1e-4);
                assert_relative_eq!(closed, hand, max_relative = 1e-4);
            }
        }
    }

    /// xorshift64* (Vigna): enough randomness for a seeded Monte Carlo check.
    struct XorShift(u64);

    impl XorShift {
        fn next_u64(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
        }

        /// Uniform in [-half_width, half_width), from the top 53 bits.
        fn uniform(&mut self, half_width: f64) -> f64 {
            let unit = (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
            half_width * (2.0 * unit - 1.0)
        }
    }

    #[test]
    fn monte_carlo_pair_rmse_matches_bound() {
        const SAMPLES: usize = 40_000;
        const HALF_WIDTH: f64 = 0.02;
        let (s1, s2, target) = formation(0.09, 0.20);
        let sigma = uniform_sigma(HALF_WIDTH);
        let bound = crb_rms(&[(s1, sigma), (s2, sigma)], &target).expect("regular");
        let ray = |origin: Point2<f64>, noise: f64| BearingRay {
            origin,
            bearing_rad: direction(&(target - origin)) + noise,
            sigma_rad: sigma,
        };
        let mut rng = XorShift(0x9e37_79b9_7f4a_7c15);
        let mut sum_sq = 0.0;
        for _ in 0..SAMPLES {
            let a = ray(s1, rng.uniform(HALF_WIDTH));
            let b = ray(s2, rng.uniform(HALF_WIDTH));
            let fix = triangulate_pair(&a, &b, 0.05).expect("the formation always fixes");
            sum_sq += (fix.position - target).norm_squared();
        }
        let rmse = (sum_sq / SAMPLES as f64).sqrt();
        let ratio = rmse / bound;
        println!("pair RMSE {rmse:.6} m, bound {bound:.6} m, ratio {ratio:.4}");
        assert!((ratio - 1.0).abs() < 0.1, "ratio {ratio}");
    }
}
