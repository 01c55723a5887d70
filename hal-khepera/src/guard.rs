//! The control loop and its supervisor watch each other, so that whichever process
//! survives stops the wheels: the Khepera II firmware has no command time-out.
//!
//! - The supervisor watches the loop through the relay ([`crate::relay`]): a loop that
//!   dies closes its socket, and a loop that sends nothing for the watchdog period (its
//!   commands, every cycle, are its heartbeat) has the wheels stopped.
//! - The loop watches the supervisor through a second line, the beat line, on which
//!   the relay writes a beat every [`BEAT_PERIOD`]. A line that closes (the supervisor
//!   died: `kill -9`, a crash) or stays silent past the watchdog (it froze: SIGSTOP, a
//!   machine swapping) makes the loop take over: it writes a notice on the line, then
//!   the stop command on a handle of its own on the port, inherited from the
//!   supervisor (so no lock on the port stands in the way, and a frozen supervisor
//!   still holding the port does not either), and ends its run. It cannot hear the
//!   robot's answer (the supervisor may still hold the reading side), so it sends the
//!   stop [`STOP_REPEATS`] times.
//! - A supervisor that resumes after the loop took over finds the notice before it
//!   writes anything more to the port, and leaves the port alone.
//! - Both dead: nothing is left to stop the wheels, which keep the last command.
//!
//! One supervisor may serve several loops (a radio base serves every robot from one
//! port): each loop has its own relay, beat line and watchdog.

use std::io::{self, Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

use khepera_protocol::{Command, TERMINATOR};
use tracker_core::time::{ReadClock, Span, Time};

/// How often the supervisor's relay beats.
pub const BEAT_PERIOD: Span = Span::from_millis(100);
/// How long one look at the beat line waits.
const WATCH_POLL: Span = Span::from_millis(20);
/// How long a loop whose relay failed waits for its guard's verdict
/// ([`SupervisorGuard::verdict_after_failure`]).
pub const VERDICT_WAIT: Duration = Duration::from_millis(300);
/// The stop is sent this many times: nothing reads the robot's answer, and a lossy
/// line may garble one.
pub const STOP_REPEATS: usize = 3;
const BEAT: u8 = b'.';
/// The loop's notice that it took the port over.
const SUPERSEDED: u8 = b'!';

/// The supervisor's side of the beat line, as the relay uses it.
pub trait LoopLine {
    /// Sends a beat if one is due at `now`.
    fn beat(&mut self, now: Time);
    /// Whether the loop has taken the port over (it found this supervisor frozen or
    /// gone); once true, stays true.
    fn superseded(&mut self) -> bool;
}

/// A relay without a beat line (its loop does not watch it).
pub struct NoLoopLine;

impl LoopLine for NoLoopLine {
    fn beat(&mut self, _now: Time) {}

    fn superseded(&mut self) -> bool {
        false
    }
}

/// The supervisor's end of a beat line: `line` must not block (reads return
/// `WouldBlock` when nothing came).
pub struct BeatLine<L> {
    line: L,
    next_beat: Option<Time>,
    superseded: bool,
}

impl<L: Read + Write> BeatLine<L> {
    pub fn new(line: L) -> Self {
        Self {
            line,
            next_beat: None,
            superseded: false,
        }
    }
}

impl<L: Read + Write> LoopLine for BeatLine<L> {
    fn beat(&mut self, now: Time) {
        if self.next_beat.is_none_or(|due| now >= due) {
            // A full or closed line is the loop's to notice (a loop that is gone has
            // closed the relay too).
            let _ = self.line.write(&[BEAT]);
            self.next_beat = Some(now + BEAT_PERIOD);
        }
    }

    fn superseded(&mut self) -> bool {
        let mut buf = [0u8; 16];
        while !self.superseded {
            match self.line.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => self.superseded = buf[..n].contains(&SUPERSEDED),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(_) => break,
            }
        }
        self.superseded
    }
}

/// Why the loop took the port over.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SupervisorLost {
    /// The beat line closed: the supervisor's process is gone.
    Died,
    /// No beat for longer than the watchdog: the supervisor is frozen.
    Frozen { silent: Span },
}

impl std::fmt::Display for SupervisorLost {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Died => write!(f, "the supervisor died (its beat line closed)"),
            Self::Frozen { silent } => write!(
                f,
                "the supervisor froze (no heartbeat for {:.1} s)",
                silent.as_secs_f64()
            ),
        }
    }
}

/// What the loop did when it lost its supervisor.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TakeOver {
    pub lost: SupervisorLost,
    /// Whether the stop reached the port (sent, never confirmed); the error otherwise.
    pub stop_sent: Result<(), String>,
}

impl std::fmt::Display for TakeOver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.stop_sent {
            Ok(()) => write!(
                f,
                "{}: the control loop stopped the wheels itself (D,0,0 sent {STOP_REPEATS} times on the port, unconfirmed)",
                self.lost
            ),
            Err(error) => write!(
                f,
                "{}: the control loop could not stop the wheels ({error}): check the robot",
                self.lost
            ),
        }
    }
}

/// The loop's side of a beat line: reads what came within `timeout`; `Ok(0)` when
/// nothing did; an error (`UnexpectedEof` included) when the line is gone.
pub trait BeatSource {
    fn read_beats(&mut self, timeout: Span) -> io::Result<usize>;
}

impl BeatSource for std::os::unix::net::UnixStream {
    fn read_beats(&mut self, timeout: Span) -> io::Result<usize> {
        let wait =
            Duration::from_micros(timeout.as_micros().unsigned_abs()).max(Duration::from_millis(1));
        self.set_read_timeout(Some(wait))?;
        let mut buf = [0u8; 64];
        match self.read(&mut buf) {
            Ok(0) => Err(io::ErrorKind::UnexpectedEof.into()),
            Ok(n) => Ok(n),
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) =>
            {
                Ok(0)
            }
            Err(e) => Err(e),
        }
    }
}

/// Watches `source` until the supervisor is lost or `disarmed` is set. Silence is
/// judged only after a look that found nothing, so a loop that was itself frozen
/// (and finds the beats that came meanwhile waiting) is not fooled by its own pause.
pub fn watch(
    source: &mut impl BeatSource,
    clock: &impl ReadClock,
    watchdog: Span,
    disarmed: &AtomicBool,
) -> Option<SupervisorLost> {
    let mut last_beat = clock.now();
    while !disarmed.load(Ordering::Relaxed) {
        match source.read_beats(WATCH_POLL) {
            Ok(0) => {
                let silent = clock.now() - last_beat;
                if silent > watchdog {
                    return Some(SupervisorLost::Frozen { silent });
                }
            }
            Ok(_) => last_beat = clock.now(),
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(_) => return Some(SupervisorLost::Died),
        }
    }
    None
}

/// Takes the port over: the notice first (a supervisor that resumes then reads it
/// before it writes again), then the stop, on a fresh line.
pub fn take_over(line: &mut impl Write, port: &mut impl Write, lost: SupervisorLost) -> TakeOver {
    let _ = line.write_all(&[SUPERSEDED]);
    // A supervisor frozen half-way through a command: end its line first (the
    // firmware ignores an empty line).
    let mut bytes = vec![TERMINATOR];
    for _ in 0..STOP_REPEATS {
        bytes.extend(Command::SetSpeed { left: 0, right: 0 }.encode());
    }
    let stop_sent = port
        .write_all(&bytes)
        .and_then(|()| port.flush())
        .map_err(|e| e.to_string());
    TakeOver { lost, stop_sent }
}

struct Verdict {
    taken: Mutex<Option<TakeOver>>,
    changed: Condvar,
}

/// The loop's watch on its supervisor, on a thread of its own: on losing it, takes
/// the port over and sets `stop` so that the run ends.
pub struct SupervisorGuard {
    disarmed: Arc<AtomicBool>,
    verdict: Arc<Verdict>,
    thread: Mutex<Option<std::thread::JoinHandle<()>>>,
}

impl SupervisorGuard {
    /// Starts watching `line` (the loop's end of the beat line) on `clock`, with
    /// `port` (the loop's own handle on the robot's port) for the stop.
    pub fn start<L, P, C>(
        mut line: L,
        mut port: P,
        watchdog: Span,
        stop: Arc<AtomicBool>,
        clock: C,
    ) -> io::Result<Self>
    where
        L: BeatSource + Write + Send + 'static,
        P: Write + Send + 'static,
        C: ReadClock + Send + 'static,
    {
        let disarmed = Arc::new(AtomicBool::new(false));
        let verdict = Arc::new(Verdict {
            taken: Mutex::new(None),
            changed: Condvar::new(),
        });
        let thread = {
            let (disarmed, verdict) = (disarmed.clone(), verdict.clone());
            std::thread::Builder::new()
                .name("supervisor-guard".into())
                .spawn(move || {
                    let Some(lost) = watch(&mut line, &clock, watchdog, &disarmed) else {
                        return;
                    };
                    let taken = take_over(&mut line, &mut port, lost);
                    tracing::error!("{taken}");
                    stop.store(true, Ordering::SeqCst);
                    let mut slot = verdict.taken.lock().unwrap_or_else(|p| p.into_inner());
                    *slot = Some(taken);
                    verdict.changed.notify_all();
                })?
        };
        Ok(Self {
            disarmed,
            verdict,
            thread: Mutex::new(Some(thread)),
        })
    }

    /// What the guard did, if it took over.
    pub fn took_over(&self) -> Option<TakeOver> {
        self.lock().clone()
    }

    /// What the guard did, for a loop whose relay just failed: a supervisor that died
    /// closes the relay and the beat line at once, and the guard's look at its line
    /// comes a moment after the loop's failed read, so this waits up to
    /// [`VERDICT_WAIT`] for it.
    pub fn verdict_after_failure(&self) -> Option<TakeOver> {
        self.wait_for_take_over(VERDICT_WAIT)
    }

    /// Waits up to `limit` for the guard to take over.
    pub fn wait_for_take_over(&self, limit: Duration) -> Option<TakeOver> {
        let slot = self.lock();
        let (slot, _) = self
            .verdict
            .changed
            .wait_timeout_while(slot, limit, |taken| taken.is_none())
            .unwrap_or_else(|p| p.into_inner());
        slot.clone()
    }

    /// Stops watching (before the loop closes the relay, so that the supervisor's end
    /// is not taken for its death) and returns what the guard did, if anything.
    pub fn disarm(&self) -> Option<TakeOver> {
        self.disarmed.store(true, Ordering::SeqCst);
        let thread = self.thread.lock().unwrap_or_else(|p| p.into_inner()).take();
        if let Some(thread) = thread {
            let _ = thread.join();
        }
        self.took_over()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Option<TakeOver>> {
        self.verdict.taken.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl Drop for SupervisorGuard {
    fn drop(&mut self) {
        self.disarm();
    }
}

#[cfg(test)]
#[path = "guard_tests.rs"]
mod tests;
