//! One file for a team of robots, simulated or real, checked once when it is loaded.
//!
//! A scenario (what the simulator and the emulator run) and a team file (what each
//! real robot's tracker reads) are the same file: the robots and the trackers' tuning,
//! which every run needs; the world and the target, which a simulation needs; and the
//! serial link, which real robots need. [`Team::load`] reads it, places the robots,
//! and checks every value; what it returns is ready to run and is not checked again.
//!
//! This crate is the file's schema and its checks, and nothing that runs: it depends
//! on the tracker's types (tracker-core) and the protocol's camera read modes, never on
//! a HAL. The simulator builds its world from a [`Team`] (`hal_sim::TeamWorld`), the
//! runner the serial driver's configuration (`runner::hardware::khepera_config`). The
//! world's parts are described here ([`world`], [`camera`], [`faults`], [`attack`])
//! and the target's path ([`target`]), which the checks need to know where the target
//! will be; how a world steps, renders and injects faults is `hal-sim`'s.

pub mod attack;
pub mod camera;
mod fault_error;
pub mod faults;
mod file;
mod limits;
pub mod target;
pub mod world;

use std::path::Path;
use std::sync::Arc;

use thiserror::Error;
use tracker_core::geometry::{Pose, left_normal, unit, wrap_angle};
use tracker_core::planning::FormationConfig;
use tracker_core::radio::{FrameAuth, KeyError, TeamKey};
use tracker_core::time::Span;
use tracker_core::tracker::{CheckedConfig, RobotIdentity, RobotTracker, Timing, TrackerConfig};

use crate::camera::BearingNoise;
use crate::target::TargetPath;

pub use file::{
    BUILT_IN, DEFAULT_ACQUISITION_PERIOD_ID, DEFAULT_OUTAGE_BUDGET_S, DEFAULT_SCENARIO,
    LinkSection, MAX_ACQUISITION_PERIOD_ID, MAX_DURATION_S, MAX_FILE_BYTES, MAX_OUTAGE_BUDGET_S,
    MAX_PLACEMENT_ERROR_M, MAX_PLACEMENT_ERROR_RAD, PoseConfig, RADIO_POSITION_LIMIT_M,
    RadioSection, RobotConfig, StartConfig, TeamFile,
};

#[derive(Debug, Error)]
pub enum TeamError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{origin} is not a valid scenario or team file: {source}")]
    Parse {
        origin: String,
        source: toml::de::Error,
    },
    #[error("no built-in scenario named '{0}' (known: {known})", known = known_names())]
    UnknownName(String),
    #[error("{origin}: {reason}")]
    Invalid { origin: String, reason: String },
    #[error("{path} is {bytes} bytes: a scenario or team file is at most {MAX_FILE_BYTES}")]
    TooLarge { path: String, bytes: u64 },
    #[error(
        "{origin} has no [target] section: the simulator and the emulator need one to know how the target moves"
    )]
    NoTarget { origin: String },
    #[error("{origin}: the radio key{from}: {source}")]
    Key {
        origin: String,
        from: String,
        source: KeyError,
    },
    #[error("robot {id} is not among {origin}'s robots ({known})")]
    UnknownRobot {
        id: u8,
        origin: String,
        known: String,
    },
}

fn known_names() -> String {
    BUILT_IN
        .iter()
        .map(|(name, _)| *name)
        .collect::<Vec<_>>()
        .join(", ")
}

/// Reads a configuration file of at most [`MAX_FILE_BYTES`], so that a wrong path (a
/// log, a device) is refused rather than read whole.
pub fn read_config_file(path: &Path) -> Result<String, TeamError> {
    use std::io::Read as _;
    let display = path.display().to_string();
    let read_error = |source| TeamError::Read {
        path: display.clone(),
        source,
    };
    let file = std::fs::File::open(path).map_err(read_error)?;
    let mut text = String::new();
    file.take(MAX_FILE_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(read_error)?;
    if text.len() as u64 > MAX_FILE_BYTES {
        return Err(TeamError::TooLarge {
            path: display,
            bytes: std::fs::metadata(path).map_or(text.len() as u64, |m| m.len()),
        });
    }
    Ok(text)
}

/// A run's length: positive and at most [`MAX_DURATION_S`] (11.6 days of robot time, a
/// few minutes of wall time), as a span. Every duration a user gives passes here.
pub fn check_duration(duration_s: f64) -> Result<Span, String> {
    let span = Span::from_secs_f64(duration_s).ok();
    match span {
        Some(span) if duration_s > 0.0 && duration_s <= MAX_DURATION_S => Ok(span),
        _ => Err(format!(
            "{duration_s:?} s: must be positive and at most {MAX_DURATION_S:?} s"
        )),
    }
}

/// A run shorter than a control period takes no step, and its summary would report
/// a perfect run of nothing: refused, naming the period it needs.
fn check_one_period(duration_s: f64, trackers: &[CheckedConfig]) -> Result<(), String> {
    let longest = trackers
        .iter()
        .map(|t| t.timing().control_period)
        .max()
        .unwrap_or(Span::ZERO);
    if duration_s < longest.as_secs_f64() {
        return Err(format!(
            "{duration_s:?} s: shorter than one control period ({} s), the run would take no step",
            longest.as_secs_f64()
        ));
    }
    Ok(())
}

/// A scenario or team file, loaded and checked: every robot placed, every tracker's
/// configuration checked against its robot, the world's and the link's values in
/// range, and the target's path built.
#[derive(Debug, Clone)]
pub struct Team {
    file: TeamFile,
    origin: String,
    trackers: Vec<CheckedConfig>,
    link_timing: LinkTiming,
    /// `duration_s` as a span.
    duration: Span,
    /// Shared: a random curve's table is a few megabytes and clones of a team (the
    /// Monte Carlo variants) need not copy it.
    target: Option<Arc<TargetPath>>,
    /// How the robots seal and open their frames (the team's key, if it has one).
    auth: FrameAuth,
}

impl std::ops::Deref for Team {
    type Target = TeamFile;
    fn deref(&self) -> &TeamFile {
        &self.file
    }
}

/// A team is written back as its file, every start explicit.
impl serde::Serialize for Team {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        self.file.serialize(serializer)
    }
}

impl Team {
    /// Radio messages each robot reads per cycle ([`LinkSection::radio_reads`] for
    /// this team's size), in the simulator and on hardware alike.
    pub fn radio_reads_per_cycle(&self) -> usize {
        self.link.radio_reads(self.robots.len().saturating_sub(1))
    }

    pub fn load(path: &Path) -> Result<Self, TeamError> {
        let text = read_config_file(path)?;
        let origin = path.display().to_string();
        let file: TeamFile = toml::from_str(&text).map_err(|source| TeamError::Parse {
            origin: origin.clone(),
            source,
        })?;
        Self::new_in(file, &origin, path.parent())
    }

    pub fn built_in(name: &str) -> Result<Self, TeamError> {
        let (_, text) = BUILT_IN
            .iter()
            .find(|(n, _)| *n == name)
            .ok_or_else(|| TeamError::UnknownName(name.to_string()))?;
        Self::from_toml(text, &format!("built-in scenario '{name}'"))
    }

    /// `origin` names the text in errors (a path, or what it is).
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, TeamError> {
        let file: TeamFile = toml::from_str(text).map_err(|source| TeamError::Parse {
            origin: origin.to_string(),
            source,
        })?;
        Self::new(file, origin)
    }

    /// Places the robots and checks everything that can be checked before anything
    /// moves. A relative `radio.key_file` is taken from the current directory.
    pub fn new(file: TeamFile, origin: &str) -> Result<Self, TeamError> {
        Self::new_in(file, origin, None)
    }

    /// [`Team::new`], a relative `radio.key_file` taken from `directory`.
    fn new_in(
        mut file: TeamFile,
        origin: &str,
        directory: Option<&Path>,
    ) -> Result<Self, TeamError> {
        let invalid = |reason: String| TeamError::Invalid {
            origin: origin.to_string(),
            reason,
        };
        check_name(&file.name).map_err(invalid)?;
        let duration =
            check_duration(file.duration_s).map_err(|e| invalid(format!("duration_s = {e}")))?;
        let target = file
            .target
            .as_ref()
            .map(|motion| TargetPath::new(motion).map(Arc::new))
            .transpose()
            .map_err(|e| invalid(format!("target: {e}")))?;
        resolve_starts(&mut file, target.as_deref()).map_err(invalid)?;
        if !(2..=MAX_TEAM_SIZE).contains(&file.robots.len()) {
            return Err(invalid(format!(
                "robots: {} given; triangulation needs at least 2, and a team has at most {MAX_TEAM_SIZE}",
                file.robots.len()
            )));
        }
        let trackers = (0..file.robots.len())
            .map(|index| {
                let robot = &file.robots[index];
                robot
                    .tracker_config(&file.tracker)
                    .check(team_identity(&file.robots, index))
                    .map_err(|e| invalid(format!("robot {}: {e}", robot.id)))
            })
            .collect::<Result<Vec<_>, _>>()?;
        check_one_period(file.duration_s, &trackers)
            .map_err(|e| invalid(format!("duration_s = {e}")))?;
        let radio_ids: Vec<u8> = file.robots.iter().map(|r| r.id).collect();
        file.world
            .validate(&radio_ids)
            .map_err(|e| invalid(e.to_string()))?;
        let link_timing =
            check_link(&file.link, &file.tracker, file.robots.len()).map_err(invalid)?;
        check_radio_range(&file, target.as_deref()).map_err(invalid)?;
        let auth = read_key(&file, origin, directory)?;
        Ok(Self {
            file,
            origin: origin.to_string(),
            trackers,
            link_timing,
            duration,
            target,
            auth,
        })
    }

    /// Seals the team's frames with `key` (a command line's `--radio-key-file`), in
    /// place of any the file gives.
    pub fn set_radio_key(&mut self, key: TeamKey) {
        self.auth = FrameAuth::Keyed {
            key,
            team: self.file.name.clone(),
        };
    }

    /// How the team's frames are sealed: with its key, or unauthenticated.
    pub fn frame_auth(&self) -> &FrameAuth {
        &self.auth
    }

    /// What the file is called in errors: its path, or what it is.
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// The file as loaded, with every robot's start filled in.
    pub fn file(&self) -> &TeamFile {
        &self.file
    }

    pub fn set_seed(&mut self, seed: u64) {
        self.file.seed = seed;
    }

    /// Sets the run's length, within (0, [`MAX_DURATION_S`]], and checks again that
    /// the target stays inside the radio frame's positions for that long.
    pub fn set_duration(&mut self, duration_s: f64) -> Result<(), String> {
        let duration = check_duration(duration_s)?;
        check_one_period(duration_s, &self.trackers)?;
        let previous = self.file.duration_s;
        self.file.duration_s = duration_s;
        if let Err(reason) = check_radio_range(&self.file, self.target.as_deref()) {
            self.file.duration_s = previous;
            return Err(format!("{duration_s} s: {reason}"));
        }
        self.duration = duration;
        Ok(())
    }

    /// Robot `robot_id`'s index in the file.
    pub fn index_of(&self, robot_id: u8) -> Result<usize, TeamError> {
        self.robots
            .iter()
            .position(|r| r.id == robot_id)
            .ok_or_else(|| TeamError::UnknownRobot {
                id: robot_id,
                origin: self.origin.clone(),
                known: self
                    .robots
                    .iter()
                    .map(|r| r.id.to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// What robot `index` is told about itself and its teammates.
    pub fn identity(&self, index: usize) -> &RobotIdentity {
        self.trackers[index].identity()
    }

    /// Robot `index`'s tracker configuration: the team's, with its own calibration.
    /// Robot `index`'s tracker's times as spans (its control and event periods, ...).
    pub fn timing(&self, index: usize) -> Timing {
        self.trackers[index].timing()
    }

    /// The link section's times as spans.
    pub fn link_timing(&self) -> LinkTiming {
        self.link_timing
    }

    /// The run's duration as a span.
    pub fn duration(&self) -> Span {
        self.duration
    }

    pub fn tracker_config(&self, index: usize) -> &TrackerConfig {
        self.trackers[index].config()
    }

    /// A fresh tracker for robot `index`.
    pub fn tracker(&self, index: usize) -> RobotTracker {
        let mut tracker = RobotTracker::new(self.trackers[index].clone());
        tracker.set_frame_auth(self.auth.clone());
        tracker
    }

    /// The target's path; the simulator and the emulator need one.
    pub fn target_path(&self) -> Result<&TargetPath, TeamError> {
        self.target.as_deref().ok_or_else(|| TeamError::NoTarget {
            origin: self.origin.clone(),
        })
    }

    /// Robots (by id) that cannot see the target at t = 0: the run can still work (a
    /// search is not built yet, so they may never find it), but the user should know.
    pub fn blind_at_start(&self) -> Vec<u8> {
        let Some(path) = &self.target else {
            return Vec::new();
        };
        let target = path.position(0.0);
        self.robots
            .iter()
            .filter(|r| !self.world.camera.in_view(&r.start_pose(), &target))
            .map(|r| r.id)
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

/// Reads a key file of at most this many bytes (a key is 32 digits and a newline).
const MAX_KEY_FILE_BYTES: u64 = 256;

/// A radio key read from a key file (not the team file). A key file that its
/// group or others may read is refused: whoever reads the key can forge the team's
/// frames (`tracker-app team-key` writes it owner-only).
pub fn read_key_file(path: &Path) -> Result<TeamKey, String> {
    use std::io::Read as _;
    let cannot =
        |e: std::io::Error| format!("cannot read the radio key file {}: {e}", path.display());
    let file = std::fs::File::open(path).map_err(cannot)?;
    check_key_file_mode(path, &file.metadata().map_err(cannot)?)?;
    let mut text = String::new();
    file.take(MAX_KEY_FILE_BYTES)
        .read_to_string(&mut text)
        .map_err(cannot)?;
    TeamKey::from_hex(&text).map_err(|e| format!("{}: {e}", path.display()))
}

/// Refuses a key file whose mode lets its group or others read or write it.
#[cfg(unix)]
fn check_key_file_mode(path: &Path, metadata: &std::fs::Metadata) -> Result<(), String> {
    use std::os::unix::fs::PermissionsExt as _;
    let mode = metadata.permissions().mode() & 0o777;
    if mode & 0o077 == 0 {
        return Ok(());
    }
    Err(format!(
        "the radio key file {path} has mode {mode:03o}: its group or others can read or change it, and whoever reads the key can forge the team's frames; make it the owner's only with `chmod 600 {path}`",
        path = path.display()
    ))
}

#[cfg(not(unix))]
fn check_key_file_mode(_: &Path, _: &std::fs::Metadata) -> Result<(), String> {
    Ok(())
}

/// The team's frame authentication, from `[radio]`: `key` or `key_file`, not both.
fn read_key(
    file: &TeamFile,
    origin: &str,
    directory: Option<&Path>,
) -> Result<FrameAuth, TeamError> {
    let radio = &file.radio;
    let invalid = |reason: String| TeamError::Invalid {
        origin: origin.to_string(),
        reason,
    };
    let key = match (&radio.key, &radio.key_file) {
        (Some(_), Some(_)) => {
            return Err(invalid("radio: give key or key_file, not both".to_string()));
        }
        (Some(hex), None) => TeamKey::from_hex(hex).map_err(|source| TeamError::Key {
            origin: origin.to_string(),
            from: String::new(),
            source,
        })?,
        (None, Some(path)) => {
            let path = match directory {
                Some(dir) if path.is_relative() => dir.join(path),
                _ => path.clone(),
            };
            read_key_file(&path).map_err(|reason| invalid(format!("radio.key_file: {reason}")))?
        }
        (None, None) => return Ok(FrameAuth::Unauthenticated),
    };
    Ok(FrameAuth::Keyed {
        key,
        team: file.name.clone(),
    })
}

/// What robot `index` of a team is told about itself and its teammates: its id, role
/// and start pose, and the others' ids and roles (never their poses).
fn team_identity(robots: &[RobotConfig], index: usize) -> RobotIdentity {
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

/// The largest team a file may describe: every robot's frame goes to every teammate,
/// so the radio's share of a cycle grows with the team.
pub const MAX_TEAM_SIZE: usize = 8;

/// Fills in every robot's start pose; afterwards the file says `Given`, so the
/// configuration a run writes back is explicit.
fn resolve_starts(file: &mut TeamFile, target: Option<&TargetPath>) -> Result<(), String> {
    let StartConfig::Formation { offset } = file.start else {
        return match file.robots.iter().find(|r| r.start.is_none()) {
            Some(robot) => Err(format!(
                "robot {} has no start; give it start = {{ x_m, y_m, heading_rad }} where it stands, or set start = \"formation\" with a [target]",
                robot.id
            )),
            None => Ok(()),
        };
    };
    let Some(path) = target else {
        return Err("start = \"formation\" places the robots behind the target, but there is no [target] section".into());
    };
    let formation = file.tracker.formation;
    let target = path.position(0.0);
    let velocity = path.velocity(0.0);
    let heading = if velocity.norm() > 1e-9 {
        velocity.y.atan2(velocity.x)
    } else {
        0.0
    };
    let forward = unit(heading);
    let left = left_normal(heading);
    let midpoint =
        target - formation.target_distance_m * forward + offset.x_m * forward + offset.y_m * left;
    for robot in &mut file.robots {
        let at = FormationConfig::slot_position(midpoint, heading, robot.role.slot(&formation));
        robot.start = Some(PoseConfig {
            x_m: at.x,
            y_m: at.y,
            heading_rad: wrap_angle(heading + offset.heading_rad),
        });
    }
    file.start = StartConfig::Given;
    Ok(())
}

use tracker_core::driver::MAX_RADIO_PER_CYCLE;

/// The link section's times as spans, checked at load.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LinkTiming {
    /// `link.watchdog_s`: how long a quiet control loop may be before the supervisor
    /// stops the wheels.
    pub watchdog: Span,
    /// `link.outage_budget_s`: how long the link may be down before the run fails.
    pub outage_budget: Span,
    /// `link.wheels_refresh_s`: how long an unchanged wheel command may go unsent.
    pub wheels_refresh: Span,
}

/// The ceilings of the link's waits (ms) and retries: far above what any line needs
/// (the defaults are 150, 30, 500, 1200 ms and 3), low enough that a run still ends
/// within seconds of its duration or a Ctrl-C.
pub const MAX_REPLY_SLACK_MS: u64 = 5_000;
pub const MAX_DRAIN_QUIET_MS: u64 = 1_000;
pub const MAX_BOOT_DRAIN_MS: u64 = 5_000;
pub const MAX_STALL_WAIT_MS: u64 = 10_000;
pub const MAX_RETRIES: u32 = 10;

/// Checks the link section and returns its times as spans.
fn check_link(
    link: &LinkSection,
    tracker: &TrackerConfig,
    robots: usize,
) -> Result<LinkTiming, String> {
    let watchdog = link.watchdog_s;
    if !(watchdog.is_finite() && watchdog > tracker.control_period_s && watchdog <= 60.0) {
        return Err(format!(
            "link.watchdog_s = {watchdog:?}: must be longer than tracker.control_period_s ({} s) and at most 60 s",
            tracker.control_period_s
        ));
    }
    let budget = link.outage_budget_s;
    if !(budget.is_finite() && (0.0..=MAX_OUTAGE_BUDGET_S).contains(&budget)) {
        return Err(format!(
            "link.outage_budget_s = {budget:?}: must be between 0 and {MAX_OUTAGE_BUDGET_S} s"
        ));
    }
    let refresh = link.wheels_refresh_s;
    if !(refresh.is_finite() && refresh >= 0.0 && refresh < watchdog) {
        return Err(format!(
            "link.wheels_refresh_s = {refresh:?}: must be at least 0 (0 sends every wheel command) and shorter than link.watchdog_s ({watchdog} s), whose stop the control loop would not see"
        ));
    }
    if let Some(reads) = link.radio_reads_per_cycle {
        if !(1..=MAX_RADIO_PER_CYCLE).contains(&reads) {
            return Err(format!(
                "link.radio_reads_per_cycle = {reads}: must be between 1 and {MAX_RADIO_PER_CYCLE}"
            ));
        }
        let teammates = robots.saturating_sub(1);
        if reads < teammates {
            return Err(format!(
                "link.radio_reads_per_cycle = {reads} reads fewer frames a cycle than the {teammates} teammates send: the turret's queue would grow for as long as the run lasts and every frame read would be stale; remove the key (two reads per teammate) or set at least {teammates}"
            ));
        }
    }
    // Every wait and count of the link has a ceiling, so that no setting makes a run
    // that ignores its duration and Ctrl-C, nor wraps a count.
    for (key, value, most) in [
        ("reply_slack_ms", link.reply_slack_ms, MAX_REPLY_SLACK_MS),
        (
            "min_reply_slack_ms",
            link.min_reply_slack_ms,
            MAX_REPLY_SLACK_MS,
        ),
        ("drain_quiet_ms", link.drain_quiet_ms, MAX_DRAIN_QUIET_MS),
        ("boot_drain_ms", link.boot_drain_ms, MAX_BOOT_DRAIN_MS),
        ("stall_wait_ms", link.stall_wait_ms, MAX_STALL_WAIT_MS),
        ("retries", u64::from(link.retries), u64::from(MAX_RETRIES)),
    ] {
        if value > most {
            return Err(format!("link.{key} = {value}: must be at most {most}"));
        }
    }
    if let Some(id) = link.acquisition_period_id
        && id > MAX_ACQUISITION_PERIOD_ID
    {
        return Err(format!(
            "link.acquisition_period_id = {id}: the K213 has ids 0 to {MAX_ACQUISITION_PERIOD_ID}"
        ));
    }
    // In range by the checks above, so each fits a span; said by name if not.
    let span = |key: &str, seconds: f64| {
        Span::from_secs_f64(seconds).map_err(|e| format!("link.{key} = {e}"))
    };
    Ok(LinkTiming {
        watchdog: span("watchdog_s", watchdog)?,
        outage_budget: span("outage_budget_s", budget)?,
        wheels_refresh: span("wheels_refresh_s", refresh)?,
    })
}

/// A team's name is printed in summaries and logs and names its default output
/// directory and journals: no control characters (a newline would forge a log line).
fn check_name(name: &str) -> Result<(), String> {
    if name.trim().is_empty() {
        return Err(format!("name = {name:?}: must not be empty"));
    }
    match name.chars().find(|c| c.is_control()) {
        Some(c) => Err(format!(
            "name = {name:?}: holds the control character {c:?}; give a name of one line of text"
        )),
        None => Ok(()),
    }
}

/// Whether a robot may start at `pose`: a finite pose inside the radio frame's
/// +-[`RADIO_POSITION_LIMIT_M`] (its frames could not carry it beyond). The check of
/// every configured start, and of a pose a restarted loop would resume from its
/// journal. The reason reads after "starts" ("at (x, y) m, outside ...").
pub fn check_start_pose(pose: &Pose) -> Result<(), String> {
    let limit = RADIO_POSITION_LIMIT_M;
    // A NaN heading is not a place: said as what it is, not as a position.
    if !pose.heading.is_finite() {
        return Err(format!(
            "with heading_rad = {}: must be a finite number",
            pose.heading
        ));
    }
    if !(pose.x().is_finite() && pose.y().is_finite()) {
        return Err(format!(
            "at ({}, {}) m: x_m and y_m must be finite numbers",
            pose.x(),
            pose.y()
        ));
    }
    if !(pose.x().abs() <= limit && pose.y().abs() <= limit) {
        return Err(format!(
            "at ({:.3}, {:.3}) m, outside the radio frame's +-{limit} m",
            pose.x(),
            pose.y()
        ));
    }
    Ok(())
}

/// A placement error within its bounds (finite, at most
/// [`file::MAX_PLACEMENT_ERROR_M`] each way and [`file::MAX_PLACEMENT_ERROR_RAD`]).
fn check_placement_error(robot: &file::RobotConfig) -> Result<(), String> {
    let Some(error) = robot.placement_error else {
        return Ok(());
    };
    let (m, rad) = (file::MAX_PLACEMENT_ERROR_M, file::MAX_PLACEMENT_ERROR_RAD);
    let within = |v: f64, limit: f64| v.is_finite() && v.abs() <= limit;
    if within(error.x_m, m) && within(error.y_m, m) && within(error.heading_rad, rad) {
        Ok(())
    } else {
        Err(format!(
            "robot {}: placement_error ({}, {}, {}) must be finite, x_m and y_m within +-{m} m and heading_rad within +-{rad} rad",
            robot.id, error.x_m, error.y_m, error.heading_rad
        ))
    }
}

/// The radio frame carries positions within +-3.2767 m: the robots start inside it,
/// and the target keeps far enough inside it over the run that the formation
/// following it does too.
fn check_radio_range(file: &TeamFile, path: Option<&TargetPath>) -> Result<(), String> {
    let limit = RADIO_POSITION_LIMIT_M;
    for robot in &file.robots {
        check_start_pose(&robot.start_pose())
            .map_err(|why| format!("robot {} starts {why}", robot.id))?;
        check_placement_error(robot)?;
    }
    let Some(path) = path else {
        return Ok(());
    };
    let formation = file.tracker.formation;
    // The farthest robot's slot from the target, and a margin for how far it strays.
    let reach = file
        .robots
        .iter()
        .map(|robot| formation.desired_range(robot.role.slot(&formation)))
        .fold(0.0, f64::max)
        + 0.1;
    // One sample a second (at most 10 000, spread over the run) is enough: the
    // target moves centimetres per second.
    let duration_s = file.duration_s;
    let samples = (duration_s.ceil() as u64).clamp(1, 10_000);
    for k in 0..=samples {
        let t = duration_s * k as f64 / samples as f64;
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

#[cfg(test)]
mod tests;
