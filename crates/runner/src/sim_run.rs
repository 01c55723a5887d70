//! Runs a scenario on the simulated backend: every robot's loop in lockstep on one
//! thread, the record streamed to a sink as the run goes.

use hal_sim::TeamWorld as _;
use std::ops::ControlFlow;
use std::sync::atomic::{AtomicBool, Ordering};

use hal_sim::Lockstep;
use team_file::{Team, TeamError, check_duration};
use thiserror::Error;
use tracker_core::time::{Span, Time};

use crate::robot_loop::{LoopError, RobotLoop};
use run_record::Expectation;
use run_record::{
    CameraView, Entry, FORMAT_VERSION, Forged, Header, RecordError, RunOutcome, Sink, Source,
    Truth, xyh,
};

#[derive(Debug, Error)]
pub enum RunError {
    #[error(transparent)]
    Team(#[from] TeamError),
    #[error("simulation: {0}")]
    Sim(#[from] hal_sim::SimError),
    #[error("--duration {0}")]
    Duration(String),
    #[error(transparent)]
    Loop(#[from] LoopError),
    #[error("recording the run: {0}")]
    Record(#[from] RecordError),
}

/// Overrides given on the command line.
#[derive(Debug, Clone, Copy)]
pub struct RunOptions {
    pub seed: u64,
    pub duration_s: f64,
}

/// What the run did, besides what it recorded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SimOutcome {
    pub ticks: u64,
    /// Stopped early (Ctrl-C) rather than at the end of the duration.
    pub interrupted: bool,
}

/// The evaluation's expectations for a simulated run: the bound with the world's true
/// bearing noise and lens.
pub fn expectation(scenario: &Team) -> Expectation {
    crate::expectation_of_team(
        scenario,
        scenario.true_bearing_sigma(),
        scenario.world.camera.mount_offset_m,
    )
}

/// The record's first entry for a simulated run of `scenario`.
pub fn header(scenario: &Team, seed: u64) -> Header {
    Header {
        format: FORMAT_VERSION,
        scenario: scenario.name.clone(),
        source: Source::Simulation { seed },
        robot_ids: scenario.robots.iter().map(|r| r.id).collect(),
        control_period: scenario.timing(0).control_period,
        expectation: expectation(scenario),
        camera: CameraView {
            field_of_view_rad: scenario.world.camera.field_of_view_rad,
            max_range_m: scenario.world.camera.max_range_m,
            mount_offset_m: scenario.world.camera.mount_offset_m,
        },
    }
}

/// The header of the emulator's truth record for `team`: the simulation's, as the
/// emulator runs the same world (its expectation holds the world's true noise); the
/// emulator sets when the world started.
pub fn truth_header(team: &Team) -> Header {
    Header {
        source: Source::EmulatorTruth {
            world_start: Time::ZERO,
        },
        ..header(team, team.seed)
    }
}

/// Runs the whole scenario, streaming the record (header first) into `sink`.
pub fn run_simulation(
    scenario: &Team,
    options: RunOptions,
    sink: &mut impl Sink,
) -> Result<SimOutcome, RunError> {
    run_simulation_until(scenario, options, sink, &AtomicBool::new(false), |_| {})
}

/// As [`run_simulation`], stopping at the next tick once `stop` is set, and calling
/// `progress` with the simulated time after each tick.
pub fn run_simulation_until(
    scenario: &Team,
    options: RunOptions,
    sink: &mut impl Sink,
    stop: &AtomicBool,
    mut progress: impl FnMut(Time),
) -> Result<SimOutcome, RunError> {
    let duration = check_duration(options.duration_s).map_err(RunError::Duration)?;
    let mut loops: Vec<RobotLoop> = (0..scenario.robots.len())
        .map(|index| {
            RobotLoop::new(scenario.tracker(index))
                .with_radio_reads(scenario.radio_reads_per_cycle())
                // Reads cost nothing here: a flood is drained.
                .with_radio_read_limit(tracker_core::driver::MAX_RADIO_READS_PER_CYCLE)
                .on_closed_channel(scenario.world.faults.radio.attack.is_none())
        })
        .collect();
    let period = loops
        .first()
        .map_or(Span::ZERO, |l| l.tracker().timing().control_period);
    let lockstep = Lockstep::new(period, duration)?;
    let mut world = scenario.build_world(options.seed)?;
    sink.record(&Entry::Header(header(scenario, options.seed)))?;

    let mut failure: Option<RunError> = None;
    let mut interrupted = false;
    let ticks = lockstep.run(&mut world, |_, time, world| {
        if stop.load(Ordering::Relaxed) {
            interrupted = true;
            return ControlFlow::Break(());
        }
        let result = (|| -> Result<(), RunError> {
            sink.record(&Entry::Truth(truth_of(world)))?;
            for injection in world.take_injections() {
                sink.record(&Entry::Forged(Forged {
                    time: injection.sent_at,
                    to: world.radio_id(injection.to_index),
                    sender: injection.sender,
                    sequence: injection.sequence,
                    stamp: injection.stamp,
                }))?;
            }
            for (index, robot_loop) in loops.iter_mut().enumerate() {
                // A stalled serial link: no cycle, and the wheels hold their command.
                if !world.link_carries_cycle(index) {
                    continue;
                }
                let mut robot = world.robot(index)?;
                robot_loop.cycle(&mut robot, time, sink)?;
            }
            Ok(())
        })();
        progress(time);
        match result {
            Ok(()) => ControlFlow::Continue(()),
            Err(error) => {
                failure = Some(error);
                ControlFlow::Break(())
            }
        }
    });
    // The record ends as the run did, also when it failed.
    let outcome = match (&failure, interrupted) {
        (Some(error), _) => RunOutcome::Failed {
            error: error.to_string(),
        },
        (None, true) => RunOutcome::Stopped,
        (None, false) => RunOutcome::Completed,
    };
    let closed = sink.close(&outcome);
    match failure {
        Some(error) => Err(error),
        None => closed
            .map(|()| SimOutcome { ticks, interrupted })
            .map_err(Into::into),
    }
}

/// The ground truth of a world at its current time.
pub fn truth_of(world: &hal_sim::World) -> Truth {
    let target = world.target_position();
    Truth {
        time: world.now(),
        target: [target.x, target.y],
        robots: (0..world.robot_count())
            .map(|i| xyh(&world.true_pose(i)))
            .collect(),
    }
}
