//! A team radio made worse on purpose: received frames are lost with a probability and
//! held back by a latency plus a uniform jitter, on a seeded random stream, so a run
//! over a perfect link (the simulator, a LAN) shows how the team copes with a poor one.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use tracker_core::radio::RADIO_PAYLOAD_LEN;
use tracker_core::robot::{
    EncoderCounts, ErrorType, LinearCamera, RadioPacket, Scan, TeamRadio, WheelCommand, Wheels,
};
use tracker_core::time::{ReadClock, Span, Time};

/// Longest latency or jitter accepted: far beyond any radio, so a larger value is a
/// unit mistake (milliseconds given as seconds).
pub const MAX_DELAY: Span = Span::from_millis(10_000);

/// How much worse than the inner radio the [`Degraded`] one is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Degradation {
    /// Probability, in 0..=1, that each received frame is lost.
    pub loss: f64,
    /// Added to every received frame's delivery.
    pub latency: Span,
    /// An extra delay drawn uniformly from 0..=jitter for each frame, which can reorder
    /// frames that arrive less than `jitter` apart.
    pub jitter: Span,
    /// Seeds the random streams: the same seed loses and delays the same frames.
    pub seed: u64,
}

impl Degradation {
    /// No loss and no delay: the wrapped radio unchanged.
    pub const NONE: Degradation = Degradation {
        loss: 0.0,
        latency: Span::ZERO,
        jitter: Span::ZERO,
        seed: 0,
    };

    /// Checks that the loss is a probability and the delays are in 0..=10 s.
    pub fn check(&self) -> Result<(), DegradationError> {
        if !(self.loss.is_finite() && (0.0..=1.0).contains(&self.loss)) {
            return Err(DegradationError::Loss(self.loss));
        }
        if !(Span::ZERO..=MAX_DELAY).contains(&self.latency) {
            return Err(DegradationError::Latency(self.latency));
        }
        if !(Span::ZERO..=MAX_DELAY).contains(&self.jitter) {
            return Err(DegradationError::Jitter(self.jitter));
        }
        Ok(())
    }
}

impl Default for Degradation {
    fn default() -> Self {
        Degradation::NONE
    }
}

/// A [`Degradation`] field out of range.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum DegradationError {
    #[error("degradation loss = {0} is not a probability: it must be a finite number in 0..=1")]
    Loss(f64),
    // In microseconds: the clock's unit, and exact where seconds would round.
    #[error("degradation latency = {} us must be in 0..=10 s", .0.as_micros())]
    Latency(Span),
    #[error("degradation jitter = {} us must be in 0..=10 s", .0.as_micros())]
    Jitter(Span),
}

impl DegradationError {
    /// The name of the offending field.
    pub fn field(&self) -> &'static str {
        match self {
            DegradationError::Loss(_) => "loss",
            DegradationError::Latency(_) => "latency",
            DegradationError::Jitter(_) => "jitter",
        }
    }
}

/// What a [`Degraded`] radio has done with the frames it received.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DegradedCounters {
    /// Frames handed to the caller.
    pub delivered: u64,
    /// Frames dropped by the loss draw.
    pub lost: u64,
    /// Frames held back, not yet due.
    pub waiting: usize,
}

/// A held-back frame. Ordered by due time, then by arrival, so frames due at the same
/// instant leave in the order they came.
#[derive(Debug)]
struct Held {
    due: Time,
    arrival: u64,
    packet: RadioPacket,
}

impl PartialEq for Held {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == std::cmp::Ordering::Equal
    }
}

impl Eq for Held {}

impl PartialOrd for Held {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Held {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        (self.due, self.arrival).cmp(&(other.due, other.arrival))
    }
}

/// Any [`TeamRadio`] with received frames lost and delayed as a [`Degradation`] says,
/// timed by a [`ReadClock`]. Sending passes straight through: the receiving side's
/// degradation stands for the whole link's. Wheels and camera pass through too, so a
/// whole robot can be wrapped.
#[derive(Debug)]
pub struct Degraded<R, C> {
    inner: R,
    clock: C,
    degradation: Degradation,
    // Separate streams so the same seed loses the same frames whatever the jitter.
    loss_rng: ChaCha8Rng,
    jitter_rng: ChaCha8Rng,
    held: BinaryHeap<Reverse<Held>>,
    arrivals: u64,
    delivered: u64,
    lost: u64,
}

impl<R: TeamRadio, C: ReadClock> Degraded<R, C> {
    /// Wraps `inner`, refusing a degradation that [`Degradation::check`] refuses.
    pub fn new(inner: R, clock: C, degradation: Degradation) -> Result<Self, DegradationError> {
        degradation.check()?;
        Ok(Degraded {
            inner,
            clock,
            degradation,
            loss_rng: ChaCha8Rng::seed_from_u64(degradation.seed),
            // Any fixed odd constant gives an unrelated stream (seed_from_u64 mixes it).
            jitter_rng: ChaCha8Rng::seed_from_u64(degradation.seed ^ 0x9E37_79B9_7F4A_7C15),
            held: BinaryHeap::new(),
            arrivals: 0,
            delivered: 0,
            lost: 0,
        })
    }
}

impl<R, C> Degraded<R, C> {
    pub fn degradation(&self) -> &Degradation {
        &self.degradation
    }

    pub fn counters(&self) -> DegradedCounters {
        DegradedCounters {
            delivered: self.delivered,
            lost: self.lost,
            waiting: self.held.len(),
        }
    }

    pub fn inner(&self) -> &R {
        &self.inner
    }

    pub fn inner_mut(&mut self) -> &mut R {
        &mut self.inner
    }

    pub fn clock_mut(&mut self) -> &mut C {
        &mut self.clock
    }

    /// The wrapped radio; frames still held back are dropped.
    pub fn into_inner(self) -> R {
        self.inner
    }
}

impl<R: TeamRadio, C: ReadClock> Degraded<R, C> {
    /// The extra delay for one frame: latency plus a uniform draw in 0..=jitter.
    fn delay(&mut self) -> Span {
        let jitter = self.degradation.jitter.as_micros();
        let extra = if jitter > 0 {
            self.jitter_rng.random_range(0..=jitter)
        } else {
            0
        };
        self.degradation.latency + Span::from_micros(extra)
    }
}

impl<R: ErrorType, C> ErrorType for Degraded<R, C> {
    type Error = R::Error;
}

impl<R: TeamRadio, C: ReadClock> TeamRadio for Degraded<R, C> {
    fn send_radio(&mut self, payload: &[u8; RADIO_PAYLOAD_LEN]) -> Result<(), Self::Error> {
        self.inner.send_radio(payload)
    }

    fn receive_radio(&mut self) -> Result<Option<RadioPacket>, Self::Error> {
        // Take everything that has arrived, so each frame's delay counts from when the
        // inner radio had it, not from when the caller got round to it.
        let now = self.clock.now();
        while let Some(packet) = self.inner.receive_radio()? {
            if self.loss_rng.random_bool(self.degradation.loss) {
                self.lost += 1;
                continue;
            }
            let due = now + self.delay();
            self.held.push(Reverse(Held {
                due,
                arrival: self.arrivals,
                packet,
            }));
            self.arrivals += 1;
        }
        match self.held.peek() {
            Some(Reverse(first)) if first.due <= now => {
                let packet = first.packet;
                self.held.pop();
                self.delivered += 1;
                Ok(Some(packet))
            }
            _ => Ok(None),
        }
    }
}

impl<R: Wheels, C> Wheels for Degraded<R, C> {
    fn read_encoders(&mut self) -> Result<EncoderCounts, Self::Error> {
        self.inner.read_encoders()
    }
    fn set_wheel_speeds(&mut self, command: WheelCommand) -> Result<(), Self::Error> {
        self.inner.set_wheel_speeds(command)
    }
    fn stop(&mut self) -> Result<(), Self::Error> {
        self.inner.stop()
    }
}

impl<R: LinearCamera, C> LinearCamera for Degraded<R, C> {
    fn read_scan(&mut self) -> Result<Scan, Self::Error> {
        self.inner.read_scan()
    }
    fn last_scan_age(&self) -> Option<tracker_core::time::Span> {
        self.inner.last_scan_age()
    }
}

#[cfg(test)]
mod tests {
    use std::cell::Cell;
    use std::collections::VecDeque;
    use std::rc::Rc;

    use tracker_core::robot::{self, ErrorKind};

    use super::*;

    /// A clock that stands where the test puts it; clones share the time.
    #[derive(Debug, Clone, Default)]
    struct ManualClock(Rc<Cell<Time>>);

    impl ManualClock {
        fn set(&self, now: Time) {
            self.0.set(now);
        }
    }

    impl ReadClock for ManualClock {
        fn now(&self) -> Time {
            self.0.get()
        }
    }

    #[derive(Debug, thiserror::Error)]
    #[error("mock radio failure")]
    struct MockError;

    impl robot::Error for MockError {
        fn kind(&self) -> ErrorKind {
            ErrorKind::Other
        }
    }

    /// Hands out the frames queued in `incoming`, records what is sent.
    #[derive(Debug, Default)]
    struct MockRadio {
        incoming: VecDeque<RadioPacket>,
        sent: Vec<[u8; RADIO_PAYLOAD_LEN]>,
    }

    impl ErrorType for MockRadio {
        type Error = MockError;
    }

    impl TeamRadio for MockRadio {
        fn send_radio(&mut self, payload: &[u8; RADIO_PAYLOAD_LEN]) -> Result<(), MockError> {
            self.sent.push(*payload);
            Ok(())
        }
        fn receive_radio(&mut self) -> Result<Option<RadioPacket>, MockError> {
            Ok(self.incoming.pop_front())
        }
    }

    /// Frame number `n`, told apart by its payload.
    fn frame(n: u32) -> RadioPacket {
        let mut payload = [0u8; RADIO_PAYLOAD_LEN];
        payload[..4].copy_from_slice(&n.to_le_bytes());
        RadioPacket {
            from: (n % 15 + 1) as u8,
            payload,
        }
    }

    fn number(packet: &RadioPacket) -> u32 {
        let mut bytes = [0u8; 4];
        bytes.copy_from_slice(&packet.payload[..4]);
        u32::from_le_bytes(bytes)
    }

    fn degraded(degradation: Degradation) -> (Degraded<MockRadio, ManualClock>, ManualClock) {
        let clock = ManualClock::default();
        let radio = Degraded::new(MockRadio::default(), clock.clone(), degradation)
            .expect("a valid degradation");
        (radio, clock)
    }

    fn drain(radio: &mut Degraded<MockRadio, ManualClock>) -> Vec<RadioPacket> {
        std::iter::from_fn(|| radio.receive_radio().expect("the mock never fails")).collect()
    }

    #[test]
    fn no_loss_and_no_delay_is_transparent() {
        let (mut radio, clock) = degraded(Degradation::NONE);
        let sent: Vec<RadioPacket> = (0..20).map(frame).collect();
        radio
            .inner_mut()
            .incoming
            .extend(sent[..10].iter().copied());
        let mut received = vec![radio.receive_radio().expect("ok").expect("a frame")];
        // Frames arriving between two calls join the back of the queue.
        radio
            .inner_mut()
            .incoming
            .extend(sent[10..].iter().copied());
        clock.set(Time::from_millis(5));
        received.extend(drain(&mut radio));
        assert_eq!(received, sent);
        assert_eq!(
            radio.counters(),
            DegradedCounters {
                delivered: 20,
                lost: 0,
                waiting: 0
            }
        );
        radio.send_radio(&[7; RADIO_PAYLOAD_LEN]).expect("ok");
        assert_eq!(radio.into_inner().sent, vec![[7; RADIO_PAYLOAD_LEN]]);
    }

    #[test]
    fn latency_holds_a_frame_until_exactly_due() {
        let latency = Span::from_millis(100);
        let (mut radio, clock) = degraded(Degradation {
            latency,
            ..Degradation::NONE
        });
        let arrival = Time::from_millis(1_000);
        clock.set(arrival);
        radio.inner_mut().incoming.push_back(frame(1));
        assert_eq!(radio.receive_radio().expect("ok"), None);
        assert_eq!(radio.counters().waiting, 1);
        clock.set(arrival + latency - Span::from_micros(1));
        assert_eq!(radio.receive_radio().expect("ok"), None);
        clock.set(arrival + latency);
        assert_eq!(radio.receive_radio().expect("ok"), Some(frame(1)));
        assert_eq!(radio.receive_radio().expect("ok"), None);
        assert_eq!(
            radio.counters(),
            DegradedCounters {
                delivered: 1,
                lost: 0,
                waiting: 0
            }
        );
    }

    #[test]
    fn frames_due_together_keep_their_order() {
        let (mut radio, clock) = degraded(Degradation {
            latency: Span::from_millis(10),
            ..Degradation::NONE
        });
        radio.inner_mut().incoming.extend((0..5).map(frame));
        assert_eq!(radio.receive_radio().expect("ok"), None);
        clock.set(Time::from_millis(10));
        let order: Vec<u32> = drain(&mut radio).iter().map(number).collect();
        assert_eq!(order, vec![0, 1, 2, 3, 4]);
    }

    #[test]
    fn total_loss_loses_every_frame_and_counts_them() {
        let (mut radio, clock) = degraded(Degradation {
            loss: 1.0,
            ..Degradation::NONE
        });
        radio.inner_mut().incoming.extend((0..100).map(frame));
        assert_eq!(radio.receive_radio().expect("ok"), None);
        clock.set(Time::from_millis(10_000));
        assert_eq!(radio.receive_radio().expect("ok"), None);
        assert_eq!(
            radio.counters(),
            DegradedCounters {
                delivered: 0,
                lost: 100,
                waiting: 0
            }
        );
    }

    /// The numbers of the frames that get through 10 000 sent at 30 % loss.
    fn survivors(seed: u64, jitter: Span) -> Vec<u32> {
        let (mut radio, clock) = degraded(Degradation {
            loss: 0.3,
            jitter,
            seed,
            ..Degradation::NONE
        });
        radio.inner_mut().incoming.extend((0..10_000).map(frame));
        // All arrive at 0; then past every frame's jitter, so all survivors leave.
        let mut numbers: Vec<u32> = drain(&mut radio).iter().map(number).collect();
        clock.set(Time::ZERO + jitter);
        numbers.extend(drain(&mut radio).iter().map(number));
        let counters = radio.counters();
        assert_eq!(counters.waiting, 0);
        assert_eq!(counters.delivered + counters.lost, 10_000);
        assert_eq!(counters.delivered as usize, numbers.len());
        numbers.sort_unstable();
        numbers
    }

    #[test]
    fn partial_loss_is_binomial_and_repeats_with_the_seed() {
        let kept = survivors(42, Span::ZERO);
        let lost = (10_000 - kept.len()) as f64;
        // Binomial(10 000, 0.3): mean 3000, sigma sqrt(10 000 * 0.3 * 0.7) = 45.8.
        let sigma = (10_000.0f64 * 0.3 * 0.7).sqrt();
        assert!(
            (lost - 3000.0).abs() <= 3.0 * sigma,
            "{lost} lost, expected 3000 +- {:.0}",
            3.0 * sigma
        );
        assert_eq!(survivors(42, Span::ZERO), kept, "same seed, same losses");
        assert_eq!(
            survivors(42, Span::from_millis(30)),
            kept,
            "jitter draws do not shift the loss draws"
        );
        assert_ne!(
            survivors(43, Span::ZERO),
            kept,
            "another seed, other losses"
        );
    }

    /// Sends frame `n` at `n` ms for `count` frames and polls every 250 us; returns
    /// (frame number, arrival, delivery) in delivery order.
    fn delivery_log(degradation: Degradation, count: u32) -> Vec<(u32, Time, Time)> {
        let (mut radio, clock) = degraded(degradation);
        let step = Span::from_micros(250);
        let end = Time::from_millis(i64::from(count)) + degradation.latency + degradation.jitter;
        let mut log = Vec::new();
        let mut now = Time::ZERO;
        while now <= end + step {
            clock.set(now);
            if now.as_micros() % 1000 == 0 && now.as_millis() < i64::from(count) {
                radio
                    .inner_mut()
                    .incoming
                    .push_back(frame(now.as_millis() as u32));
            }
            for packet in drain(&mut radio) {
                let n = number(&packet);
                log.push((n, Time::from_millis(i64::from(n)), now));
            }
            now = now + step;
        }
        assert_eq!(log.len(), count as usize, "every frame is delivered");
        log
    }

    #[test]
    fn jitter_delays_within_its_bound_and_reorders_only_within_it() {
        let latency = Span::from_millis(50);
        let jitter = Span::from_millis(20);
        let log = delivery_log(
            Degradation {
                latency,
                jitter,
                seed: 7,
                ..Degradation::NONE
            },
            300,
        );
        let step = Span::from_micros(250);
        let mut delays = Vec::new();
        for &(n, arrival, delivery) in &log {
            let delay = delivery - arrival;
            assert!(
                delay >= latency && delay < latency + jitter + step,
                "frame {n} delayed {delay}"
            );
            delays.push(delay);
        }
        let mut inversions = 0;
        for (i, &(a, arrival_a, _)) in log.iter().enumerate() {
            for &(b, arrival_b, _) in &log[i + 1..] {
                if b < a {
                    inversions += 1;
                    assert!(
                        arrival_a - arrival_b <= jitter,
                        "frame {a} overtook frame {b}, sent {} earlier",
                        arrival_a - arrival_b
                    );
                }
            }
        }
        // Frames 1 ms apart with 20 ms of jitter: many reorderings, and delays spread
        // over the jitter rather than all at one end.
        assert!(inversions > 100, "only {inversions} reorderings");
        let spread = *delays.iter().max().expect("frames") - *delays.iter().min().expect("frames");
        assert!(
            spread > Span::from_millis(15),
            "delays spread over {spread}"
        );

        let steady = delivery_log(
            Degradation {
                latency,
                ..Degradation::NONE
            },
            300,
        );
        let order: Vec<u32> = steady.iter().map(|&(n, _, _)| n).collect();
        assert_eq!(
            order,
            (0..300).collect::<Vec<_>>(),
            "no jitter, no reordering"
        );
    }

    #[test]
    fn bad_degradations_are_refused_naming_the_field() {
        let refused = |degradation: Degradation, field: &str, value: &str| {
            let error = degradation.check().expect_err("refused");
            assert_eq!(error.field(), field);
            let message = error.to_string();
            assert!(
                message.contains(field) && message.contains(value),
                "{message}"
            );
            let new = Degraded::new(MockRadio::default(), ManualClock::default(), degradation);
            // Compared as text: a NaN loss is not equal to itself.
            assert_eq!(new.err().map(|e| e.to_string()), Some(message));
        };
        for (loss, shown) in [
            (-0.1, "-0.1"),
            (1.01, "1.01"),
            (f64::NAN, "NaN"),
            (f64::INFINITY, "inf"),
        ] {
            refused(
                Degradation {
                    loss,
                    ..Degradation::NONE
                },
                "loss",
                shown,
            );
        }
        let too_long = MAX_DELAY + Span::from_micros(1);
        let negative = Span::from_micros(-1);
        for (span, shown) in [(too_long, "= 10000001 us"), (negative, "= -1 us")] {
            refused(
                Degradation {
                    latency: span,
                    ..Degradation::NONE
                },
                "latency",
                shown,
            );
            refused(
                Degradation {
                    jitter: span,
                    ..Degradation::NONE
                },
                "jitter",
                shown,
            );
        }
        for fine in [
            Degradation {
                loss: 1.0,
                latency: MAX_DELAY,
                jitter: MAX_DELAY,
                seed: 1,
            },
            Degradation::NONE,
        ] {
            assert_eq!(fine.check(), Ok(()));
        }
    }
}
