//! How long the robot's next command may stand before the next cycle replaces it.
//!
//! The controller's gains assume a command stands for one control period. On a
//! flaky serial link a cycle can wait a second or more for a reply (a stall, a
//! resync), and the wheels keep the last command all that time, since the Khepera's
//! firmware has no command time-out. A turn that is right for 0.1 s then turns the
//! robot well past its aim. The tracker therefore sizes its commands for the
//! longest gap it has recently seen between its own cycles, which it measures itself.

use crate::time::Span;

/// How fast a long gap is forgotten once the cycles are regular again: after this
/// long, the excess over the control period has fallen to 1/e.
pub const HOLD_MEMORY: Span = Span::from_millis(20_000);

/// The longest recent gap between cycles, forgotten exponentially, never below the
/// control period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoldEstimate {
    period_s: f64,
    hold_s: f64,
}

impl HoldEstimate {
    pub fn new(control_period: Span) -> Self {
        let period_s = control_period.as_secs_f64();
        Self {
            period_s,
            hold_s: period_s,
        }
    }

    /// Takes the gap since the previous cycle.
    pub fn observe(&mut self, gap: Span) {
        let gap_s = gap.as_secs_f64().max(0.0);
        let fade = (-gap_s / HOLD_MEMORY.as_secs_f64()).exp();
        let remembered = self.period_s + (self.hold_s - self.period_s) * fade;
        self.hold_s = remembered.max(gap_s).max(self.period_s);
    }

    /// How long to assume the next command stands, s.
    pub fn seconds(&self) -> f64 {
        self.hold_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(millis: i64) -> Span {
        Span::from_millis(millis)
    }

    #[test]
    fn a_regular_loop_holds_for_its_period() {
        let mut hold = HoldEstimate::new(ms(100));
        for _ in 0..50 {
            hold.observe(ms(100));
        }
        assert!((hold.seconds() - 0.1).abs() < 1e-12);
        // A shorter gap does not shorten it below the period.
        hold.observe(ms(20));
        assert!((hold.seconds() - 0.1).abs() < 1e-12);
    }

    #[test]
    fn a_stall_is_remembered_then_forgotten() {
        let mut hold = HoldEstimate::new(ms(100));
        hold.observe(ms(1200));
        assert!((hold.seconds() - 1.2).abs() < 1e-12);
        // One memory's worth of regular cycles later the excess is down to 1/e.
        for _ in 0..200 {
            hold.observe(ms(100));
        }
        let expected = 0.1 + 1.1 * (-1.0f64).exp();
        assert!(
            (hold.seconds() - expected).abs() < 1e-9,
            "{}",
            hold.seconds()
        );
        // A shorter stall while a longer one is remembered changes nothing much.
        let before = hold.seconds();
        hold.observe(ms(300));
        assert!(hold.seconds() < before && hold.seconds() > 0.3);
    }
}
