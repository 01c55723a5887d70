//! Command and reply over a byte transport: time-outs, re-synchronisation and bounded
//! retries. What a line says is the protocol crate's business; this module only cuts
//! the byte stream into lines at LF (dropping a CR before it).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use tracker_core::time::{ReadClock, Span, Time};

use khepera_protocol::boot::{BANNER_START, is_banner_line};
use khepera_protocol::{Command, MAX_LINE_LEN, Reply};
use serde::{Deserialize, Serialize};

use crate::error::{KheperaError, is_disconnect};
use crate::reply_timer::{ReplyKind, ReplyTimer, SlackBounds};
use crate::transport::Transport;

pub use khepera_protocol::BITS_PER_CHAR;

#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkConfig {
    pub baud: u32,
    /// Time-out on top of the time the bytes take on the wire at `baud`: the most it
    /// may be, and what it is until a kind of command has answered a few times.
    pub reply_slack_ms: u64,
    /// The least the learnt time-out slack may be (see `reply_timer`); at or above
    /// `reply_slack_ms` the slack stays fixed at that.
    pub min_reply_slack_ms: u64,
    /// Further attempts after the first, for a time-out or a garbled reply.
    pub retries: u32,
    /// Quiet time that ends draining (after a bad reply, and the boot banner).
    pub drain_quiet_ms: u64,
    /// Longest time spent draining the boot banner after opening the port (its text
    /// and length are not documented).
    pub boot_drain_ms: u64,
    /// After a time-out, how long the robot is waited for to answer the marker (`B`)
    /// before anything else is sent: commands sent to a robot that stalls queue up
    /// behind it, and each can stall it again.
    pub stall_wait_ms: u64,
}

impl Default for LinkConfig {
    fn default() -> Self {
        Self {
            baud: 9600,
            reply_slack_ms: 150,
            // Above a USB serial adapter's usual 16 ms latency timer.
            min_reply_slack_ms: 25,
            retries: 3,
            drain_quiet_ms: 30,
            boot_drain_ms: 500,
            stall_wait_ms: 1200,
        }
    }
}

impl LinkConfig {
    /// Where the learnt reply slack is kept.
    pub fn slack_bounds(&self) -> SlackBounds {
        SlackBounds {
            floor: ms(self.min_reply_slack_ms),
            ceiling: ms(self.reply_slack_ms),
        }
    }

    /// Wire time of `chars` characters, to the microsecond.
    pub fn wire_time(&self, chars: usize) -> Span {
        // A zero baud rate is rejected by connect; max(1) keeps this from dividing by it.
        let micros = chars as f64 * f64::from(BITS_PER_CHAR) * 1e6 / f64::from(self.baud.max(1));
        Span::from_micros(micros.round() as i64)
    }
}

/// A configured number of milliseconds as a span.
fn ms(millis: u64) -> Span {
    Span::from_millis(i64::try_from(millis).unwrap_or(i64::MAX))
}

/// Stands for a line that ran past MAX_LINE_LEN without an end (never a real reply:
/// it is not ASCII).
const OVERLONG_MARKER: &[u8] = &[0xFF, 0x00];

/// The longest a wait goes on without a look at the link's cancel.
pub const CANCEL_SLICE: Span = Span::from_millis(100);

/// Characters' worth of wire time added to the slack for the quiet that ends a resync.
const RESYNC_QUIET_CHARS: usize = 16;

/// Counters of what the link has been through, for logs and the probe.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LinkStats {
    pub transactions: u64,
    pub retries: u64,
    pub stale_lines: u64,
    pub bytes_sent: u64,
    pub bytes_received: u64,
    /// Lines received that parse as a reply, whatever they answered: the robot is
    /// alive while they come (noise on a wrong baud rate does not parse).
    pub replies_received: u64,
    /// Boot banners seen after connecting: the robot reset.
    pub resets: u64,
    /// Attempts that got no whole reply within their time-out.
    pub timeouts: u64,
    /// Time-outs whose reply came late, during the quiet wait before the retry: the
    /// robot stalled. The other time-outs lost their reply (a drop).
    pub late_replies: u64,
    /// Time-outs that ended with half a line: the reply was cut short.
    pub partial_lines: u64,
    /// Replies that did not parse (damaged on the wire).
    pub garbled: u64,
    /// `Command not found` answers (the command was damaged on the way in).
    pub not_found: u64,
    /// Transactions ended by a reply that came after its time-out, kept rather than
    /// asked for again ([`late_answer_counts`]).
    pub late_answers_kept: u64,
    /// Transactions that failed after all their attempts.
    pub failed: u64,
    /// Times the link was re-synchronised after a failed transaction.
    pub resyncs: u64,
}

impl LinkStats {
    /// Time-outs whose reply never came.
    pub fn dropped_replies(&self) -> u64 {
        self.timeouts.saturating_sub(self.late_replies)
    }
}

pub struct Link<T: Transport> {
    transport: T,
    /// The clock the time-outs run on: the host's over a port, a simulated line's
    /// over an in-memory one.
    clock: Box<dyn ReadClock>,
    config: LinkConfig,
    pending: Vec<u8>,
    timer: ReplyTimer,
    /// When the attempt that the last transaction's reply answered was written, on
    /// the transport's clock: the robot reads its sensors as a command arrives.
    answered_sent_at: Option<Time>,
    /// How many settles the link has made: each marks with the next letter of
    /// [`MARKERS`].
    settles: usize,
    /// Set (Ctrl-C, SIGTERM): every wait ends within [`CANCEL_SLICE`] with
    /// [`KheperaError::Cancelled`], however long the time-outs are configured.
    cancel: Option<Arc<AtomicBool>>,
    /// No wait goes past this (a final stop's budget): reads then fail with
    /// [`KheperaError::OutOfTime`].
    hard_deadline: Option<Time>,
    pub stats: LinkStats,
}

/// What a drain threw away.
struct Drained {
    bytes: usize,
    /// The banner's first words were among them.
    banner: bool,
}

fn contains(haystack: &[u8], needle: &str) -> bool {
    haystack
        .windows(needle.len())
        .any(|window| window == needle.as_bytes())
}

/// When an attempt was written, and the wire time its time-out allowed.
#[derive(Debug, Clone, Copy)]
struct Sent {
    /// On the link's clock.
    at: Time,
    wire: Span,
}

/// What one attempt ended with.
enum Attempt {
    Reply(Reply),
    /// Worth sending again, with the error to report if no attempt succeeds.
    Retry(KheperaError),
}

impl<T: Transport> Link<T> {
    /// A link over `transport` whose time-outs run on `clock`.
    pub fn new(transport: T, clock: impl ReadClock + 'static, config: LinkConfig) -> Self {
        Self {
            transport,
            clock: Box::new(clock),
            config,
            pending: Vec::new(),
            timer: ReplyTimer::default(),
            answered_sent_at: None,
            settles: 0,
            cancel: None,
            hard_deadline: None,
            stats: LinkStats::default(),
        }
    }

    /// Makes every wait end soon after `cancel` is set (None: waits run their course).
    pub fn set_cancel(&mut self, cancel: Option<Arc<AtomicBool>>) {
        self.cancel = cancel;
    }

    /// Bounds every wait to end by `deadline` on the link's clock (None: no bound).
    pub fn set_deadline(&mut self, deadline: Option<Time>) {
        self.hard_deadline = deadline;
    }

    pub fn config(&self) -> &LinkConfig {
        &self.config
    }

    /// The time on the link's clock, which its time-outs run on.
    pub fn now(&self) -> Time {
        self.clock.now()
    }

    /// When the robot took the reading that the last successful transaction returned,
    /// on the transport's clock: when the attempt it answered was written. After a
    /// lost reply the robot answered the retry, so its camera image (or its counters)
    /// are of the retry's time, not the first attempt's; a late reply kept
    /// ([`LinkStats::late_answers_kept`]) answers the attempt before the markers.
    pub fn last_answer_written_at(&self) -> Option<Time> {
        self.answered_sent_at
    }

    /// How long ago `at` (on the link's clock) was; never negative.
    fn since(&self, at: Time) -> Span {
        (self.clock.now() - at).max(Span::ZERO)
    }

    /// Reads and throws away input until the line has been quiet for the drain time
    /// or `at_most` has passed (the boot banner after opening the port): how many
    /// bytes, and whether a banner went by (the robot was switched on or reset just
    /// before).
    pub fn drain_boot(&mut self, at_most: Span) -> Result<(usize, bool), KheperaError> {
        let quiet = ms(self.config.drain_quiet_ms);
        let drained = self.drain_until_quiet(quiet, at_most)?;
        Ok((drained.bytes, drained.banner))
    }

    /// After a failed transaction: throws away whatever is still arriving (a late or
    /// partial reply) until the line has been quiet for a reply's time-out, so that
    /// the next command starts on a clean line. Returns whether a boot banner went by.
    pub fn discard_in_flight(&mut self) -> Result<bool, KheperaError> {
        self.stats.resyncs += 1;
        // As long as a short reply may take to start: its slack and a few characters.
        let quiet = self.config.wire_time(RESYNC_QUIET_CHARS) + ms(self.config.reply_slack_ms);
        let at_most = quiet + ms(self.config.boot_drain_ms);
        Ok(self.drain_until_quiet(quiet, at_most)?.banner)
    }

    /// Reads and throws away input until nothing has come for `quiet`, or `at_most`,
    /// noting whether a banner went by.
    fn drain_until_quiet(&mut self, quiet: Span, at_most: Span) -> Result<Drained, KheperaError> {
        let end = self.clock.now() + at_most;
        let mut buf = [0u8; 256];
        // The drained bytes' tail, enough to hold the banner's first words across reads.
        let mut tail = std::mem::take(&mut self.pending);
        let mut drained = Drained {
            bytes: tail.len(),
            banner: contains(&tail, BANNER_START),
        };
        while self.clock.now() < end {
            let n = self.read(&mut buf, quiet.min(end - self.clock.now()))?;
            if n == 0 {
                break;
            }
            drained.bytes += n;
            tail.extend_from_slice(&buf[..n]);
            drained.banner |= contains(&tail, BANNER_START);
            let keep = BANNER_START.len();
            if tail.len() > keep {
                tail.drain(..tail.len() - keep);
            }
        }
        Ok(drained)
    }

    /// The robot reset: let the rest of its banner go by and say so.
    fn reset_seen(&mut self, command: &Command) -> Result<Attempt, KheperaError> {
        let quiet = ms(self.config.drain_quiet_ms);
        self.drain_until_quiet(quiet, ms(self.config.boot_drain_ms))?;
        self.stats.resets += 1;
        Err(KheperaError::RobotReset {
            command: describe(command),
        })
    }

    /// Sends `command` once and returns its reply: for commands that must not be
    /// repeated (reading the radio buffer empties it), and a first contact, which must
    /// find out fast whether anything is there at all.
    pub fn transact_once(&mut self, command: &Command) -> Result<Reply, KheperaError> {
        self.transact_with(command, 0)
    }

    /// Sends `command` and returns its reply, retrying a bounded number of times.
    pub fn transact(&mut self, command: &Command) -> Result<Reply, KheperaError> {
        self.transact_with(command, self.config.retries)
    }

    fn transact_with(&mut self, command: &Command, retries: u32) -> Result<Reply, KheperaError> {
        // A value outside what the firmware takes never reaches the wire.
        let bytes = command
            .try_encode()
            .map_err(|error| KheperaError::InvalidCommand {
                command: describe(command),
                error,
            })?;
        self.stats.transactions += 1;
        let kind = ReplyKind::of(&bytes);
        let (wire, timeout) = self.attempt_timing(command, &bytes);
        let attempts = retries + 1;
        let mut last_error = None;
        // A stalled robot is waited for before every retry: a robot that stalls again
        // and again is slow, not gone, and each command sent to it meanwhile would
        // queue and may stall it once more. The transaction fails after its attempts;
        // the caller's outage budget counts the robot's silence, not its slowness.
        let stall_wait = ms(self.config.stall_wait_ms);
        self.answered_sent_at = None;
        let mut sent_at = self.clock.now();
        for attempt in 1..=attempts {
            if attempt > 1 {
                // Whatever is still arriving belongs to the failed attempt. After a
                // time-out the late reply may not have started yet: wait a whole
                // time-out of quiet for it, or it would be taken for the retry's answer
                // (same letter, older readings). A late answer that is still good
                // ends the transaction instead ([`late_answer_counts`]).
                if matches!(last_error, Some(KheperaError::Timeout { .. })) {
                    let first = (attempt == 2).then_some(Sent { at: sent_at, wire });
                    let marker = marker_for(command, self.settles);
                    self.settles = self.settles.wrapping_add(1);
                    if let Some(reply) =
                        self.settle_after_timeout(command, &marker, timeout, stall_wait, first)?
                    {
                        // The robot answers in order: a reply before the markers'
                        // answers the attempt they followed.
                        self.stats.late_answers_kept += 1;
                        self.answered_sent_at = Some(sent_at);
                        return Ok(reply);
                    }
                } else {
                    // A robot that reset while the last attempt waited prints its
                    // banner into this drain: the retry must not be taken for a clean
                    // answer.
                    let quiet = ms(self.config.drain_quiet_ms);
                    if self.drain_until_quiet(quiet, timeout + quiet)?.banner {
                        self.reset_seen(command)?;
                    }
                }
            }
            if attempt > 1 {
                self.stats.retries += 1;
            }
            self.write(&bytes)?;
            sent_at = self.clock.now();
            match self.await_reply(command, timeout, attempt)? {
                Attempt::Reply(reply) => {
                    // Only a first attempt's reply times the robot: after a retry it
                    // may answer either attempt.
                    if attempt == 1 {
                        let delay = (self.since(sent_at) - wire).max(Span::ZERO);
                        self.timer.observe(kind, delay, self.config.slack_bounds());
                    }
                    self.answered_sent_at = Some(sent_at);
                    return Ok(reply);
                }
                Attempt::Retry(error) => {
                    tracing::debug!(%error, attempt, "retrying {}", describe(command));
                    last_error = Some(error);
                }
            }
        }
        self.stats.failed += 1;
        Err(last_error.unwrap_or(KheperaError::Timeout {
            command: describe(command),
            attempts,
            timeout_ms: timeout.as_millis().max(0) as u64,
        }))
    }

    /// How long one attempt of `command` waits for its reply now: the wire time of
    /// the command and its longest reply, and the slack learnt for its kind. None for
    /// a command that cannot be encoded.
    pub fn reply_timeout(&self, command: &Command) -> Option<Span> {
        let bytes = command.try_encode().ok()?;
        Some(self.attempt_timing(command, &bytes).1)
    }

    /// The wire time of `command` (encoded as `bytes`) and its longest reply, and the
    /// attempt's whole time-out: that and the slack learnt for its kind.
    fn attempt_timing(&self, command: &Command, bytes: &[u8]) -> (Span, Span) {
        let wire = self
            .config
            .wire_time(bytes.len() + command.longest_reply_len());
        let slack = self
            .timer
            .slack(ReplyKind::of(bytes), self.config.slack_bounds());
        (wire, wire + slack)
    }

    /// Sends `B` once and waits for its answer as long as a stalled robot is waited
    /// for (`stall_wait_ms` beyond the time-out), skipping what is still in flight:
    /// bringing a link back must not pile commands up behind a robot that is busy,
    /// since each of them may stall it again.
    pub fn await_robot(&mut self) -> Result<Reply, KheperaError> {
        let command = Command::Versions;
        let bytes = command.encode();
        self.stats.transactions += 1;
        let timeout = self
            .config
            .wire_time(bytes.len() + command.longest_reply_len())
            + ms(self.config.reply_slack_ms + self.config.stall_wait_ms);
        self.write(&bytes)?;
        match self.await_reply(&command, timeout, 1)? {
            Attempt::Reply(reply) => Ok(reply),
            Attempt::Retry(error) => {
                self.stats.failed += 1;
                Err(error)
            }
        }
    }

    /// After a time-out, makes sure the late reply (if it comes at all) is not taken
    /// for the retry's: the robot answers in order, so `marker` is sent (`B`, `E`, `K` or
    /// `N` in turn: see [`marker_for`]) and everything before its answer belongs to the
    /// failed attempt. A reply dropped on the
    /// way costs one short round trip instead of a whole time-out of quiet. A robot
    /// that stalls is waited for (up to `stall_wait`) until it answers the marker. The marker is sent a second time in case its own
    /// answer was lost, and no more: every command sent to a stalled robot queues
    /// behind it, and each may stall it again. When no marker is answered, a whole
    /// time-out of quiet is waited for instead. `first` is the first attempt, whose
    /// late reply times the robot. Returns the late reply when it answers `command`
    /// and [`late_answer_counts`] for it: the transaction is then done.
    fn settle_after_timeout(
        &mut self,
        command: &Command,
        marker: &Command,
        timeout: Span,
        stall_wait: Span,
        first: Option<Sent>,
    ) -> Result<Option<Reply>, KheperaError> {
        let mut answer = None;
        // Half a reply that never ended would swallow the marker's answer.
        self.pending.clear();
        let marker_bytes = marker.encode();
        let (_, marker_timeout) = self.attempt_timing(marker, &marker_bytes);
        let give_up = self.clock.now() + timeout + stall_wait;
        let mut late = false;
        for marker_sent in 1..=2 {
            self.write(&marker_bytes)?;
            let deadline = if marker_sent == 1 {
                self.clock.now() + marker_timeout
            } else {
                give_up.max(self.clock.now() + marker_timeout)
            };
            while let Some(line) = self.read_line(deadline)? {
                if line.is_empty() {
                    continue;
                }
                if is_banner_line(&line) {
                    self.reset_seen(command)?;
                }
                let marks = |r: &Reply| r.answers(marker);
                if Reply::parse(&line).is_ok_and(|r| marks(&r)) || salvage(&line, marks).is_some() {
                    if late {
                        self.stats.late_replies += 1;
                    }
                    return Ok(answer);
                }
                let answers = |r: &Reply| r.answers(command);
                let late_answer = Reply::parse(&line)
                    .ok()
                    .filter(answers)
                    .or_else(|| salvage(&line, answers));
                if answer.is_none() && late_answer_counts(command) {
                    answer = late_answer.clone();
                }
                if let Some(sent) = first
                    && !late
                    && late_answer.is_some()
                {
                    // A slow robot, not a lost reply: learn how slow (a stall's
                    // delay is beyond the ceiling and ignored).
                    let delay = (self.since(sent.at) - sent.wire).max(Span::ZERO);
                    let kind = ReplyKind::of(&command.encode());
                    self.timer.observe(kind, delay, self.config.slack_bounds());
                }
                late = true;
                self.stats.stale_lines += 1;
            }
            if self.clock.now() >= give_up {
                break;
            }
        }
        let drained = self.drain_until_quiet(timeout, timeout + timeout)?;
        if late || drained.bytes > 0 {
            self.stats.late_replies += 1;
        }
        if drained.banner {
            self.reset_seen(command)?;
        }
        Ok(answer)
    }

    /// Reads lines until one answers `command` or the time-out passes. Lines that are
    /// well formed but answer something else are left-overs of an earlier, timed-out
    /// command: skipping them is how the link re-synchronises.
    fn await_reply(
        &mut self,
        command: &Command,
        timeout: Span,
        attempt: u32,
    ) -> Result<Attempt, KheperaError> {
        let deadline = self.clock.now() + timeout;
        loop {
            let Some(line) = self.read_line(deadline)? else {
                self.stats.timeouts += 1;
                if !self.pending.is_empty() {
                    self.stats.partial_lines += 1;
                }
                return Ok(Attempt::Retry(KheperaError::Timeout {
                    command: describe(command),
                    attempts: attempt,
                    timeout_ms: timeout.as_millis().max(0) as u64,
                }));
            };
            if line.is_empty() {
                continue;
            }
            if line == OVERLONG_MARKER {
                self.stats.garbled += 1;
                return Ok(Attempt::Retry(KheperaError::LineTooLong {
                    max: MAX_LINE_LEN,
                }));
            }
            if is_banner_line(&line) {
                // The robot reset (any banner line says so: its first may be garbled):
                // it lost this command and its state. The caller must set it up again.
                return self.reset_seen(command);
            }
            match Reply::parse(&line) {
                Ok(reply) if reply.answers(command) => return Ok(Attempt::Reply(reply)),
                _ if let Some(reply) = salvage(&line, |r| r.answers(command)) => {
                    self.stats.stale_lines += 1;
                    return Ok(Attempt::Reply(reply));
                }
                Ok(Reply::CommandNotFound) => {
                    // A command garbled on the way in looks unknown: worth a retry.
                    self.stats.not_found += 1;
                    return Ok(Attempt::Retry(KheperaError::CommandNotFound {
                        command: describe(command),
                        attempts: attempt,
                    }));
                }
                Ok(Reply::Error(message)) => {
                    return Ok(Attempt::Retry(KheperaError::Rejected {
                        command: describe(command),
                        message,
                    }));
                }
                Ok(_) => self.stats.stale_lines += 1,
                Err(error) => {
                    self.stats.garbled += 1;
                    return Ok(Attempt::Retry(KheperaError::Garbled {
                        command: describe(command),
                        line: String::from_utf8_lossy(&line).into_owned(),
                        error,
                        attempts: attempt,
                    }));
                }
            }
        }
    }

    /// The next line without its CR LF, or None at the deadline.
    fn read_line(&mut self, deadline: Time) -> Result<Option<Vec<u8>>, KheperaError> {
        let mut buf = [0u8; 512];
        loop {
            if let Some(end) = self.pending.iter().position(|&b| b == b'\n') {
                let mut line: Vec<u8> = self.pending.drain(..=end).collect();
                line.pop();
                while line.last() == Some(&b'\r') {
                    line.pop();
                }
                tracing::trace!(line = %String::from_utf8_lossy(&line), "received");
                if Reply::parse(&line).is_ok() {
                    self.stats.replies_received += 1;
                }
                return Ok(Some(line));
            }
            if self.pending.len() > MAX_LINE_LEN {
                // A lost line end: throw the run-on line away; the caller retries.
                self.pending.clear();
                return Ok(Some(Vec::from(OVERLONG_MARKER)));
            }
            let now = self.clock.now();
            if now >= deadline {
                return Ok(None);
            }
            let n = self.read(&mut buf, deadline - now)?;
            self.pending.extend_from_slice(&buf[..n]);
        }
    }

    /// Waits `span` on the transport's clock, keeping what arrives meanwhile for the
    /// next transaction (which skips it as stale): a pause between commands that a
    /// simulated transport passes without sleeping.
    pub fn pause(&mut self, span: Span) -> Result<(), KheperaError> {
        let end = self.clock.now() + span;
        let mut buf = [0u8; 512];
        loop {
            let now = self.clock.now();
            if now >= end {
                return Ok(());
            }
            let n = self.read(&mut buf, end - now)?;
            // Bounded as a line is: a run-on line is thrown away when it is read.
            if self.pending.len() + n <= 2 * MAX_LINE_LEN {
                self.pending.extend_from_slice(&buf[..n]);
            }
        }
    }

    /// Writes bytes that are not a command (a line end that closes a half-sent one).
    pub fn write_raw(&mut self, bytes: &[u8]) -> Result<(), KheperaError> {
        self.write(bytes)
    }

    /// Reads what comes within `timeout`, in slices of at most [`CANCEL_SLICE`] when
    /// the link can be cancelled, and never past its hard deadline.
    fn read(&mut self, buf: &mut [u8], timeout: Span) -> Result<usize, KheperaError> {
        let mut end = self.clock.now() + timeout;
        if let Some(deadline) = self.hard_deadline {
            if self.clock.now() >= deadline {
                return Err(KheperaError::OutOfTime);
            }
            end = end.min(deadline);
        }
        let Some(cancel) = self.cancel.clone() else {
            return self.read_once(buf, end - self.clock.now());
        };
        loop {
            if cancel.load(Ordering::Relaxed) {
                return Err(KheperaError::Cancelled);
            }
            let left = end - self.clock.now();
            let n = self.read_once(buf, left.min(CANCEL_SLICE))?;
            if n > 0 || self.clock.now() >= end {
                return Ok(n);
            }
        }
    }

    fn read_once(&mut self, buf: &mut [u8], timeout: Span) -> Result<usize, KheperaError> {
        match self.transport.read_timeout(buf, timeout) {
            Ok(n) => {
                self.stats.bytes_received += n as u64;
                Ok(n)
            }
            Err(e) if is_disconnect(&e) => Err(KheperaError::Disconnected),
            Err(e) => Err(KheperaError::Io(e)),
        }
    }

    fn write(&mut self, bytes: &[u8]) -> Result<(), KheperaError> {
        tracing::trace!(bytes = %String::from_utf8_lossy(bytes).trim_end(), "sent");
        match self.transport.write_all(bytes) {
            Ok(()) => {
                self.stats.bytes_sent += bytes.len() as u64;
                Ok(())
            }
            Err(e) if is_disconnect(&e) => Err(KheperaError::Disconnected),
            Err(e) => Err(KheperaError::Io(e)),
        }
    }
}

/// The commands that mark the end of a failed attempt's replies, in turn: `B`, a speed
/// read (`E`), a motion status (`K`), the proximity sensors (`N`). None changes
/// anything on the robot.
const MARKERS: [Command; 4] = [
    Command::Versions,
    Command::ReadSpeed,
    Command::MotionStatus,
    Command::ReadProximity,
];

/// The marker of the link's `settle`-th settle (from 0), never `command` itself. A
/// stall longer than a settle's wait holds its markers back behind what follows,
/// and their answers come during later settles, of this transaction or the next:
/// with one letter, a later settle would take an earlier one's answer for its own
/// and the retry after it would be answered by an attempt before (counters seconds
/// old, dated now). Markers in turn are confused only three or four settles apart.
fn marker_for(command: &Command, settle: usize) -> Command {
    let others = || MARKERS.iter().filter(|marker| *marker != command);
    let index = settle % others().count();
    others().nth(index).cloned().unwrap_or(Command::Versions)
}

/// A reply at the end of a line that a cut-short line ran into: a reply that lost its
/// line end is glued to the next one (`b,5.02t,2,m,51,...`), which starts at one of the
/// line's letters. The last such tail that parses and is `wanted` is the real reply.
/// Whether a reply that comes after its attempt timed out (a stalled robot) still
/// answers the transaction. A command with an effect was carried out: sending it
/// again costs another reply that may stall the robot again. A camera image or a
/// radio frame is what the robot held when the command arrived, right after the
/// caller stamped its cycle, and a radio read thrown away loses its frame. Only the
/// motor and sensor readings are asked again: the caller stamps them when the call
/// returns, and an answer a second old would be stamped a second late.
fn late_answer_counts(command: &Command) -> bool {
    !matches!(
        command,
        Command::ReadPosition
            | Command::ReadSpeed
            | Command::MotionStatus
            | Command::ReadProximity
            | Command::ReadAmbient
            | Command::ReadAdc { .. }
            | Command::ReadBus { .. }
    )
}

fn salvage(line: &[u8], wanted: impl Fn(&Reply) -> bool) -> Option<Reply> {
    (1..line.len())
        .rev()
        .filter(|&i| {
            line[i].is_ascii_lowercase() && line.get(i + 1).is_none_or(|&next| next == b',')
        })
        .find_map(|i| Reply::parse(&line[i..]).ok().filter(|r| wanted(r)))
}

/// A command as text for messages, without its terminator.
pub fn describe(command: &Command) -> String {
    let bytes = command.encode();
    String::from_utf8_lossy(&bytes).trim_end().to_string()
}

impl<T: Transport> Link<T> {
    /// Sends a line that is not a protocol command (a text command such as `restart`)
    /// and returns the lines that come back until the line has been quiet for
    /// `quiet`, or `at_most` has passed.
    pub fn send_text(
        &mut self,
        bytes: &[u8],
        quiet: Span,
        at_most: Span,
    ) -> Result<Vec<String>, KheperaError> {
        self.pending.clear();
        self.write(bytes)?;
        let end = self.clock.now() + at_most;
        let mut lines = Vec::new();
        loop {
            let deadline = (self.clock.now() + quiet).min(end);
            match self.read_line(deadline)? {
                Some(line) if line == OVERLONG_MARKER => {}
                Some(line) if line.is_empty() => {}
                Some(line) => lines.push(String::from_utf8_lossy(&line).into_owned()),
                None => return Ok(lines),
            }
        }
    }
}

#[cfg(test)]
#[path = "link_tests.rs"]
mod tests;
