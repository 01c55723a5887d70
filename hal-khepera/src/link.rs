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
mod tests {
    use std::collections::VecDeque;

    use super::*;
    use khepera_protocol::{CameraCommand, RadioCommand};

    /// Answers every write with the next scripted reply, at once; `late` comes, once,
    /// this long after the first write.
    /// Its clock is simulated: a read that waits moves it, so nothing sleeps.
    struct Scripted {
        replies: VecDeque<&'static str>,
        ready: Vec<u8>,
        written: Vec<u8>,
        late: Option<(Span, &'static str)>,
        first_write: Option<Time>,
        /// When each write came, on the simulated clock.
        writes_at: Vec<Time>,
        clock: crate::transport::SharedClock,
        /// Set this flag once the clock reaches this time (a Ctrl-C mid-wait).
        cancel_at: Option<(Time, Arc<AtomicBool>)>,
    }

    impl Transport for Scripted {
        fn write_all(&mut self, bytes: &[u8]) -> std::io::Result<()> {
            self.written.extend_from_slice(bytes);
            let now = self.clock.now();
            self.writes_at.push(now);
            self.first_write.get_or_insert(now);
            if let Some(reply) = self.replies.pop_front() {
                self.ready.extend_from_slice(reply.as_bytes());
            }
            Ok(())
        }

        fn read_timeout(&mut self, buf: &mut [u8], timeout: Span) -> std::io::Result<usize> {
            if self.ready.is_empty() {
                let now = self.clock.now();
                // As a port does: wait up to the time-out for the late bytes.
                let due = self
                    .late
                    .zip(self.first_write)
                    .map(|((after, text), first)| (first + after, text));
                match due {
                    Some((at, text)) if at <= now + timeout => {
                        self.clock.advance_to(at);
                        self.ready.extend_from_slice(text.as_bytes());
                        self.late = None;
                    }
                    _ => self.clock.advance(timeout),
                }
            }
            if let Some((at, flag)) = &self.cancel_at
                && self.clock.now() >= *at
            {
                flag.store(true, Ordering::Relaxed);
            }
            let n = buf.len().min(self.ready.len());
            buf[..n].copy_from_slice(&self.ready[..n]);
            self.ready.drain(..n);
            Ok(n)
        }

        fn discard_input(&mut self) -> std::io::Result<()> {
            self.ready.clear();
            Ok(())
        }
    }

    /// What was written to the robot, as text.
    fn written(link: &Link<Scripted>) -> String {
        String::from_utf8(link.transport.written.clone()).expect("ASCII")
    }

    fn link(replies: &[&'static str]) -> Link<Scripted> {
        let transport = Scripted {
            replies: replies.iter().copied().collect(),
            ready: Vec::new(),
            written: Vec::new(),
            late: None,
            first_write: None,
            writes_at: Vec::new(),
            clock: crate::transport::SharedClock::new(),
            cancel_at: None,
        };
        let config = LinkConfig {
            retries: 1,
            drain_quiet_ms: 1,
            reply_slack_ms: 5,
            ..LinkConfig::default()
        };
        let clock = transport.clock.clone();
        Link::new(transport, clock, config)
    }

    /// A robot that never answers, behind the longest waits a team file allows (5 s
    /// of slack, 10 s of stall wait, 10 retries), and a stop asked at 3 s.
    fn silent_link_at_the_ceilings(cancel: Option<Arc<AtomicBool>>) -> Link<Scripted> {
        let mut link = link(&[]);
        link.config = LinkConfig {
            retries: 10,
            reply_slack_ms: 5_000,
            min_reply_slack_ms: 5_000,
            stall_wait_ms: 10_000,
            ..link.config
        };
        if let Some(flag) = &cancel {
            link.transport.cancel_at = Some((Time::from_millis(3_000), flag.clone()));
        }
        link.set_cancel(cancel);
        link
    }

    #[test]
    fn a_cancel_ends_a_wait_within_a_slice_whatever_the_time_outs() {
        let mut uncancelled = silent_link_at_the_ceilings(None);
        let error = uncancelled
            .transact(&Command::Versions)
            .expect_err("silence");
        assert!(matches!(error, KheperaError::Timeout { .. }), "{error}");
        // The premise: uncancelled, the waits run for minutes.
        assert!(
            uncancelled.now() > Time::from_millis(60_000),
            "{:?}",
            uncancelled.now()
        );

        let flag = Arc::new(AtomicBool::new(false));
        let mut link = silent_link_at_the_ceilings(Some(flag));
        let error = link.transact(&Command::Versions).expect_err("cancelled");
        assert!(matches!(error, KheperaError::Cancelled), "{error}");
        assert!(
            link.now() <= Time::from_millis(3_000) + CANCEL_SLICE,
            "ended at {:?}",
            link.now()
        );
    }

    #[test]
    fn a_deadline_bounds_every_wait() {
        let mut link = silent_link_at_the_ceilings(None);
        link.set_deadline(Some(Time::from_millis(1_000)));
        let error = link.transact(&Command::SetSpeed { left: 0, right: 0 });
        assert!(matches!(error, Err(KheperaError::OutOfTime)), "{error:?}");
        assert_eq!(link.now(), Time::from_millis(1_000));
    }

    #[test]
    fn a_reply_in_an_unknown_shape_names_the_command_and_the_line() {
        let mut link = link(&["b,5.02\r\n", "b,5.02\r\n"]);
        let error = link.transact(&Command::Versions).expect_err("a short b");
        let text = error.to_string();
        assert!(
            matches!(error, KheperaError::Garbled { attempts: 2, .. }),
            "{text}"
        );
        assert!(
            text.contains("reply to B") && text.contains("\"b,5.02\""),
            "{text}"
        );
        assert_eq!(link.stats.garbled, 2);
    }

    #[test]
    fn a_pause_waits_on_the_transport_s_clock_and_loses_nothing_that_arrives() {
        // A stray line waiting when the pause starts: the next transaction must see the
        // line as it would have without the pause.
        let stray = |paused: bool| {
            let mut link = link(&["h,3,4\r\n"]);
            link.transport.ready.extend_from_slice(b"h,1,2\r\n");
            if paused {
                link.pause(Span::from_millis(100)).expect("a pause");
                assert_eq!(link.now(), Time::from_millis(100));
                assert!(link.transport.ready.is_empty(), "read during the pause");
            }
            let reply = link.transact(&Command::ReadPosition).expect("H");
            (reply, link.stats.stale_lines)
        };
        assert_eq!(stray(true), stray(false));
        // Nothing waiting: the pause is its span on the clock, and nothing is written.
        let mut link = link(&[]);
        link.pause(Span::from_millis(250)).expect("a pause");
        assert_eq!(link.now(), Time::from_millis(250));
        assert!(written(&link).is_empty());
    }

    #[test]
    fn a_banner_mid_command_is_a_reset_and_its_tail_is_not_a_reply() {
        let mut link = link(&[
            "ROM of minirobot KHEPERA, Edoardo Franzi K-Team S.A. October 22, 1998 Rev. 5.01\r\nSerial Communication Protocol\r\n",
            "h,1,2\r\n",
        ]);
        let error = link.transact(&Command::ReadPosition).expect_err("a reset");
        assert!(matches!(error, KheperaError::RobotReset { .. }), "{error}");
        assert_eq!(link.stats.resets, 1);
        assert_eq!(
            link.transact(&Command::ReadPosition).expect("H"),
            Reply::Position { left: 1, right: 2 }
        );
    }

    #[test]
    fn a_banner_without_its_first_line_is_still_a_reset() {
        let mut link = link(&["Serial Communication Protocol\r\n", "h,1,2\r\n"]);
        let error = link.transact(&Command::ReadPosition).expect_err("a reset");
        assert!(matches!(error, KheperaError::RobotReset { .. }), "{error}");
    }

    #[test]
    fn a_banner_that_comes_while_a_retry_drains_is_a_reset_not_a_clean_answer() {
        // H gets no answer; the banner comes after its time-out, during the quiet wait
        // before the retry, whose answer would otherwise be taken as good.
        let mut link = link(&["", "h,0,0\r\n"]);
        let timeout = link
            .config
            .wire_time(2 + Command::ReadPosition.longest_reply_len())
            + Span::from_millis(link.config.reply_slack_ms as i64);
        link.transport.late = Some((
            timeout + Span::from_millis(2),
            "ROM of minirobot KHEPERA, Edoardo Franzi K-Team S.A. October 22, 1998 Rev. 5.01\r\n",
        ));
        let error = link.transact(&Command::ReadPosition).expect_err("a reset");
        assert!(matches!(error, KheperaError::RobotReset { .. }), "{error}");
        assert_eq!(link.stats.resets, 1);
    }

    #[test]
    fn after_a_time_out_a_marker_keeps_the_late_reply_from_being_taken_for_the_retrys() {
        // H gets no answer in time; the marker B brings the late h (older counters)
        // and then its b; the retry's own answer is the one returned.
        let mut link = link(&["", "h,1,1\r\nb,5.02,5.01\r\n", "h,2,2\r\n"]);
        assert_eq!(
            link.transact(&Command::ReadPosition).expect("H"),
            Reply::Position { left: 2, right: 2 }
        );
        let sent = written(&link);
        assert_eq!(sent, "H\nB\nH\n");
        let stats = link.stats;
        assert_eq!(
            (
                stats.timeouts,
                stats.late_replies,
                stats.stale_lines,
                stats.retries
            ),
            (1, 1, 1, 1)
        );
        assert_eq!(stats.dropped_replies(), 0);
    }

    #[test]
    fn a_late_answer_to_a_command_that_acted_ends_the_transaction() {
        // D is carried out when it arrives; only its answer stalled. Sending it again
        // would cost one more reply that may stall the robot again.
        let mut speed = link(&["", "d\r\nb,5.02,5.01\r\n", "d\r\n"]);
        assert_eq!(
            speed
                .transact(&Command::SetSpeed { left: 5, right: 5 })
                .expect("D"),
            Reply::Ack(b'd')
        );
        let sent = written(&speed);
        assert_eq!(sent, "D,5,5\nB\n");
        assert_eq!(speed.stats.late_answers_kept, 1);
        assert_eq!(speed.stats.retries, 0, "D was not sent again");
        assert_eq!((speed.stats.timeouts, speed.stats.late_replies), (1, 1));
        // A radio read keeps its frame the same way, rather than lose it to a retry.
        let mut radio = link(&[
            "",
            "t,4,r,1,16,17,6,145,212,42,14,226,247,171,71,0,128,1,0,135,179\r\nb,5.02,5.01\r\n",
        ]);
        let reply = radio
            .transact(&Command::Radio(RadioCommand::Read))
            .expect("T,4,R");
        assert!(matches!(reply, Reply::Radio(_)), "{reply:?}");
        assert_eq!(radio.stats.late_answers_kept, 1);
        // A reading is asked again (the test above): its caller stamps it on return.
        assert!(!late_answer_counts(&Command::ReadPosition));
        assert!(late_answer_counts(&Command::Camera(
            CameraCommand::Image4Bit
        )));
    }

    /// A 4-bit image reply, as the robot sends it.
    fn image_reply(trailer: &str) -> &'static str {
        let reply = Reply::Camera(khepera_protocol::CameraReply::Image4Bit([51; 32])).encode();
        let text = String::from_utf8(reply).expect("ASCII") + trailer;
        Box::leak(text.into_boxed_str())
    }

    #[test]
    fn the_reading_returned_is_dated_by_the_attempt_that_it_answers() {
        let camera = Command::Camera(CameraCommand::Image4Bit);
        // The first reply lost (the marker answered in its place): the image is the
        // retry's, taken when the retry came (the third write, after the marker).
        let mut lost = link(&["", "b,5.02,5.01\r\n", image_reply("")]);
        lost.transact(&camera).expect("the retry's image");
        let writes = lost.transport.writes_at.clone();
        assert_eq!(written(&lost), "T,2,M\nB\nT,2,M\n");
        assert!(writes[2] > writes[0]);
        assert_eq!(lost.last_answer_written_at(), Some(writes[2]));
        // A garbled first reply: the same.
        let mut garbled = link(&["t,2,m,5#\r\n", image_reply("")]);
        garbled.transact(&camera).expect("the retry's image");
        let writes = garbled.transport.writes_at.clone();
        assert_eq!(writes.len(), 2);
        assert!(writes[1] > writes[0]);
        assert_eq!(garbled.last_answer_written_at(), Some(writes[1]));
        // A stalled reply, kept: it answers the first attempt, whose image it is.
        let mut stalled = link(&["", image_reply("b,5.02,5.01\r\n")]);
        stalled.transact(&camera).expect("the late image");
        assert_eq!(stalled.stats.late_answers_kept, 1);
        let first = stalled.transport.writes_at[0];
        assert!(stalled.now() > first);
        assert_eq!(stalled.last_answer_written_at(), Some(first));
        // A transaction that fails dates nothing.
        let mut silent = link(&[]);
        silent.transact(&camera).expect_err("no reply");
        assert_eq!(silent.last_answer_written_at(), None);
    }

    #[test]
    fn a_transaction_s_settles_mark_with_b_then_e_then_k() {
        // Nothing answers: every settle sends its two markers, B the first time and E
        // the second, so the second cannot take the first's late `b` for its own.
        let mut link = link(&[]);
        link.config.retries = 2;
        link.transact(&Command::ReadPosition).expect_err("no reply");
        assert_eq!(written(&link), "H\nB\nB\nH\nE\nE\nH\n");
        // Three settles, three letters; one that reads the speed skips its own.
        let mut three = self::link(&[]);
        three.config.retries = 3;
        three
            .transact(&Command::ReadPosition)
            .expect_err("no reply");
        assert_eq!(written(&three), "H\nB\nB\nH\nE\nE\nH\nK\nK\nH\n");
        let mut speed = self::link(&[]);
        speed.config.retries = 3;
        speed.transact(&Command::ReadSpeed).expect_err("no reply");
        assert_eq!(written(&speed), "E\nB\nB\nE\nK\nK\nE\nN\nN\nE\n");
    }

    #[test]
    fn a_late_b_is_not_taken_for_the_second_settle_s_marker() {
        // H's reply and the first settle's markers come 1.8 s late, during the second
        // settle (the first gave up at 1.2 s): only the second's own marker (E) ends
        // it, and the retry's reply is the third H's, not the second's.
        let mut link = link(&["", "", "", "", "", "", "h,3,3\r\n"]);
        link.config.retries = 2;
        link.transport.late = Some((
            Span::from_millis(1800),
            "h,1,1\r\nb,5.02,5.01\r\nb,5.02,5.01\r\nh,2,2\r\ne,0,0\r\n",
        ));
        assert_eq!(
            link.transact(&Command::ReadPosition).expect("H"),
            Reply::Position { left: 3, right: 3 }
        );
        assert_eq!(written(&link), "H\nB\nB\nH\nE\nE\nH\n");
    }

    #[test]
    fn a_dropped_reply_costs_a_marker_round_trip_and_is_counted_as_dropped() {
        let mut link = link(&["", "b,5.02,5.01\r\n", "h,2,2\r\n"]);
        assert_eq!(
            link.transact(&Command::ReadPosition).expect("H"),
            Reply::Position { left: 2, right: 2 }
        );
        assert_eq!((link.stats.dropped_replies(), link.stats.failed), (1, 0));
    }

    #[test]
    fn a_transaction_that_fails_every_attempt_is_counted_and_a_resync_clears_the_line() {
        let mut link = link(&["", "", "", "", "h,9,9\r\n"]);
        link.transport.late = None;
        let error = link.transact(&Command::ReadPosition).expect_err("no reply");
        assert!(matches!(error, KheperaError::Timeout { .. }), "{error}");
        assert_eq!((link.stats.failed, link.stats.timeouts), (1, 2));
        // What comes after the failure is thrown away before the next command.
        link.transport.ready.extend_from_slice(b"h,9,9\r\n");
        assert!(!link.discard_in_flight().expect("drains"));
        assert_eq!(link.stats.resyncs, 1);
        assert!(link.transport.ready.is_empty());
    }

    #[test]
    fn an_out_of_range_command_is_refused_before_the_wire() {
        let mut link = link(&["i,3\r\n"]);
        let error = link
            .transact(&Command::ReadAdc { channel: 9 })
            .expect_err("channel 9");
        assert!(
            matches!(error, KheperaError::InvalidCommand { .. }),
            "{error}"
        );
        assert!(error.to_string().contains("I,9"), "{error}");
        assert!(link.transport.written.is_empty());
        assert_eq!(link.stats.transactions, 0);
    }

    #[test]
    fn a_reply_glued_to_a_cut_short_line_is_still_taken() {
        // The first H's reply loses its second half and its line end; the marker's
        // answer runs into it, then the retry's reply into a cut-short marker answer.
        let mut link = link(&["h,12", "b,5.02,5.01\r\n", "b,5.0h,7,8\r\n"]);
        assert_eq!(
            link.transact(&Command::ReadPosition).expect("H"),
            Reply::Position { left: 7, right: 8 }
        );
        assert_eq!(link.stats.partial_lines, 1);
        // A tail that answers something else is not taken for the reply.
        assert_eq!(
            salvage(b"h,1,2b,5.02,5.01", |r| matches!(r, Reply::Position { .. })),
            None
        );
        assert_eq!(
            salvage(b"b,5.0d", |r| matches!(r, Reply::Ack(b'd'))),
            Some(Reply::Ack(b'd'))
        );
    }

    #[test]
    fn a_marker_whose_answer_is_lost_is_sent_again() {
        // H gets no answer, nor does the first B (lost on the way); the second B is
        // answered, so the retry goes out without waiting out the stall time.
        let mut link = link(&["", "", "b,5.02,5.01\r\n", "h,2,2\r\n"]);
        assert_eq!(
            link.transact(&Command::ReadPosition).expect("H"),
            Reply::Position { left: 2, right: 2 }
        );
        let sent = written(&link);
        assert_eq!(sent, "H\nB\nB\nH\n");
        let stats = link.stats;
        assert_eq!((stats.transactions, stats.retries), (1, 1));
        assert_eq!((stats.late_replies, stats.dropped_replies()), (0, 1));
    }

    #[test]
    fn a_robot_that_answers_at_once_gets_a_shorter_time_out() {
        let mut replies = vec!["h,1,1\r\n"; 6];
        replies.push("d\r\n");
        let mut link = link(&replies);
        link.config.reply_slack_ms = 200;
        link.config.min_reply_slack_ms = 10;
        let read = Command::ReadPosition;
        let configured = link.reply_timeout(&read).expect("H encodes");
        for _ in 0..6 {
            link.transact(&read).expect("H");
        }
        let learnt = link.reply_timeout(&read).expect("H encodes");
        // Answers within microseconds: the floor, 190 ms less than the configured slack.
        assert_eq!(configured - learnt, Span::from_millis(190));
        // D has not answered yet: it keeps the configured slack.
        let wheels = Command::SetSpeed { left: 1, right: 1 };
        let before = link.reply_timeout(&wheels).expect("D encodes");
        assert_eq!(
            before - link.config.wire_time(6 + wheels.longest_reply_len()),
            Span::from_millis(200)
        );
    }

    #[test]
    fn a_reply_that_comes_after_a_learnt_time_out_lengthens_it() {
        let mut link = link(&["h,1,1\r\n"; 5]);
        link.config.baud = 115_200;
        link.config.reply_slack_ms = 200;
        link.config.min_reply_slack_ms = 10;
        let read = Command::ReadPosition;
        for _ in 0..5 {
            link.transact(&read).expect("H");
        }
        let short = link.reply_timeout(&read).expect("H encodes");
        // The next H answers 60 ms late: after its time-out, while the marker (whose
        // own time-out is still the configured 200 ms) waits.
        link.transport.first_write = None;
        link.transport.late = Some((Span::from_millis(60), "h,1,1\r\nb,5.02,5.01\r\n"));
        link.transport.replies = ["", "", "h,2,2\r\n"].into_iter().collect();
        assert_eq!(
            link.transact(&read).expect("H"),
            Reply::Position { left: 2, right: 2 }
        );
        let longer = link.reply_timeout(&read).expect("H encodes");
        assert!(
            longer > short + Span::from_millis(40),
            "{short:?} -> {longer:?}"
        );
    }

    #[test]
    fn a_stalled_robot_is_sent_two_markers_and_waited_for() {
        // H's reply and both markers' answers come 60 ms late, far past the time-outs
        // (13 ms at 115200 baud): no more markers pile up behind the stall.
        let mut link = link(&[]);
        link.config.baud = 115_200;
        link.config.stall_wait_ms = 400;
        link.transport.late = Some((
            Span::from_millis(60),
            "h,1,1\r\nb,5.02,5.01\r\nb,5.02,5.01\r\n",
        ));
        link.transport.replies = ["", "", "", "h,2,2\r\n"].into_iter().collect();
        assert_eq!(
            link.transact(&Command::ReadPosition).expect("H"),
            Reply::Position { left: 2, right: 2 }
        );
        let sent = written(&link);
        assert_eq!(sent, "H\nB\nB\nH\n");
        assert_eq!(link.stats.late_replies, 1);
    }

    #[test]
    fn bringing_a_link_back_waits_for_a_stalled_robot_with_one_marker() {
        let mut stalled = link(&[""]);
        stalled.config.stall_wait_ms = 300;
        stalled.transport.late = Some((Span::from_millis(80), "b,5.02,5.01\r\n"));
        assert!(matches!(
            stalled
                .await_robot()
                .expect("answers within the stall wait"),
            Reply::Versions { .. }
        ));
        assert_eq!(stalled.transport.written, b"B\n");
        // One that stays silent fails after the wait, still with one marker.
        let mut silent = link(&[""]);
        silent.config.stall_wait_ms = 20;
        assert!(matches!(
            silent.await_robot(),
            Err(KheperaError::Timeout { .. })
        ));
        assert_eq!(silent.transport.written, b"B\n");
        assert_eq!(silent.stats.failed, 1);
    }

    /// A link whose robot never answers the marker, so each retry waits out the stall
    /// time (none here) and then a whole time-out of quiet.
    fn unanswered_link() -> Link<Scripted> {
        let mut link = link(&[]);
        link.config.stall_wait_ms = 0;
        // Time-outs long enough that a late reply lands well inside the quiet wait.
        link.config.reply_slack_ms = 100;
        link
    }

    #[test]
    fn a_reply_that_never_comes_is_counted_as_dropped_not_late() {
        let mut link = unanswered_link();
        let error = link.transact(&Command::ReadPosition).expect_err("no reply");
        assert!(matches!(error, KheperaError::Timeout { .. }), "{error}");
        assert_eq!(
            (
                link.stats.timeouts,
                link.stats.late_replies,
                link.stats.dropped_replies()
            ),
            (2, 0, 2)
        );
    }

    #[test]
    fn a_reply_late_past_the_markers_wait_is_counted_late() {
        // The late h comes after the marker was given up, in the quiet wait before the
        // retry (or, on a slow machine, just before: counted late either way).
        let mut link = unanswered_link();
        let timeout = link
            .config
            .wire_time(2 + Command::ReadPosition.longest_reply_len())
            + Span::from_millis(link.config.reply_slack_ms as i64);
        link.transport.late = Some((Span::from_micros(timeout.as_micros() * 5 / 2), "h,1,1\r\n"));
        let error = link.transact(&Command::ReadPosition).expect_err("no reply");
        assert!(matches!(error, KheperaError::Timeout { .. }), "{error}");
        assert_eq!((link.stats.timeouts, link.stats.late_replies), (2, 1));
        // The late h was not taken for the retry's answer, nor left on the line.
        assert!(link.pending.is_empty() && link.transport.ready.is_empty());
    }

    #[test]
    fn the_wire_time_is_eleven_bits_a_character_at_the_baud_rate() {
        // Every time-out is built on it: 96 characters at 9600 baud take 0.11 s.
        let wire = LinkConfig::default().wire_time(96);
        assert!((wire.as_secs_f64() - 0.11).abs() < 1e-9, "{wire:?}");
    }

    const BANNER: &str =
        "ROM of minirobot KHEPERA, Edoardo Franzi K-Team S.A. October 22, 1998 Rev. 5.01\r\n";

    #[test]
    fn a_drain_counts_what_it_threw_away_and_says_whether_a_banner_went_by() {
        let mut link = link(&[]);
        // Replies longer than the banner's first words, but not them.
        link.transport
            .ready
            .extend_from_slice(b"h,1,2\r\nb,5.02,5.01\r\n");
        assert_eq!(
            link.drain_boot(Span::from_millis(50)).expect("drains"),
            (20, false)
        );
        // The banner's first words split across two reads (256 bytes each).
        let noise = [b'.'; 250];
        link.transport.ready.extend_from_slice(&noise);
        link.transport.ready.extend_from_slice(BANNER.as_bytes());
        assert_eq!(
            link.drain_boot(Span::from_millis(50)).expect("drains"),
            (250 + BANNER.len(), true)
        );
        link.transport.ready.extend_from_slice(b"h,1,2\r\n");
        assert_eq!(
            link.drain_boot(Span::from_millis(50)).expect("drains"),
            (7, false)
        );
        // A resync that meets a banner says the robot reset.
        link.transport.ready.extend_from_slice(BANNER.as_bytes());
        assert!(link.discard_in_flight().expect("drains"));
    }

    #[test]
    fn a_reply_cut_short_at_the_time_out_is_counted_as_partial() {
        let mut link = link(&["h,1"]);
        let error = link
            .transact_once(&Command::ReadPosition)
            .expect_err("no line end");
        assert!(matches!(error, KheperaError::Timeout { .. }), "{error}");
        assert_eq!((link.stats.timeouts, link.stats.partial_lines), (1, 1));
    }

    #[test]
    fn a_line_that_never_ends_is_thrown_away_as_too_long() {
        // Cut once it passes the limit, wherever the reads fall (here not on it).
        let mut link = link(&[String::leak("x".repeat(100))]);
        link.pending = vec![b'x'; MAX_LINE_LEN - 24];
        let error = link
            .transact_once(&Command::ReadPosition)
            .expect_err("too long");
        assert!(matches!(error, KheperaError::LineTooLong { .. }), "{error}");
        assert_eq!(link.stats.garbled, 1);
    }

    #[test]
    fn a_command_damaged_on_the_way_in_is_sent_again() {
        let mut link = link(&["Command not found\r\n", "h,1,2\r\n"]);
        assert_eq!(
            link.transact(&Command::ReadPosition).expect("H"),
            Reply::Position { left: 1, right: 2 }
        );
        assert_eq!((link.stats.not_found, link.stats.retries), (1, 1));
    }

    /// A port whose writes or reads fail with `kind`; a write that succeeds brings
    /// nothing back.
    struct Failing {
        kind: std::io::ErrorKind,
        when_writing: bool,
    }

    impl Transport for Failing {
        fn write_all(&mut self, _: &[u8]) -> std::io::Result<()> {
            if self.when_writing {
                return Err(self.kind.into());
            }
            Ok(())
        }

        fn read_timeout(&mut self, _: &mut [u8], _: Span) -> std::io::Result<usize> {
            if self.when_writing {
                return Ok(0);
            }
            Err(self.kind.into())
        }

        fn discard_input(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_port_that_is_gone_is_a_disconnect_and_other_failures_are_io_errors() {
        // The loop ends a run at once on a disconnect, so the two must not be confused.
        use std::io::ErrorKind::{BrokenPipe, PermissionDenied};
        for when_writing in [true, false] {
            for (kind, gone) in [(BrokenPipe, true), (PermissionDenied, false)] {
                let mut link = Link::new(
                    Failing { kind, when_writing },
                    crate::transport::SharedClock::new(),
                    LinkConfig::default(),
                );
                let error = link
                    .transact_once(&Command::ReadPosition)
                    .expect_err("fails");
                let disconnected = matches!(error, KheperaError::Disconnected);
                let io = matches!(error, KheperaError::Io(_));
                assert!(
                    (disconnected, io) == (gone, !gone),
                    "{kind:?} writing {when_writing}: {error}"
                );
                if when_writing {
                    assert!(link.write_raw(b"\n").is_err(), "{kind:?}");
                }
            }
        }
    }

    #[test]
    fn sent_text_returns_the_lines_that_come_back_until_the_line_goes_quiet() {
        // Blank lines and a run-on line without an end are not lines of the answer.
        let answer = String::leak(format!(
            "\r\nrestarting\r\n\r\nready\r\n{}",
            "x".repeat(MAX_LINE_LEN + 76)
        ));
        let mut link = link(&[answer]);
        let lines = link
            .send_text(b"restart\n", Span::from_millis(5), Span::from_millis(500))
            .expect("sent");
        assert_eq!(lines, ["restarting", "ready"]);
        assert_eq!(link.transport.written, b"restart\n");
        assert_eq!(
            (link.stats.bytes_sent, link.stats.bytes_received),
            (8, answer.len() as u64)
        );
    }

    #[test]
    fn a_left_over_answer_to_another_command_is_skipped() {
        // A b still on the line from an earlier, timed-out B is not the answer to H.
        let mut link = link(&["b,5.02,5.01\r\nh,1,2\r\n"]);
        assert_eq!(
            link.transact_once(&Command::ReadPosition).expect("H"),
            Reply::Position { left: 1, right: 2 }
        );
        assert_eq!(link.stats.stale_lines, 1);
    }
}
