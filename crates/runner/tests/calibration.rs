//! The calibrations (`tracker-app calibrate`) against the emulated firmware: a robot
//! whose true wheel base and lens differ from the nominal ones, seen through the real
//! driver on an in-memory line on a simulated clock (no pseudo-terminal, no sleeping:
//! the moves take their time on the line's clock only).

use hal_khepera::{KheperaConfig, KheperaRobot, LinkConfig, Transport};
use hal_sim::camera::Render as _;
use hal_sim::camera::{BearingNoise, CameraModel};
use hal_sim::target::TargetMotion;
use hal_sim::world::{RobotSpec, World, WorldConfig};
use khepera_firmware::FaultConfig;
use runner::calibrate::{self, CameraOptions, Motion, WheelBaseOptions};
use tracker_core::bearing::{BearingExtractor, PixelCalibration};
use tracker_core::geometry::{Pose, unit};

/// One robot at the origin facing +x, a still target at `range_m`, `bearing_rad` to
/// its left, and the world's own wheel base and camera.
fn world(wheel_base_m: f64, camera: CameraModel, range_m: f64, bearing_rad: f64) -> World {
    let mut config = WorldConfig::default();
    config.wheels.wheel_base_m = wheel_base_m;
    config.camera = camera;
    let target = unit(bearing_rad) * range_m;
    let motion = TargetMotion::Line {
        start: [target.x, target.y],
        heading_rad: 0.0,
        speed_mps: 0.0,
    };
    let robot = RobotSpec {
        radio_id: 1,
        start: Pose::new(0.0, 0.0, 0.0),
    };
    World::new(config, &motion, &[robot], 5).expect("a valid world")
}

/// A sharp calibration stripe: less bearing noise than the paper's tracking runs.
fn sharp_camera() -> CameraModel {
    CameraModel {
        bearing_noise: BearingNoise::Uniform {
            half_width_rad: 0.004,
        },
        ..CameraModel::default()
    }
}

/// Fast moves and few scans, so the test stays short.
fn quick() -> Motion {
    Motion {
        max_speed: 60,
        acceleration: 255,
        samples: 3,
        ..Motion::default()
    }
}

/// The driver connected to `world`'s robot over the simulated line, as
/// `tracker-app calibrate` connects over a port.
fn connect(world: World) -> KheperaRobot<impl Transport> {
    let (transport, clock) =
        runner::rehearsal::simulated_line(world, FaultConfig::default(), 115_200);
    let config = KheperaConfig {
        link: LinkConfig {
            baud: 115_200,
            ..LinkConfig::default()
        },
        acquisition_period_id: Some(1),
        ..KheperaConfig::default()
    };
    KheperaRobot::connect_on(transport, clock, config).expect("connects")
}

#[test]
fn wheel_base_is_recovered_within_a_tenth_of_a_millimetre() {
    // 10 degrees left: the nominal first turn (53 mm against 54.5) ends 10 degrees
    // short, which puts the target at 20 degrees, out of the 18 degree half view.
    let mut robot = connect(world(0.0545, sharp_camera(), 0.15, 10f64.to_radians()));
    let result = calibrate::wheel_base(
        &mut robot,
        &BearingExtractor::default(),
        &quick(),
        &WheelBaseOptions::default(),
    )
    .expect("calibrates");
    let error_mm = (result.wheel_base_m - 0.0545) * 1e3;
    assert!(error_mm.abs() < 0.1, "{:.3} mm off", error_mm);
    assert!(
        (result.first_turn_error_rad.to_degrees() + 9.9).abs() < 1.0,
        "first turn {:.1} degrees off",
        result.first_turn_error_rad.to_degrees()
    );
    assert_eq!(result.turns, 4);
}

#[test]
fn camera_table_brings_the_bearing_error_under_a_fifth_of_a_degree() {
    let lens = CameraModel {
        lens_distortion: 0.08,
        mount_offset_m: 0.015,
        ..sharp_camera()
    };
    let mut robot = connect(world(0.053, lens.clone(), 0.12, 0.0));
    let options = CameraOptions {
        range_m: 0.12,
        back_off_m: 0.1,
        steps: 9,
        ..CameraOptions::default()
    };
    // More scans per bearing than the wheel base needs: the fit rests on them.
    let motion = Motion {
        samples: 6,
        ..quick()
    };
    let result = calibrate::camera(&mut robot, &BearingExtractor::default(), &motion, &options)
        .expect("calibrates");
    assert!(
        (result.mount_offset_m - 0.015).abs() < 0.004,
        "offset {:.1} mm",
        result.mount_offset_m * 1e3
    );
    // The bearing as the tracker uses it: a ray from the fitted lens position (the
    // fitted offset ahead of the axis) at the table's angle. Its error is the angle
    // between that ray and the true direction from there to the target, over the
    // view, at ranges across the working band; the stripe is rendered noise free.
    let clean = CameraModel {
        bearing_noise: BearingNoise::None,
        pixel_noise_std: 0.0,
        ..lens
    };
    let fitted = BearingExtractor::new(
        Default::default(),
        PixelCalibration::from_table(result.table.iter().map(|p| (p[0], p[1])).collect())
            .expect("a valid table"),
    );
    let linear = BearingExtractor::default();
    let robot_pose = Pose::new(0.0, 0.0, 0.0);
    let ray_error = |extractor: &BearingExtractor, offset_m: f64, range_m: f64, theta: f64| {
        let target = unit(theta) * range_m;
        let scan = clean.render(&robot_pose, &target.into(), &mut rand_free());
        let bearing = extractor.extract(&scan).ok()?;
        // Only blobs clear of the scan's ends: a cut blob is biased whatever the table.
        let margin = 0.5 * bearing.width_px as f64 + 1.5;
        if !(margin..=64.0 - margin).contains(&bearing.centre_px) {
            return None;
        }
        let origin = unit(0.0) * offset_m;
        let truth = (target - origin).y.atan2((target - origin).x);
        Some((bearing.alpha_rad - truth).abs())
    };
    let (mut worst_fitted, mut worst_linear, mut points) = (0.0f64, 0.0f64, 0);
    // The band the sweeps span: nearer, a wide blob's centre bends differently
    // under a distorting lens, which no table can follow at every range.
    for range_m in [0.12, 0.17, 0.22] {
        for k in -20..=20 {
            let theta = f64::from(k) * 1f64.to_radians();
            let fitted_error = ray_error(&fitted, result.mount_offset_m, range_m, theta);
            let linear_error = ray_error(&linear, 0.0, range_m, theta);
            if let (Some(f), Some(l)) = (fitted_error, linear_error) {
                worst_fitted = worst_fitted.max(f);
                worst_linear = worst_linear.max(l);
                points += 1;
            }
        }
    }
    assert!(points > 60, "{points} bearings in view");
    assert!(
        worst_fitted.to_degrees() < 0.2,
        "fitted table off by {:.3} degrees",
        worst_fitted.to_degrees()
    );
    assert!(
        worst_linear.to_degrees() > 1.0,
        "the default table is off by only {:.3} degrees: the test lens is too kind",
        worst_linear.to_degrees()
    );
}

/// A generator for a noise-free render (it draws, but the draws are multiplied by 0).
fn rand_free() -> rand::rngs::ChaCha8Rng {
    use rand::SeedableRng;
    rand::rngs::ChaCha8Rng::seed_from_u64(0)
}
