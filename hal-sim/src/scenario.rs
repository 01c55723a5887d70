//! Scenario files: the world, the target, the robots and every tuning constant.
//!
//! A scenario is what the simulator and the emulator run; it carries the trackers'
//! configuration too, so one file describes a whole experiment.

use std::path::Path;

use crate::camera::BearingNoise;
use crate::target::{TargetMotion, TargetPath};
use crate::world::{RobotSpec, World, WorldConfig, WorldError};
use serde::{Deserialize, Serialize};
use thiserror::Error;
use tracker_core::geometry::Pose;
use tracker_core::planning::Role;
use tracker_core::tracker::{RobotIdentity, TrackerConfig};

/// Scenarios shipped in the repository, by name.
pub const BUILT_IN: &[(&str, &str)] = &[
    (
        "paper-simulation",
        include_str!("../../scenarios/paper-simulation.toml"),
    ),
    (
        "paper-experiment",
        include_str!("../../scenarios/paper-experiment.toml"),
    ),
    (
        "circle-fast",
        include_str!("../../scenarios/circle-fast.toml"),
    ),
    (
        "figure-eight",
        include_str!("../../scenarios/figure-eight.toml"),
    ),
    (
        "figure-eight-fast",
        include_str!("../../scenarios/figure-eight-fast.toml"),
    ),
    (
        "sharp-turns",
        include_str!("../../scenarios/sharp-turns.toml"),
    ),
    (
        "stop-start",
        include_str!("../../scenarios/stop-start.toml"),
    ),
];

/// The scenario `tracker-app --backend sim` runs when given none.
pub const DEFAULT_SCENARIO: &str = "paper-simulation";

#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PoseConfig {
    pub x_m: f64,
    pub y_m: f64,
    pub heading_rad: f64,
}

impl From<PoseConfig> for Pose {
    fn from(p: PoseConfig) -> Pose {
        Pose::new(p.x_m, p.y_m, p.heading_rad)
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// Radio id, 1..=15.
    pub id: u8,
    pub role: Role,
    /// Where the robot starts in the shared frame. May be left out when the scenario
    /// says `start = "formation"`; filled in when the file is loaded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<PoseConfig>,
    /// This robot's own wheel base, in place of `tracker.wheels.wheel_base_m`
    /// (`tracker-app calibrate wheel-base` measures it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wheel_base_m: Option<f64>,
    /// This robot's own camera table of [pixel centre, alpha rad] points, in place of
    /// `tracker.camera.calibration_table` (`tracker-app calibrate camera` fits it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration_table: Option<Vec<[f64; 2]>>,
}

impl RobotConfig {
    /// The start pose (every loaded configuration has one; see [`StartConfig`]).
    pub fn start_pose(&self) -> Pose {
        self.start.unwrap_or_default().into()
    }

    /// The team's tracker configuration with this robot's own calibration in it.
    pub fn tracker_config(&self, team: &TrackerConfig) -> TrackerConfig {
        let mut config = team.clone();
        if let Some(wheel_base) = self.wheel_base_m {
            config.wheels.wheel_base_m = wheel_base;
        }
        if let Some(table) = &self.calibration_table {
            config.camera.calibration_table = Some(table.clone());
        }
        config
    }
}

/// How the robots' start poses are given: `start = "given"` (the default),
/// `start = "formation"`, or `start = { formation = { offset = {...} } }`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case", try_from = "StartSpec")]
pub enum StartConfig {
    /// Each robot's `start` in the file.
    #[default]
    Given,
    /// In the desired formation behind the target's initial position, facing its
    /// initial motion, then moved by `offset` (in the formation's frame: x forward, y
    /// left, heading added).
    Formation {
        #[serde(default)]
        offset: PoseConfig,
    },
}

/// The forms `start` may be written in.
#[derive(Deserialize)]
#[serde(untagged)]
enum StartSpec {
    Word(String),
    Table { formation: FormationStart },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FormationStart {
    #[serde(default)]
    offset: PoseConfig,
}

impl TryFrom<StartSpec> for StartConfig {
    type Error = String;
    fn try_from(spec: StartSpec) -> Result<Self, String> {
        match spec {
            StartSpec::Word(word) if word == "given" => Ok(StartConfig::Given),
            StartSpec::Word(word) if word == "formation" => Ok(StartConfig::Formation {
                offset: PoseConfig::default(),
            }),
            StartSpec::Word(word) => Err(format!(
                "start = \"{word}\": expected \"given\", \"formation\" or {{ formation = {{ offset = {{ x_m, y_m, heading_rad }} }} }}"
            )),
            StartSpec::Table { formation } => Ok(StartConfig::Formation {
                offset: formation.offset,
            }),
        }
    }
}

/// Longest simulated run accepted: 11.6 days of robot time, a few minutes of wall time.
pub const MAX_DURATION_S: f64 = 1e6;
/// Largest scenario or team file read: far above any real one, so a wrong path (a
/// log, a device) is refused rather than read whole.
pub const MAX_FILE_BYTES: u64 = 1 << 20;
/// Positions the radio frame carries (16-bit, 0.1 mm steps).
pub const RADIO_POSITION_LIMIT_M: f64 = 3.2767;

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    #[serde(default = "default_duration")]
    pub duration_s: f64,
    /// `"formation"` (or `{ formation = { offset = {...} } }`) places the robots in the
    /// desired formation behind the target; default: each robot's `start`.
    #[serde(default, skip_serializing_if = "is_given")]
    pub start: StartConfig,
    #[serde(default = "default_seed")]
    pub seed: u64,
    #[serde(default)]
    pub tracker: TrackerConfig,
    #[serde(default)]
    pub world: WorldConfig,
    pub target: TargetMotion,
    pub robots: Vec<RobotConfig>,
}

/// What robot `index` of a team is told about itself and its teammates: its id, role
/// and start pose, and the others' ids and roles (never their poses).
pub fn team_identity(robots: &[RobotConfig], index: usize) -> RobotIdentity {
    let me = &robots[index];
    RobotIdentity {
        id: me.id,
        role: me.role,
        start: me.start_pose(),
        teammates: robots
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != index)
            .map(|(_, r)| (r.id, r.role))
            .collect(),
    }
}

fn is_given(start: &StartConfig) -> bool {
    *start == StartConfig::Given
}

fn default_duration() -> f64 {
    120.0
}

fn default_seed() -> u64 {
    1
}

#[derive(Debug, Error)]
pub enum ScenarioError {
    #[error("cannot read scenario file {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("scenario {origin}: {source}")]
    Parse {
        origin: String,
        source: toml::de::Error,
    },
    #[error("no built-in scenario named '{0}' (known: {known})", known = known_names())]
    UnknownName(String),
    #[error("scenario {origin}: {reason}")]
    Invalid { origin: String, reason: String },
    #[error("{path} is {bytes} bytes: a scenario or team file is at most {MAX_FILE_BYTES}")]
    TooLarge { path: String, bytes: u64 },
}

/// Reads a configuration file of at most [`MAX_FILE_BYTES`].
pub fn read_config_file(path: &Path) -> Result<String, ScenarioError> {
    use std::io::Read as _;
    let display = path.display().to_string();
    let read_error = |source| ScenarioError::Read {
        path: display.clone(),
        source,
    };
    let file = std::fs::File::open(path).map_err(read_error)?;
    let mut text = String::new();
    file.take(MAX_FILE_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(read_error)?;
    if text.len() as u64 > MAX_FILE_BYTES {
        return Err(ScenarioError::TooLarge {
            path: display,
            bytes: std::fs::metadata(path).map_or(text.len() as u64, |m| m.len()),
        });
    }
    Ok(text)
}

fn known_names() -> String {
    BUILT_IN
        .iter()
        .map(|(name, _)| *name)
        .collect::<Vec<_>>()
        .join(", ")
}

impl Scenario {
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        let mut scenario: Scenario =
            toml::from_str(text).map_err(|source| ScenarioError::Parse {
                origin: origin.to_string(),
                source,
            })?;
        scenario.resolve_starts(origin)?;
        scenario.validate(origin)?;
        Ok(scenario)
    }

    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text = read_config_file(path)?;
        Self::from_toml(&text, &path.display().to_string())
    }

    /// Fills in every robot's start pose; afterwards the scenario says `Given`, so the
    /// configuration it writes back is explicit.
    fn resolve_starts(&mut self, origin: &str) -> Result<(), ScenarioError> {
        let StartConfig::Formation { offset } = self.start else {
            if let Some(robot) = self.robots.iter().find(|r| r.start.is_none()) {
                return Err(ScenarioError::Invalid {
                    origin: origin.to_string(),
                    reason: format!(
                        "robot {} has no start; give it start = {{ x_m, y_m, heading_rad }} or set start = \"formation\"",
                        robot.id
                    ),
                });
            }
            return Ok(());
        };
        let path = TargetPath::new(&self.target).map_err(|e| ScenarioError::Invalid {
            origin: origin.to_string(),
            reason: format!("target: {e}"),
        })?;
        let formation = self.tracker.formation;
        let target = path.position(0.0);
        let velocity = path.velocity(0.0);
        let heading = if velocity.norm() > 1e-9 {
            velocity.y.atan2(velocity.x)
        } else {
            0.0
        };
        let forward = tracker_core::geometry::unit(heading);
        let left = tracker_core::geometry::left_normal(heading);
        let midpoint = target - formation.target_distance_m * forward
            + offset.x_m * forward
            + offset.y_m * left;
        for robot in &mut self.robots {
            let lateral = robot.role.lateral_offset_m(&formation);
            let at =
                tracker_core::planning::FormationConfig::slot_position(midpoint, heading, lateral);
            robot.start = Some(PoseConfig {
                x_m: at.x,
                y_m: at.y,
                heading_rad: tracker_core::geometry::wrap_angle(heading + offset.heading_rad),
            });
        }
        self.start = StartConfig::Given;
        Ok(())
    }

    /// Sets the run's length, within (0, [`MAX_DURATION_S`]], and checks again that
    /// the target stays inside the radio frame's positions for that long.
    pub fn set_duration(&mut self, duration_s: f64) -> Result<(), String> {
        if !(duration_s.is_finite() && duration_s > 0.0 && duration_s <= MAX_DURATION_S) {
            return Err(format!(
                "{duration_s} s: must be positive and at most {MAX_DURATION_S} s"
            ));
        }
        let previous = self.duration_s;
        self.duration_s = duration_s;
        let path = TargetPath::new(&self.target).map_err(|e| format!("target: {e}"))?;
        if let Err(reason) = self.check_radio_range(&path) {
            self.duration_s = previous;
            return Err(format!("{duration_s} s: {reason}"));
        }
        Ok(())
    }

    /// Robots (by id) that cannot see the target at t = 0: the run can still work (a
    /// search is not built yet, so they may never find it), but the user should know.
    pub fn blind_at_start(&self) -> Vec<u8> {
        let Ok(path) = TargetPath::new(&self.target) else {
            return Vec::new();
        };
        let target = path.position(0.0);
        self.robots
            .iter()
            .filter(|r| !self.world.camera.in_view(&r.start_pose(), &target))
            .map(|r| r.id)
            .collect()
    }

    pub fn built_in(name: &str) -> Result<Self, ScenarioError> {
        let (_, text) = BUILT_IN
            .iter()
            .find(|(n, _)| *n == name)
            .ok_or_else(|| ScenarioError::UnknownName(name.to_string()))?;
        Self::from_toml(text, &format!("'{name}' (built in)"))
    }

    /// Every check that can be made before anything moves.
    pub fn validate(&self, origin: &str) -> Result<(), ScenarioError> {
        let invalid = |reason: String| ScenarioError::Invalid {
            origin: origin.to_string(),
            reason,
        };
        if !(self.duration_s.is_finite()
            && self.duration_s > 0.0
            && self.duration_s <= MAX_DURATION_S)
        {
            return Err(invalid(format!(
                "duration_s = {} must be positive and at most {MAX_DURATION_S} s",
                self.duration_s
            )));
        }
        if self.robots.len() < 2 {
            return Err(invalid(format!(
                "robots: {} given, triangulation needs at least 2",
                self.robots.len()
            )));
        }
        for (index, robot) in self.robots.iter().enumerate() {
            let identity = self.identity(index);
            identity.validate().map_err(|e| invalid(e.to_string()))?;
            robot
                .tracker_config(&self.tracker)
                .validate(&identity.offsets_m(&self.tracker.formation))
                .map_err(|e| invalid(format!("robot {}: {e}", robot.id)))?;
        }
        self.world_config_check().map_err(invalid)?;
        let path = TargetPath::new(&self.target).map_err(|e| invalid(format!("target: {e}")))?;
        self.check_radio_range(&path).map_err(invalid)?;
        Ok(())
    }

    /// The radio frame carries positions within +-3.2767 m: the robots start inside it,
    /// and the target keeps far enough inside it over the run that the formation
    /// following it does too.
    fn check_radio_range(&self, path: &TargetPath) -> Result<(), String> {
        let limit = RADIO_POSITION_LIMIT_M;
        for robot in &self.robots {
            let start = robot.start_pose();
            if !(start.heading.is_finite() && start.x().abs() <= limit && start.y().abs() <= limit)
            {
                return Err(format!(
                    "robot {} starts at ({:.3}, {:.3}) m, outside the radio frame's +-{limit} m",
                    robot.id,
                    start.x(),
                    start.y()
                ));
            }
        }
        let formation = self.tracker.formation;
        let reach = formation.target_distance_m.hypot(formation.separation_m) + 0.1;
        // One sample a second (at most 10 000, spread over the run) is enough: the
        // target moves centimetres per second.
        let samples = (self.duration_s.ceil() as u64).clamp(1, 10_000);
        for k in 0..=samples {
            let t = self.duration_s * k as f64 / samples as f64;
            let p = path.position(t);
            if p.x.abs() + reach > limit || p.y.abs() + reach > limit {
                return Err(format!(
                    "the target reaches ({:.3}, {:.3}) m at {t:.1} s: the robots following it would leave the radio frame's +-{limit} m (place the scenario nearer the origin)",
                    p.x, p.y
                ));
            }
        }
        Ok(())
    }

    fn world_config_check(&self) -> Result<(), String> {
        // Building the world runs all of its own checks.
        self.build_world(0).map(|_| ()).map_err(|e| e.to_string())
    }

    /// What robot `index` is told about itself and its teammates.
    pub fn identity(&self, index: usize) -> RobotIdentity {
        team_identity(&self.robots, index)
    }

    /// Robot `index`'s tracker configuration: the team's, with its own calibration.
    pub fn tracker_config(&self, index: usize) -> TrackerConfig {
        self.robots[index].tracker_config(&self.tracker)
    }

    /// The simulated world this scenario describes, its random streams seeded by `seed`.
    pub fn build_world(&self, seed: u64) -> Result<World, WorldError> {
        World::new(self.world.clone(), &self.target, &self.robot_specs(), seed)
    }

    pub fn robot_specs(&self) -> Vec<RobotSpec> {
        self.robots
            .iter()
            .map(|r| RobotSpec {
                radio_id: r.id,
                start: r.start_pose(),
            })
            .collect()
    }

    /// The bearing noise sigma the simulated camera really has, for the bound.
    pub fn true_bearing_sigma(&self) -> f64 {
        match self.world.camera.bearing_noise {
            BearingNoise::None => 0.0,
            BearingNoise::Uniform { half_width_rad } => half_width_rad / 3f64.sqrt(),
            BearingNoise::Gaussian { std_rad } => std_rad,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default scenario with its robots' start lines replaced by `start`.
    fn without_starts(extra: &str) -> String {
        let text: String = BUILT_IN[0]
            .1
            .lines()
            .filter(|line| !line.starts_with("start = "))
            .map(|line| format!("{line}\n"))
            .collect();
        format!("{extra}\n{text}")
    }

    #[test]
    fn start_formation_places_the_robots_in_the_desired_formation() {
        let scenario = Scenario::from_toml(&without_starts("start = { formation = {} }"), "test")
            .expect("valid");
        let word = Scenario::from_toml(&without_starts("start = \"formation\""), "word")
            .expect("the plain word works too");
        assert_eq!(word.robots, scenario.robots);
        let typo = Scenario::from_toml(&without_starts("start = \"formatoin\""), "typo")
            .expect_err("unknown start");
        assert!(typo.to_string().contains("formatoin"), "{typo}");
        // The target starts at (0.4, 0) heading +y: the midpoint is 0.2 m behind it.
        let left = scenario.robots[0].start_pose();
        let right = scenario.robots[1].start_pose();
        assert!(
            (left.x() - 0.355).abs() < 1e-12 && (left.y() + 0.2).abs() < 1e-12,
            "{left:?}"
        );
        assert!((right.x() - 0.445).abs() < 1e-12, "{right:?}");
        assert!((left.heading - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!(
            scenario.blind_at_start().is_empty(),
            "in formation both see it"
        );
        // Written back, the starts are explicit.
        assert_eq!(scenario.start, StartConfig::Given);
        let again = Scenario::from_toml(&toml::to_string(&scenario).expect("toml"), "again")
            .expect("reloads");
        assert_eq!(again.robots, scenario.robots);

        let turned = Scenario::from_toml(
            &without_starts(
                "start = { formation = { offset = { x_m = 0.0, y_m = 0.0, heading_rad = 0.6 } } }",
            ),
            "test",
        )
        .expect("valid");
        assert_eq!(
            turned.blind_at_start(),
            vec![1, 2],
            "turned 34 degrees away"
        );
    }

    #[test]
    fn a_robot_without_a_start_is_named() {
        let error = Scenario::from_toml(&without_starts(""), "test").expect_err("no starts");
        assert!(
            error.to_string().contains("robot 1 has no start"),
            "{error}"
        );
    }

    #[test]
    fn runaway_runs_and_files_are_refused() {
        let mut scenario = Scenario::built_in("paper-simulation").expect("valid");
        assert!(scenario.set_duration(MAX_DURATION_S).is_ok());
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e12] {
            assert!(scenario.set_duration(bad).is_err(), "{bad}");
        }
        let dir = std::env::temp_dir().join(format!("scenario-size-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let big = dir.join("big.toml");
        std::fs::write(&big, vec![b'#'; MAX_FILE_BYTES as usize + 1]).expect("write");
        let error = Scenario::load(&big).expect_err("too large");
        assert!(matches!(error, ScenarioError::TooLarge { .. }), "{error}");
        std::fs::remove_dir_all(&dir).expect("clean up");
    }

    #[test]
    fn a_scenario_beyond_the_radio_frames_positions_is_refused() {
        let far = BUILT_IN[0]
            .1
            .replace("centre = [0.0, 0.0]", "centre = [3.0, 0.0]");
        let error = Scenario::from_toml(&far, "far").expect_err("outside the frame");
        assert!(error.to_string().contains("radio frame"), "{error}");
        // The circle reaches x = centre + 0.4; the formation 0.22 m + 0.1 m beyond it.
        let near = BUILT_IN[0]
            .1
            .replace("centre = [0.0, 0.0]", "centre = [2.5, 0.0]");
        Scenario::from_toml(&near, "near").expect("3.22 m at most: inside");
        let edge = BUILT_IN[0]
            .1
            .replace("centre = [0.0, 0.0]", "centre = [2.6, 0.0]");
        assert!(
            Scenario::from_toml(&edge, "edge").is_err(),
            "3.32 m: outside"
        );
    }

    #[test]
    fn every_built_in_scenario_loads() {
        for (name, _) in BUILT_IN {
            Scenario::built_in(name).expect("built-in scenario is valid");
        }
    }

    #[test]
    fn a_robot_s_own_calibration_overrides_the_team_s() {
        let base = BUILT_IN[0].1;
        let own = base.replacen(
            "[[robots]]\nid = 1",
            "[[robots]]\nid = 1\nwheel_base_m = 0.0545\ncalibration_table = [[0.0, 0.33], [64.0, -0.3]]",
            1,
        );
        assert_ne!(own, base, "the default scenario lists robot 1 first");
        let scenario = Scenario::from_toml(&own, "test").expect("valid");
        let first = scenario.tracker_config(0);
        assert_eq!(first.wheels.wheel_base_m, 0.0545);
        assert_eq!(
            first.camera.calibration_table,
            Some(vec![[0.0, 0.33], [64.0, -0.3]])
        );
        let second = scenario.tracker_config(1);
        assert_eq!(
            second.wheels.wheel_base_m,
            scenario.tracker.wheels.wheel_base_m
        );
        assert_eq!(second.camera.calibration_table, None);
        // A bad table names the robot it belongs to.
        let bad = base.replacen(
            "[[robots]]\nid = 1",
            "[[robots]]\nid = 1\ncalibration_table = [[10.0, 0.1], [5.0, 0.2]]",
            1,
        );
        let err = Scenario::from_toml(&bad, "test").unwrap_err().to_string();
        assert!(
            err.contains("robot 1") && err.contains("calibration"),
            "{err}"
        );
    }

    #[test]
    fn unknown_keys_and_bad_values_are_named() {
        let base = BUILT_IN[0].1;
        let unknown = format!("{base}\nbogus_key = 3\n");
        let err = Scenario::from_toml(&unknown, "test")
            .unwrap_err()
            .to_string();
        assert!(err.contains("bogus_key"), "{err}");
        let negative = base.replace("max_range_m = 0.25", "max_range_m = -0.25");
        assert_ne!(negative, base, "the default scenario sets max_range_m");
        let err = Scenario::from_toml(&negative, "test")
            .unwrap_err()
            .to_string();
        assert!(err.contains("max_range_m"), "{err}");
        let wide = base.replace("separation_m = 0.09", "separation_m = 0.2");
        let err = Scenario::from_toml(&wide, "test").unwrap_err().to_string();
        assert!(err.contains("formation"), "{err}");
        let err = Scenario::built_in("nope").unwrap_err().to_string();
        assert!(err.contains("paper-simulation"), "{err}");
        // A key of another estimator kind is an error, not silently ignored.
        let mixed = base.replace(
            "window_s = 1.0\n\n[tracker.camera]",
            "window_s = 1.0\nmin_baseline_s = 0.5\n\n[tracker.camera]",
        );
        assert_ne!(mixed, base, "the default scenario sets the line fit");
        let err = Scenario::from_toml(&mixed, "test").unwrap_err().to_string();
        assert!(err.contains("min_baseline_s"), "{err}");
    }
}
