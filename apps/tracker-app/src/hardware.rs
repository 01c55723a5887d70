//! `--backend khepera`: one process per robot, tethered to it by serial cable, running
//! the same tracker as in simulation on the wall clock.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use hal_khepera::{
    CameraRead, KheperaConfig, KheperaError, KheperaRobot, LinkConfig, SerialTransport, Transport,
};
use hal_sim::scenario::{RobotConfig, ScenarioError, team_identity};
use serde::{Deserialize, Serialize};
use thiserror::Error;
use tracker_core::robot::Wheels;
use tracker_core::time::Span;
use tracker_core::tracker::{ConfigError, RobotIdentity, RobotTracker, TrackerConfig};

use crate::clock::WallClock;
use crate::record::{CameraView, Entry, FORMAT_VERSION, Header, RecordError, Sink, Source};
use crate::robot_loop::{LoopError, PacedRun, Pacing, RobotLoop, run_paced};

/// The serial link section of a robot configuration file.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkSection {
    pub camera_read: CameraRead,
    pub reply_slack_ms: u64,
    pub retries: u32,
    pub drain_quiet_ms: u64,
    /// Zero both encoder counters on connecting (odometry works either way).
    pub reset_counters: bool,
    /// A control loop that has not finished a cycle for this long has its wheels
    /// stopped by a watchdog on a second handle of the port.
    pub watchdog_s: f64,
    /// Boot banner drain on connecting, in milliseconds.
    pub boot_drain_ms: u64,
    /// K213 acquisition period id to set on connecting (1 = 50 ms, 4 = 250 ms ...
    /// 7 = 5 s; docs/protocol.md), [`DEFAULT_ACQUISITION_PERIOD_ID`] unless given.
    pub acquisition_period_id: Option<u8>,
}

/// The acquisition period id set unless the team file says otherwise: 50 ms by
/// KiKS's table (one source), so that a camera read at a 100 ms control period is a
/// new image rather than the power-on period's (200 ms by the same table).
pub const DEFAULT_ACQUISITION_PERIOD_ID: u8 = 1;

impl Default for LinkSection {
    fn default() -> Self {
        let link = LinkConfig::default();
        Self {
            camera_read: CameraRead::Full,
            reply_slack_ms: link.reply_slack_ms,
            retries: link.retries,
            drain_quiet_ms: link.drain_quiet_ms,
            reset_counters: true,
            // Above one command's worst case of retries at 9600 baud (a full image:
            // 4 attempts of about 0.46 s), so an ordinary fault does not trip it.
            watchdog_s: 2.5,
            boot_drain_ms: link.boot_drain_ms,
            acquisition_period_id: Some(DEFAULT_ACQUISITION_PERIOD_ID),
        }
    }
}

/// A team's configuration for real robots: every robot's id, role and start pose in
/// the shared frame, the tracker's tuning, and the link.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct HardwareConfig {
    pub name: String,
    #[serde(default)]
    pub description: String,
    #[serde(default)]
    pub tracker: tracker_core::tracker::TrackerConfig,
    #[serde(default)]
    pub link: LinkSection,
    pub robots: Vec<RobotConfig>,
}

#[derive(Debug, Error)]
pub enum HardwareError {
    #[error("robot configuration {path}: {source}")]
    Parse {
        path: String,
        source: toml::de::Error,
    },
    #[error(
        "{path}: robot {id} has no start; give start = {{ x_m, y_m, heading_rad }} where it stands"
    )]
    NoStart { path: String, id: u8 },
    #[error("--robot-id {0} is not among the configuration's robots ({1})")]
    UnknownRobot(u8, String),
    #[error("robot configuration: {0}")]
    Invalid(#[from] ConfigError),
    #[error("robot configuration: {0}")]
    Scenario(#[from] ScenarioError),
    #[error("cannot open {port}: {source}")]
    Open {
        port: String,
        source: serialport::Error,
    },
    #[error("robot {id}: {source}")]
    Robot { id: u8, source: KheperaError },
    #[error("link.watchdog_s = {0}: must be longer than tracker.control_period_s")]
    Watchdog(f64),
    #[error(transparent)]
    Loop(#[from] LoopError),
    #[error("recording the run: {0}")]
    Record(#[from] RecordError),
}

impl HardwareError {
    /// Whether the user gave something wrong (exit 2) rather than the run failing.
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            HardwareError::Parse { .. }
                | HardwareError::NoStart { .. }
                | HardwareError::UnknownRobot(..)
                | HardwareError::Watchdog(_)
                | HardwareError::Invalid(_)
                | HardwareError::Scenario(_)
        )
    }
}

impl HardwareConfig {
    pub fn load(path: &Path) -> Result<Self, HardwareError> {
        let display = path.display().to_string();
        let text = hal_sim::scenario::read_config_file(path)?;
        let config: HardwareConfig =
            toml::from_str(&text).map_err(|source| HardwareError::Parse {
                path: display.clone(),
                source,
            })?;
        // A team on real robots starts where the user put it: every start is given.
        if let Some(robot) = config.robots.iter().find(|r| r.start.is_none()) {
            return Err(HardwareError::NoStart {
                path: display,
                id: robot.id,
            });
        }
        Ok(config)
    }

    /// This robot's identity and its teammates', checked.
    pub fn identity(&self, robot_id: u8) -> Result<RobotIdentity, HardwareError> {
        let index = self.index_of(robot_id)?;
        let identity = team_identity(&self.robots, index);
        identity.validate()?;
        self.robots[index]
            .tracker_config(&self.tracker)
            .validate(&identity.offsets_m(&self.tracker.formation))?;
        let watchdog = self.link.watchdog_s;
        if !(watchdog.is_finite() && watchdog > self.tracker.control_period_s) {
            return Err(HardwareError::Watchdog(watchdog));
        }
        Ok(identity)
    }

    /// This robot's tracker configuration: the team's, with its own calibration.
    pub fn tracker_config(&self, robot_id: u8) -> Result<TrackerConfig, HardwareError> {
        let index = self.index_of(robot_id)?;
        Ok(self.robots[index].tracker_config(&self.tracker))
    }

    fn index_of(&self, robot_id: u8) -> Result<usize, HardwareError> {
        self.robots
            .iter()
            .position(|r| r.id == robot_id)
            .ok_or_else(|| {
                let ids: Vec<String> = self.robots.iter().map(|r| r.id.to_string()).collect();
                HardwareError::UnknownRobot(robot_id, ids.join(", "))
            })
    }

    pub fn khepera_config(&self, baud: u32, identity: &RobotIdentity) -> KheperaConfig {
        KheperaConfig {
            link: LinkConfig {
                baud,
                reply_slack_ms: self.link.reply_slack_ms,
                retries: self.link.retries,
                drain_quiet_ms: self.link.drain_quiet_ms,
                boot_drain_ms: self.link.boot_drain_ms,
            },
            camera_read: self.link.camera_read,
            radio_destinations: identity.teammates.iter().map(|(id, _)| *id).collect(),
            acquisition_period_id: self.link.acquisition_period_id,
        }
    }
}

/// The evaluation's expectations for a hardware run (no ground truth: only what the
/// robot itself measured is summarised).
pub fn expectation(config: &HardwareConfig) -> crate::metrics::Expectation {
    let formation = config.tracker.formation;
    crate::metrics::Expectation {
        formation,
        desired_bearings: config
            .robots
            .iter()
            .map(|r| formation.desired_bearing(r.role.lateral_offset_m(&formation)))
            .collect(),
        lateral_offsets: config
            .robots
            .iter()
            .map(|r| r.role.lateral_offset_m(&formation))
            .collect(),
        event_period: Span::from_secs_f64(config.tracker.event_period_s).unwrap_or(Span::ZERO),
        bearing_sigma_rad: config.tracker.bearing_sigma_rad,
        lens_offset_m: config.tracker.camera.mount_offset_m,
    }
}

/// What a hardware run needs besides the configuration.
pub struct HardwareRun<'a> {
    pub config: &'a HardwareConfig,
    pub robot_id: u8,
    pub port: &'a str,
    pub baud: u32,
    /// Stop after this many seconds; None runs until `stop` is set.
    pub duration_s: Option<f64>,
    pub stop: Arc<AtomicBool>,
}

/// The record's first entry for robot `robot_id`'s run.
pub fn header(config: &HardwareConfig, robot_id: u8, port: &str) -> Header {
    Header {
        format: FORMAT_VERSION,
        scenario: config.name.clone(),
        source: Source::Hardware {
            robot_id,
            port: port.to_string(),
        },
        robot_ids: vec![robot_id],
        control_period: Span::from_secs_f64(config.tracker.control_period_s).unwrap_or(Span::ZERO),
        expectation: expectation(config),
        camera: CameraView {
            field_of_view_rad: config.tracker.camera.field_of_view_rad,
            max_range_m: config.tracker.camera.max_range_m,
            mount_offset_m: config.tracker.camera.mount_offset_m,
        },
    }
}

/// Opens the port, connects, and runs the control loop until the duration passes or
/// `stop` is set, streaming the record into `sink` (flushed every cycle, so a failed
/// or killed run keeps what it recorded). The wheels are stopped on every way out.
pub fn run_hardware(
    run: &HardwareRun<'_>,
    sink: &mut impl Sink,
) -> Result<PacedRun, HardwareError> {
    let identity = run.config.identity(run.robot_id)?;
    let transport =
        SerialTransport::open(run.port, run.baud).map_err(|source| HardwareError::Open {
            port: run.port.to_string(),
            source,
        })?;
    let id = identity.id;
    let robot_error = |source| HardwareError::Robot { id, source };
    let watchdog_port = transport
        .try_clone()
        .map_err(|source| HardwareError::Open {
            port: run.port.to_string(),
            source,
        })?;
    let mut robot =
        KheperaRobot::connect(transport, run.config.khepera_config(run.baud, &identity))
            .map_err(robot_error)?;
    if run.config.link.reset_counters {
        robot.set_counters(0, 0).map_err(robot_error)?;
    }
    let tracker = RobotTracker::new(run.config.tracker_config(run.robot_id)?, identity)?;
    sink.record(&Entry::Header(header(run.config, run.robot_id, run.port)))?;
    let watchdog = Watchdog::start(watchdog_port, run.config.link.watchdog_s);
    let period = tracker.timing().control_period;
    let pacing = Pacing {
        period,
        cycles: run
            .duration_s
            .map(|d| ((d / period.as_secs_f64()).round() as u64).max(1)),
    };
    let mut clock = WallClock::new(run.stop.clone());
    let result = run_paced(
        &mut RobotLoop::new(tracker),
        &mut robot,
        &mut clock,
        pacing,
        sink,
        || watchdog.feed(),
    );
    let trips = watchdog.stop();
    if trips > 0 {
        tracing::warn!(
            trips,
            "the watchdog stopped the wheels of a stalled control loop"
        );
    }
    // Stop first, report after; dropping the robot tries once more.
    if let Err(error) = robot.stop() {
        tracing::warn!(%error, "could not stop the wheels");
    }
    let stats = robot.link_stats();
    tracing::info!(
        transactions = stats.transactions,
        retries = stats.retries,
        stale_lines = stats.stale_lines,
        bytes_sent = stats.bytes_sent,
        bytes_received = stats.bytes_received,
        radio_messages_lost = robot.radio_messages_lost(),
        radio_sends_failed = robot.radio_sends_failed(),
        robot_resets = robot.resets(),
        "link statistics"
    );
    Ok(result?)
}

/// Stops the wheels when the control loop goes quiet: the driver never blocks forever,
/// but at 9600 baud its time-outs and retries can take seconds, and a robot must not
/// drive blind on its last command for that long.
struct Watchdog {
    fed: Arc<std::sync::Mutex<std::time::Instant>>,
    done: Arc<AtomicBool>,
    trips: Arc<std::sync::atomic::AtomicU64>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Watchdog {
    fn start(mut port: impl Transport + 'static, limit_s: f64) -> Self {
        let fed = Arc::new(std::sync::Mutex::new(std::time::Instant::now()));
        let done = Arc::new(AtomicBool::new(false));
        let trips = Arc::new(std::sync::atomic::AtomicU64::new(0));
        let (fed_w, done_w, trips_w) = (fed.clone(), done.clone(), trips.clone());
        let limit = Duration::from_secs_f64(limit_s);
        let thread = std::thread::Builder::new()
            .name("watchdog".into())
            .spawn(move || {
                let stop = khepera_protocol::Command::SetSpeed { left: 0, right: 0 }.encode();
                let mut tripped = false;
                while !done_w.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(20));
                    let quiet = fed_w.lock().map_or(Duration::ZERO, |t| t.elapsed());
                    if quiet > limit && !tripped {
                        // The robot's "d" reply reaches the loop as a stale line, which
                        // the link skips.
                        tracing::warn!(
                            quiet_s = quiet.as_secs_f64(),
                            "control loop stalled: stopping the wheels"
                        );
                        if let Err(error) = port.write_all(&stop) {
                            tracing::error!(%error, "watchdog could not stop the wheels");
                        }
                        trips_w.fetch_add(1, Ordering::Relaxed);
                        tripped = true;
                    } else if quiet <= limit {
                        tripped = false;
                    }
                }
            })
            .ok();
        Self {
            fed,
            done,
            trips,
            thread,
        }
    }

    fn feed(&self) {
        if let Ok(mut t) = self.fed.lock() {
            *t = std::time::Instant::now();
        }
    }

    /// Ends the watchdog and says how often it stopped the wheels.
    fn stop(mut self) -> u64 {
        self.done.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
        self.trips.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    /// A port that records what is written to it.
    #[derive(Clone, Default)]
    struct Recorder(Arc<Mutex<Vec<u8>>>);

    impl Transport for Recorder {
        fn write_all(&mut self, bytes: &[u8]) -> std::io::Result<()> {
            self.0
                .lock()
                .map_err(|_| std::io::Error::other("poisoned"))?
                .extend_from_slice(bytes);
            Ok(())
        }
        fn read_timeout(&mut self, _: &mut [u8], _: Duration) -> std::io::Result<usize> {
            Ok(0)
        }
        fn discard_input(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn watchdog_stops_the_wheels_once_when_the_loop_goes_quiet() {
        let port = Recorder::default();
        let watchdog = Watchdog::start(port.clone(), 0.15);
        // Fed regularly: quiet.
        for _ in 0..10 {
            std::thread::sleep(Duration::from_millis(30));
            watchdog.feed();
        }
        assert!(port.0.lock().expect("lock").is_empty(), "tripped while fed");
        // Not fed for well past the limit: one stop command, not a stream of them.
        std::thread::sleep(Duration::from_millis(500));
        let written = String::from_utf8(port.0.lock().expect("lock").clone()).expect("ASCII");
        assert_eq!(written, "D,0,0\n");
        assert_eq!(watchdog.stop(), 1);
    }
}
