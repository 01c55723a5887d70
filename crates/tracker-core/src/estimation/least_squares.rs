//! Weighted least-squares intersection of N bearing lines (algorithm note, section 1).
//!
//! Each ray constrains the target to its line: n_i . (T - s_i) = 0 with n_i = n(beta_i).
//! Minimising sum_i w_i (n_i . (T - s_i))^2 gives the normal equations
//! sum_i w_i n_i n_i^T T = sum_i w_i n_i n_i^T s_i. The perpendicular miss of a bearing
//! error delta at range d is about d delta, so w_i = 1 / (sigma_i^2 d_i^2) makes each
//! residual unit variance; d_i is unknown until there is a solution, hence the iteration.
//!
//! Conditioning floor. For two equally weighted rays with crossing angle gamma the normal
//! matrix has eigenvalues 1 +/- |cos gamma|, so lambda_min / trace = (1 - |cos gamma|) / 2.
//! The same ratio r for any number of rays defines an equivalent two-ray
//! |sin gamma| = 2 sqrt(r (1 - r)), and the fix is rejected when that is below
//! `min_abs_det`, i.e. when r < (1 - sqrt(1 - min_abs_det^2)) / 2. For two rays this is
//! exactly the test of [`triangulate_pair`](super::triangulate_pair). The test is made on
//! the equally weighted matrix, so it judges the geometry of the bearings alone and does
//! not depend on the iteration.

use super::triangulation::{BearingRay, NoFix, check_in_front};
use crate::geometry::{Point2, left_normal, unit};
use nalgebra::{Matrix2, Vector2};

/// N-robot weighted least squares intersection: sum w_i n_i n_i^T T = sum w_i n_i n_i^T s_i,
/// n_i = n(beta_i), w_i = 1/(sigma_i^2 d_i^2), starting with equal weights and re-weighting
/// `iterations` times with the ranges d_i of the current solution.
///
/// Rejects fewer than two rays, non-finite inputs (and, when `iterations > 0`, any
/// `sigma_rad` that is not finite and positive), a system whose equivalent two-ray
/// |sin gamma| (module docs) is below `min_abs_det`, and a solution that is behind or on
/// any robot (its signed range (T - s_i) . e(beta_i) is not positive) at any iteration.
pub fn triangulate_least_squares(
    rays: &[BearingRay],
    min_abs_det: f64,
    iterations: usize,
) -> Result<Point2<f64>, NoFix> {
    if rays.len() < 2 {
        return Err(NoFix::TooFewRays { count: rays.len() });
    }
    if min_abs_det.is_nan() || rays.iter().any(|ray| !ray.is_finite()) {
        return Err(NoFix::NotFinite);
    }
    if iterations > 0 && rays.iter().any(|ray| !valid_sigma(ray.sigma_rad)) {
        return Err(NoFix::NotFinite);
    }
    let equal = vec![1.0; rays.len()];
    check_conditioning(&normal_matrix(rays, &equal), min_abs_det)?;
    let mut estimate = solve(rays, &equal)?;
    let mut ranges = ranges_in_front(rays, &estimate)?;
    for _ in 0..iterations {
        estimate = solve(rays, &range_weights(rays, &ranges))?;
        ranges = ranges_in_front(rays, &estimate)?;
    }
    Ok(estimate)
}

fn valid_sigma(sigma: f64) -> bool {
    sigma.is_finite() && sigma > 0.0
}

fn normal_matrix(rays: &[BearingRay], weights: &[f64]) -> Matrix2<f64> {
    rays.iter()
        .zip(weights)
        .fold(Matrix2::zeros(), |acc, (ray, w)| {
            let n = left_normal(ray.bearing_rad);
            acc + *w * n * n.transpose()
        })
}

fn right_hand_side(rays: &[BearingRay], weights: &[f64]) -> Vector2<f64> {
    rays.iter()
        .zip(weights)
        .fold(Vector2::zeros(), |acc, (ray, w)| {
            let n = left_normal(ray.bearing_rad);
            acc + *w * n * n.dot(&ray.origin.coords)
        })
}

/// Equivalent two-ray |sin gamma| of a symmetric positive semi-definite normal matrix.
fn equivalent_abs_sin(normal: &Matrix2<f64>) -> f64 {
    let trace = normal.trace();
    let half_gap = (0.25 * (normal.m11 - normal.m22).powi(2) + normal.m12.powi(2)).sqrt();
    let ratio = ((0.5 * trace - half_gap) / trace).clamp(0.0, 0.5);
    2.0 * (ratio * (1.0 - ratio)).sqrt()
}

fn check_conditioning(normal: &Matrix2<f64>, min_abs_det: f64) -> Result<(), NoFix> {
    let abs_sin = equivalent_abs_sin(normal);
    // Exact zero (and NaN) always fails, so the solve below never meets a singular matrix.
    if abs_sin.is_nan() || abs_sin < min_abs_det || abs_sin == 0.0 {
        return Err(NoFix::NearlyParallel {
            abs_det: abs_sin,
            min: min_abs_det,
        });
    }
    Ok(())
}

fn solve(rays: &[BearingRay], weights: &[f64]) -> Result<Point2<f64>, NoFix> {
    let inverse = normal_matrix(rays, weights)
        .try_inverse()
        .ok_or(NoFix::NotFinite)?;
    let estimate = Point2::from(inverse * right_hand_side(rays, weights));
    if estimate.x.is_finite() && estimate.y.is_finite() {
        Ok(estimate)
    } else {
        Err(NoFix::NotFinite)
    }
}

/// Signed ranges along each bearing; all must be positive.
fn ranges_in_front(rays: &[BearingRay], estimate: &Point2<f64>) -> Result<Vec<f64>, NoFix> {
    rays.iter()
        .enumerate()
        .map(|(i, ray)| {
            let range = (estimate - ray.origin).dot(&unit(ray.bearing_rad));
            check_in_front(i, range).map(|()| range)
        })
        .collect()
}

/// w_i = 1 / (sigma_i d_i)^2, scaled so the largest is 1: the solution does not change
/// under a common factor, and the scaling keeps a very close robot from overflowing.
fn range_weights(rays: &[BearingRay], ranges: &[f64]) -> Vec<f64> {
    let spreads: Vec<f64> = rays
        .iter()
        .zip(ranges)
        .map(|(ray, d)| ray.sigma_rad * d)
        .collect();
    let smallest = spreads.iter().copied().fold(f64::INFINITY, f64::min);
    spreads.iter().map(|s| (smallest / s).powi(2)).collect()
}

#[cfg(test)]
mod tests {
    use super::super::triangulation::triangulate_pair;
    use super::*;
    use crate::geometry::direction;
    use approx::assert_relative_eq;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    fn ray_towards(origin: Point2<f64>, target: Point2<f64>, sigma_rad: f64) -> BearingRay {
        BearingRay {
            origin,
            bearing_rad: direction(&(target - origin)),
            sigma_rad,
        }
    }

    fn pair(target: Point2<f64>) -> [BearingRay; 2] {
        [
            ray_towards(Point2::new(0.0, 0.0), target, 0.01),
            ray_towards(Point2::new(0.1, 0.0), target, 0.03),
        ]
    }

    #[test]
    fn two_rays_equal_pair_fix() {
        for target in [Point2::new(0.05, 0.2), Point2::new(-0.3, 0.4)] {
            let mut rays = pair(target);
            // A bearing error, so the weights could matter if the lines did not cross exactly.
            rays[1].bearing_rad += 0.02;
            let fix = triangulate_pair(&rays[0], &rays[1], 0.1).expect("pair fix");
            for iterations in [0, 1, 3] {
                let ls = triangulate_least_squares(&rays, 0.1, iterations).expect("ls fix");
                assert_relative_eq!(ls, fix.position, epsilon = 1e-12);
            }
        }
    }

    #[test]
    fn two_ray_floor_matches_pair_floor() {
        // |sin gamma| of this pair, then floors just above and just below it.
        let rays = pair(Point2::new(0.05, 0.2));
        let abs_sin = (rays[0].bearing_rad - rays[1].bearing_rad).sin().abs();
        for (floor, accepted) in [(abs_sin * 0.999, true), (abs_sin * 1.001, false)] {
            let ls = triangulate_least_squares(&rays, floor, 0);
            let pair_fix = triangulate_pair(&rays[0], &rays[1], floor);
            assert_eq!(ls.is_ok(), accepted);
            assert_eq!(pair_fix.is_ok(), accepted);
        }
    }

    #[test]
    fn noise_free_rays_recover_target() {
        let target = Point2::new(0.07, 0.25);
        let origins = [
            (0.0, 0.0),
            (0.1, 0.0),
            (0.3, -0.1),
            (-0.2, 0.05),
            (0.07, -0.4),
        ];
        let rays: Vec<BearingRay> = origins
            .iter()
            .enumerate()
            .map(|(i, &(x, y))| ray_towards(Point2::new(x, y), target, 0.005 * (i + 1) as f64))
            .collect();
        for count in 3..=rays.len() {
            for iterations in [0, 2] {
                let ls = triangulate_least_squares(&rays[..count], 0.1, iterations)
                    .expect("well-conditioned");
                assert!((ls - target).norm() < 1e-9, "{count} rays: {ls}");
            }
        }
    }

    #[test]
    fn reweighting_discounts_the_far_noisy_ray() {
        // Two accurate near rays cross at the target; a far, noisy third ray misses it.
        let target = Point2::new(0.0, 0.2);
        let mut rays = vec![
            ray_towards(Point2::new(-0.05, 0.0), target, 0.001),
            ray_towards(Point2::new(0.05, 0.0), target, 0.001),
            ray_towards(Point2::new(1.0, 0.2), target, 0.05),
        ];
        rays[2].bearing_rad += 0.05;
        let equal = triangulate_least_squares(&rays, 0.1, 0).expect("fix");
        let weighted = triangulate_least_squares(&rays, 0.1, 2).expect("fix");
        let (equal_err, weighted_err) = ((equal - target).norm(), (weighted - target).norm());
        assert!(
            weighted_err < 0.01 * equal_err,
            "{weighted_err} vs {equal_err}"
        );
    }

    #[test]
    fn parallel_rays_rejected() {
        let rays: Vec<BearingRay> = [0.0, 0.1, 0.2]
            .iter()
            .map(|&x| BearingRay {
                origin: Point2::new(x, 0.0),
                bearing_rad: 1.2,
                sigma_rad: 0.01,
            })
            .collect();
        for floor in [0.0, 0.1] {
            assert!(matches!(
                triangulate_least_squares(&rays, floor, 1),
                Err(NoFix::NearlyParallel { .. })
            ));
        }
    }

    #[test]
    fn too_few_rays_rejected() {
        let rays = pair(Point2::new(0.05, 0.2));
        assert_eq!(
            triangulate_least_squares(&rays[..1], 0.1, 1),
            Err(NoFix::TooFewRays { count: 1 })
        );
        assert_eq!(
            triangulate_least_squares(&[], 0.1, 1),
            Err(NoFix::TooFewRays { count: 0 })
        );
    }

    #[test]
    fn target_behind_a_robot_rejected() {
        let target = Point2::new(0.05, 0.2);
        let mut rays = vec![
            ray_towards(Point2::new(0.0, 0.0), target, 0.01),
            ray_towards(Point2::new(0.1, 0.0), target, 0.01),
            ray_towards(Point2::new(0.3, 0.3), target, 0.01),
        ];
        rays[2].bearing_rad += PI;
        match triangulate_least_squares(&rays, 0.1, 1) {
            Err(NoFix::BehindRobot { ray: 2, range_m }) => assert!(range_m < 0.0),
            other => panic!("expected BehindRobot for ray 2, got {other:?}"),
        }
    }

    #[test]
    fn reweighting_needs_valid_sigmas() {
        let mut rays = pair(Point2::new(0.05, 0.2));
        rays[0].sigma_rad = 0.0;
        assert_eq!(
            triangulate_least_squares(&rays, 0.1, 1),
            Err(NoFix::NotFinite)
        );
        // Without reweighting sigma is not used.
        assert!(triangulate_least_squares(&rays, 0.1, 0).is_ok());
    }

    #[test]
    fn reweighting_rejects_negative_and_non_finite_sigmas() {
        // Noise-free rays, so any surviving weights would still give the target: only
        // the sigma check can reject. A negative sigma would otherwise act as |sigma|,
        // an infinite one would silently drop its ray.
        let target = Point2::new(0.05, 0.2);
        let good = [
            ray_towards(Point2::new(0.0, 0.0), target, 0.01),
            ray_towards(Point2::new(0.1, 0.0), target, 0.01),
            ray_towards(Point2::new(0.3, 0.3), target, 0.01),
        ];
        for bad in [-0.01, f64::INFINITY, f64::NAN, 0.0] {
            let mut rays = good;
            rays[0].sigma_rad = bad;
            assert_eq!(
                triangulate_least_squares(&rays, 0.1, 2),
                Err(NoFix::NotFinite),
                "sigma {bad}"
            );
            let unweighted = triangulate_least_squares(&rays, 0.1, 0).expect("sigma unused");
            assert!((unweighted - target).norm() < 1e-12);
        }
    }

    #[test]
    fn non_finite_inputs_rejected() {
        let rays = pair(Point2::new(0.05, 0.2));
        assert_eq!(
            triangulate_least_squares(&rays, f64::NAN, 0),
            Err(NoFix::NotFinite)
        );
        for (origin, bearing) in [
            (Point2::new(f64::INFINITY, 0.0), 1.0),
            (Point2::new(0.0, f64::NAN), 1.0),
            (Point2::new(0.0, 0.0), f64::NAN),
        ] {
            let mut bad = rays;
            bad[1].origin = origin;
            bad[1].bearing_rad = bearing;
            assert_eq!(
                triangulate_least_squares(&bad, 0.1, 0),
                Err(NoFix::NotFinite)
            );
        }
    }

    #[test]
    fn a_fix_beyond_f64_range_is_not_finite() {
        // Rays at +-0.3 rad from (x0, -+h) cross at (x0 + h / tan 0.3, 0). Scaled down the
        // crossing is (2, 0); scaled to 1e308 its x overflows while y stays exactly 0.
        let rays = |scale: f64| {
            let (x0, h) = (1.5 * scale, 0.5 * scale * 0.3f64.tan());
            [
                BearingRay {
                    origin: Point2::new(x0, -h),
                    bearing_rad: 0.3,
                    sigma_rad: 0.01,
                },
                BearingRay {
                    origin: Point2::new(x0, h),
                    bearing_rad: -0.3,
                    sigma_rad: 0.01,
                },
            ]
        };
        let small = triangulate_least_squares(&rays(1.0), 0.1, 0).expect("fix");
        assert_relative_eq!(small, Point2::new(2.0, 0.0), epsilon = 1e-12);
        assert_eq!(
            triangulate_least_squares(&rays(1e308), 0.1, 0),
            Err(NoFix::NotFinite)
        );
    }

    #[test]
    fn a_system_exactly_at_the_floor_is_accepted() {
        // Rejected only below the floor, as triangulate_pair: the floor itself passes.
        let rays = pair(Point2::new(0.05, 0.2));
        let floor = equivalent_abs_sin(&normal_matrix(&rays, &[1.0, 1.0]));
        assert!(triangulate_least_squares(&rays, floor, 0).is_ok());
        assert!(triangulate_least_squares(&rays, floor.next_up(), 0).is_err());
    }

    proptest! {
        #[test]
        fn recovers_noise_free_targets(
            (tx, ty) in (-1.0..1.0f64, -1.0..1.0f64),
            spokes in proptest::collection::vec((0.05..2.0f64, 0.001..0.05f64), 3..8),
            first in -PI..PI,
        ) {
            // Bearings spread evenly over a half turn, so the geometry is well conditioned.
            let target = Point2::new(tx, ty);
            let count = spokes.len() as f64;
            let rays: Vec<BearingRay> = spokes.iter().enumerate().map(|(i, &(d, sigma))| {
                let beta = first + PI * i as f64 / count;
                BearingRay { origin: target - d * unit(beta), bearing_rad: beta, sigma_rad: sigma }
            }).collect();
            let ls = triangulate_least_squares(&rays, 0.1, 2).expect("well-conditioned");
            prop_assert!((ls - target).norm() < 1e-9);
        }

        #[test]
        fn never_panics(
            v in proptest::collection::vec(proptest::num::f64::ANY, 0..16),
            min_abs_det in proptest::num::f64::ANY,
            iterations in 0usize..4,
        ) {
            let rays: Vec<BearingRay> = v.chunks_exact(4).map(|c| BearingRay {
                origin: Point2::new(c[0], c[1]),
                bearing_rad: c[2],
                sigma_rad: c[3],
            }).collect();
            if let Ok(fix) = triangulate_least_squares(&rays, min_abs_det, iterations) {
                prop_assert!(fix.x.is_finite() && fix.y.is_finite());
            }
        }
    }
}
