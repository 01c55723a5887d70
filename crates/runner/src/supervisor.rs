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

use std::os::fd::{AsRawFd as _, FromRawFd as _};
use std::os::unix::process::CommandExt as _;

use hal_khepera::{
    BeatLine, HostClock, LinkConfig, LoopLine, RelayConfig, RelayReport, SerialTransport,
    SupervisorGuard, relay,
};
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
    #[error("--guard {spec}: {reason} (an internal option: the supervisor passes it)")]
    Guard { spec: String, reason: String },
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
    // The loop's guard: a handle on the port and the beat line, inherited.
    let stop_handle = reader.stop_handle().map_err(SupervisorError::Spawn)?;
    let (beat_line, loop_end) = UnixStream::pair().map_err(SupervisorError::Spawn)?;
    beat_line
        .set_nonblocking(true)
        .map_err(SupervisorError::Spawn)?;
    let inherited = [stop_handle.as_raw_fd(), loop_end.as_raw_fd()];
    let mut command = Command::new(exe);
    command
        .args(loop_args)
        .arg("--relay")
        .arg(&socket.0)
        .arg("--guard")
        .arg(format!("{},{}", inherited[0], inherited[1]));
    // SAFETY: between fork and exec only fcntl runs, which is async-signal-safe; it
    // lets the two descriptors live on in the loop (Rust opens every file
    // close-on-exec).
    unsafe {
        command.pre_exec(move || {
            for fd in inherited {
                if libc::fcntl(fd, libc::F_SETFD, 0) == -1 {
                    return Err(std::io::Error::last_os_error());
                }
            }
            Ok(())
        });
    }
    let mut child = command.spawn().map_err(SupervisorError::Spawn)?;
    drop((stop_handle, loop_end));
    tracing::debug!(pid = child.id(), "control loop started");
    let mut line = BeatLine::new(beat_line);
    let stream = match accept(&listener, &mut child, HostClock, &*stop, &mut line)? {
        Accepted::Stream(stream) => stream,
        Accepted::Ended(status) => {
            return Ok(Supervised {
                status,
                relay: None,
            });
        }
    };
    let pass_on = pass_stop_on(stop, child.id());
    let report = relay_stream(
        reader,
        writer,
        stream,
        RelayConfig { watchdog, link },
        &mut line,
    );
    pass_on.store(true, Ordering::Relaxed);
    let status = wait_beating(&mut child, HostClock, &mut line)?;
    Ok(Supervised {
        status,
        relay: report,
    })
}

/// The control loop's side of `--guard PORT_FD,LINE_FD`: adopts the port handle and
/// the beat line the supervisor passed down, and watches the supervisor on the host's
/// clock; on losing it, the guard stops the wheels and sets `stop`.
pub fn watch_supervisor(
    spec: &str,
    watchdog: Span,
    stop: Arc<AtomicBool>,
) -> Result<SupervisorGuard, SupervisorError> {
    let refuse = |reason: String| SupervisorError::Guard {
        spec: spec.to_string(),
        reason,
    };
    let fds: Vec<libc::c_int> = spec
        .split(',')
        .map(|part| part.trim().parse())
        .collect::<Result<_, _>>()
        .map_err(|e| refuse(format!("not two descriptor numbers: {e}")))?;
    let [port, line] = fds[..] else {
        return Err(refuse("not two descriptor numbers".into()));
    };
    if port < 3 || line < 3 || port == line {
        return Err(refuse("not two descriptors past stderr".into()));
    }
    // SAFETY: fcntl, isatty and fstat only look at the descriptors.
    let (port_ok, line_ok) = unsafe {
        let mut stat: libc::stat = std::mem::zeroed();
        let line_is_socket =
            libc::fstat(line, &mut stat) == 0 && (stat.st_mode & libc::S_IFMT) == libc::S_IFSOCK;
        (libc::isatty(port) == 1, line_is_socket)
    };
    if !port_ok {
        return Err(refuse(format!("descriptor {port} is not a terminal")));
    }
    if !line_ok {
        return Err(refuse(format!("descriptor {line} is not a socket")));
    }
    // SAFETY: both were checked open above, were passed to this process alone, and
    // are owned from here on (closed on exec again, so no child of the loop holds the
    // port).
    let (port, line) = unsafe {
        libc::fcntl(port, libc::F_SETFD, libc::FD_CLOEXEC);
        libc::fcntl(line, libc::F_SETFD, libc::FD_CLOEXEC);
        (
            std::fs::File::from_raw_fd(port),
            UnixStream::from_raw_fd(line),
        )
    };
    SupervisorGuard::start(line, port, watchdog, stop, HostClock)
        .map_err(|e| refuse(format!("cannot start the guard: {e}")))
}

/// Waits for the loop to end, beating meanwhile: a loop whose relay ended (a broken
/// port) is still writing its record, and must not take this supervisor for dead.
fn wait_beating(
    child: &mut Child,
    mut clock: impl Clock,
    line: &mut dyn LoopLine,
) -> Result<ExitStatus, SupervisorError> {
    loop {
        if let Some(status) = child.try_wait().map_err(SupervisorError::Spawn)? {
            return Ok(status);
        }
        line.beat(clock.now());
        let next = clock.now() + POLL;
        clock.wait_until(next, &tracker_core::time::NeverCancelled);
    }
}

fn relay_stream(
    reader: SerialTransport,
    writer: SerialTransport,
    stream: UnixStream,
    config: RelayConfig,
    line: &mut dyn LoopLine,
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
    Some(relay(
        reader, writer, stream, to_loop, config, HostClock, line,
    ))
}

enum Accepted {
    Stream(UnixStream),
    Ended(ExitStatus),
}

/// Waits on `clock` for the loop to connect, or to end first (bad input it reports
/// itself), beating on `line` meanwhile. A loop that does not connect within
/// [`CONNECT_WAIT`], or a stop asked meanwhile, is killed: it has not touched the
/// robot.
fn accept(
    listener: &UnixListener,
    child: &mut Child,
    mut clock: impl Clock,
    stop: &dyn Cancel,
    line: &mut dyn LoopLine,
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
        line.beat(now);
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
    use hal_khepera::NoLoopLine;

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
        let accepted = accept(
            &listener,
            &mut child,
            &mut clock,
            &NeverCancelled,
            &mut NoLoopLine,
        );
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
        let accepted = accept(
            &listener,
            &mut child,
            &mut clock,
            &CancelOnCheck::at(4),
            &mut NoLoopLine,
        );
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
        let accepted = accept(
            &listener,
            &mut child,
            &mut clock,
            &NeverCancelled,
            &mut NoLoopLine,
        );
        assert!(matches!(accepted, Ok(Accepted::Stream(_))));
        assert_eq!(clock.waits(), 0);
        let _ = child.kill();
        let _ = child.wait();
    }
}
