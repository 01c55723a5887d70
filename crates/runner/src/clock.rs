//! The wall clock and a manual clock for tests; the simulated world is the third
//! [`Clock`] (hal-sim).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use tracker_core::time::{Clock, Span, Time};

/// Robot clocks on hardware are the host's wall clock counted from this instant
/// (2023-11-14 22:13:20 UTC), so two processes, even on two hosts with synchronised
/// clocks, share event times t_k = k * period, their bearing time stamps pair, and their
/// records line up.
pub const CLOCK_EPOCH_UNIX_S: u64 = tracker_core::time::ROBOT_CLOCK_EPOCH_UNIX_S;

/// The longest a wait sleeps before it looks at the stop flag again.
const STOP_POLL: Duration = Duration::from_millis(50);

/// The host's clock, interruptible by a stop flag (Ctrl-C).
#[derive(Debug, Clone)]
pub struct WallClock {
    stop: Arc<AtomicBool>,
}

impl WallClock {
    pub fn new(stop: Arc<AtomicBool>) -> Self {
        Self { stop }
    }

    /// The time now on the shared robot clock.
    pub fn read() -> Time {
        let micros = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_micros() as i64);
        Time::from_micros(micros - CLOCK_EPOCH_UNIX_S as i64 * 1_000_000)
    }
}

impl Clock for WallClock {
    fn now(&mut self) -> Time {
        Self::read()
    }

    fn wait_until(&mut self, deadline: Time) -> bool {
        loop {
            if self.stop.load(Ordering::Relaxed) {
                return false;
            }
            let remaining = deadline - Self::read();
            if remaining <= Span::ZERO {
                return true;
            }
            let micros = remaining.as_micros().unsigned_abs();
            std::thread::sleep(Duration::from_micros(micros).min(STOP_POLL));
        }
    }
}

/// A clock a test moves: waits jump to their deadline at once, and each reading can
/// cost time, so a test can make cycles overrun without sleeping.
#[derive(Debug, Clone)]
pub struct ManualClock {
    now: Time,
    /// Added to the clock at every `now()`: what one reading of the robot costs.
    pub cost_per_read: Span,
    /// The wait at which a stop is asked for (the n-th wait returns false).
    pub stop_at_wait: Option<u64>,
    waits: u64,
}

impl ManualClock {
    pub fn starting_at(now: Time) -> Self {
        Self {
            now,
            cost_per_read: Span::ZERO,
            stop_at_wait: None,
            waits: 0,
        }
    }

    pub fn advance(&mut self, span: Span) {
        self.now = self.now + span;
    }

    pub fn waits(&self) -> u64 {
        self.waits
    }
}

impl Clock for ManualClock {
    fn now(&mut self) -> Time {
        let now = self.now;
        self.now = self.now + self.cost_per_read;
        now
    }

    fn wait_until(&mut self, deadline: Time) -> bool {
        self.waits += 1;
        if self.stop_at_wait.is_some_and(|n| self.waits >= n) {
            return false;
        }
        self.now = self.now.max(deadline);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_wall_clock_counts_from_the_epoch_and_a_stop_cuts_a_wait_short() {
        // 2026 is about 96 million seconds after the epoch.
        let now = WallClock::read().as_secs_f64();
        assert!((5e7..1e9).contains(&now), "{now}");
        let stop = Arc::new(AtomicBool::new(true));
        let mut clock = WallClock::new(stop);
        let far = clock.now() + Span::from_millis(60_000);
        assert!(!clock.wait_until(far), "a stopped clock does not wait");
    }

    #[test]
    fn a_manual_clock_jumps_and_charges_for_reads() {
        let mut clock = ManualClock::starting_at(Time::from_millis(1000));
        clock.cost_per_read = Span::from_millis(30);
        assert_eq!(clock.now(), Time::from_millis(1000));
        assert_eq!(clock.now(), Time::from_millis(1030));
        assert!(clock.wait_until(Time::from_millis(2000)));
        assert_eq!(clock.now(), Time::from_millis(2000));
        // A deadline in the past does not turn the clock back.
        assert!(clock.wait_until(Time::from_millis(1500)));
        assert_eq!(clock.now(), Time::from_millis(2030));
        clock.stop_at_wait = Some(3);
        assert!(!clock.wait_until(Time::from_millis(9000)));
        assert_eq!(clock.waits(), 3);
    }
}
