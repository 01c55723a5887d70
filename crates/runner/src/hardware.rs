//! `--backend khepera`: one process per robot, tethered to it by serial cable, running
//! the same tracker as in simulation on the wall clock.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use std::time::Duration;

use hal_khepera::{
    HostClock, KheperaConfig, KheperaError, KheperaRobot, LinkConfig, SupervisorGuard, TakeOver,
    Transport,
};
use team_file::{Team, TeamError};
use thiserror::Error;
use tracker_core::robot::{Assembled, PartError, TeamRadio, Wheels as _};

use crate::net_radio::NetworkRadio;
use tracker_core::time::{Clock, ReadClock, Span};

use crate::clock::WallClock;
use crate::journal::{self, Journal, JournalError, Previous, Start};
use crate::robot_loop::{LoopError, PacedRun, Pacing, Resync, RobotLoop, run_paced};
use run_record::{
    CameraView, Entry, Event, FORMAT_VERSION, Happening, Header, LinkCounts, RecordError,
    RunOutcome, Sink, Source, Tee,
};

impl<T: Transport> Resync for KheperaRobot<T> {
    fn resync(&mut self) -> Result<(), KheperaError> {
        KheperaRobot::resync(self)
    }

    fn lines_heard(&self) -> u64 {
        self.link_stats().replies_received
    }
}

/// A robot on its serial cable with its team radio on the network (`--radio zenoh`):
/// only the cable is resynchronised.
impl<T: Transport, R: TeamRadio> Resync for Assembled<&mut KheperaRobot<T>, R> {
    fn resync(&mut self) -> Result<(), Self::Error> {
        KheperaRobot::resync(self.body).map_err(PartError::Body)
    }

    fn lines_heard(&self) -> u64 {
        self.body.link_stats().replies_received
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
    #[error(
        "at {baud} baud a control cycle takes {needed} on the serial line ({chars} characters, camera read `{camera}`), more than the control period of {period}\n  give the robot's rate with --baud (38400 for the emulator), a [tracker] control_period_s of at least {needed}, or a smaller [link] camera_read"
    )]
    LinkTooSlow {
        baud: u32,
        chars: usize,
        needed: Span,
        period: Span,
        camera: String,
    },
    #[error("robot {id}: {source}")]
    Robot { id: u8, source: KheperaError },
    #[error(transparent)]
    Loop(#[from] LoopError),
    #[error("recording the run: {0}")]
    Record(#[from] RecordError),
    #[error(transparent)]
    Journal(#[from] JournalError),
    #[error("stopped (Ctrl-C or a signal) before the run on {port} began: nothing ran")]
    StoppedConnecting { port: String },
    /// The loop's guard found the supervisor dead or frozen and stopped the wheels.
    #[error("{0}")]
    SupervisorLost(TakeOver),
}

impl HardwareError {
    /// Whether the user gave something wrong (exit 2) rather than the run failing: a
    /// bad team file, a port that does not open or where no robot answers. A link that fails once the robot
    /// has answered is a run-time failure (exit 1).
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            HardwareError::Team(_)
                | HardwareError::Open { .. }
                | HardwareError::Connect { .. }
                | HardwareError::LinkTooSlow { .. }
        )
    }
}

/// The evaluation's expectations for a hardware run (no ground truth: only what the
/// robot itself measured is summarised, with the tracker's own noise and lens).
pub fn expectation(config: &Team) -> run_record::Expectation {
    crate::expectation_of_team(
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
    /// Stop after this long; None runs until `stop` is set.
    pub duration: Option<Span>,
    pub stop: Arc<AtomicBool>,
    /// The robot's journal (None keeps none); `resume` says whether a journal left
    /// by a run that did not end cleanly is resumed.
    pub journal: Option<PathBuf>,
    pub resume: bool,
    /// Builds the tracker's target estimator instead of the configuration (None
    /// builds the configured one; the rehearsal's `--oracle` passes the truth).
    pub estimator: Option<&'a EstimatorFactory>,
    /// The loop's watch on its supervisor (None without one: the rehearsal). It sets
    /// `stop` when it takes the port over.
    pub guard: Option<&'a SupervisorGuard>,
}

/// What the guard did, once the run ended (`failed`: the guard may still be deciding).
fn supervisor_lost(guard: Option<&SupervisorGuard>, failed: bool) -> Option<TakeOver> {
    let guard = guard?;
    if failed {
        guard.verdict_after_failure()
    } else {
        guard.took_over()
    }
}

/// Builds a target estimator for a robot's tracker.
pub type EstimatorFactory =
    dyn Fn() -> Box<dyn tracker_core::estimation::motion::TargetEstimator> + Sync;

/// Radio messages read and thrown away at most when a run starts.
const STALE_RADIO_DRAIN: usize = 64;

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
        control_period: config.timing(0).control_period,
        expectation: expectation(config),
        camera: CameraView {
            field_of_view_rad: config.tracker.camera.field_of_view_rad,
            max_range_m: config.tracker.camera.max_range_m,
            mount_offset_m: config.tracker.camera.mount_offset_m,
        },
    }
}

/// Connects over `transport` (the supervisor's relay to the port), and runs the
/// control loop until the duration passes or `stop` is set, streaming the record into
/// `sink` (flushed every cycle, so a failed or killed run keeps what it recorded). The
/// wheels are commanded to stop on every way out; the supervisor stops them again
/// when this process ends, however it ends.
///
/// With `network`, the team's frames go over it instead of the radio turret
/// (`--radio zenoh`), which is then not used at all. Whether the line can carry a
/// cycle in the period is the caller's to check first ([`check_link_budget`]: the
/// supervisor does, before it opens the port).
pub fn run_hardware<T: Transport>(
    run: &HardwareRun<'_>,
    transport: T,
    network: Option<&mut dyn NetworkRadio>,
    sink: &mut impl Sink,
) -> Result<PacedRun, HardwareError> {
    run_hardware_with(run, transport, HostClock, WallClock, network, sink)
}

/// [`run_hardware`] on a given clock (the rehearsal's simulated one, see
/// [`crate::rehearsal`]), which must be the transport's too; `run.stop` cancels its
/// waits.
pub fn run_hardware_with<T: Transport, C: Clock>(
    run: &HardwareRun<'_>,
    transport: T,
    link_clock: impl ReadClock + 'static,
    mut clock: C,
    mut network: Option<&mut dyn NetworkRadio>,
    sink: &mut impl Sink,
) -> Result<PacedRun, HardwareError> {
    let index = run.config.index_of(run.robot_id)?;
    let id = run.robot_id;
    // Before the cycles: a wait a stop cut short means nothing ran.
    let robot_error = |source| match source {
        KheperaError::Cancelled => HardwareError::StoppedConnecting {
            port: run.port.to_string(),
        },
        source => HardwareError::Robot { id, source },
    };
    let config = khepera_config(run.config, index, run.baud);
    let cancel = Some(run.stop.clone());
    let connected = KheperaRobot::connect_cancellable(transport, link_clock, config, cancel);
    let mut robot = connected.map_err(|source| match supervisor_lost(run.guard, true) {
        Some(taken) => HardwareError::SupervisorLost(taken),
        None if matches!(source, KheperaError::Cancelled) => HardwareError::StoppedConnecting {
            port: run.port.to_string(),
        },
        None => HardwareError::Connect {
            port: run.port.to_string(),
            source: Box::new(source),
        },
    })?;
    let stale = match network.as_deref_mut() {
        None => robot.drain_radio(STALE_RADIO_DRAIN).map_err(robot_error)?,
        Some(radio) => drain_network(radio),
    };
    if stale > 0 {
        tracing::info!(stale, "dropped the radio messages queued before this run");
    }
    let mut tracker = run.config.tracker(index);
    if let Some(build) = run.estimator {
        tracker.replace_estimator(build());
    }
    let mut journal = start_journal(run, &mut robot, &mut tracker)?;
    let mut tee = Tee(sink, &mut journal);
    let sink = &mut tee;
    sink.record(&Entry::Header(header(run.config, run.robot_id, run.port)))?;
    let period = tracker.timing().control_period;
    let pacing = Pacing {
        period,
        slots: run.duration.map(|d| slots_in(d, period)),
        outage_budget: run.config.link_timing().outage_budget,
    };
    let mut robot_loop =
        RobotLoop::new(tracker).with_radio_reads(run.config.radio_reads_per_cycle());
    let (paced, result) = match network.as_deref_mut() {
        None => run_paced(
            &mut robot_loop,
            &mut robot,
            &mut clock,
            &*run.stop,
            pacing,
            sink,
        ),
        Some(radio) => {
            let mut assembled = Assembled {
                body: &mut robot,
                radio,
            };
            run_paced(
                &mut robot_loop,
                &mut assembled,
                &mut clock,
                &*run.stop,
                pacing,
                sink,
            )
        }
    };
    if let Some(radio) = network.as_deref() {
        tracing::info!("{}", radio.describe());
    }
    // Stop first, report after. Only the robot's `d` says the wheels stopped. A loop
    // whose guard took the port over has stopped them itself: the relay is dead or
    // frozen.
    let mut taken = supervisor_lost(run.guard, result.is_err());
    if taken.is_none() {
        match robot.stop_within(hal_khepera::FINAL_STOP_BUDGET) {
            Ok(()) => tracing::debug!("wheels stopped (the robot confirmed)"),
            Err(error) => tracing::warn!(
                %error,
                "could not confirm that the wheels stopped (the supervisor tries again)"
            ),
        }
    }
    // Before the relay closes: the supervisor's end of the beat line closing after it
    // is not its death.
    if let Some(guard) = run.guard {
        taken = taken.or(guard.disarm());
    }
    let result = match taken {
        Some(taken) => Err(HardwareError::SupervisorLost(taken)),
        None => result.map_err(HardwareError::from),
    };
    let counts = link_counts(&robot, &paced);
    tracing::info!(
        %counts,
        late_answers_kept = robot.link_stats().late_answers_kept,
        wheel_commands_skipped = robot.wheel_commands_skipped(),
        radio_sends_unconfirmed = robot.radio_sends_unconfirmed(),
        "link statistics"
    );
    let time = clock.now();
    // The record ends as the run did, also when it failed.
    let outcome = match &result {
        Err(error) => RunOutcome::Failed {
            error: error.to_string(),
        },
        Ok(_) if paced.stopped => RunOutcome::Stopped,
        Ok(_) => RunOutcome::Completed,
    };
    let recorded = sink
        .record(&Entry::Event(Event {
            robot: id,
            time,
            what: Happening::LinkReport(counts),
        }))
        .and_then(|()| sink.close(&outcome));
    if matches!(result, Err(HardwareError::SupervisorLost(_))) {
        robot.release_without_stop();
    }
    // The loop's own error, if any, is the one to report.
    result?;
    recorded?;
    // Only a run that ended as asked is not resumed by the next.
    if let Some(journal) = journal {
        journal.finish()?;
    }
    Ok(paced)
}

/// Reads and drops what waits on a network radio at start; a radio that fails is
/// left for the first cycle to report.
fn drain_network(radio: &mut dyn NetworkRadio) -> usize {
    let mut drained = 0;
    while drained < STALE_RADIO_DRAIN && matches!(radio.receive_radio(), Ok(Some(_))) {
        drained += 1;
    }
    drained
}

/// Where the run starts: from the journal a run that did not end cleanly left (the
/// robot's counters kept since), or from the configured pose, with the counters
/// zeroed if the team file asks. Returns the journal this run writes.
fn start_journal<T: Transport>(
    run: &HardwareRun<'_>,
    robot: &mut KheperaRobot<T>,
    tracker: &mut tracker_core::tracker::RobotTracker,
) -> Result<Option<Journal>, HardwareError> {
    let id = run.robot_id;
    let robot_error = |source| HardwareError::Robot { id, source };
    let team = &run.config.name;
    let previous = match (&run.journal, run.resume) {
        (Some(path), true) => journal::read_last(path, team, id).unwrap_or_else(|error| {
            tracing::warn!(%error, "the journal cannot be read; starting from the configured pose");
            Previous::Nothing
        }),
        _ => Previous::Nothing,
    };
    let start = if previous == Previous::Nothing {
        Start::Configured(None)
    } else {
        let counts = robot.read_encoders().map_err(robot_error)?;
        let now = WallClock::read();
        let metres_per_pulse = tracker.config().wheels.metres_per_pulse();
        journal::decide(
            previous,
            now,
            robot.booted_at_connect(),
            counts,
            metres_per_pulse,
        )
    };
    let journal = match start {
        Start::Resume(entry) => {
            tracing::info!(
                x_m = entry.pose.x(),
                y_m = entry.pose.y(),
                heading_rad = entry.pose.heading,
                age_s = (WallClock::read() - entry.time).as_secs_f64(),
                "resuming from the journal: the robot's counters were kept, so it goes on from its last pose (not the configured start)"
            );
            tracker.resume(entry.pose, entry.counts);
            run.journal
                .as_deref()
                .map(|path| Journal::resume(path, team, id))
                .transpose()?
        }
        Start::Configured(reason) => {
            if let Some(reason) = reason {
                tracing::warn!(
                    "not resuming from the journal: {reason}; starting from the configured pose"
                );
            }
            if run.config.link.reset_counters {
                robot.set_counters(0, 0).map_err(robot_error)?;
            }
            run.journal
                .as_deref()
                .map(|path| Journal::create(path, team, id))
                .transpose()?
        }
    };
    Ok(journal)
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

/// The serial driver's configuration for robot `index` of `team` at `baud`: the team
/// file's `[link]`, and the robot's teammates as its radio's destinations.
pub fn khepera_config(team: &Team, index: usize, baud: u32) -> KheperaConfig {
    let link = &team.link;
    KheperaConfig {
        link: LinkConfig {
            baud,
            reply_slack_ms: link.reply_slack_ms,
            min_reply_slack_ms: link.min_reply_slack_ms,
            retries: link.retries,
            drain_quiet_ms: link.drain_quiet_ms,
            boot_drain_ms: link.boot_drain_ms,
            stall_wait_ms: link.stall_wait_ms,
        },
        camera_read: link.camera_read,
        radio_destinations: team
            .identity(index)
            .teammates
            .iter()
            .map(|(id, _)| *id)
            .collect(),
        acquisition_period_id: link.acquisition_period_id,
        wheels_refresh: team.link_timing().wheels_refresh,
    }
}

/// A cycle that takes more than this share of the control period on the wire leaves
/// too little for the robot's replies and a retry: warned of.
const LINK_BUDGET_WARN_SHARE: (i64, i64) = (4, 5);

/// Whether robot `index`'s serial line at `baud` can carry one control cycle in its
/// control period (what [`KheperaConfig::cycle_on_the_wire`] counts): an error when
/// it cannot, a warning when it leaves less than a fifth of the period to spare.
pub fn check_link_budget(team: &Team, index: usize, baud: u32) -> Result<(), HardwareError> {
    let config = khepera_config(team, index, baud);
    // A cycle reads one frame per teammate; the extra reads of `radio_reads_per_cycle`
    // drain a queue after an outage and may overrun then.
    let cycle = config.cycle_on_the_wire(config.radio_destinations.len());
    let period = team.timing(index).control_period;
    let camera = config.camera_read.name().to_string();
    if cycle.time > period {
        return Err(HardwareError::LinkTooSlow {
            baud,
            chars: cycle.chars,
            needed: cycle.time,
            period,
            camera,
        });
    }
    let (share, of) = LINK_BUDGET_WARN_SHARE;
    if cycle.time.times(of) > period.times(share) {
        tracing::warn!(
            baud,
            chars = cycle.chars,
            needed_s = cycle.time.as_secs_f64(),
            period_s = period.as_secs_f64(),
            "one control cycle takes most of the control period on the serial line: a slow reply or a retry will overrun it"
        );
    }
    Ok(())
}

/// How many control periods `duration` holds, to the nearest, at least one.
fn slots_in(duration: Span, period: Span) -> u64 {
    let (d, p) = (duration.as_micros().max(0), period.as_micros().max(1));
    u64::try_from((2 * d + p) / (2 * p))
        .unwrap_or(u64::MAX)
        .max(1)
}

/// A span as the driver's `Duration`; a negative one (none is: they are checked at
/// load) as no time.
pub fn duration_of(span: Span) -> Duration {
    Duration::from_micros(u64::try_from(span.as_micros()).unwrap_or(0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_link_too_slow_for_the_control_period_is_refused_with_the_numbers() {
        let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../config/emulator-pair.toml");
        let team = Team::load(&shipped).expect("the shipped pair file");
        check_link_budget(&team, 0, 38_400).expect("its own rate carries a cycle");
        // Forgetting --baud 38400: the 0.125 s period cannot be kept at 9600.
        let error = check_link_budget(&team, 0, 9600).expect_err("too slow");
        assert!(error.is_bad_input());
        let text = error.to_string();
        for part in [
            "at 9600 baud",
            "0.398 s",
            "347 characters",
            "`four_bit`",
            "0.125 s",
        ] {
            assert!(text.contains(part), "{part}: {text}");
        }
        // A period long enough at 9600 passes.
        let text = std::fs::read_to_string(&shipped).expect("readable");
        let longer = text.replace("control_period_s = 0.125", "control_period_s = 0.5");
        assert_ne!(longer, text, "the pair file sets its period");
        let slow = Team::from_toml(&longer, "test").expect("still a team file");
        check_link_budget(&slow, 0, 9600).expect("0.5 s is enough at 9600");
    }

    #[test]
    fn a_team_file_s_link_defaults_are_the_driver_s() {
        // The team file keeps its own defaults (it knows no driver): they must be
        // the driver's, so a file without `[link]` runs as the driver would alone.
        let team = Team::built_in("paper-simulation").expect("built in");
        let config = khepera_config(&team, 0, 9600);
        let driver = KheperaConfig::default();
        assert_eq!(config.link, driver.link);
        assert_eq!(config.camera_read, driver.camera_read);
        assert_eq!(config.wheels_refresh, driver.wheels_refresh);
    }

    #[test]
    fn the_shipped_team_file_names_each_robot_s_teammates_as_its_radio_s_destinations() {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/khepera-pair.toml");
        let team = Team::load(&path).expect("the shipped team file loads");
        let config = khepera_config(&team, team.index_of(2).expect("robot 2"), 38_400);
        assert_eq!(config.radio_destinations, vec![1]);
        assert_eq!(config.link.baud, 38_400);
        let text = format!(
            "{}\n[link]\nwheels_refresh_s = 2.4\n",
            team_file::BUILT_IN[0].1
        );
        let team = Team::from_toml(&text, "link").expect("just inside the 2.5 s watchdog");
        assert_eq!(
            khepera_config(&team, 0, 38_400).wheels_refresh,
            Span::from_millis(2400)
        );
    }
}
