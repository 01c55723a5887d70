//! The one sign convention a real robot would expose: a target on the robot's left is
//! drawn at low pixel indices and comes back as a positive bearing, through the
//! simulator's renderer and the core's extractor together.

use hal_sim::camera::Render as _;
use hal_sim::camera::{BearingNoise, CameraModel};
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use tracker_core::bearing::BearingExtractor;
use tracker_core::geometry::{Point2, Pose};

#[test]
fn target_on_the_left_is_a_low_pixel_and_a_positive_bearing() {
    let camera = CameraModel {
        bearing_noise: BearingNoise::None,
        ..CameraModel::default()
    };
    let robot = Pose::new(0.0, 0.0, 0.0);
    // 10 degrees to the left at 20 cm.
    let alpha = 10f64.to_radians();
    let target = Point2::new(0.2 * alpha.cos(), 0.2 * alpha.sin());
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let scan = camera.render(&robot, &target, &mut rng);
    let brightest = (0..64).max_by_key(|&i| scan.0[i]).expect("64 pixels");
    assert!(
        brightest < 32,
        "brightest pixel {brightest} is not on the left half"
    );
    let bearing = BearingExtractor::default()
        .extract(&scan)
        .expect("target seen");
    assert!(bearing.alpha_rad > 0.0);
    assert!(
        (bearing.alpha_rad - alpha).abs() < 2e-3,
        "extracted {} rad for {alpha} rad",
        bearing.alpha_rad
    );
}

#[test]
fn rendered_and_extracted_bearings_agree_across_the_view() {
    let camera = CameraModel {
        bearing_noise: BearingNoise::None,
        ..CameraModel::default()
    };
    let extractor = BearingExtractor::default();
    let robot = Pose::new(0.1, -0.2, 0.7);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for tenth_degree in -150..=150 {
        let alpha = f64::from(tenth_degree).to_radians() / 10.0;
        let direction = robot.heading + alpha;
        let target =
            robot.position + 0.18 * nalgebra::Vector2::new(direction.cos(), direction.sin());
        let scan = camera.render(&robot, &Point2::from(target.coords), &mut rng);
        let bearing = extractor.extract(&scan).expect("target seen");
        assert!(
            (bearing.alpha_rad - alpha).abs() < 2e-3,
            "alpha {alpha:.4}: extracted {:.4}",
            bearing.alpha_rad
        );
    }
}
