//! Two-robot triangulation (algorithm note, section 1) and the corrected equation (3).

use crate::geometry::{Point2, direction, unit, wrap_angle};

/// One bearing line: where the robot was and the global bearing beta it measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BearingRay {
    pub origin: Point2<f64>,
    /// Global bearing beta, radians; need not be wrapped.
    pub bearing_rad: f64,
    /// Standard deviation of the bearing error, radians (used only for weighting).
    pub sigma_rad: f64,
}

impl BearingRay {
    /// Origin and bearing are finite; sigma is checked only where it is used.
    pub(crate) fn is_finite(&self) -> bool {
        self.origin.x.is_finite() && self.origin.y.is_finite() && self.bearing_rad.is_finite()
    }
}

/// A valid two-robot fix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairFix {
    pub position: Point2<f64>,
    /// Range d_1 from the first ray's origin along its bearing, > 0.
    pub range_a_m: f64,
    /// Range d_2 from the second ray's origin along its bearing, > 0.
    pub range_b_m: f64,
    /// Signed crossing angle gamma = beta_1 - beta_2, wrapped to (-pi, pi]; det = sin gamma.
    pub crossing_angle_rad: f64,
}

/// Why a set of bearings gave no fix.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error, serde::Serialize, serde::Deserialize)]
pub enum NoFix {
    #[error("need at least two bearing rays, got {count}")]
    TooFewRays { count: usize },
    /// The rays are too close to parallel to carry range; for the least-squares fix
    /// `abs_det` is the equivalent two-ray |sin gamma| (see `least_squares`).
    #[error("bearing rays nearly parallel: |det| = {abs_det} below {min}")]
    NearlyParallel { abs_det: f64, min: f64 },
    /// The intersection lies behind (or on) the robot of ray index `ray`.
    #[error("target behind robot of ray {ray} (range {range_m} m)")]
    BehindRobot { ray: usize, range_m: f64 },
    #[error("non-finite input or result")]
    NotFinite,
    /// The fix lies farther from a robot whose bearing made it than its camera sees
    /// (an outlier bearing, or a forged frame).
    #[error("fix {range_m} m from a robot, beyond the camera's range (gate {limit_m} m)")]
    BeyondRange { range_m: f64, limit_m: f64 },
}

/// Two-robot triangulation exactly as section 1: det = sin(beta_1 - beta_2),
/// D = s_1 - s_2, d_1 = (sin b2 Dx - cos b2 Dy)/det, d_2 = (sin b1 Dx - cos b1 Dy)/det;
/// valid only if |det| >= min_abs_det and both ranges > 0.
pub fn triangulate_pair(
    a: &BearingRay,
    b: &BearingRay,
    min_abs_det: f64,
) -> Result<PairFix, NoFix> {
    if !a.is_finite() || !b.is_finite() || min_abs_det.is_nan() {
        return Err(NoFix::NotFinite);
    }
    let det = (a.bearing_rad - b.bearing_rad).sin();
    // An exact zero is rejected whatever the floor, so nothing divides by zero.
    if det.abs() < min_abs_det || det == 0.0 {
        return Err(NoFix::NearlyParallel {
            abs_det: det.abs(),
            min: min_abs_det,
        });
    }
    let (range_a, range_b) = pair_ranges(a, b, det);
    if !range_a.is_finite() || !range_b.is_finite() {
        return Err(NoFix::NotFinite);
    }
    check_in_front(0, range_a)?;
    check_in_front(1, range_b)?;
    let position = a.origin + range_a * unit(a.bearing_rad);
    if !position.x.is_finite() || !position.y.is_finite() {
        return Err(NoFix::NotFinite);
    }
    Ok(PairFix {
        position,
        range_a_m: range_a,
        range_b_m: range_b,
        crossing_angle_rad: wrap_angle(a.bearing_rad - b.bearing_rad),
    })
}

/// Cramer's rule on [-e(beta_1) e(beta_2)] [d_1 d_2]^T = s_1 - s_2.
fn pair_ranges(a: &BearingRay, b: &BearingRay, det: f64) -> (f64, f64) {
    let d = a.origin - b.origin;
    let (sin_a, cos_a) = a.bearing_rad.sin_cos();
    let (sin_b, cos_b) = b.bearing_rad.sin_cos();
    let range_a = (sin_b * d.x - cos_b * d.y) / det;
    let range_b = (sin_a * d.x - cos_a * d.y) / det;
    (range_a, range_b)
}

/// A range of zero puts the target on the robot, where no bearing exists; so strictly > 0.
pub(crate) fn check_in_front(ray: usize, range_m: f64) -> Result<(), NoFix> {
    if range_m > 0.0 {
        Ok(())
    } else {
        Err(NoFix::BehindRobot { ray, range_m })
    }
}

/// The corrected equation (3): d_i = d_j cos(beta_i - beta_j) - p_ij cos(beta_i - psi_ij),
/// with p_ij = |s_i - s_j| and psi_ij the direction of s_i - s_j (equation (2) dotted with
/// e(beta_i)). Exact when both bearings point at the same target; with noisy bearings it
/// is the projection onto ray i of the point the teammate's ray places at range d_j.
pub fn range_from_teammate(
    d_j: f64,
    beta_i: f64,
    beta_j: f64,
    s_i: Point2<f64>,
    s_j: Point2<f64>,
) -> f64 {
    let offset = s_i - s_j;
    let p_ij = offset.norm();
    // atan2 keeps the quadrant that the paper's arctan(dy/dx) loses.
    let psi_ij = direction(&offset);
    d_j * (beta_i - beta_j).cos() - p_ij * (beta_i - psi_ij).cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI, SQRT_2};

    fn ray_towards(origin: Point2<f64>, target: Point2<f64>) -> BearingRay {
        BearingRay {
            origin,
            bearing_rad: direction(&(target - origin)),
            sigma_rad: 0.01,
        }
    }

    #[test]
    fn symmetric_hand_geometry() {
        // Robots 10 cm apart, target 20 cm ahead of the midpoint: by hand
        // d_1 = d_2 = sqrt(0.05^2 + 0.2^2) = sqrt(0.0425) and
        // det = (0.2 * -0.05 - 0.05 * 0.2) / 0.0425 = -0.02 / 0.0425.
        let target = Point2::new(0.05, 0.2);
        let a = ray_towards(Point2::new(0.0, 0.0), target);
        let b = ray_towards(Point2::new(0.1, 0.0), target);
        let fix = triangulate_pair(&a, &b, 0.1).expect("well-conditioned");
        let hand_range = 0.0425_f64.sqrt();
        assert_relative_eq!(fix.range_a_m, hand_range, epsilon = 1e-12);
        assert_relative_eq!(fix.range_b_m, hand_range, epsilon = 1e-12);
        assert_relative_eq!(
            fix.crossing_angle_rad.sin(),
            -0.02 / 0.0425,
            epsilon = 1e-12
        );
        assert_relative_eq!(fix.position, target, epsilon = 1e-12);
    }

    #[test]
    fn asymmetric_hand_geometry() {
        // s_1 = (0,0) looking north, s_2 = (1,0) looking north-west: det = sin(-pi/4),
        // D = (-1, 0), so d_1 = (-sin(3pi/4)) / det = 1 and d_2 = (-sin(pi/2)) / det = sqrt 2.
        let a = BearingRay {
            origin: Point2::new(0.0, 0.0),
            bearing_rad: FRAC_PI_2,
            sigma_rad: 0.01,
        };
        let b = BearingRay {
            origin: Point2::new(1.0, 0.0),
            bearing_rad: 3.0 * FRAC_PI_4,
            sigma_rad: 0.01,
        };
        let fix = triangulate_pair(&a, &b, 0.1).expect("well-conditioned");
        assert_relative_eq!(fix.range_a_m, 1.0, epsilon = 1e-12);
        assert_relative_eq!(fix.range_b_m, SQRT_2, epsilon = 1e-12);
        assert_relative_eq!(fix.crossing_angle_rad, -FRAC_PI_4, epsilon = 1e-12);
        assert_relative_eq!(fix.position, Point2::new(0.0, 1.0), epsilon = 1e-12);
    }

    #[test]
    fn corrected_equation_3_reproduces_true_range() {
        let s_i = Point2::new(0.0, 0.0);
        let s_j = Point2::new(0.1, 0.0);
        let target = Point2::new(0.03, 0.18);
        let (beta_i, beta_j) = (direction(&(target - s_i)), direction(&(target - s_j)));
        let (d_i, d_j) = ((target - s_i).norm(), (target - s_j).norm());
        let corrected = range_from_teammate(d_j, beta_i, beta_j, s_i, s_j);
        assert_relative_eq!(corrected, d_i, epsilon = 1e-12);
        // And symmetrically from the other robot's point of view.
        let other = range_from_teammate(d_i, beta_j, beta_i, s_j, s_i);
        assert_relative_eq!(other, d_j, epsilon = 1e-12);
    }

    #[test]
    fn corrected_equation_3_holds_for_robots_off_the_x_axis() {
        // With both robots on the x axis psi_ij is 0 or pi, where cos(beta_i - psi_ij)
        // cannot tell the sign of psi_ij; here s_i - s_j points into the third quadrant.
        let s_i = Point2::new(-0.05, -0.1);
        let s_j = Point2::new(0.2, 0.3);
        let target = Point2::new(0.4, 0.6);
        let (beta_i, beta_j) = (direction(&(target - s_i)), direction(&(target - s_j)));
        let (d_i, d_j) = ((target - s_i).norm(), (target - s_j).norm());
        assert_relative_eq!(
            range_from_teammate(d_j, beta_i, beta_j, s_i, s_j),
            d_i,
            epsilon = 1e-12
        );
        assert_relative_eq!(
            range_from_teammate(d_i, beta_j, beta_i, s_j, s_i),
            d_j,
            epsilon = 1e-12
        );
    }

    #[test]
    fn printed_equation_3_is_wrong() {
        let s_i = Point2::new(0.0, 0.0);
        let s_j = Point2::new(0.1, 0.0);
        let target = Point2::new(0.03, 0.18);
        let (beta_i, beta_j) = (direction(&(target - s_i)), direction(&(target - s_j)));
        let (d_i, d_j) = ((target - s_i).norm(), (target - s_j).norm());
        let offset = s_i - s_j;
        let (p_ij, psi_ij) = (offset.norm(), direction(&offset));
        let printed = d_j * (beta_i - beta_j).cos() - (beta_j - psi_ij).cos() / p_ij;
        assert!(
            (printed - d_i).abs() > 1.0,
            "printed {printed} vs true {d_i}"
        );
        // Fixing only 1/p_ij is not enough: the angle must be beta_i, not beta_j.
        let half_fixed = d_j * (beta_i - beta_j).cos() - p_ij * (beta_j - psi_ij).cos();
        assert!(
            (half_fixed - d_i).abs() > 0.01,
            "half-fixed {half_fixed} vs {d_i}"
        );
    }

    #[test]
    fn parallel_rays_rejected() {
        let a = BearingRay {
            origin: Point2::new(0.0, 0.0),
            bearing_rad: 1.0,
            sigma_rad: 0.01,
        };
        let same = BearingRay {
            origin: Point2::new(0.1, 0.0),
            ..a
        };
        let opposite = BearingRay {
            bearing_rad: 1.0 + PI,
            ..same
        };
        for b in [same, opposite] {
            assert!(matches!(
                triangulate_pair(&a, &b, 0.05),
                Err(NoFix::NearlyParallel { .. })
            ));
        }
        // Even with no floor, exactly parallel rays never divide by zero.
        assert!(matches!(
            triangulate_pair(&a, &same, 0.0),
            Err(NoFix::NearlyParallel { .. })
        ));
    }

    #[test]
    fn target_behind_one_robot_rejected() {
        let target = Point2::new(0.05, 0.2);
        let mut a = ray_towards(Point2::new(0.0, 0.0), target);
        let b = ray_towards(Point2::new(0.1, 0.0), target);
        // Robot a looks straight away from the target: same line, wrong half.
        a.bearing_rad += PI;
        match triangulate_pair(&a, &b, 0.1) {
            Err(NoFix::BehindRobot { ray: 0, range_m }) => {
                assert_relative_eq!(range_m, -0.0425_f64.sqrt(), epsilon = 1e-12)
            }
            other => panic!("expected BehindRobot for ray 0, got {other:?}"),
        }
    }

    #[test]
    fn non_finite_inputs_rejected() {
        let target = Point2::new(0.05, 0.2);
        let a = ray_towards(Point2::new(0.0, 0.0), target);
        let b = ray_towards(Point2::new(0.1, 0.0), target);
        let bad = BearingRay {
            bearing_rad: f64::NAN,
            ..a
        };
        assert_eq!(triangulate_pair(&bad, &b, 0.1), Err(NoFix::NotFinite));
        assert_eq!(triangulate_pair(&a, &b, f64::NAN), Err(NoFix::NotFinite));
        // Sigma plays no part in a pair fix.
        let no_sigma = BearingRay {
            sigma_rad: f64::NAN,
            ..a
        };
        assert!(triangulate_pair(&no_sigma, &b, 0.1).is_ok());
    }

    #[test]
    fn a_non_finite_origin_is_not_finite_even_on_parallel_rays() {
        // The input check comes first: parallel bearings must not turn a NaN origin into
        // a NearlyParallel verdict. Each coordinate of each ray on its own.
        let good = BearingRay {
            origin: Point2::new(0.0, 0.0),
            bearing_rad: 1.0,
            sigma_rad: 0.01,
        };
        for origin in [Point2::new(f64::NAN, 0.1), Point2::new(0.1, f64::INFINITY)] {
            let bad = BearingRay { origin, ..good };
            assert_eq!(triangulate_pair(&bad, &good, 0.05), Err(NoFix::NotFinite));
            assert_eq!(triangulate_pair(&good, &bad, 0.05), Err(NoFix::NotFinite));
        }
    }

    #[test]
    fn a_crossing_exactly_at_the_floor_is_accepted() {
        // Valid if |det| >= min_abs_det: the floor itself passes.
        let target = Point2::new(0.05, 0.2);
        let a = ray_towards(Point2::new(0.0, 0.0), target);
        let b = ray_towards(Point2::new(0.1, 0.0), target);
        let floor = (a.bearing_rad - b.bearing_rad).sin().abs();
        let fix = triangulate_pair(&a, &b, floor).expect("|det| equal to the floor");
        assert_relative_eq!(fix.position, target, epsilon = 1e-12);
    }

    #[test]
    fn a_target_on_a_robot_itself_is_no_fix() {
        // b looks east along the x axis straight through a's origin: d_1 = 0 exactly.
        let a = BearingRay {
            origin: Point2::new(0.0, 0.0),
            bearing_rad: FRAC_PI_2,
            sigma_rad: 0.01,
        };
        let b = BearingRay {
            origin: Point2::new(-1.0, 0.0),
            bearing_rad: 0.0,
            sigma_rad: 0.01,
        };
        assert_eq!(
            triangulate_pair(&a, &b, 0.1),
            Err(NoFix::BehindRobot {
                ray: 0,
                range_m: 0.0
            })
        );
    }

    #[test]
    fn a_range_beyond_f64_is_not_finite() {
        // a looks north from the origin; b, 1.5e308 m out to the south-east, looks at
        // 3pi/4 - 0.1 and meets a's ray about 3.3e307 m up, over 2.3e308 m from b:
        // d_1 is finite, d_2 overflows.
        let a = BearingRay {
            origin: Point2::new(0.0, 0.0),
            bearing_rad: FRAC_PI_2,
            sigma_rad: 0.01,
        };
        let b = BearingRay {
            origin: Point2::new(1.5e308, -1.5e308),
            bearing_rad: 3.0 * FRAC_PI_4 - 0.1,
            sigma_rad: 0.01,
        };
        assert_eq!(triangulate_pair(&a, &b, 0.1), Err(NoFix::NotFinite));
    }

    #[test]
    fn a_position_beyond_f64_is_not_finite() {
        // a at x = 1.5e308 looks east; b, 1e308 m south of a, looks north-east: they meet
        // 1e308 m east of a (d_1, d_2 finite), at x = 2.5e308, which overflows.
        let a = BearingRay {
            origin: Point2::new(1.5e308, 0.0),
            bearing_rad: 0.0,
            sigma_rad: 0.01,
        };
        let b = BearingRay {
            origin: Point2::new(1.5e308, -1e308),
            bearing_rad: FRAC_PI_4,
            sigma_rad: 0.01,
        };
        assert_eq!(triangulate_pair(&a, &b, 0.1), Err(NoFix::NotFinite));
    }

    /// A target, two ranges, the first bearing and a crossing angle of 10 to 170 degrees
    /// (either sign); the robots are placed back along the bearings, so the target is in
    /// front by construction.
    fn pair_geometry() -> impl Strategy<Value = (Point2<f64>, [BearingRay; 2], [f64; 2])> {
        (
            (-2.0..2.0f64, -2.0..2.0f64),
            (0.01..2.0f64, 0.01..2.0f64),
            -PI..PI,
            10f64.to_radians()..170f64.to_radians(),
            any::<bool>(),
        )
            .prop_map(|((tx, ty), (d1, d2), beta1, gamma, flip)| {
                let target = Point2::new(tx, ty);
                let beta2 = beta1 - if flip { -gamma } else { gamma };
                let ray = |beta: f64, d: f64| BearingRay {
                    origin: target - d * unit(beta),
                    bearing_rad: beta,
                    sigma_rad: 0.01,
                };
                (target, [ray(beta1, d1), ray(beta2, d2)], [d1, d2])
            })
    }

    proptest! {
        #[test]
        fn recovers_noise_free_positions((target, rays, ranges) in pair_geometry()) {
            let fix = triangulate_pair(&rays[0], &rays[1], 0.1).expect("valid geometry");
            prop_assert!((fix.position - target).norm() < 1e-9);
            prop_assert!((fix.range_a_m - ranges[0]).abs() < 1e-9);
            prop_assert!((fix.range_b_m - ranges[1]).abs() < 1e-9);
        }

        #[test]
        fn rejects_parallel_rays(
            (ax, ay, bx, by) in (-2.0..2.0f64, -2.0..2.0f64, -2.0..2.0f64, -2.0..2.0f64),
            beta in -PI..PI,
            min_abs_det in 0.01..0.5f64,
            fraction in -0.99..0.99f64,
            opposite in any::<bool>(),
        ) {
            let delta = fraction * min_abs_det.asin() + if opposite { PI } else { 0.0 };
            let a = BearingRay { origin: Point2::new(ax, ay), bearing_rad: beta, sigma_rad: 0.01 };
            let b = BearingRay { origin: Point2::new(bx, by), bearing_rad: beta + delta, sigma_rad: 0.01 };
            let is_parallel = matches!(
                triangulate_pair(&a, &b, min_abs_det),
                Err(NoFix::NearlyParallel { .. })
            );
            prop_assert!(is_parallel);
        }

        #[test]
        fn rejects_target_behind_a_robot(
            (_target, rays, ranges) in pair_geometry(),
            which in 0usize..2,
        ) {
            let mut rays = rays;
            rays[which].bearing_rad += PI;
            match triangulate_pair(&rays[0], &rays[1], 0.1) {
                Err(NoFix::BehindRobot { ray, range_m }) => {
                    prop_assert_eq!(ray, which);
                    prop_assert!((range_m + ranges[which]).abs() < 1e-9);
                }
                other => prop_assert!(false, "expected BehindRobot, got {:?}", other),
            }
        }

        #[test]
        fn never_panics(
            v in proptest::collection::vec(proptest::num::f64::ANY, 7),
        ) {
            let a = BearingRay { origin: Point2::new(v[0], v[1]), bearing_rad: v[2], sigma_rad: 0.01 };
            let b = BearingRay { origin: Point2::new(v[3], v[4]), bearing_rad: v[5], sigma_rad: 0.01 };
            if let Ok(fix) = triangulate_pair(&a, &b, v[6]) {
                prop_assert!(fix.position.x.is_finite() && fix.position.y.is_finite());
                prop_assert!(fix.range_a_m > 0.0 && fix.range_b_m > 0.0);
            }
        }

        #[test]
        fn never_panics_on_finite_inputs(
            (ax, ay, bx, by) in (-1e300..1e300f64, -1e300..1e300f64, -1e300..1e300f64, -1e300..1e300f64),
            (beta_a, beta_b) in (-1e300..1e300f64, -1e300..1e300f64),
            min_abs_det in -1.0..1.0f64,
        ) {
            let a = BearingRay { origin: Point2::new(ax, ay), bearing_rad: beta_a, sigma_rad: 0.01 };
            let b = BearingRay { origin: Point2::new(bx, by), bearing_rad: beta_b, sigma_rad: 0.01 };
            if let Ok(fix) = triangulate_pair(&a, &b, min_abs_det) {
                prop_assert!(fix.position.x.is_finite() && fix.position.y.is_finite());
                prop_assert!(fix.range_a_m > 0.0 && fix.range_b_m > 0.0);
            }
        }
    }
}
