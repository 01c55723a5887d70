//! The simulated K213 as a scenario file describes it: its view and range, its
//! optics (the lens's offset and bend), its grey levels and its noise, and the
//! geometry that follows from them (where the lens is, where it images an angle,
//! what it can see). Drawing the scan is the simulator's (`hal_sim::camera`).

use serde::{Deserialize, Serialize};
use tracker_core::geometry::{Point2, Pose};
use tracker_core::robot::SCAN_PIXELS;

/// How the global bearing at which the target is drawn is perturbed, once per scan.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum BearingNoise {
    /// The target is drawn at its true bearing.
    None,
    /// U(-half_width, half_width): the paper's simulated error (half width 0.02 rad).
    Uniform { half_width_rad: f64 },
    /// N(0, std^2).
    Gaussian { std_rad: f64 },
}

impl Default for BearingNoise {
    fn default() -> Self {
        BearingNoise::Uniform {
            half_width_rad: 0.02,
        }
    }
}

/// Optical and photometric model of a simulated K213 camera.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraModel {
    /// Full horizontal view; the K213 sees about 36 degrees.
    pub field_of_view_rad: f64,
    /// Closer than this the lens is out of focus and the target is not rendered.
    pub min_range_m: f64,
    /// Farther than this the target is too small and dim to be rendered.
    pub max_range_m: f64,
    /// Radius of the bright target cylinder.
    pub target_radius_m: f64,
    /// Grey level of the background, 0..=255.
    pub background_level: f64,
    /// Grey level of the target, 0..=255, brighter than the background.
    pub target_level: f64,
    /// Standard deviation of the per-pixel Gaussian grey-level noise.
    pub pixel_noise_std: f64,
    /// Per-scan perturbation of the global bearing at which the target is drawn.
    pub bearing_noise: BearingNoise,
    /// How far ahead of the turning axis the lens sits, along the heading: the view
    /// is taken from there.
    pub mount_offset_m: f64,
    /// Lens non-linearity k: a target at angle alpha from the optical axis is imaged
    /// where a linear lens would image alpha * (1 + k (alpha / h)^2), h being the half
    /// view. 0 is the linear lens the default calibration assumes.
    pub lens_distortion: f64,
}

impl Default for CameraModel {
    fn default() -> Self {
        Self {
            field_of_view_rad: 36.0_f64.to_radians(),
            min_range_m: 0.03,
            max_range_m: 0.25,
            target_radius_m: 0.005,
            background_level: 60.0,
            target_level: 200.0,
            pixel_noise_std: 1.0,
            bearing_noise: BearingNoise::default(),
            mount_offset_m: 0.0,
            lens_distortion: 0.0,
        }
    }
}

/// A camera model parameter out of its valid range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraConfigError {
    #[error("camera.{field} = {value}: {reason}")]
    Invalid {
        field: &'static str,
        value: f64,
        reason: &'static str,
    },
}

fn invalid(field: &'static str, value: f64, reason: &'static str) -> CameraConfigError {
    CameraConfigError::Invalid {
        field,
        value,
        reason,
    }
}

impl CameraModel {
    /// Angular width `w` of one pixel.
    pub fn pixel_width_rad(&self) -> f64 {
        self.field_of_view_rad / SCAN_PIXELS as f64
    }

    /// Whether the target centre is geometrically inside the view and range, without
    /// noise: what the camera "should" see.
    pub fn in_view(&self, robot: &Pose, target: &Point2<f64>) -> bool {
        let lens = self.lens_pose(robot);
        let distance = (target - lens.position).norm();
        self.renders_at(distance)
            && self.image_angle(lens.relative_bearing_to(target)).abs()
                <= 0.5 * self.field_of_view_rad
    }

    /// Where the lens is, looking along the robot's heading.
    pub fn lens_pose(&self, robot: &Pose) -> Pose {
        Pose {
            position: robot.position + self.mount_offset_m * robot.forward(),
            heading: robot.heading,
        }
    }

    /// Where the lens images a target at angle `alpha` from its axis, as the angle a
    /// linear lens would image there.
    /// Past the edge of the view the map goes on straight, so that no target outside
    /// the view is folded into it.
    pub fn image_angle(&self, alpha: f64) -> f64 {
        let h = 0.5 * self.field_of_view_rad;
        let k = self.lens_distortion;
        if alpha.abs() <= h {
            alpha * (1.0 + k * (alpha / h).powi(2))
        } else {
            alpha.signum() * (h * (1.0 + k) + (1.0 + 3.0 * k) * (alpha.abs() - h))
        }
    }

    /// Checks every parameter; the error names the first offending field.
    pub fn validate(&self) -> Result<(), CameraConfigError> {
        let fov = self.field_of_view_rad;
        // The upper bound keeps the view and a behind-the-robot target disjoint.
        if !(fov > 0.0 && fov < std::f64::consts::PI) {
            return Err(invalid("field_of_view_rad", fov, "must be in (0, pi)"));
        }
        if !(self.min_range_m >= 0.0 && self.min_range_m.is_finite()) {
            return Err(invalid(
                "min_range_m",
                self.min_range_m,
                "must be finite and non-negative",
            ));
        }
        if !(self.max_range_m > self.min_range_m && self.max_range_m.is_finite()) {
            return Err(invalid(
                "max_range_m",
                self.max_range_m,
                "must be finite and greater than min_range_m",
            ));
        }
        if !(self.target_radius_m > 0.0 && self.target_radius_m.is_finite()) {
            return Err(invalid(
                "target_radius_m",
                self.target_radius_m,
                "must be finite and positive",
            ));
        }
        let level_ok = |level: f64| (0.0..=255.0).contains(&level);
        if !level_ok(self.background_level) {
            return Err(invalid(
                "background_level",
                self.background_level,
                "must be in 0..=255",
            ));
        }
        if !level_ok(self.target_level) {
            return Err(invalid(
                "target_level",
                self.target_level,
                "must be in 0..=255",
            ));
        }
        if self.target_level <= self.background_level {
            return Err(invalid(
                "target_level",
                self.target_level,
                "must be brighter than background_level",
            ));
        }
        if !(self.mount_offset_m.is_finite() && self.mount_offset_m.abs() <= 0.035) {
            return Err(invalid(
                "mount_offset_m",
                self.mount_offset_m,
                "must be within the body's radius, 0.035 m",
            ));
        }
        // Below -1/3 the image angle stops growing with alpha inside the view.
        if !(self.lens_distortion.is_finite() && self.lens_distortion.abs() <= 0.3) {
            return Err(invalid(
                "lens_distortion",
                self.lens_distortion,
                "must be in [-0.3, 0.3]",
            ));
        }
        if !(self.pixel_noise_std >= 0.0 && self.pixel_noise_std.is_finite()) {
            return Err(invalid(
                "pixel_noise_std",
                self.pixel_noise_std,
                "must be finite and non-negative",
            ));
        }
        match self.bearing_noise {
            BearingNoise::None => {}
            BearingNoise::Uniform { half_width_rad } => {
                if !(half_width_rad >= 0.0 && half_width_rad.is_finite()) {
                    return Err(invalid(
                        "bearing_noise.half_width_rad",
                        half_width_rad,
                        "must be finite and non-negative",
                    ));
                }
            }
            BearingNoise::Gaussian { std_rad } => {
                if !(std_rad >= 0.0 && std_rad.is_finite()) {
                    return Err(invalid(
                        "bearing_noise.std_rad",
                        std_rad,
                        "must be finite and non-negative",
                    ));
                }
            }
        }
        Ok(())
    }

    /// Whether a target at `distance` is drawn at all. Inside the cylinder (distance at
    /// most its radius) there is no meaningful image, so that counts as out of range.
    pub fn renders_at(&self, distance: f64) -> bool {
        distance >= self.min_range_m
            && distance <= self.max_range_m
            && distance > self.target_radius_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn noise_free() -> CameraModel {
        CameraModel {
            pixel_noise_std: 0.0,
            bearing_noise: BearingNoise::None,
            ..CameraModel::default()
        }
    }

    #[test]
    fn default_model_validates() {
        assert_eq!(CameraModel::default().validate(), Ok(()));
        assert_eq!(noise_free().validate(), Ok(()));
    }

    #[test]
    fn validate_names_the_bad_field() {
        let base = CameraModel::default();
        let cases: Vec<(CameraModel, &str)> = vec![
            (
                CameraModel {
                    field_of_view_rad: 0.0,
                    ..base.clone()
                },
                "field_of_view_rad",
            ),
            (
                CameraModel {
                    field_of_view_rad: PI,
                    ..base.clone()
                },
                "field_of_view_rad",
            ),
            (
                CameraModel {
                    min_range_m: -0.01,
                    ..base.clone()
                },
                "min_range_m",
            ),
            (
                CameraModel {
                    max_range_m: 0.03,
                    ..base.clone()
                },
                "max_range_m",
            ),
            (
                CameraModel {
                    max_range_m: f64::INFINITY,
                    ..base.clone()
                },
                "max_range_m",
            ),
            (
                CameraModel {
                    target_radius_m: 0.0,
                    ..base.clone()
                },
                "target_radius_m",
            ),
            (
                CameraModel {
                    background_level: -1.0,
                    ..base.clone()
                },
                "background_level",
            ),
            (
                CameraModel {
                    target_level: 256.0,
                    ..base.clone()
                },
                "target_level",
            ),
            (
                CameraModel {
                    target_level: 60.0,
                    ..base.clone()
                },
                "target_level",
            ),
            (
                CameraModel {
                    pixel_noise_std: f64::NAN,
                    ..base.clone()
                },
                "pixel_noise_std",
            ),
            (
                CameraModel {
                    bearing_noise: BearingNoise::Uniform {
                        half_width_rad: -0.02,
                    },
                    ..base.clone()
                },
                "bearing_noise.half_width_rad",
            ),
            (
                CameraModel {
                    bearing_noise: BearingNoise::Gaussian { std_rad: f64::NAN },
                    ..base.clone()
                },
                "bearing_noise.std_rad",
            ),
        ];
        for (model, field) in cases {
            let err = model.validate().expect_err(field);
            let CameraConfigError::Invalid { field: named, .. } = &err;
            assert_eq!(*named, field);
            assert!(err.to_string().contains(field), "{err}");
        }
    }
}
