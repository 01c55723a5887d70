//! How long to wait for a reply beyond its wire time, learnt from the replies that
//! came: the smoothed delay plus four deviations (the estimator TCP uses for its
//! retransmission time-out, RFC 6298), kept between a floor and the configured
//! slack. A lost reply then costs about the robot's real answer time instead of the
//! configured worst case, which is what decides how many cycles a faulty line keeps.
//!
//! Each kind of command learns on its own: the base answers within milliseconds, a
//! turret forwards the command over the extension bus and may take longer.

use std::collections::HashMap;
use tracker_core::time::Span;

/// Gains of the smoothed delay and of its deviation (RFC 6298: 1/8, 1/4).
const DELAY_GAIN: f64 = 0.125;
const DEVIATION_GAIN: f64 = 0.25;
/// Deviations on top of the smoothed delay.
const DEVIATIONS: f64 = 4.0;
/// Replies a kind of command must have had before its own estimate is trusted.
const SAMPLES_BEFORE_USE: u32 = 4;

/// Which estimate a command's reply delay belongs to: its letter, and for a turret
/// command (`T,<id>,...`) the turret's id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ReplyKind {
    letter: u8,
    turret: Option<u8>,
}

impl ReplyKind {
    /// The kind of an encoded command line.
    pub fn of(command: &[u8]) -> Self {
        let letter = command.first().copied().unwrap_or(0);
        let turret = (letter == b'T')
            .then(|| {
                let digits = command.get(2..)?;
                let end = digits
                    .iter()
                    .position(|b| !b.is_ascii_digit())
                    .unwrap_or(digits.len());
                std::str::from_utf8(&digits[..end]).ok()?.parse().ok()
            })
            .flatten();
        Self { letter, turret }
    }
}

#[derive(Debug, Clone, Copy)]
struct Estimate {
    delay_s: f64,
    deviation_s: f64,
    samples: u32,
}

/// Where the learnt slack is kept: at least `floor`, at most `ceiling`, and the
/// ceiling until a kind has answered a few times. A floor at or above the ceiling
/// turns the learning off.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SlackBounds {
    pub floor: Span,
    pub ceiling: Span,
}

/// The learnt reply slack of each kind of command.
#[derive(Debug, Clone, Default)]
pub struct ReplyTimer {
    estimates: HashMap<ReplyKind, Estimate>,
}

impl ReplyTimer {
    /// The slack to wait for a reply of `kind` beyond its wire time.
    pub fn slack(&self, kind: ReplyKind, bounds: SlackBounds) -> Span {
        let ceiling = bounds.ceiling;
        match self.estimates.get(&kind) {
            Some(estimate) if estimate.samples >= SAMPLES_BEFORE_USE => {
                let learnt = estimate.delay_s + DEVIATIONS * estimate.deviation_s;
                Span::from_secs_f64(learnt.max(0.0))
                    // Finite by the estimates' updates; the ceiling if it were not.
                    .unwrap_or(ceiling)
                    .clamp(bounds.floor.min(ceiling), ceiling)
            }
            _ => ceiling,
        }
    }

    /// A reply of `kind` came `delay` after its wire time. Only replies to a first
    /// attempt count (after a retry, which attempt a reply answers is unknown), and
    /// none slower than the ceiling: a stall says nothing about the next reply.
    pub fn observe(&mut self, kind: ReplyKind, delay: Span, bounds: SlackBounds) {
        if delay > bounds.ceiling {
            return;
        }
        let sample = delay.as_secs_f64();
        self.estimates
            .entry(kind)
            .and_modify(|estimate| {
                let error = sample - estimate.delay_s;
                estimate.deviation_s += DEVIATION_GAIN * (error.abs() - estimate.deviation_s);
                estimate.delay_s += DELAY_GAIN * error;
                estimate.samples = estimate.samples.saturating_add(1);
            })
            .or_insert(Estimate {
                delay_s: sample,
                deviation_s: sample / 2.0,
                samples: 1,
            });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FLOOR: Span = Span::from_millis(20);
    const CEILING: Span = Span::from_millis(150);
    const BOUNDS: SlackBounds = SlackBounds {
        floor: FLOOR,
        ceiling: CEILING,
    };

    fn ms(n: u64) -> Span {
        Span::from_millis(n as i64)
    }

    #[test]
    fn kinds_are_told_apart_by_letter_and_turret() {
        assert_eq!(ReplyKind::of(b"D,1,2\n"), ReplyKind::of(b"D,-5,0\n"));
        assert_ne!(ReplyKind::of(b"D,1,2\n"), ReplyKind::of(b"H\n"));
        assert_eq!(ReplyKind::of(b"T,4,F\n"), ReplyKind::of(b"T,4,R\n"));
        assert_ne!(ReplyKind::of(b"T,2,M\n"), ReplyKind::of(b"T,4,F\n"));
        assert_eq!(ReplyKind::of(b"T,12,B\n").turret, Some(12));
        assert_eq!(ReplyKind::of(b"T\n").turret, None);
        assert_eq!(ReplyKind::of(b"").letter, 0);
    }

    #[test]
    fn the_ceiling_holds_until_a_kind_has_answered_a_few_times() {
        let mut timer = ReplyTimer::default();
        let kind = ReplyKind::of(b"H\n");
        for _ in 1..SAMPLES_BEFORE_USE {
            timer.observe(kind, ms(2), BOUNDS);
            assert_eq!(timer.slack(kind, BOUNDS), CEILING);
        }
        timer.observe(kind, ms(2), BOUNDS);
        assert_eq!(timer.slack(kind, BOUNDS), FLOOR);
        // Another kind has learnt nothing.
        assert_eq!(timer.slack(ReplyKind::of(b"T,2,M\n"), BOUNDS), CEILING);
    }

    #[test]
    fn the_estimate_follows_rfc_6298() {
        // First sample 40 ms: delay 40, deviation 20. Three more of 40 ms leave the
        // delay and shrink the deviation by 3/4 each: 20 * 27 / 64 = 8.4375 ms.
        let mut timer = ReplyTimer::default();
        let kind = ReplyKind::of(b"H\n");
        for _ in 0..4 {
            timer.observe(kind, ms(40), BOUNDS);
        }
        let slack = timer.slack(kind, BOUNDS).as_secs_f64();
        assert!((slack - (0.040 + 4.0 * 0.0084375)).abs() < 1e-9, "{slack}");
        // A reply exactly at the ceiling still counts; one beyond it does not.
        let mut edge = ReplyTimer::default();
        edge.observe(kind, CEILING, BOUNDS);
        edge.observe(kind, CEILING + ms(1), BOUNDS);
        assert_eq!(edge.estimates[&kind].samples, 1);
    }

    #[test]
    fn a_slow_robot_raises_its_slack_above_the_floor() {
        let mut timer = ReplyTimer::default();
        let kind = ReplyKind::of(b"T,2,M\n");
        for delay in [40, 44, 36, 40, 42, 38, 40, 40] {
            timer.observe(kind, ms(delay), BOUNDS);
        }
        let slack = timer.slack(kind, BOUNDS);
        // Smoothed about 40 ms, deviation a few ms: between 45 and 80 ms.
        assert!(slack > ms(45) && slack < ms(80), "{slack:?}");
    }

    #[test]
    fn jitter_widens_the_slack_and_a_stall_is_not_learnt() {
        let mut steady = ReplyTimer::default();
        let mut jittery = ReplyTimer::default();
        let kind = ReplyKind::of(b"H\n");
        for i in 0..20 {
            steady.observe(kind, ms(10), BOUNDS);
            jittery.observe(kind, ms(if i % 2 == 0 { 2 } else { 18 }), BOUNDS);
        }
        assert!(jittery.slack(kind, BOUNDS) > steady.slack(kind, BOUNDS) + ms(10));
        let before = steady.slack(kind, BOUNDS);
        steady.observe(kind, ms(1000), BOUNDS);
        assert_eq!(steady.slack(kind, BOUNDS), before);
    }

    #[test]
    fn the_slack_never_leaves_its_bounds() {
        let mut timer = ReplyTimer::default();
        let kind = ReplyKind::of(b"B\n");
        for _ in 0..10 {
            timer.observe(kind, ms(140), BOUNDS);
            timer.observe(kind, ms(0), BOUNDS);
        }
        assert!(timer.slack(kind, BOUNDS) <= CEILING);
        let mut off = ReplyTimer::default();
        let fixed = SlackBounds {
            floor: CEILING,
            ceiling: CEILING,
        };
        for _ in 0..10 {
            off.observe(kind, ms(1), fixed);
        }
        assert_eq!(off.slack(kind, fixed), CEILING);
    }
}
