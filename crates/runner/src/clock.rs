//! The wall clock and a manual clock for tests; a simulated world (hal-sim) and a
//! rehearsal's line ([`crate::rehearsal`]) are the others.

use std::cell::Cell;
use std::time::{SystemTime, UNIX_EPOCH};

use hal_khepera::HostClock;
use tracker_core::time::{Cancel, Clock, ReadClock, Span, Time, Waited};

/// Robot clocks on hardware are the host's wall clock counted from this instant
/// (2023-11-14 22:13:20 UTC), so two processes, even on two hosts with synchronised
/// clocks, share event times t_k = k * period, their bearing time stamps pair, and their
/// records line up.
pub const CLOCK_EPOCH_UNIX_S: u64 = tracker_core::time::ROBOT_CLOCK_EPOCH_UNIX_S;

/// The host's clock on the shared robot time line. It waits on the host's monotonic
/// clock ([`HostClock`]), so a step of the system clock moves readings, not the
/// length of a wait already begun.
#[derive(Debug, Clone, Copy, Default)]
pub struct WallClock;

impl WallClock {
    /// The time now on the shared robot clock.
    pub fn read() -> Time {
        let micros = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_micros() as i64);
        Time::from_micros(micros - CLOCK_EPOCH_UNIX_S as i64 * 1_000_000)
    }
}

impl ReadClock for WallClock {
    fn now(&self) -> Time {
        Self::read()
    }
}

impl Clock for WallClock {
    fn wait_until(&mut self, deadline: Time, cancel: &dyn Cancel) -> Waited {
        let host = HostClock.now() + (deadline - Self::read()).max(Span::ZERO);
        HostClock.wait_until(host, cancel)
    }
}

/// A clock a test moves: waits jump to their deadline at once (unless cancelled),
/// and each reading can cost time, so a test can make cycles overrun without
/// sleeping. Clones share nothing.
#[derive(Debug, Clone)]
pub struct ManualClock {
    now: Cell<Time>,
    /// Added to the clock at every `now()`: what one reading of the robot costs.
    pub cost_per_read: Span,
    waits: u64,
}

impl ManualClock {
    pub fn starting_at(now: Time) -> Self {
        Self {
            now: Cell::new(now),
            cost_per_read: Span::ZERO,
            waits: 0,
        }
    }

    pub fn advance(&self, span: Span) {
        self.now.set(self.now.get() + span);
    }

    pub fn waits(&self) -> u64 {
        self.waits
    }
}

impl ReadClock for ManualClock {
    fn now(&self) -> Time {
        let now = self.now.get();
        self.now.set(now + self.cost_per_read);
        now
    }
}

impl Clock for ManualClock {
    fn wait_until(&mut self, deadline: Time, cancel: &dyn Cancel) -> Waited {
        self.waits += 1;
        if cancel.is_cancelled() {
            return Waited::Cancelled;
        }
        self.now.set(self.now.get().max(deadline));
        Waited::Reached
    }
}

/// A cancel that a test arms for its `at`-th check (Ctrl-C at a chosen moment).
#[derive(Debug, Default)]
pub struct CancelOnCheck {
    at: u64,
    checks: Cell<u64>,
}

impl CancelOnCheck {
    pub fn at(check: u64) -> Self {
        Self {
            at: check,
            checks: Cell::new(0),
        }
    }
}

impl Cancel for CancelOnCheck {
    fn is_cancelled(&self) -> bool {
        self.checks.set(self.checks.get() + 1);
        self.checks.get() >= self.at
    }
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::AtomicBool;

    use tracker_core::time::NeverCancelled;

    use super::*;

    #[test]
    fn the_wall_clock_counts_from_the_epoch_and_a_cancel_cuts_a_wait_short() {
        // 2026 is about 96 million seconds after the epoch.
        let now = WallClock::read().as_secs_f64();
        assert!((5e7..1e9).contains(&now), "{now}");
        let mut clock = WallClock;
        let far = clock.now() + Span::from_millis(60_000);
        let stop = AtomicBool::new(true);
        assert_eq!(clock.wait_until(far, &stop), Waited::Cancelled);
        // A deadline already past is reached without sleeping.
        let past = clock.now() - Span::from_millis(1);
        assert_eq!(clock.wait_until(past, &NeverCancelled), Waited::Reached);
    }

    #[test]
    fn a_manual_clock_jumps_and_charges_for_reads() {
        let mut clock = ManualClock::starting_at(Time::from_millis(1000));
        clock.cost_per_read = Span::from_millis(30);
        assert_eq!(clock.now(), Time::from_millis(1000));
        assert_eq!(clock.now(), Time::from_millis(1030));
        let never = NeverCancelled;
        assert_eq!(
            clock.wait_until(Time::from_millis(2000), &never),
            Waited::Reached
        );
        assert_eq!(clock.now(), Time::from_millis(2000));
        // A deadline in the past does not turn the clock back.
        assert_eq!(
            clock.wait_until(Time::from_millis(1500), &never),
            Waited::Reached
        );
        assert_eq!(clock.now(), Time::from_millis(2030));
        // Cancelled on the third check: the first two waits reach their deadlines.
        let cancel = CancelOnCheck::at(3);
        assert_eq!(
            clock.wait_until(Time::from_millis(3000), &cancel),
            Waited::Reached
        );
        assert_eq!(
            clock.wait_until(Time::from_millis(4000), &cancel),
            Waited::Reached
        );
        assert_eq!(
            clock.wait_until(Time::from_millis(9000), &cancel),
            Waited::Cancelled
        );
        assert_eq!(
            clock.now(),
            Time::from_millis(4000),
            "a cancelled wait does not move"
        );
        assert_eq!(clock.waits(), 5);
    }
}
