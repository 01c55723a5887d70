//! `--backend khepera` runs as two processes, so that a robot is never left driving:
//! this supervisor holds the robot's serial port, and the control loop (this same
//! program, started again with `--relay SOCKET`) talks to the robot through it. When the
//! loop dies (a crash, `kill -9`) its side of the socket closes and the supervisor
//! stops the wheels at once; a loop that stalls past `link.watchdog_s` has them stopped
//! too. The Khepera II firmware has no command time-out of its own.

use std::ffi::OsString;
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use hal_khepera::{HostClock, LinkConfig, RelayConfig, RelayReport, SerialTransport, relay};
use thiserror::Error;
use tracker_core::time::{Cancel, Clock, Span, Time, Waited};

/// Longest wait for the control loop to connect (it loads and checks the team file
/// first).
const CONNECT_WAIT: Span = Span::from_secs(30);
/// How long the supervisor waits between looks while the loop connects.
const POLL: Span = Span::from_millis(10);
/// How long a read of the loop's socket waits before the relay looks at its watchdog.
const SOCKET_POLL: Duration = Duration::from_millis(10);

#[derive(Debug, Error)]
pub enum SupervisorError {
    #[error("cannot open {port}: {source} (check --port)")]
    Open {
        port: String,
        source: serialport::Error,
    },
    #[error("cannot start the control loop: {0}")]
    Spawn(std::io::Error),
    #[error("the control loop did not connect within {0}")]
    NoConnection(Span),
}

/// How a supervised run ended.
#[derive(Debug)]
pub struct Supervised {
    pub status: ExitStatus,
    /// None when the loop ended before it connected (it never touched the robot).
    pub relay: Option<RelayReport>,
}

/// Opens `port`, starts the control loop with `loop_args` and `--relay SOCKET`, relays
/// until the loop's side closes, stops the wheels and waits for the loop to end. A
/// stop asked of the supervisor (Ctrl-C, SIGTERM) is passed on to the loop, which
/// ends its run and writes its record. Every wait here, and the relay's watchdog, runs
/// on the host's monotonic clock.
pub fn supervise(
    port: &str,
    baud: u32,
    link: LinkConfig,
    watchdog: Span,
    loop_args: Vec<OsString>,
    stop: Arc<AtomicBool>,
) -> Result<Supervised, SupervisorError> {
    let open_error = |source| SupervisorError::Open {
        port: port.to_string(),
        source,
    };
    let reader = SerialTransport::open(port, baud).map_err(open_error)?;
    let writer = reader.try_clone().map_err(open_error)?;
    let socket = SocketPath::new().map_err(SupervisorError::Spawn)?;
    let listener = UnixListener::bind(&socket.0).map_err(SupervisorError::Spawn)?;
    let exe = std::env::current_exe().map_err(SupervisorError::Spawn)?;
    let mut child = Command::new(exe)
        .args(loop_args)
        .arg("--relay")
        .arg(&socket.0)
        .spawn()
        .map_err(SupervisorError::Spawn)?;
    tracing::debug!(pid = child.id(), "control loop started");
    let stream = match accept(&listener, &mut child, HostClock, &*stop)? {
        Accepted::Stream(stream) => stream,
        Accepted::Ended(status) => {
            return Ok(Supervised {
                status,
                relay: None,
            });
        }
    };
    let pass_on = pass_stop_on(stop, child.id());
    let report = relay_stream(reader, writer, stream, RelayConfig { watchdog, link });
    pass_on.store(true, Ordering::Relaxed);
    let status = child.wait().map_err(SupervisorError::Spawn)?;
    Ok(Supervised {
        status,
        relay: report,
    })
}

fn relay_stream(
    reader: SerialTransport,
    writer: SerialTransport,
    stream: UnixStream,
    config: RelayConfig,
) -> Option<RelayReport> {
    let to_loop = match stream.try_clone() {
        Ok(clone) => clone,
        Err(error) => {
            tracing::error!(%error, "cannot relay to the control loop");
            return None;
        }
    };
    if let Err(error) = stream.set_read_timeout(Some(SOCKET_POLL)) {
        tracing::error!(%error, "cannot relay to the control loop");
        return None;
    }
    Some(relay(reader, writer, stream, to_loop, config, HostClock))
}

enum Accepted {
    Stream(UnixStream),
    Ended(ExitStatus),
}

/// Waits on `clock` for the loop to connect, or to end first (bad input it reports
/// itself). A loop that does not connect within [`CONNECT_WAIT`], or a stop asked
/// meanwhile, is killed: it has not touched the robot.
fn accept(
    listener: &UnixListener,
    child: &mut Child,
    mut clock: impl Clock,
    stop: &dyn Cancel,
) -> Result<Accepted, SupervisorError> {
    listener
        .set_nonblocking(true)
        .map_err(SupervisorError::Spawn)?;
    let give_up = clock.now() + CONNECT_WAIT;
    loop {
        match listener.accept() {
            Ok((stream, _)) => {
                stream
                    .set_nonblocking(false)
                    .map_err(SupervisorError::Spawn)?;
                return Ok(Accepted::Stream(stream));
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
            Err(e) => return Err(SupervisorError::Spawn(e)),
        }
        if let Some(status) = child.try_wait().map_err(SupervisorError::Spawn)? {
            return Ok(Accepted::Ended(status));
        }
        let now = clock.now();
        if now >= give_up {
            let _ = child.kill();
            let _ = child.wait();
            return Err(SupervisorError::NoConnection(CONNECT_WAIT));
        }
        if clock.wait_until((now + POLL).min(give_up), stop) == Waited::Cancelled {
            let _ = child.kill();
            let status = child.wait().map_err(SupervisorError::Spawn)?;
            return Ok(Accepted::Ended(status));
        }
    }
}

/// Sends the loop SIGTERM once `stop` is set (until the returned flag says the relay
/// is over): a signal for the supervisor alone, `kill PID`, must still end the loop's
/// run cleanly. A Ctrl-C at the terminal reaches both processes anyway.
fn pass_stop_on(stop: Arc<AtomicBool>, pid: u32) -> Arc<AtomicBool> {
    let over = Arc::new(AtomicBool::new(false));
    let over_here = over.clone();
    let spawned = std::thread::Builder::new()
        .name("pass-stop-on".into())
        .spawn(move || {
            let mut clock = HostClock;
            let either = (&*stop, &*over_here);
            while clock.wait_until(Time::MAX, &either) == Waited::Reached {}
            if !over_here.load(Ordering::Relaxed)
                && let Ok(pid) = libc::pid_t::try_from(pid)
            {
                // SAFETY: kill has no memory effects; the pid is our child's,
                // which is not reaped before the relay is over.
                unsafe { libc::kill(pid, libc::SIGTERM) };
            }
        });
    if let Err(error) = spawned {
        tracing::warn!(%error, "a stop of the supervisor will not reach the control loop");
    }
    over
}

/// A socket path of this process's own, removed when dropped.
struct SocketPath(PathBuf);

impl SocketPath {
    fn new() -> std::io::Result<Self> {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos());
        let path = std::env::temp_dir().join(format!(
            "khepera-tracker-{}-{nanos}.sock",
            std::process::id()
        ));
        remove_if_there(&path)?;
        Ok(Self(path))
    }
}

fn remove_if_there(path: &Path) -> std::io::Result<()> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
        _ => Ok(()),
    }
}

impl Drop for SocketPath {
    fn drop(&mut self) {
        let _ = remove_if_there(&self.0);
    }
}

#[cfg(test)]
mod tests {
    use std::os::unix::process::ExitStatusExt;

    use tracker_core::time::{NeverCancelled, ReadClock};

    use super::*;
    use crate::clock::{CancelOnCheck, ManualClock};

    /// A control loop that never connects (nor ends by itself), on a listener of its
    /// own.
    fn silent_loop() -> (SocketPath, UnixListener, Child) {
        let socket = SocketPath::new().expect("a socket path");
        let listener = UnixListener::bind(&socket.0).expect("binds");
        let child = Command::new("sleep")
            .arg("600")
            .spawn()
            .expect("spawns sleep");
        (socket, listener, child)
    }

    fn killed(child: &mut Child) -> bool {
        child
            .try_wait()
            .expect("waits")
            .is_some_and(|status| status.signal() == Some(libc::SIGKILL))
    }

    #[test]
    fn a_loop_that_does_not_connect_is_killed_after_the_connect_wait() {
        let (_socket, listener, mut child) = silent_loop();
        let mut clock = ManualClock::starting_at(Time::from_millis(5000));
        let accepted = accept(&listener, &mut child, &mut clock, &NeverCancelled);
        assert!(
            matches!(accepted, Err(SupervisorError::NoConnection(wait)) if wait == CONNECT_WAIT),
            "{:?}",
            accepted.err()
        );
        assert_eq!(
            clock.now(),
            Time::from_millis(35_000),
            "gave up at the wait's end"
        );
        assert_eq!(clock.waits(), 3000, "looked every 10 ms");
        assert!(killed(&mut child), "the loop was killed and reaped");
    }

    #[test]
    fn a_stop_while_the_loop_connects_kills_it() {
        let (_socket, listener, mut child) = silent_loop();
        let mut clock = ManualClock::starting_at(Time::ZERO);
        let accepted = accept(&listener, &mut child, &mut clock, &CancelOnCheck::at(4));
        let Ok(Accepted::Ended(status)) = accepted else {
            panic!("a stop ends the wait with the loop's end");
        };
        assert_eq!(status.signal(), Some(libc::SIGKILL));
        assert_eq!(clock.waits(), 4, "the fourth look was cancelled");
    }

    #[test]
    fn a_loop_that_connects_is_accepted_before_any_wait() {
        let (socket, listener, mut child) = silent_loop();
        let _loop_side = UnixStream::connect(&socket.0).expect("connects");
        let mut clock = ManualClock::starting_at(Time::ZERO);
        let accepted = accept(&listener, &mut child, &mut clock, &NeverCancelled);
        assert!(matches!(accepted, Ok(Accepted::Stream(_))));
        assert_eq!(clock.waits(), 0);
        let _ = child.kill();
        let _ = child.wait();
    }
}
