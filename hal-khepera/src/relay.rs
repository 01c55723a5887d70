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

use khepera_protocol::{Command, Reply, TERMINATOR};

use crate::error::KheperaError;
use crate::guard::LoopLine;
use crate::link::{Link, LinkConfig};
use crate::transport::Transport;
use tracker_core::time::{ReadClock, Span};

/// How often each side is polled for bytes (and the watchdog checked).
const POLL_SPAN: Span = Span::from_millis(10);

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelayConfig {
    /// The loop sending nothing for this long has its wheels stopped.
    pub watchdog: Span,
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
    /// The loop found this supervisor frozen and took the port over; the relay then
    /// wrote nothing more to it (no final stop either: the loop sent it).
    pub superseded: bool,
    /// The robot's port failed (unplugged, closed): reported once, and the relay ended.
    pub port_failed: Option<String>,
}

/// Relays between the robot's port (`robot` reads, `robot_writer` writes: two handles
/// on one port) and a control loop (`from_loop` must have a read time-out, so that a
/// read returns `TimedOut` or `WouldBlock` when nothing came; `Ok(0)` is its end)
/// until the loop's side closes, then stops the wheels and waits for the robot to
/// confirm. The watchdog and the final stop's time-outs run on `clock` (the host's
/// over a port; a test's moves as its `from_loop` waits).
///
/// On `line` the relay beats for the loop's guard, and it looks for the loop's notice
/// that it took the port over before every write to the port ([`crate::guard`]): a
/// supervisor resumed after a freeze must not replay the loop's queued commands.
pub fn relay<T: Transport + 'static, C: ReadClock + Clone + 'static>(
    robot: T,
    robot_writer: T,
    mut from_loop: impl Read,
    to_loop: impl Write + Send + 'static,
    config: RelayConfig,
    clock: C,
    line: &mut dyn LoopLine,
) -> RelayReport {
    let done = Arc::new(AtomicBool::new(false));
    let port_failed = Arc::new(std::sync::Mutex::new(None));
    let to_loop_thread = {
        let (done, port_failed) = (done.clone(), port_failed.clone());
        std::thread::Builder::new()
            .name("robot-to-loop".into())
            .spawn(move || robot_to_loop(robot, to_loop, &done, &port_failed))
    };
    let mut writer = robot_writer;
    let mut report = RelayReport {
        bytes_to_robot: 0,
        bytes_to_loop: 0,
        stalls: 0,
        wheels_stopped: Ok(()),
        superseded: false,
        port_failed: None,
    };
    let stop_line = Command::SetSpeed { left: 0, right: 0 }.encode();
    let mut last_from_loop = clock.now();
    let mut at_line_start = true;
    let mut tripped = false;
    let mut buf = [0u8; 512];
    loop {
        line.beat(clock.now());
        if done.load(Ordering::Relaxed) {
            // The reading thread found the port broken.
            break;
        }
        match from_loop.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => {
                if line.superseded() {
                    report.superseded = true;
                    break;
                }
                if let Err(error) = writer.write_all(&buf[..n]) {
                    tracing::error!(%error, "cannot write to the robot's port");
                    report.port_failed = Some(error.to_string());
                    break;
                }
                report.bytes_to_robot += n as u64;
                at_line_start = buf[n - 1] == TERMINATOR;
                last_from_loop = clock.now();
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
        let quiet = clock.now() - last_from_loop;
        if quiet > config.watchdog && !tripped {
            if line.superseded() {
                report.superseded = true;
                break;
            }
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
    if let Some(error) = port_failed.lock().unwrap_or_else(|p| p.into_inner()).take() {
        report.port_failed.get_or_insert(error);
    }
    if report.superseded || line.superseded() {
        report.superseded = true;
        report.wheels_stopped = Err(KheperaError::Superseded);
        return report;
    }
    report.wheels_stopped = match robot {
        Some(mut robot) => {
            // A robot that never sent a byte (nothing on the port) cannot confirm: it
            // gets the stop without the seconds of retries a confirmation would wait.
            if report.bytes_to_loop == 0 && !heard_anything(&mut robot) {
                stop_unconfirmed(&mut writer, at_line_start, config.link.baud)
            } else {
                stop_and_confirm(robot, writer, at_line_start, config.link, clock)
            }
        }
        None => Err(KheperaError::Io(io::Error::other(
            "the relay's reading thread failed",
        ))),
    };
    report
}

/// Copies the robot's bytes to the loop until `done`; returns the port's reading
/// handle and the bytes copied. A loop that is gone loses them, which is fine: only
/// the supervisor's own stop is still to be answered.
///
/// A port that fails to read (unplugged, closed) is reported once, in `port_failed`,
/// and ends the relay (`done`): retrying a dead port only floods the log.
fn robot_to_loop<T: Transport>(
    mut robot: T,
    mut to_loop: impl Write,
    done: &AtomicBool,
    port_failed: &std::sync::Mutex<Option<String>>,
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
            Err(error)
                if matches!(
                    error.kind(),
                    io::ErrorKind::Interrupted | io::ErrorKind::WouldBlock
                ) => {}
            Err(error) => {
                tracing::error!(%error, "cannot read the robot's port: ending the relay");
                *port_failed.lock().unwrap_or_else(|p| p.into_inner()) = Some(error.to_string());
                done.store(true, Ordering::Relaxed);
            }
        }
    }
    (robot, forwarded)
}

/// Whether anything is still arriving from the robot (the reading thread may have
/// ended before the robot's last bytes came).
fn heard_anything<T: Transport>(robot: &mut T) -> bool {
    let mut buf = [0u8; 64];
    robot.read_timeout(&mut buf, POLL_SPAN).is_ok_and(|n| n > 0)
}

/// Sends the stop and says that nothing answered.
fn stop_unconfirmed<T: Transport>(
    writer: &mut T,
    at_line_start: bool,
    baud: u32,
) -> Result<(), KheperaError> {
    let end_line: &[u8] = if at_line_start { &[] } else { &[TERMINATOR] };
    let stop = Command::SetSpeed { left: 0, right: 0 }.encode();
    writer.write_all(end_line)?;
    writer.write_all(&stop)?;
    Err(KheperaError::NoAnswer { baud, waited_ms: 0 })
}

/// Stops the wheels on a line of the supervisor's own and waits for the robot's `d`.
fn stop_and_confirm<T: Transport>(
    reader: T,
    writer: T,
    at_line_start: bool,
    config: LinkConfig,
    clock: impl ReadClock + 'static,
) -> Result<(), KheperaError> {
    let mut link = Link::new(Duplex { reader, writer }, clock, config);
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

#[cfg(test)]
mod tests {
    use std::sync::Mutex;

    use super::*;
    use crate::guard::NoLoopLine;
    use crate::transport::SharedClock;
    use tracker_core::time::Time;

    /// What the robot's port saw: each write and when, on the test's clock.
    #[derive(Default)]
    struct Port {
        writes: Vec<(Time, String)>,
        ready: Vec<u8>,
        failed_reads: u32,
    }

    /// One handle on the robot's port; the firmware answers each `D` with `d` at once.
    #[derive(Clone)]
    struct Robot {
        port: Arc<Mutex<Port>>,
        clock: SharedClock,
        /// Nothing on the port: no `d` ever comes.
        mute: bool,
        /// Every read fails, as a port whose device is gone.
        broken: bool,
    }

    impl Transport for Robot {
        fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
            if bytes.is_empty() {
                return Ok(());
            }
            let mut port = self.port.lock().expect("port");
            let text = String::from_utf8_lossy(bytes).into_owned();
            let stops = text.lines().filter(|l| l.starts_with('D')).count();
            port.writes.push((self.clock.now(), text));
            for _ in 0..stops * usize::from(!self.mute) {
                port.ready.extend_from_slice(b"d\r\n");
            }
            Ok(())
        }

        fn read_timeout(&mut self, buf: &mut [u8], timeout: Span) -> io::Result<usize> {
            if self.broken {
                self.port.lock().expect("port").failed_reads += 1;
                self.clock.advance(timeout);
                std::thread::yield_now();
                return Err(io::Error::from_raw_os_error(5));
            }
            if self.mute {
                self.clock.advance(timeout);
                std::thread::yield_now();
                return Ok(0);
            }
            let mut port = self.port.lock().expect("port");
            let n = buf.len().min(port.ready.len());
            buf[..n].copy_from_slice(&port.ready[..n]);
            port.ready.drain(..n);
            drop(port);
            if n == 0 {
                // The relay's reading thread polls: let the test's thread run.
                std::thread::yield_now();
            }
            Ok(n)
        }

        fn discard_input(&mut self) -> io::Result<()> {
            self.port.lock().expect("port").ready.clear();
            Ok(())
        }
    }

    /// The control loop's side: bytes, or a poll period of silence (the socket's read
    /// time-out, which moves the clock), then its end.
    enum Step {
        Send(&'static str),
        Quiet(u32),
        /// Silence with the clock standing, for at most this many looks: a relay
        /// that ends meanwhile (its port failed) does not get to the steps after.
        SilentWhileTheRelayRuns(u32),
    }

    struct Loop {
        steps: std::collections::VecDeque<Step>,
        clock: SharedClock,
    }

    impl Read for Loop {
        fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
            match self.steps.pop_front() {
                None => Ok(0),
                Some(Step::Send(text)) => {
                    buf[..text.len()].copy_from_slice(text.as_bytes());
                    Ok(text.len())
                }
                Some(Step::Quiet(polls)) => {
                    if polls > 1 {
                        self.steps.push_front(Step::Quiet(polls - 1));
                    }
                    self.clock.advance(POLL_SPAN);
                    Err(io::ErrorKind::WouldBlock.into())
                }
                Some(Step::SilentWhileTheRelayRuns(looks)) => {
                    if looks > 1 {
                        self.steps
                            .push_front(Step::SilentWhileTheRelayRuns(looks - 1));
                    }
                    // The relay's reading thread runs meanwhile.
                    std::thread::yield_now();
                    Err(io::ErrorKind::WouldBlock.into())
                }
            }
        }
    }

    fn relayed(steps: Vec<Step>) -> (RelayReport, Vec<(Time, String)>) {
        relayed_to(steps, false)
    }

    fn relayed_to(steps: Vec<Step>, mute: bool) -> (RelayReport, Vec<(Time, String)>) {
        let port = Arc::default();
        relayed_on(steps, mute, false, &mut NoLoopLine, &port)
    }

    /// A beat line whose loop took the port over after `superseded_after` looks.
    struct Line {
        beats: Vec<Time>,
        looks: u32,
        superseded_after: u32,
    }

    impl LoopLine for Line {
        fn beat(&mut self, now: Time) {
            self.beats.push(now);
        }

        fn superseded(&mut self) -> bool {
            self.looks += 1;
            self.looks > self.superseded_after
        }
    }

    fn relayed_on(
        steps: Vec<Step>,
        mute: bool,
        broken: bool,
        line: &mut dyn LoopLine,
        port: &Arc<Mutex<Port>>,
    ) -> (RelayReport, Vec<(Time, String)>) {
        let clock = SharedClock::new();
        let robot = Robot {
            port: port.clone(),
            clock: clock.clone(),
            mute,
            broken,
        };
        let from_loop = Loop {
            steps: steps.into(),
            clock: clock.clone(),
        };
        let config = RelayConfig {
            watchdog: Span::from_millis(100),
            link: LinkConfig {
                retries: 0,
                ..LinkConfig::default()
            },
        };
        let report = relay(
            robot.clone(),
            robot.clone(),
            from_loop,
            io::sink(),
            config,
            clock,
            line,
        );
        let writes = robot.port.lock().expect("port").writes.clone();
        (report, writes)
    }

    #[test]
    fn a_loop_quiet_past_the_watchdog_has_the_wheels_stopped_once_on_the_relay_s_clock() {
        let (report, writes) = relayed(vec![
            Step::Send("D,5,5\n"),
            Step::Quiet(15),
            Step::Send("H\n"),
            Step::Quiet(3),
        ]);
        let texts: Vec<&str> = writes.iter().map(|(_, t)| t.as_str()).collect();
        assert_eq!(
            texts,
            ["D,5,5\n", "D,0,0\n", "H\n", "D,0,0\n"],
            "{writes:?}"
        );
        // The stop came at the first poll past 100 ms of silence, not before.
        assert_eq!(writes[1].0, Time::from_millis(110));
        assert_eq!(report.stalls, 1);
        assert!(report.wheels_stopped.is_ok(), "{:?}", report.wheels_stopped);
        assert_eq!(report.bytes_to_robot, 8);
    }

    #[test]
    fn a_loop_that_speaks_within_the_watchdog_is_left_alone_until_it_ends() {
        let (report, writes) = relayed(vec![
            Step::Send("D,5,5\n"),
            Step::Quiet(10),
            Step::Send("D,5,5\n"),
            Step::Quiet(10),
        ]);
        let texts: Vec<&str> = writes.iter().map(|(_, t)| t.as_str()).collect();
        assert_eq!(texts, ["D,5,5\n", "D,5,5\n", "D,0,0\n"], "{writes:?}");
        assert_eq!(report.stalls, 0);
        // Its end stops the wheels, confirmed by the robot's d.
        assert!(report.wheels_stopped.is_ok());
    }

    #[test]
    fn a_robot_that_never_answered_gets_its_stop_without_a_wait_for_confirmation() {
        let (report, writes) = relayed_to(vec![Step::Send("B\n"), Step::Quiet(2)], true);
        let texts: Vec<&str> = writes.iter().map(|(_, t)| t.as_str()).collect();
        assert_eq!(texts, ["B\n", "D,0,0\n"], "{writes:?}");
        assert!(
            matches!(
                report.wheels_stopped,
                Err(KheperaError::NoAnswer { baud: 9600, .. })
            ),
            "{:?}",
            report.wheels_stopped
        );
        // The reading thread's polls move the shared clock too: well under a second,
        // not the seconds a confirmation's retries take.
        assert!(writes[1].0 < Time::from_millis(1000), "{writes:?}");
    }

    #[test]
    fn a_superseded_relay_writes_nothing_more_to_the_port() {
        // The loop's second command waits in the socket when the supervisor resumes
        // from a freeze to find the loop's notice: it is not replayed, and no final
        // stop follows.
        let mut line = Line {
            beats: Vec::new(),
            looks: 0,
            superseded_after: 1,
        };
        let port = Arc::default();
        let steps = vec![
            Step::Send("D,5,5\n"),
            Step::Quiet(3),
            Step::Send("D,9,9\n"),
            Step::Quiet(3),
        ];
        let (report, writes) = relayed_on(steps, false, false, &mut line, &port);
        let texts: Vec<&str> = writes.iter().map(|(_, t)| t.as_str()).collect();
        assert_eq!(texts, ["D,5,5\n"], "{writes:?}");
        assert!(report.superseded);
        assert!(matches!(
            report.wheels_stopped,
            Err(KheperaError::Superseded)
        ));
        // It beat on every pass until then.
        assert_eq!(line.beats.len(), 5, "{:?}", line.beats);
    }

    #[test]
    fn a_port_that_fails_is_reported_once_and_ends_the_relay() {
        let port = Arc::default();
        // The loop would go on for ten seconds of polls.
        let steps = vec![
            Step::Send("D,5,5\n"),
            Step::SilentWhileTheRelayRuns(1_000_000),
            Step::Quiet(1000),
        ];
        let (report, writes) = relayed_on(steps, false, true, &mut NoLoopLine, &port);
        assert!(
            report
                .port_failed
                .as_deref()
                .is_some_and(|e| e.contains("os error 5")),
            "{:?}",
            report.port_failed
        );
        let failed_reads = port.lock().expect("port").failed_reads;
        // The reading thread's one failure, and the final stop's (bounded) tries.
        assert!(failed_reads < 10, "{failed_reads} reads of a dead port");
        // Ended at once: the final stop went out within a second of the loop's
        // command, not after the loop's ten seconds.
        let last = writes.last().expect("the final stop");
        assert!(last.1.contains("D,0,0"), "{writes:?}");
        assert!(last.0 < Time::from_millis(1000), "{writes:?}");
    }
}
