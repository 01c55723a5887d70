//! What every command that talks to a robot shares (`--backend khepera`, `probe`,
//! `calibrate`): the process the user starts is the supervisor, which holds the port
//! and runs the command again as its control loop (with `--relay` and `--guard`), so
//! that whichever of the two survives stops the wheels (see `runner::supervisor`).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use hal_khepera::{KheperaRobot, LinkConfig, StreamTransport, SupervisorGuard};
use runner::supervisor::{self, SupervisorError};
use tracker_core::time::Span;

use super::{Failure, stop_on_ctrl_c};

/// The hidden options the supervisor passes its control loop.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct LoopSide {
    /// Internal: run as the control loop, reaching the robot through the supervisor's
    /// relay at this socket. The supervisor passes it.
    #[arg(long, value_name = "SOCKET", hide = true)]
    pub relay: Option<PathBuf>,
    /// Internal: the control loop's handle on the port and its beat line from the
    /// supervisor, for stopping the wheels if the supervisor is lost.
    #[arg(long, value_name = "PORT_FD,LINE_FD", hide = true, requires = "relay")]
    pub guard: Option<String>,
}

/// The watchdog of a command run without a team file.
pub fn default_watchdog() -> Span {
    Span::from_secs_f64(team_file::LinkSection::default().watchdog_s).unwrap_or(Span::from_secs(2))
}

/// The process the user starts: holds `port`, runs this command line again as the
/// control loop, stops the wheels when it ends, and exits with its status.
pub fn supervise(port: &str, link: LinkConfig, watchdog: Span) -> Result<(), Failure> {
    let stop = stop_on_ctrl_c()?;
    let loop_args: Vec<std::ffi::OsString> = std::env::args_os().skip(1).collect();
    let supervised = supervisor::supervise(port, link.baud, link, watchdog, loop_args, stop)
        .map_err(|e| match e {
            SupervisorError::Open { .. } => Failure::BadInput(e.into()),
            _ => Failure::Runtime(e.into()),
        })?;
    if let Some(relay) = &supervised.relay {
        if relay.superseded {
            // The loop reported its take-over itself; this process only says why it
            // wrote nothing more.
            return Err(Failure::Runtime(anyhow::anyhow!(
                "this supervisor was frozen long enough (past link.watchdog_s) for the control loop to take the port over and stop the wheels; it exits without touching the port"
            )));
        }
        if let Some(error) = &relay.port_failed {
            tracing::error!(%error, "the robot's port failed: the run ended");
        }
        if relay.stalls > 0 {
            tracing::warn!(
                stalls = relay.stalls,
                "the control loop stalled past link.watchdog_s; its wheels were commanded to stop each time"
            );
        }
        match &relay.wheels_stopped {
            Ok(()) => tracing::info!("wheels stopped (the robot confirmed)"),
            Err(hal_khepera::KheperaError::NoAnswer { .. }) => {
                tracing::info!("the robot never answered: a stop was sent, unconfirmed")
            }
            Err(error) => {
                tracing::error!(%error, "could not confirm that the wheels stopped: check the robot")
            }
        }
    }
    let status = supervised.status;
    match status.code() {
        Some(0) => Ok(()),
        Some(code) => Err(Failure::Reported(u8::try_from(code).unwrap_or(1))),
        None => {
            use std::os::unix::process::ExitStatusExt as _;
            let signal = status.signal().unwrap_or(0);
            let stopped = match supervised.relay.as_ref().map(|r| &r.wheels_stopped) {
                Some(Ok(())) => "the supervisor stopped the wheels (the robot confirmed)",
                _ => "the wheels may still turn: check the robot",
            };
            Err(Failure::Runtime(anyhow::anyhow!(
                "the control loop was killed by signal {signal}; {stopped}"
            )))
        }
    }
}

/// The control loop's ends: the relay to the robot and the watch on the supervisor.
pub struct LoopEnds {
    pub transport: StreamTransport,
    /// None when the supervisor passed no `--guard`.
    pub guard: Option<SupervisorGuard>,
    /// Set by Ctrl-C, SIGTERM, or the guard when it takes the port over.
    pub stop: Arc<AtomicBool>,
}

/// Connects the control loop to its supervisor (`relay`), and starts its guard, which
/// sets `stop` if it takes the port over.
pub fn connect_loop(
    relay: &Path,
    guard: Option<&str>,
    watchdog: Span,
    stop: Arc<AtomicBool>,
) -> Result<LoopEnds, Failure> {
    let guard = guard
        .map(|spec| supervisor::watch_supervisor(spec, watchdog, stop.clone()))
        .transpose()
        .map_err(|e| Failure::Runtime(e.into()))?;
    let transport = StreamTransport::connect(relay).map_err(|error| {
        Failure::Runtime(anyhow::anyhow!(
            "cannot reach the supervisor's relay at {}: {error}",
            relay.display()
        ))
    })?;
    Ok(LoopEnds {
        transport,
        guard,
        stop,
    })
}

/// Connects to the robot through `ends` (with a K213 acquisition period id to set if
/// given), runs `work` on it, then stops its wheels through the relay and disarms the
/// guard before the relay closes. A failure that the supervisor's loss caused says so.
pub fn on_robot<R>(
    ends: LoopEnds,
    baud: u32,
    acquisition_period_id: Option<u8>,
    work: impl FnOnce(&mut KheperaRobot<StreamTransport>) -> Result<R, Failure>,
) -> Result<R, Failure> {
    let LoopEnds {
        transport,
        guard,
        stop,
    } = ends;
    let guard = guard.as_ref();
    // No robot answering on the port is the user's --port or --baud to correct (exit
    // 2); a command that fails on a robot that answered is a run-time failure (exit 1).
    let mut robot = match runner::probe::connect(transport, baud, acquisition_period_id, stop) {
        Ok(robot) => robot,
        Err(e) => return Err(blame(guard, Failure::BadInput(e.into()))),
    };
    let done = work(&mut robot).map_err(|failure| blame(guard, failure));
    let taken = guard.and_then(SupervisorGuard::took_over);
    if taken.is_none()
        && let Err(error) = robot.stop_within(hal_khepera::FINAL_STOP_BUDGET)
    {
        tracing::warn!(%error, "could not confirm that the wheels stopped (the supervisor tries again)");
    }
    let taken = taken.or(guard.and_then(SupervisorGuard::disarm));
    match taken {
        Some(taken) => {
            robot.release_without_stop();
            done.and(Err(Failure::Runtime(anyhow::anyhow!("{taken}"))))
        }
        None => done,
    }
}

/// A command's failure, or the guard's take-over if that is what caused it.
pub fn blame(guard: Option<&SupervisorGuard>, failure: Failure) -> Failure {
    match guard.and_then(SupervisorGuard::verdict_after_failure) {
        Some(taken) => Failure::Runtime(anyhow::anyhow!("{taken}")),
        None => failure,
    }
}
