//! The supervisor's side of a robot's serial port: it relays a control loop's bytes to
//! the robot and the robot's bytes back, and stops the wheels when the loop dies (its
//! side closes) or goes quiet for longer than the watchdog allows.
//!
//! A control loop runs as its own process so that nothing it does (a panic, a hang,
//! `kill -9`) can leave the robot driving: the real Khepera II firmware has no command
//! time-out. Two processes reading one tty would race for its bytes, so only the
//! supervisor holds the port; the loop talks to it through a byte stream.

use std::io::{self, Read, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use khepera_protocol::{Command, Reply, TERMINATOR};

use crate::error::KheperaError;
use crate::link::{Link, LinkConfig};
use crate::transport::{HostClock, Transport};
use tracker_core::time::Span;

/// How often each side is polled for bytes (and the watchdog checked).
const POLL: Duration = Duration::from_millis(10);
const POLL_SPAN: Span = Span::from_millis(10);

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelayConfig {
    /// The loop sending nothing for this long has its wheels stopped.
    pub watchdog: Duration,
    /// The link the supervisor uses itself, to stop the wheels and hear the `d`.
    pub link: LinkConfig,
}

/// What a relay did, once the loop's side has closed.
#[derive(Debug)]
pub struct RelayReport {
    pub bytes_to_robot: u64,
    pub bytes_to_loop: u64,
    /// Times the loop went quiet past the watchdog and the wheels were commanded to
    /// stop.
    pub stalls: u64,
    /// The final stop: Ok only when the robot's `d` confirmed it.
    pub wheels_stopped: Result<(), KheperaError>,
}

/// Relays between the robot's port (`robot` reads, `robot_writer` writes: two handles
/// on one port) and a control loop (`from_loop` must have a read time-out, so that a
/// read returns `TimedOut` or `WouldBlock` when nothing came; `Ok(0)` is its end)
/// until the loop's side closes, then stops the wheels and waits for the robot to
/// confirm.
pub fn relay<T: Transport + 'static>(
    robot: T,
    robot_writer: T,
    mut from_loop: impl Read,
    to_loop: impl Write + Send + 'static,
    config: RelayConfig,
) -> RelayReport {
    let done = Arc::new(AtomicBool::new(false));
    let to_loop_thread = {
        let done = done.clone();
        std::thread::Builder::new()
            .name("robot-to-loop".into())
            .spawn(move || robot_to_loop(robot, to_loop, &done))
    };
    let mut writer = robot_writer;
    let mut report = RelayReport {
        bytes_to_robot: 0,
        bytes_to_loop: 0,
        stalls: 0,
        wheels_stopped: Ok(()),
    };
    let stop_line = Command::SetSpeed { left: 0, right: 0 }.encode();
    let mut last_from_loop = Instant::now();
    let mut at_line_start = true;
    let mut tripped = false;
    let mut buf = [0u8; 512];
    loop {
        match from_loop.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => {
                if let Err(error) = writer.write_all(&buf[..n]) {
                    tracing::error!(%error, "cannot write to the robot's port");
                    break;
                }
                report.bytes_to_robot += n as u64;
                at_line_start = buf[n - 1] == TERMINATOR;
                last_from_loop = Instant::now();
                tripped = false;
            }
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) => {}
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(error) => {
                tracing::warn!(%error, "the control loop's side failed");
                break;
            }
        }
        let quiet = last_from_loop.elapsed();
        if quiet > config.watchdog && !tripped {
            tracing::warn!(
                quiet_s = quiet.as_secs_f64(),
                "the control loop is stalled: commanding the wheels to stop"
            );
            // A loop stuck half-way through a command: end its line first.
            let end_line: &[u8] = if at_line_start { &[] } else { &[TERMINATOR] };
            if let Err(error) = writer
                .write_all(end_line)
                .and_then(|()| writer.write_all(&stop_line))
            {
                tracing::error!(%error, "could not command the wheels to stop");
            }
            at_line_start = true;
            report.stalls += 1;
            tripped = true;
        }
    }
    done.store(true, Ordering::Relaxed);
    let robot = match to_loop_thread.map(|t| t.join()) {
        Ok(Ok((robot, forwarded))) => {
            report.bytes_to_loop = forwarded;
            Some(robot)
        }
        _ => None,
    };
    report.wheels_stopped = match robot {
        Some(robot) => stop_and_confirm(robot, writer, at_line_start, config.link),
        None => Err(KheperaError::Io(io::Error::other(
            "the relay's reading thread failed",
        ))),
    };
    report
}

/// Copies the robot's bytes to the loop until `done`; returns the port's reading
/// handle and the bytes copied. A loop that is gone loses them, which is fine: only
/// the supervisor's own stop is still to be answered.
fn robot_to_loop<T: Transport>(
    mut robot: T,
    mut to_loop: impl Write,
    done: &AtomicBool,
) -> (T, u64) {
    let mut buf = [0u8; 512];
    let mut forwarded = 0;
    let mut loop_open = true;
    while !done.load(Ordering::Relaxed) {
        match robot.read_timeout(&mut buf, POLL_SPAN) {
            Ok(0) => {}
            Ok(n) if loop_open => {
                if to_loop.write_all(&buf[..n]).is_err() {
                    loop_open = false;
                } else {
                    forwarded += n as u64;
                }
            }
            Ok(_) => {}
            Err(error) => {
                tracing::warn!(%error, "cannot read the robot's port");
                std::thread::sleep(POLL);
            }
        }
    }
    (robot, forwarded)
}

/// Stops the wheels on a line of the supervisor's own and waits for the robot's `d`.
fn stop_and_confirm<T: Transport>(
    reader: T,
    writer: T,
    at_line_start: bool,
    config: LinkConfig,
) -> Result<(), KheperaError> {
    let mut link = Link::new(Duplex { reader, writer }, HostClock, config);
    if !at_line_start {
        // Whatever the robot makes of half a command, its answer is skipped as stale.
        link.write_raw(&[TERMINATOR])?;
    }
    let command = Command::SetSpeed { left: 0, right: 0 };
    match link.transact(&command)? {
        Reply::Ack(b'd') => Ok(()),
        other => Err(KheperaError::Unexpected {
            command: "D,0,0".into(),
            reply: format!("{other:?}"),
        }),
    }
}

/// Two handles on one port as one transport.
struct Duplex<T> {
    reader: T,
    writer: T,
}

impl<T: Transport> Transport for Duplex<T> {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.writer.write_all(bytes)
    }

    fn read_timeout(&mut self, buf: &mut [u8], timeout: Span) -> io::Result<usize> {
        self.reader.read_timeout(buf, timeout)
    }

    fn discard_input(&mut self) -> io::Result<()> {
        self.reader.discard_input()
    }
}
