//! K213 linear camera rendering: the 64-pixel grey scan a robot sees of the target.
//!
//! Pixel geometry (shared with the bearing extractor in `tracker-core`): with half view
//! `h = fov / 2` and pixel width `w = fov / 64`, pixel `i` covers the relative bearings
//! `[h - (i + 1) w, h - i w]`, so the pixel coordinate `c` (pixel `i` spans `[i, i + 1)`)
//! maps to `alpha = (32 - c) w` and pixel 0 is at the left of the view (positive alpha).
//!
//! The target is a narrow bright vertical cylinder. Each pixel is the background level
//! blended towards the target level by the fraction of its angular interval the cylinder
//! covers, computed as an exact interval overlap: the lit area then equals the subtended
//! angle and the coverage-weighted centroid of the pixel centres sits on the true
//! bearing up to at most `1 / (8 n)` pixel for a blob `n` pixels wide (the two partial
//! edge pixels), and exactly for a symmetric blob.
//!
//! Noise follows the paper's error model: one bearing perturbation per scan on the
//! global bearing beta, then independent Gaussian grey-level noise on every pixel.

use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use tracker_core::geometry::{Point2, Pose, wrap_angle};
use tracker_core::robot::{SCAN_PIXELS, Scan};

/// The camera's description is the scenario file's (`team_file::camera`).
pub use team_file::camera::{BearingNoise, CameraConfigError, CameraModel};

/// Draws one bearing perturbation. `None` draws nothing, so switching noise off does
/// not shift the rest of the stream in a way that depends on geometry.
fn sample_noise<R: Rng + ?Sized>(noise: &BearingNoise, rng: &mut R) -> f64 {
    match *noise {
        BearingNoise::None => 0.0,
        // Scaling a unit draw (rather than `random_range`) keeps a zero half width
        // valid and the draw count fixed.
        BearingNoise::Uniform { half_width_rad } => {
            half_width_rad * (2.0 * rng.random::<f64>() - 1.0)
        }
        BearingNoise::Gaussian { std_rad } => std_rad * rng.sample::<f64, _>(StandardNormal),
    }
}

/// Drawing the scan a camera of this description sees.
pub trait Render {
    /// Renders the scan seen from `camera` (the robot pose; the camera looks along the
    /// heading) of the target at `target`.
    ///
    /// The bearing noise perturbs the global bearing beta at which the target is drawn;
    /// pixel noise is added per pixel; levels are rounded and clamped to 0..=255. The
    /// generator is always consumed in the same order (the bearing draw, then pixels 0
    /// to 63) whatever the geometry, so a seeded generator reproduces a run bit for bit
    /// even when the target leaves the view.
    fn render<R: rand::Rng + ?Sized>(
        &self,
        camera: &Pose,
        target: &Point2<f64>,
        rng: &mut R,
    ) -> Scan;
}

impl Render for CameraModel {
    fn render<R: rand::Rng + ?Sized>(
        &self,
        camera: &Pose,
        target: &Point2<f64>,
        rng: &mut R,
    ) -> Scan {
        let bearing_offset = sample_noise(&self.bearing_noise, rng);
        let coverage = coverage(self, camera, target, bearing_offset);
        let contrast = self.target_level - self.background_level;
        let mut pixels = [0u8; SCAN_PIXELS];
        for (pixel, covered) in pixels.iter_mut().zip(coverage) {
            // Drawn even when the noise std is zero, to keep the draw count fixed.
            let noise: f64 = rng.sample(StandardNormal);
            let level = self.background_level + covered * contrast + self.pixel_noise_std * noise;
            // Rounds half away from zero, as `f64::round` does on non-negative values,
            // without the library call: the cast truncates the clamped, shifted level and
            // saturates at 255; a NaN (only from a NaN pose) becomes 0.
            *pixel = (level.clamp(0.0, 255.0) + 0.5) as u8;
        }
        Scan(pixels)
    }
}

/// Noise-free fraction of each pixel's angular interval covered by the target drawn
/// at global bearing `beta + bearing_offset`.
fn coverage(
    model: &CameraModel,
    robot: &Pose,
    target: &Point2<f64>,
    bearing_offset: f64,
) -> [f64; SCAN_PIXELS] {
    let mut coverage = [0.0; SCAN_PIXELS];
    let camera = model.lens_pose(robot);
    let offset = target - camera.position;
    let distance = offset.norm();
    if !model.renders_at(distance) {
        return coverage;
    }
    let beta = offset.y.atan2(offset.x);
    let alpha_centre = wrap_angle(beta + bearing_offset - camera.heading);
    // Tangent lines from the camera to the cylinder; distance > radius so asin is defined.
    let half_angle = (model.target_radius_m / distance).asin();
    // The lens maps angles monotonically (|k| <= 0.3), so the cylinder's edges
    // map to the edges of its image.
    let (low, high) = (
        model.image_angle(alpha_centre - half_angle),
        model.image_angle(alpha_centre + half_angle),
    );
    // A target near +-pi needs no wrap handling: half_angle <= pi/2 and the half view
    // is below pi/2, so its interval cannot reach the view.
    let half_view = 0.5 * model.field_of_view_rad;
    let width = model.pixel_width_rad();
    // Only the pixels the image can overlap (pixel i spans half_view - (i + 1) w to
    // half_view - i w), one either side for rounding; the others stay 0.
    let pixel_of = |angle: f64| ((half_view - angle) / width).floor();
    let last = (SCAN_PIXELS - 1) as f64;
    let first = (pixel_of(high) - 1.0).clamp(0.0, last);
    let end = (pixel_of(low) + 1.0).clamp(0.0, last);
    // A NaN pose covers nothing (high >= low, so first < end otherwise).
    if first.is_nan() || end.is_nan() {
        return coverage;
    }
    for (i, covered) in coverage
        .iter_mut()
        .enumerate()
        .take(end as usize + 1)
        .skip(first as usize)
    {
        // Both edges from the same expression, so neighbouring pixels tile exactly.
        let top = half_view - i as f64 * width;
        let bottom = half_view - (i + 1) as f64 * width;
        let overlap = high.min(top) - low.max(bottom);
        *covered = overlap.max(0.0) / width;
    }
    coverage
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::SeedableRng;
    use rand::rngs::ChaCha8Rng;
    use std::f64::consts::{FRAC_PI_2, PI};
    use tracker_core::geometry::unit;

    fn noise_free() -> CameraModel {
        CameraModel {
            pixel_noise_std: 0.0,
            bearing_noise: BearingNoise::None,
            ..CameraModel::default()
        }
    }

    /// Pixel coordinate of the background-subtracted centroid (pixel centres at i + 0.5).
    fn centroid(model: &CameraModel, scan: &Scan) -> Option<f64> {
        let (mut mass, mut moment) = (0.0, 0.0);
        for (i, &v) in scan.0.iter().enumerate() {
            let weight = f64::from(v) - model.background_level;
            mass += weight;
            moment += weight * (i as f64 + 0.5);
        }
        (mass > 0.0).then(|| moment / mass)
    }

    fn alpha_of(model: &CameraModel, c: f64) -> f64 {
        (32.0 - c) * model.pixel_width_rad()
    }

    fn render_once(model: &CameraModel, camera: &Pose, target: &Point2<f64>) -> Scan {
        model.render(camera, target, &mut ChaCha8Rng::seed_from_u64(1))
    }

    #[test]
    fn an_offset_lens_sees_from_ahead_of_the_axis_and_a_distorting_one_bends_angles() {
        let plain = noise_free();
        let model = CameraModel {
            mount_offset_m: 0.02,
            lens_distortion: 0.15,
            ..noise_free()
        };
        assert_eq!(model.validate(), Ok(()));
        let robot = Pose::new(0.1, -0.3, 0.7);
        for alpha_axis in [-0.2, -0.1, 0.0, 0.12, 0.2] {
            let target = robot.position + 0.15 * unit(robot.heading + alpha_axis);
            let lens = model.lens_pose(&robot);
            let alpha_lens = lens.relative_bearing_to(&target);
            // Seen from 2 cm ahead, an off-axis target is further off-axis.
            assert!(alpha_lens.abs() >= alpha_axis.abs());
            // The blob spans the images of the cylinder's two edges.
            let half = (model.target_radius_m / (target - lens.position).norm()).asin();
            let image_centre =
                0.5 * (model.image_angle(alpha_lens - half) + model.image_angle(alpha_lens + half));
            let expected_c = 32.0 - image_centre / model.pixel_width_rad();
            let c = centroid(&model, &render_once(&model, &robot, &target)).expect("seen");
            assert!(
                (c - expected_c).abs() < 0.05,
                "alpha {alpha_axis}: {c} vs {expected_c}"
            );
            let c_plain = centroid(&plain, &render_once(&plain, &robot, &target)).expect("seen");
            if alpha_axis.abs() > 0.1 {
                assert!(
                    (c - c_plain).abs() > 0.5,
                    "alpha {alpha_axis}: {c} vs {c_plain}"
                );
            }
        }
        // The map is odd and monotonic, straight past the view: nothing folds in.
        let h = 0.5 * model.field_of_view_rad;
        let strong = CameraModel {
            lens_distortion: -0.3,
            ..noise_free()
        };
        for lens in [&model, &strong] {
            let mut previous = lens.image_angle(-3.0 * h);
            for i in 1..=600 {
                let alpha = -3.0 * h + i as f64 * 0.01 * h;
                let next = lens.image_angle(alpha);
                assert!(next > previous, "k {} at {alpha}", lens.lens_distortion);
                assert!((lens.image_angle(-alpha) + next).abs() < 1e-12);
                previous = next;
            }
        }
        assert!(
            CameraModel {
                lens_distortion: 0.5,
                ..noise_free()
            }
            .validate()
            .is_err()
        );
        assert!(
            CameraModel {
                mount_offset_m: 0.05,
                ..noise_free()
            }
            .validate()
            .is_err()
        );
    }

    #[test]
    fn dead_ahead_target_renders_symmetric_blob_centred_on_pixel_32() {
        let model = noise_free();
        for heading in [0.0, 1.0, -2.5, PI] {
            let camera = Pose::new(0.3, -0.2, heading);
            let target = camera.position + 0.12 * camera.forward();
            let scan = render_once(&model, &camera, &target);
            for i in 0..SCAN_PIXELS {
                assert_eq!(
                    scan.0[i],
                    scan.0[SCAN_PIXELS - 1 - i],
                    "pixel {i}: {scan:?}"
                );
            }
            assert!(scan.0[31] > 190 && scan.0[32] > 190, "{scan:?}");
            let c = centroid(&model, &scan).expect("target visible");
            assert!((c - 32.0).abs() < 0.01, "centroid {c}");
        }
    }

    #[test]
    fn target_on_left_gives_positive_alpha_and_low_pixel_indices() {
        let model = noise_free();
        // Looking along +y, the robot's left is -x.
        let camera = Pose::new(0.0, 0.0, FRAC_PI_2);
        let target = Point2::new(-0.03, 0.15);
        assert!(camera.relative_bearing_to(&target) > 0.0);
        assert!(model.in_view(&camera, &target));
        let scan = render_once(&model, &camera, &target);
        let lit: Vec<usize> = (0..SCAN_PIXELS)
            .filter(|&i| f64::from(scan.0[i]) > model.background_level)
            .collect();
        assert!(!lit.is_empty());
        assert!(lit.iter().all(|&i| i < 32), "lit pixels {lit:?}");
        let c = centroid(&model, &scan).expect("target visible");
        let expected = camera.relative_bearing_to(&target);
        assert!((alpha_of(&model, c) - expected).abs() < 1e-3);
    }

    #[test]
    fn coverage_sum_equals_subtended_angle_over_pixel_width() {
        let model = noise_free();
        let w = model.pixel_width_rad();
        let camera = Pose::new(0.1, 0.2, 0.4);
        for distance in [0.031, 0.05, 0.1, 0.17, 0.249] {
            let half_angle = (model.target_radius_m / distance).asin();
            let limit = 0.5 * model.field_of_view_rad - half_angle;
            for alpha in [
                -0.99 * limit,
                -0.3 * limit,
                0.0,
                0.123 * limit,
                0.99 * limit,
            ] {
                let target = camera.position + distance * unit(camera.heading + alpha);
                let coverage = coverage(&model, &camera, &target, 0.0);
                let sum: f64 = coverage.iter().sum();
                assert!(
                    (sum - 2.0 * half_angle / w).abs() < 1e-9,
                    "{distance} {alpha}"
                );
                assert!(coverage.iter().all(|c| (0.0..=1.0 + 1e-12).contains(c)));
                // The rounded scan carries the same energy up to half a level per pixel.
                let scan = render_once(&model, &camera, &target);
                let contrast = model.target_level - model.background_level;
                let energy: f64 = scan
                    .0
                    .iter()
                    .map(|&v| (f64::from(v) - model.background_level) / contrast)
                    .sum();
                assert!((energy - sum).abs() <= 64.0 * 0.5 / contrast);
            }
        }
        // Half outside the view: only the visible half is lit.
        let distance = 0.1;
        let half_angle = (model.target_radius_m / distance).asin();
        let edge = unit(camera.heading + 0.5 * model.field_of_view_rad);
        let target = camera.position + distance * edge;
        let sum: f64 = coverage(&model, &camera, &target, 0.0).iter().sum();
        assert!((sum - half_angle / w).abs() < 1e-9);
    }

    #[test]
    fn out_of_range_behind_and_beside_render_flat_background() {
        let model = noise_free();
        let camera = Pose::new(0.0, 0.0, 0.0);
        let cases = [
            Point2::new(0.26, 0.0),  // too far
            Point2::new(0.025, 0.0), // too close, out of focus
            Point2::new(-0.1, 0.0),  // behind
            Point2::new(0.0, 0.1),   // beside, at 90 degrees
            Point2::new(0.0, 0.0),   // at the camera
        ];
        for target in cases {
            assert!(!model.in_view(&camera, &target), "{target:?}");
            let scan = render_once(&model, &camera, &target);
            assert!(scan.0.iter().all(|&v| v == 60), "{target:?}: {scan:?}");
        }
        // Just inside the range limits is drawn.
        for target in [Point2::new(0.249, 0.0), Point2::new(0.031, 0.0)] {
            assert!(model.in_view(&camera, &target));
            assert!(
                render_once(&model, &camera, &target)
                    .0
                    .iter()
                    .any(|&v| v > 60)
            );
        }
    }

    #[test]
    fn seeded_render_is_reproducible_and_seeds_differ() {
        let model = CameraModel::default();
        let camera = Pose::new(0.0, 0.0, 0.3);
        let targets = [
            camera.position + 0.15 * camera.forward(),
            Point2::new(5.0, 5.0), // out of view: the stream must advance identically
            camera.position + 0.1 * unit(camera.heading + 0.2),
        ];
        let run = |seed: u64| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            (0..20)
                .map(|k| model.render(&camera, &targets[k % targets.len()], &mut rng))
                .collect::<Vec<_>>()
        };
        assert_eq!(run(7), run(7));
        assert_ne!(run(7), run(8));
        assert_ne!(run(7)[0], run(8)[0]);
    }

    #[test]
    fn uniform_bearing_noise_has_the_papers_spread() {
        let model = CameraModel {
            pixel_noise_std: 0.0,
            ..CameraModel::default()
        };
        let camera = Pose::new(0.0, 0.0, 0.0);
        let target = Point2::new(0.15, 0.0);
        let mut rng = ChaCha8Rng::seed_from_u64(2024);
        let n = 10_000;
        let alphas: Vec<f64> = (0..n)
            .map(|_| {
                let scan = model.render(&camera, &target, &mut rng);
                alpha_of(&model, centroid(&model, &scan).expect("target visible"))
            })
            .collect();
        let mean = alphas.iter().sum::<f64>() / n as f64;
        let var = alphas.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        let expected = 0.02 / 3.0_f64.sqrt();
        assert!(mean.abs() < 1e-3, "mean {mean}");
        assert!(
            (var.sqrt() / expected - 1.0).abs() < 0.1,
            "std {}",
            var.sqrt()
        );
        assert!(alphas.iter().all(|a| a.abs() < 0.02 + 1e-3));
    }

    #[test]
    fn gaussian_bearing_noise_has_its_std() {
        let model = CameraModel {
            pixel_noise_std: 0.0,
            bearing_noise: BearingNoise::Gaussian { std_rad: 0.01 },
            ..CameraModel::default()
        };
        let camera = Pose::new(0.0, 0.0, 0.0);
        let target = Point2::new(0.15, 0.0);
        let mut rng = ChaCha8Rng::seed_from_u64(99);
        let n = 5_000;
        let alphas: Vec<f64> = (0..n)
            .map(|_| {
                let scan = model.render(&camera, &target, &mut rng);
                alpha_of(&model, centroid(&model, &scan).expect("target visible"))
            })
            .collect();
        let mean = alphas.iter().sum::<f64>() / n as f64;
        let std = (alphas.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        assert!((std / 0.01 - 1.0).abs() < 0.1, "std {std}");
    }

    #[test]
    fn pixel_noise_has_its_std_and_levels_clamp() {
        let model = CameraModel {
            pixel_noise_std: 4.0,
            bearing_noise: BearingNoise::None,
            ..CameraModel::default()
        };
        let camera = Pose::new(0.0, 0.0, 0.0);
        let far = Point2::new(10.0, 0.0);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let values: Vec<f64> = (0..200)
            .flat_map(|_| model.render(&camera, &far, &mut rng).0)
            .map(f64::from)
            .collect();
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let std = (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
        assert!((mean - 60.0).abs() < 0.2, "mean {mean}");
        assert!((std - 4.0).abs() < 0.3, "std {std}");

        let loud = CameraModel {
            background_level: 0.0,
            target_level: 255.0,
            pixel_noise_std: 50.0,
            ..model
        };
        let near = Point2::new(0.05, 0.0);
        let scan = loud.render(&camera, &near, &mut rng);
        assert!(scan.0.contains(&0) && scan.0.contains(&255), "{scan:?}");
    }

    proptest! {
        #[test]
        fn noise_free_centroid_recovers_alpha(
            x in -2.0..2.0f64,
            y in -2.0..2.0f64,
            heading in -PI..PI,
            distance in 0.035..0.25f64,
            position_in_view in -1.0..1.0f64,
        ) {
            let model = noise_free();
            let camera = Pose::new(x, y, heading);
            // Keep the whole blob, plus a pixel, inside the view.
            let half_angle = (model.target_radius_m / distance).asin();
            let limit = 0.5 * model.field_of_view_rad - half_angle - model.pixel_width_rad();
            let alpha = position_in_view * limit;
            let target = camera.position + distance * unit(camera.heading + alpha);
            prop_assert!(model.in_view(&camera, &target));
            let scan = render_once(&model, &camera, &target);
            let c = centroid(&model, &scan).expect("target visible");
            prop_assert!((alpha_of(&model, c) - alpha).abs() < 1e-3, "c {} alpha {}", c, alpha);
        }
    }
}
