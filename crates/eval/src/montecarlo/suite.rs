//! The robustness suite: named cases whose scenario is generated from each run's seed,
//! so that robustness is judged on cases nobody tuned on.
//!
//! Every case starts from the default scenario's world (the paper's simulation: its
//! camera, noise, formation and tracker) and draws from the seed:
//! - `start-errors`: each robot up to 5 cm and 30 degrees off the formation, the
//!   target within its camera's range (often outside its view: acquisition);
//! - `random-curves`: a random wander at 3 to 5 cm/s, turning at up to 0.15 rad/s;
//! - `circles-ccw`, `circles-cw`: circles of 0.3 to 0.5 m at 3 to 5 cm/s;
//! - `double-occlusion`: the paper's circle, every camera blind for 3 to 5 s at a random
//!   time between 15 and 45 s (recovery);
//! - `occlusion-on-curves`: the same occlusion on a random wander.
//!
//! Except for `start-errors`, robots start up to 1.5 cm and 4 degrees off the formation
//! (the paper's experiment). Runs last 60 s unless `--duration` says otherwise.

use rand::RngExt;
use rand::rngs::ChaCha8Rng;

use hal_sim::faults::Occlusion;
use hal_sim::target::TargetMotion;
use team_file::{PoseConfig, StartConfig, Team, TeamFile};
use tracker_core::geometry::Pose;

use super::variants::Variant;

/// Suites by name, for `--suite`: this module's, and the placement suite
/// ([`super::placement`]).
pub const SUITES: &[&str] = &["robustness", "placement"];

pub use super::generate::DURATION_S;
use super::generate::{default_file, generated, random_wander, rng};
const SMALL_OFFSET_M: f64 = 0.015;
const SMALL_HEADING_RAD: f64 = 4.0 * std::f64::consts::PI / 180.0;

/// The cases of suite `name`, or None for a name no suite has.
pub fn cases(name: &str) -> Option<Vec<Variant>> {
    match name {
        "robustness" => Some(robustness()),
        "placement" => Some(super::placement::cases()),
        _ => None,
    }
}

fn robustness() -> Vec<Variant> {
    let case = generated;
    vec![
        case(
            "start-errors",
            "paper circle; each robot <= 5 cm and 30 deg off, target within camera range",
            start_errors,
        ),
        case(
            "random-curves",
            "random wander, 3-5 cm/s, turn rate <= 0.15 rad/s",
            random_curves,
        ),
        case("circles-ccw", "r 0.3-0.5 m, 3-5 cm/s, anticlockwise", |s| {
            circles(s, true)
        }),
        case("circles-cw", "r 0.3-0.5 m, 3-5 cm/s, clockwise", |s| {
            circles(s, false)
        }),
        case(
            "double-occlusion",
            "paper circle; every camera blind 3-5 s at 15-45 s",
            double_occlusion,
        ),
        case(
            "occlusion-on-curves",
            "random wander; every camera blind 3-5 s at 15-45 s",
            occlusion_on_curves,
        ),
    ]
}

/// Places every robot up to `offset_m` and `heading_rad` off its place in the
/// formation, with the target's start within its camera's range.
fn place(
    mut file: TeamFile,
    seed: u64,
    offset_m: f64,
    heading_rad: f64,
    rng: &mut ChaCha8Rng,
) -> Result<Team, String> {
    file.seed = seed;
    file.duration_s = DURATION_S;
    file.start = StartConfig::Formation {
        offset: PoseConfig::default(),
    };
    let formation = Team::new(file.clone(), "the robustness suite").map_err(|e| e.to_string())?;
    let target = formation
        .target_path()
        .map_err(|e| e.to_string())?
        .position(0.0);
    let (min_range, max_range) = (
        formation.world.camera.min_range_m,
        formation.world.camera.max_range_m,
    );
    file.start = StartConfig::Given;
    for (robot, placed) in file.robots.iter_mut().zip(&formation.file().robots) {
        let centre: Pose = placed.start.ok_or("a robot without a start")?.into();
        let mut pose = centre;
        // Draw until the target is within the camera's range (with a centimetre to
        // spare either side); the formation's own place always is.
        for _ in 0..100 {
            let r = offset_m * rng.random::<f64>().sqrt();
            let phi = rng.random_range(0.0..std::f64::consts::TAU);
            let candidate = Pose::new(
                centre.x() + r * phi.cos(),
                centre.y() + r * phi.sin(),
                centre.heading + rng.random_range(-heading_rad..=heading_rad),
            );
            let distance = (target - candidate.position).norm();
            if distance > min_range + 0.01 && distance < max_range - 0.01 {
                pose = candidate;
                break;
            }
        }
        robot.start = Some(PoseConfig {
            x_m: pose.x(),
            y_m: pose.y(),
            heading_rad: pose.heading,
        });
    }
    Team::new(file, "the robustness suite").map_err(|e| e.to_string())
}

fn start_errors(seed: u64) -> Result<Team, String> {
    let mut rng = rng(seed, 1);
    place(default_file()?, seed, 0.05, 30f64.to_radians(), &mut rng)
}

fn random_curves(seed: u64) -> Result<Team, String> {
    let mut rng = rng(seed, 2);
    let mut file = default_file()?;
    file.target = Some(random_wander(&mut rng));
    place(file, seed, SMALL_OFFSET_M, SMALL_HEADING_RAD, &mut rng)
}

fn circles(seed: u64, counter_clockwise: bool) -> Result<Team, String> {
    let mut rng = rng(seed, if counter_clockwise { 3 } else { 4 });
    let mut file = default_file()?;
    file.target = Some(TargetMotion::Circle {
        centre: [0.0, 0.0],
        radius_m: rng.random_range(0.3..=0.5),
        speed_mps: rng.random_range(0.03..=0.05),
        start_angle_rad: rng.random_range(0.0..std::f64::consts::TAU),
        counter_clockwise,
    });
    place(file, seed, SMALL_OFFSET_M, SMALL_HEADING_RAD, &mut rng)
}

fn occlude_everyone(file: &mut TeamFile, rng: &mut ChaCha8Rng) {
    let from_s = rng.random_range(15.0..=45.0);
    let length_s = rng.random_range(3.0..=5.0);
    file.world.faults.camera.occlusions.push(Occlusion {
        robot_id: None,
        from_s,
        to_s: from_s + length_s,
    });
}

fn double_occlusion(seed: u64) -> Result<Team, String> {
    let mut rng = rng(seed, 5);
    let mut file = default_file()?;
    occlude_everyone(&mut file, &mut rng);
    place(file, seed, SMALL_OFFSET_M, SMALL_HEADING_RAD, &mut rng)
}

fn occlusion_on_curves(seed: u64) -> Result<Team, String> {
    let mut rng = rng(seed, 6);
    let mut file = default_file()?;
    file.target = Some(random_wander(&mut rng));
    occlude_everyone(&mut file, &mut rng);
    place(file, seed, SMALL_OFFSET_M, SMALL_HEADING_RAD, &mut rng)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_case_generates_a_valid_scenario_that_depends_on_the_seed() {
        for case in cases("robustness").expect("the suite") {
            let one = case.team_for(1).expect("seed 1");
            let two = case.team_for(2).expect("seed 2");
            assert_ne!(one.file(), two.file(), "{}", case.name);
            assert_eq!(
                case.team_for(1).expect("again").file(),
                one.file(),
                "{}",
                case.name
            );
        }
        assert!(cases("nope").is_none());
    }

    #[test]
    fn start_errors_keep_the_target_within_camera_range_and_stay_within_bounds() {
        for seed in 0..50 {
            let team = start_errors(seed).expect("generated");
            let target = team.target_path().expect("a target").position(0.0);
            for robot in &team.file().robots {
                let start: Pose = robot.start.expect("placed").into();
                let distance = (target - start.position).norm();
                assert!((0.06..0.24).contains(&distance), "seed {seed}: {distance}");
            }
        }
    }

    #[test]
    fn occlusion_cases_blind_every_camera_for_three_to_five_seconds() {
        for seed in 0..20 {
            let team = double_occlusion(seed).expect("generated");
            let occlusions = &team.world.faults.camera.occlusions;
            assert_eq!(occlusions.len(), 1);
            let length = occlusions[0].to_s - occlusions[0].from_s;
            assert!(occlusions[0].robot_id.is_none());
            assert!((3.0..=5.0).contains(&length), "{length}");
            assert!((15.0..=45.0).contains(&occlusions[0].from_s));
        }
    }
}
