//! `--backend khepera`: one process per robot, tethered to it by serial cable, running
//! the same tracker as in simulation on the wall clock.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use hal_khepera::{KheperaError, KheperaRobot, SerialTransport, Transport};
use team_file::{Team, TeamError};
use thiserror::Error;
use tracker_core::robot::Wheels;
use tracker_core::time::{Clock as _, Span};

use crate::clock::WallClock;
use crate::record::{
    CameraView, Entry, Event, FORMAT_VERSION, Happening, Header, LinkCounts, RecordError, Sink,
    Source,
};
use crate::robot_loop::{LoopError, PacedRun, Pacing, Resync, RobotLoop, run_paced};

impl<T: Transport> Resync for KheperaRobot<T> {
    fn resync(&mut self) -> Result<(), KheperaError> {
        KheperaRobot::resync(self)
    }
}

#[derive(Debug, Error)]
pub enum HardwareError {
    #[error(transparent)]
    Team(#[from] TeamError),
    #[error("cannot open {port}: {source} (check --port)")]
    Open {
        port: String,
        source: serialport::Error,
    },
    #[error(
        "no Khepera II answers on {port}: {source} (check --port, --baud and that the robot is on)"
    )]
    Connect {
        port: String,
        source: Box<KheperaError>,
    },
    #[error("robot {id}: {source}")]
    Robot { id: u8, source: KheperaError },
    #[error(transparent)]
    Loop(#[from] LoopError),
    #[error("recording the run: {0}")]
    Record(#[from] RecordError),
}

impl HardwareError {
    /// Whether the user gave something wrong (exit 2) rather than the run failing: a
    /// bad team file, a port that does not open or where no robot answers. A link that
    /// fails once the robot has answered is a run-time failure (exit 1).
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            HardwareError::Team(_) | HardwareError::Open { .. } | HardwareError::Connect { .. }
        )
    }
}

/// The evaluation's expectations for a hardware run (no ground truth: only what the
/// robot itself measured is summarised, with the tracker's own noise and lens).
pub fn expectation(config: &Team) -> crate::metrics::Expectation {
    crate::metrics::Expectation::of_team(
        config,
        config.tracker.bearing_sigma_rad,
        config.tracker.camera.mount_offset_m,
    )
}

/// What a hardware run needs besides the configuration.
pub struct HardwareRun<'a> {
    pub config: &'a Team,
    pub robot_id: u8,
    pub port: &'a str,
    pub baud: u32,
    /// Stop after this many seconds; None runs until `stop` is set.
    pub duration_s: Option<f64>,
    pub stop: Arc<AtomicBool>,
}

/// The record's first entry for robot `robot_id`'s run.
pub fn header(config: &Team, robot_id: u8, port: &str) -> Header {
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
    let index = run.config.index_of(run.robot_id)?;
    let transport =
        SerialTransport::open(run.port, run.baud).map_err(|source| HardwareError::Open {
            port: run.port.to_string(),
            source,
        })?;
    let id = run.robot_id;
    let robot_error = |source| HardwareError::Robot { id, source };
    let watchdog_port = transport
        .try_clone()
        .map_err(|source| HardwareError::Open {
            port: run.port.to_string(),
            source,
        })?;
    let mut robot = KheperaRobot::connect(transport, run.config.khepera_config(index, run.baud))
        .map_err(|source| HardwareError::Connect {
            port: run.port.to_string(),
            source: Box::new(source),
        })?;
    if run.config.link.reset_counters {
        robot.set_counters(0, 0).map_err(robot_error)?;
    }
    let tracker = run.config.tracker(index);
    sink.record(&Entry::Header(header(run.config, run.robot_id, run.port)))?;
    let watchdog = Watchdog::start(watchdog_port, run.config.link.watchdog_s);
    let period = tracker.timing().control_period;
    let pacing = Pacing {
        period,
        slots: run
            .duration_s
            .map(|d| ((d / period.as_secs_f64()).round() as u64).max(1)),
        // Checked at load (0 to 60 s), so it always fits.
        outage_budget: Span::from_secs_f64(run.config.link.outage_budget_s).unwrap_or(Span::ZERO),
    };
    let mut clock = WallClock::new(run.stop.clone());
    let mut robot_loop = RobotLoop::new(tracker);
    let (paced, result) = run_paced(
        &mut robot_loop,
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
    // Stop first, report after; dropping the robot tries once more. Only the robot's
    // `d` says the wheels stopped.
    let stopped = robot.stop();
    match &stopped {
        Ok(()) => tracing::info!("wheels stopped (the robot confirmed)"),
        Err(error) => tracing::error!(
            %error,
            "could not confirm that the wheels stopped: check the robot"
        ),
    }
    let counts = link_counts(&robot, &paced);
    tracing::info!(?counts, "link statistics");
    let time = clock.now();
    let recorded = sink
        .record(&Entry::Event(Event {
            robot: id,
            time,
            what: Happening::LinkReport(counts),
        }))
        .and_then(|()| sink.flush());
    // The loop's own error, if any, is the one to report.
    result?;
    recorded?;
    Ok(paced)
}

/// The link's counters and the loop's outages, for the record and the summary.
fn link_counts<T: Transport>(robot: &KheperaRobot<T>, paced: &PacedRun) -> LinkCounts {
    let stats = robot.link_stats();
    LinkCounts {
        transactions: stats.transactions,
        retries: stats.retries,
        dropped: stats.dropped_replies(),
        stalled: stats.late_replies,
        partial: stats.partial_lines,
        garbled: stats.garbled,
        not_found: stats.not_found,
        stale_lines: stats.stale_lines,
        failed_transactions: stats.failed,
        resyncs: stats.resyncs,
        robot_resets: robot.resets(),
        outages: paced.outages,
        missed_cycles: paced.missed_cycles,
        longest_outage: paced.longest_outage,
    }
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
