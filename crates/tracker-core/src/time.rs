//! Robot time as integer microseconds, and the only place seconds become integers.
//!
//! Every time the core takes or returns is a [`Time`] (an instant on the robot's
//! clock) or a [`Span`] (a length of time). Integers compare and schedule exactly:
//! event t_k = k * period is a multiplication, two bearings pair when their stamps
//! differ by at most the tolerance, and no comparison needs a hand-picked slack. The
//! arithmetic of motion still runs in f64 seconds, taken from a `Span` at the point of
//! use with [`Span::as_secs_f64`].

use serde::{Deserialize, Serialize};

const MICROS_PER_SECOND: i64 = 1_000_000;

/// An instant on a robot clock, in microseconds since that clock's epoch (the run's
/// start in simulation, a fixed date on hardware; see the backends).
/// The shared robot clock's zero on hardware: the trackers stamp with microseconds
/// since this Unix second (2023-11-14 22:13:20 UTC), and the emulator's truth carries
/// the same clock, so records and truth line up.
pub const ROBOT_CLOCK_EPOCH_UNIX_S: u64 = 1_700_000_000;

#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize,
)]
#[serde(transparent)]
pub struct Time(i64);

/// A signed length of time in microseconds.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize,
)]
#[serde(transparent)]
pub struct Span(i64);

/// Seconds that do not fit the clock: not finite, or beyond about 292 000 years.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("{0} s is not a time the clock can hold")]
pub struct OutOfRange(pub f64);

/// Rounds seconds to the nearest microsecond, refusing what an i64 cannot hold.
fn micros_from_secs(seconds: f64) -> Result<i64, OutOfRange> {
    let micros = (seconds * MICROS_PER_SECOND as f64).round();
    // i64::MAX as f64 rounds up to 2^63, so the strict bound keeps the cast exact.
    if micros.is_finite() && micros.abs() < i64::MAX as f64 {
        Ok(micros as i64)
    } else {
        Err(OutOfRange(seconds))
    }
}

impl Time {
    pub const ZERO: Time = Time(0);
    /// The end of the clock: a deadline never reached.
    pub const MAX: Time = Time(i64::MAX);

    pub const fn from_micros(micros: i64) -> Self {
        Time(micros)
    }

    pub const fn from_millis(millis: i64) -> Self {
        Time(millis.saturating_mul(1000))
    }

    pub fn from_secs_f64(seconds: f64) -> Result<Self, OutOfRange> {
        micros_from_secs(seconds).map(Time)
    }

    pub const fn as_micros(self) -> i64 {
        self.0
    }

    /// Whole milliseconds, rounded down (towards the past).
    pub const fn as_millis(self) -> i64 {
        self.0.div_euclid(1000)
    }

    /// For arithmetic and display only; compare and schedule with the integers.
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 / MICROS_PER_SECOND as f64
    }

    /// `self - earlier`.
    pub const fn since(self, earlier: Time) -> Span {
        Span(self.0.saturating_sub(earlier.0))
    }

    /// How many whole `period`s have passed since the epoch (floor), for schedules
    /// t_k = k * period. None for a period that is not positive.
    pub const fn periods(self, period: Span) -> Option<i64> {
        if period.0 > 0 {
            Some(self.0.div_euclid(period.0))
        } else {
            None
        }
    }
}

impl Span {
    pub const ZERO: Span = Span(0);

    pub const fn from_micros(micros: i64) -> Self {
        Span(micros)
    }

    pub const fn from_millis(millis: i64) -> Self {
        Span(millis.saturating_mul(1000))
    }

    pub fn from_secs_f64(seconds: f64) -> Result<Self, OutOfRange> {
        micros_from_secs(seconds).map(Span)
    }

    pub const fn from_secs(secs: i64) -> Self {
        Span(secs.saturating_mul(MICROS_PER_SECOND))
    }

    /// Whole milliseconds, rounded toward zero (for messages).
    pub const fn as_millis(self) -> i64 {
        self.0 / 1000
    }

    pub const fn as_micros(self) -> i64 {
        self.0
    }

    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 / MICROS_PER_SECOND as f64
    }

    pub const fn abs(self) -> Span {
        Span(self.0.saturating_abs())
    }

    /// `self * count`, saturating.
    pub const fn times(self, count: i64) -> Span {
        Span(self.0.saturating_mul(count))
    }
}

impl std::ops::Add<Span> for Time {
    type Output = Time;
    fn add(self, span: Span) -> Time {
        Time(self.0.saturating_add(span.0))
    }
}

impl std::ops::Sub<Span> for Time {
    type Output = Time;
    fn sub(self, span: Span) -> Time {
        Time(self.0.saturating_sub(span.0))
    }
}

impl std::ops::Sub for Time {
    type Output = Span;
    fn sub(self, earlier: Time) -> Span {
        self.since(earlier)
    }
}

impl std::ops::Add for Span {
    type Output = Span;
    fn add(self, other: Span) -> Span {
        Span(self.0.saturating_add(other.0))
    }
}

impl std::ops::Sub for Span {
    type Output = Span;
    fn sub(self, other: Span) -> Span {
        Span(self.0.saturating_sub(other.0))
    }
}

impl std::fmt::Display for Time {
    /// Seconds with millisecond precision, the log's unit.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:.3} s", self.as_secs_f64())
    }
}

impl std::fmt::Display for Span {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:.3} s", self.as_secs_f64())
    }
}

/// Reading a clock, and nothing else: what a time-out needs (the serial link's, the
/// radio's delays). A host's is monotonic; a simulated one moves only as its owner's
/// waits move it, so every time-out is testable without sleeping.
pub trait ReadClock {
    fn now(&self) -> Time;
}

impl<C: ReadClock + ?Sized> ReadClock for &C {
    fn now(&self) -> Time {
        C::now(self)
    }
}

impl<C: ReadClock + ?Sized> ReadClock for &mut C {
    fn now(&self) -> Time {
        C::now(self)
    }
}

impl<C: ReadClock + ?Sized> ReadClock for std::sync::Arc<C> {
    fn now(&self) -> Time {
        C::now(self)
    }
}

impl<C: ReadClock + ?Sized> ReadClock for Box<C> {
    fn now(&self) -> Time {
        C::now(self)
    }
}

/// Asking a wait to end early: Ctrl-C on the host, the supervisor's relay ending, a
/// test's chosen moment. Separate from the clock, so one stop reaches every wait and
/// a clock need not know who may stop it.
pub trait Cancel {
    fn is_cancelled(&self) -> bool;
}

impl Cancel for std::sync::atomic::AtomicBool {
    fn is_cancelled(&self) -> bool {
        self.load(std::sync::atomic::Ordering::Relaxed)
    }
}

impl<C: Cancel + ?Sized> Cancel for &C {
    fn is_cancelled(&self) -> bool {
        C::is_cancelled(self)
    }
}

impl<C: Cancel + ?Sized> Cancel for std::sync::Arc<C> {
    fn is_cancelled(&self) -> bool {
        C::is_cancelled(self)
    }
}

/// Cancelled once either is.
impl<A: Cancel, B: Cancel> Cancel for (A, B) {
    fn is_cancelled(&self) -> bool {
        self.0.is_cancelled() || self.1.is_cancelled()
    }
}

/// A wait nothing can cut short.
#[derive(Debug, Clone, Copy, Default)]
pub struct NeverCancelled;

impl Cancel for NeverCancelled {
    fn is_cancelled(&self) -> bool {
        false
    }
}

/// How a wait ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Waited {
    /// The clock reached the deadline.
    Reached,
    /// Cut short: the cancel asked for it, or the clock has no more time to give (a
    /// rehearsal's world has run its course).
    Cancelled,
}

/// Waiting on a clock until a deadline: where a control loop waits for its next
/// cycle, the supervisor for its loop to connect. The core never calls one (time is
/// passed in); the loops around it do, so the same loop runs on the wall clock, on a
/// rehearsal's simulated line, or on a manual clock in a test.
pub trait Clock: ReadClock {
    /// Returns once the clock has reached `deadline` (a simulated clock steps to it),
    /// or earlier once `cancel` says so; a clock checks `cancel` at least once.
    fn wait_until(&mut self, deadline: Time, cancel: &dyn Cancel) -> Waited;
}

impl<C: Clock + ?Sized> Clock for &mut C {
    fn wait_until(&mut self, deadline: Time, cancel: &dyn Cancel) -> Waited {
        C::wait_until(self, deadline, cancel)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_round_to_the_nearest_microsecond() {
        assert_eq!(Time::from_secs_f64(0.1), Ok(Time::from_micros(100_000)));
        // 0.1 * 3 is 0.30000000000000004 in f64: still 300 000 us.
        assert_eq!(
            Span::from_secs_f64(0.1 * 3.0),
            Ok(Span::from_micros(300_000))
        );
        assert_eq!(Span::from_secs_f64(-0.0000015), Ok(Span::from_micros(-2)));
        assert_eq!(Time::from_secs_f64(2.5).map(Time::as_secs_f64), Ok(2.5));
    }

    #[test]
    fn a_pair_of_cancels_is_cancelled_once_either_is() {
        use std::sync::atomic::{AtomicBool, Ordering};
        let (stop, over) = (AtomicBool::new(false), AtomicBool::new(false));
        let either = (&stop, &over);
        assert!(!either.is_cancelled());
        over.store(true, Ordering::Relaxed);
        assert!(either.is_cancelled());
        over.store(false, Ordering::Relaxed);
        stop.store(true, Ordering::Relaxed);
        assert!(either.is_cancelled());
        assert!(!NeverCancelled.is_cancelled());
    }

    #[test]
    fn seconds_the_clock_cannot_hold_are_refused() {
        for bad in [f64::NAN, f64::INFINITY, -f64::INFINITY, 1e13, -1e13] {
            assert!(Time::from_secs_f64(bad).is_err(), "{bad}");
            assert!(Span::from_secs_f64(bad).is_err(), "{bad}");
        }
        assert!(Time::from_secs_f64(9e12).is_ok());
    }

    #[test]
    fn periods_count_whole_periods_also_before_the_epoch() {
        let period = Span::from_millis(500);
        assert_eq!(Time::from_millis(0).periods(period), Some(0));
        assert_eq!(Time::from_millis(499).periods(period), Some(0));
        assert_eq!(Time::from_millis(500).periods(period), Some(1));
        assert_eq!(Time::from_millis(-1).periods(period), Some(-1));
        assert_eq!(Time::ZERO.periods(Span::ZERO), None);
        assert_eq!(Time::ZERO.periods(Span::from_micros(-5)), None);
    }

    #[test]
    fn arithmetic_is_exact_and_saturates_at_the_ends() {
        let t = Time::from_millis(1500);
        assert_eq!(t + Span::from_millis(250), Time::from_millis(1750));
        assert_eq!(t - Span::from_millis(1500), Time::ZERO);
        assert_eq!(t - Time::from_millis(2000), Span::from_millis(-500));
        assert_eq!(Span::from_millis(-500).abs(), Span::from_millis(500));
        assert_eq!(Span::from_millis(100).times(3), Span::from_millis(300));
        assert_eq!(
            Time::from_micros(i64::MAX) + Span::from_micros(1),
            Time::from_micros(i64::MAX)
        );
        assert_eq!(Time::from_millis(-1).as_millis(), -1);
        assert_eq!(Time::from_micros(1999).as_millis(), 1);
    }
}
