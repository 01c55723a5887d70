//! The placement suite: robots set down near the target as a person would, not in the
//! formation, each with a placement error its tracker does not know. Judged by
//! whether the team finds the target within 15 s and tracks it from then on, and how
//! many planner events the formation takes to converge.
//!
//! Every case starts from the default scenario's world and draws from the seed:
//! - `around-target`, `around-target-curves`: each robot anywhere 12 to 35 cm from the
//!   target's start, at any heading; the paper's circle, or a random wander at 3 to
//!   5 cm/s;
//! - `off-formation`, `off-formation-curves`: each robot 8 cm from its place in the
//!   formation, in a random direction, and 45 degrees off its heading either way.
//!
//! Every robot also really stands up to 1 cm (each of x and y) and 5 degrees off where
//! its tracker believes it starts (`placement_error`).

use rand::RngExt;
use rand::rngs::ChaCha8Rng;

use team_file::{PoseConfig, StartConfig, Team, TeamFile};
use tracker_core::geometry::Pose;

use super::generate::{DURATION_S, default_file, generated, random_wander, rng};
use super::variants::Variant;

/// How near and far from the target a robot is set down in the `around-target` cases.
const AROUND_MIN_M: f64 = 0.12;
const AROUND_MAX_M: f64 = 0.35;
/// How far off the formation the `off-formation` cases set each robot down.
const OFF_FORMATION_M: f64 = 0.08;
const OFF_FORMATION_RAD: f64 = std::f64::consts::FRAC_PI_4;
/// The unknown placement error: up to this each of x and y, and of heading.
const ERROR_M: f64 = 0.01;
const ERROR_RAD: f64 = 5.0 * std::f64::consts::PI / 180.0;

/// The suite's cases.
pub fn cases() -> Vec<Variant> {
    let case = generated;
    vec![
        case(
            "around-target",
            "paper circle; each robot 12-35 cm from the target, any heading",
            |seed| around_target(seed, false),
        ),
        case(
            "around-target-curves",
            "random wander 3-5 cm/s; each robot 12-35 cm from the target, any heading",
            |seed| around_target(seed, true),
        ),
        case(
            "off-formation",
            "paper circle; each robot 8 cm and 45 deg off the formation",
            |seed| off_formation(seed, false),
        ),
        case(
            "off-formation-curves",
            "random wander 3-5 cm/s; each robot 8 cm and 45 deg off the formation",
            |seed| off_formation(seed, true),
        ),
    ]
}

/// The default scenario's file with the seed, the run's length, and a random wander
/// for its target if `curves`.
fn base(seed: u64, curves: bool, rng: &mut ChaCha8Rng) -> Result<TeamFile, String> {
    let mut file = default_file()?;
    file.seed = seed;
    file.duration_s = DURATION_S;
    if curves {
        file.target = Some(random_wander(rng));
    }
    Ok(file)
}

/// The file with each robot started at `poses` (in the file's order), each with its
/// own unknown placement error.
fn placed(mut file: TeamFile, poses: &[Pose], rng: &mut ChaCha8Rng) -> Result<Team, String> {
    file.start = StartConfig::Given;
    for (robot, pose) in file.robots.iter_mut().zip(poses) {
        robot.start = Some(PoseConfig {
            x_m: pose.x(),
            y_m: pose.y(),
            heading_rad: pose.heading,
        });
        robot.placement_error = Some(PoseConfig {
            x_m: rng.random_range(-ERROR_M..=ERROR_M),
            y_m: rng.random_range(-ERROR_M..=ERROR_M),
            heading_rad: rng.random_range(-ERROR_RAD..=ERROR_RAD),
        });
    }
    Team::new(file, "the placement suite").map_err(|e| e.to_string())
}

/// Robots anywhere in the ring 12 to 35 cm round the target's start, at any heading,
/// and at least a body's width (7 cm) apart.
fn around_target(seed: u64, curves: bool) -> Result<Team, String> {
    let mut rng = rng(seed, if curves { 12 } else { 11 });
    let file = base(seed, curves, &mut rng)?;
    let target = Team::new(file.clone(), "the placement suite")
        .map_err(|e| e.to_string())?
        .target_path()
        .map_err(|e| e.to_string())?
        .position(0.0);
    let mut poses: Vec<Pose> = Vec::new();
    for _ in &file.robots {
        let mut pose = None;
        for _ in 0..100 {
            // Uniform over the ring's area.
            let (a, b) = (AROUND_MIN_M.powi(2), AROUND_MAX_M.powi(2));
            let r = (a + (b - a) * rng.random::<f64>()).sqrt();
            let phi = rng.random_range(0.0..std::f64::consts::TAU);
            let candidate = Pose::new(
                target.x + r * phi.cos(),
                target.y + r * phi.sin(),
                rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
            );
            if poses
                .iter()
                .all(|p| (p.position - candidate.position).norm() > 0.07 + 2.0 * ERROR_M)
            {
                pose = Some(candidate);
                break;
            }
        }
        poses.push(pose.ok_or("no room for the robots round the target")?);
    }
    placed(file, &poses, &mut rng)
}

/// Robots 8 cm from their formation places, in a random direction, headings 45
/// degrees off either way.
fn off_formation(seed: u64, curves: bool) -> Result<Team, String> {
    let mut rng = rng(seed, if curves { 14 } else { 13 });
    let mut file = base(seed, curves, &mut rng)?;
    file.start = StartConfig::Formation {
        offset: PoseConfig::default(),
    };
    let formation = Team::new(file.clone(), "the placement suite").map_err(|e| e.to_string())?;
    let poses = formation
        .file()
        .robots
        .iter()
        .map(|robot| {
            let centre: Pose = robot.start.ok_or("a robot without a start")?.into();
            let phi = rng.random_range(0.0..std::f64::consts::TAU);
            let turn = if rng.random::<bool>() {
                OFF_FORMATION_RAD
            } else {
                -OFF_FORMATION_RAD
            };
            Ok(Pose::new(
                centre.x() + OFF_FORMATION_M * phi.cos(),
                centre.y() + OFF_FORMATION_M * phi.sin(),
                centre.heading + turn,
            ))
        })
        .collect::<Result<Vec<_>, String>>()?;
    placed(file, &poses, &mut rng)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn around_target_puts_every_robot_in_its_ring_apart_and_misplaced_a_little() {
        for seed in 0..40 {
            for curves in [false, true] {
                let team = around_target(seed, curves).expect("generated");
                let target = team.target_path().expect("a target").position(0.0);
                let robots = &team.file().robots;
                for robot in robots {
                    let distance = (target - robot.start_pose().position).norm();
                    assert!((0.12..=0.35).contains(&distance), "seed {seed}: {distance}");
                    let error = robot.placement_error.expect("an error");
                    assert!(error.x_m.abs() <= 0.01 && error.y_m.abs() <= 0.01);
                    assert!(error.heading_rad.abs() <= ERROR_RAD);
                    assert_ne!(robot.true_start_pose(), robot.start_pose());
                }
                let gap =
                    (robots[0].start_pose().position - robots[1].start_pose().position).norm();
                assert!(gap > 0.07, "seed {seed}: {gap}");
            }
        }
    }

    #[test]
    fn off_formation_is_eight_centimetres_and_forty_five_degrees_off() {
        let mut file = default_file().expect("the default");
        file.start = StartConfig::Formation {
            offset: PoseConfig::default(),
        };
        let formation = Team::new(file, "test").expect("the formation");
        for seed in 0..20 {
            let team = off_formation(seed, false).expect("generated");
            for (robot, place) in team.file().robots.iter().zip(&formation.file().robots) {
                let (start, place) = (robot.start_pose(), place.start_pose());
                let off = (start.position - place.position).norm();
                assert!((off - 0.08).abs() < 1e-9, "seed {seed}: {off}");
                let turned = (start.heading - place.heading).abs();
                assert!(
                    (turned - OFF_FORMATION_RAD).abs() < 1e-9,
                    "seed {seed}: {turned}"
                );
            }
        }
    }

    #[test]
    fn every_case_depends_on_the_seed_and_only_on_it() {
        for case in cases() {
            let one = case.team_for(1).expect("seed 1");
            assert_ne!(
                one.file(),
                case.team_for(2).expect("seed 2").file(),
                "{}",
                case.name
            );
            assert_eq!(
                one.file(),
                case.team_for(1).expect("again").file(),
                "{}",
                case.name
            );
        }
    }
}
