//! The file's shape: what a scenario or team file may say, as written. Nothing here is
//! checked; [`crate::Team`] checks it.

use khepera_protocol::camera::CameraRead;
use serde::{Deserialize, Serialize};
use tracker_core::driver::MAX_RADIO_PER_CYCLE;
use tracker_core::geometry::Pose;
use tracker_core::planning::Role;
use tracker_core::tracker::TrackerConfig;

use crate::target::TargetMotion;
use crate::world::WorldConfig;

/// Scenarios shipped in the repository, by name.
pub const BUILT_IN: &[(&str, &str)] = &[
    (
        "paper-simulation",
        include_str!("../../../scenarios/paper-simulation.toml"),
    ),
    (
        "paper-experiment",
        include_str!("../../../scenarios/paper-experiment.toml"),
    ),
    (
        "circle-fast",
        include_str!("../../../scenarios/circle-fast.toml"),
    ),
    (
        "figure-eight",
        include_str!("../../../scenarios/figure-eight.toml"),
    ),
    (
        "figure-eight-fast",
        include_str!("../../../scenarios/figure-eight-fast.toml"),
    ),
    (
        "sharp-turns",
        include_str!("../../../scenarios/sharp-turns.toml"),
    ),
    (
        "stop-start",
        include_str!("../../../scenarios/stop-start.toml"),
    ),
    ("team-2", include_str!("../../../scenarios/team-2.toml")),
    ("team-3", include_str!("../../../scenarios/team-3.toml")),
    ("team-4", include_str!("../../../scenarios/team-4.toml")),
    ("team-6", include_str!("../../../scenarios/team-6.toml")),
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
    /// Simulation only: how far from `start` the robot really stands (x and y in the
    /// shared frame, heading), a placement error its tracker does not know: it
    /// believes `start`. At most [`MAX_PLACEMENT_ERROR_M`] and
    /// [`MAX_PLACEMENT_ERROR_RAD`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub placement_error: Option<PoseConfig>,
}

/// The largest placement error a robot may carry, each of x and y: a person setting
/// robots down is off by centimetres, not by the formation's size.
pub const MAX_PLACEMENT_ERROR_M: f64 = 0.05;
/// ... and of heading (about 17 degrees).
pub const MAX_PLACEMENT_ERROR_RAD: f64 = 0.3;

impl RobotConfig {
    /// The start pose (every loaded configuration has one; see [`StartConfig`]).
    pub fn start_pose(&self) -> Pose {
        self.start.unwrap_or_default().into()
    }

    /// Where the robot really starts: its start with its placement error, if any.
    pub fn true_start_pose(&self) -> Pose {
        let start = self.start_pose();
        match self.placement_error {
            Some(error) => Pose::new(
                start.x() + error.x_m,
                start.y() + error.y_m,
                start.heading + error.heading_rad,
            ),
            None => start,
        }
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

pub use crate::limits::MAX_DURATION_S;
/// Largest scenario or team file read: far above any real one, so a wrong path (a
/// log, a device) is refused rather than read whole.
pub const MAX_FILE_BYTES: u64 = 1 << 20;
/// Positions the radio frame carries (16-bit, 0.1 mm steps).
pub const RADIO_POSITION_LIMIT_M: f64 = 3.2767;

/// A scenario or team file as written: the robots and the trackers' tuning, which
/// every run needs; the world and the target, which the simulator and the emulator
/// need; and the serial link, which real robots need.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TeamFile {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Simulated seconds; a run on real robots lasts `--duration` or until stopped.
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
    /// How the target moves; the simulator and the emulator need it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<TargetMotion>,
    #[serde(default)]
    pub link: LinkSection,
    /// The team radio's key: with one, every frame carries a MAC only the team can
    /// make (module `tracker_core::radio`).
    #[serde(default, skip_serializing_if = "RadioSection::is_empty")]
    pub radio: RadioSection,
    pub robots: Vec<RobotConfig>,
}

/// `[radio]`: the team's key, so that only its robots can send frames it accepts.
#[derive(Debug, Clone, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RadioSection {
    /// A file holding the key (32 hexadecimal digits, `tracker-app team-key` makes
    /// one); a relative path is taken from the team file's directory.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub key_file: Option<std::path::PathBuf>,
    /// The key itself, in the file (for a simulation; on robots prefer `key_file`,
    /// which keeps the secret out of a file that is shared). Never written back: a
    /// run's saved configuration does not carry it.
    #[serde(default, skip_serializing)]
    pub key: Option<String>,
}

impl RadioSection {
    fn is_empty(&self) -> bool {
        self.key_file.is_none()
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

/// The serial link to a real robot (the emulator's robots too).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkSection {
    pub camera_read: CameraRead,
    pub reply_slack_ms: u64,
    /// The least the reply time-out's learnt slack may be.
    pub min_reply_slack_ms: u64,
    pub retries: u32,
    pub drain_quiet_ms: u64,
    /// Zero both encoder counters on connecting (odometry works either way).
    pub reset_counters: bool,
    /// A control loop that has not finished a cycle for this long has its wheels
    /// stopped by a watchdog.
    pub watchdog_s: f64,
    /// How long the link may stay down (a failed transaction, then attempts to bring
    /// it back) before the run ends; meanwhile the wheels are stopped.
    pub outage_budget_s: f64,
    /// Boot banner drain on connecting, in milliseconds.
    pub boot_drain_ms: u64,
    /// After a time-out, how long a robot that stopped answering is waited for before
    /// the command is sent again, in milliseconds.
    pub stall_wait_ms: u64,
    /// K213 acquisition period id to set on connecting (1 = 50 ms, 4 = 250 ms ...
    /// 7 = 5 s; docs/protocol.md), [`DEFAULT_ACQUISITION_PERIOD_ID`] unless given.
    pub acquisition_period_id: Option<u8>,
    /// Radio messages read from the turret per cycle at most, besides any already too
    /// old to use (`tracker.max_frame_age_s`). Each costs a transaction, so a queue
    /// that built up during an outage is drained a few per cycle instead of in one
    /// cycle of seconds. Unless given, [`LinkSection::radio_reads`]: two per teammate.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub radio_reads_per_cycle: Option<usize>,
    /// A wheel command equal to the one the robot confirmed less than this long ago
    /// is not sent again (the firmware keeps a speed until told otherwise, and each
    /// transaction on a faulty line may stall); 0 sends every command.
    pub wheels_refresh_s: f64,
}

/// Radio messages read per cycle unless the team file says, per teammate: one for the
/// frame each cycle brings, one to shrink a queue.
pub const DEFAULT_RADIO_READS_PER_TEAMMATE: usize = 2;
/// ... and at least this many (a pair's).
pub const MIN_DEFAULT_RADIO_READS: usize = 3;

impl LinkSection {
    /// Radio messages read per cycle by a robot with `teammates` teammates.
    pub fn radio_reads(&self, teammates: usize) -> usize {
        self.radio_reads_per_cycle.unwrap_or_else(|| {
            (DEFAULT_RADIO_READS_PER_TEAMMATE * teammates)
                .clamp(MIN_DEFAULT_RADIO_READS, MAX_RADIO_PER_CYCLE)
        })
    }
}

/// The acquisition period id set unless the team file says otherwise: 50 ms by
/// KiKS's table (one source), so that a camera read at a 100 ms control period is a
/// new image rather than the power-on period's (200 ms by the same table).
pub const DEFAULT_ACQUISITION_PERIOD_ID: u8 = 1;

/// How long the link may be down before a run ends, unless the team file says.
pub const DEFAULT_OUTAGE_BUDGET_S: f64 = 3.0;

/// The longest outage budget a team file may set.
pub const MAX_OUTAGE_BUDGET_S: f64 = 60.0;

/// The K213's acquisition period ids (docs/protocol.md).
pub const MAX_ACQUISITION_PERIOD_ID: u8 = 7;

impl Default for LinkSection {
    /// The serial driver's own defaults (`hal_khepera::LinkConfig::default()`; a test
    /// of the runner, which knows both, holds them equal).
    fn default() -> Self {
        Self {
            camera_read: CameraRead::Full,
            reply_slack_ms: 150,
            // Above a USB serial adapter's usual 16 ms latency timer.
            min_reply_slack_ms: 25,
            retries: 3,
            drain_quiet_ms: 30,
            reset_counters: true,
            // Above one command's worst case of retries at 9600 baud (a full image:
            // 4 attempts of about 0.46 s), so an ordinary fault does not trip it.
            watchdog_s: 2.5,
            // A few of the emulator's 1 s stalls in a row, or an unplugged and
            // re-plugged cable.
            outage_budget_s: DEFAULT_OUTAGE_BUDGET_S,
            boot_drain_ms: 500,
            stall_wait_ms: 1200,
            acquisition_period_id: Some(DEFAULT_ACQUISITION_PERIOD_ID),
            radio_reads_per_cycle: None,
            // A wheel command repeated at least this often (`hal_khepera`'s default).
            wheels_refresh_s: 1.0,
        }
    }
}
