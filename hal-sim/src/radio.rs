//! The simulated radio: every frame is broadcast to the other robots, delayed by the
//! latency and dropped with the loss probability. With [`SimRadio::with_faults`] it also
//! duplicates, delays by a random jitter (reordering), corrupts and silences frames.

use rand::RngExt;
use rand::rngs::ChaCha8Rng;
use tracker_core::radio::RADIO_PAYLOAD_LEN;
use tracker_core::robot::RadioPacket;
use tracker_core::time::{Span, Time};

use crate::faults::{self, RadioFaultStreams, RadioFaults};
/// The radio's description is the scenario file's (`team_file::world`).
pub use team_file::world::RadioConfig;

#[derive(Debug, Clone)]
struct InFlight {
    deliver_at: Time,
    sent_at: Time,
    from_index: usize,
    /// Per-sender counter: with the fields above, a total order that does not depend
    /// on which robot thread happened to send first.
    serial: u64,
    /// 0 for a frame, 1 for its duplicate: the last tie-breaker.
    copy: u8,
    packet: RadioPacket,
    /// How many of the payload's bytes the sender gave (a turret message may be
    /// shorter than the team's 16-byte frame; the rest is zeros).
    len: usize,
}

/// A frame sent in the same instant is never delivered in it, whatever the latency.
fn deliverable(frame: &InFlight, now: Time) -> bool {
    frame.deliver_at <= now && frame.sent_at < now
}

#[derive(Debug)]
pub struct SimRadio {
    config: RadioConfig,
    latency: Span,
    queues: Vec<Vec<InFlight>>,
    serials: Vec<u64>,
    /// Frames an attacker put on the channel.
    injected: u64,
    faults: RadioFaults,
    /// The most a frame is delayed by the reorder fault.
    max_jitter: Span,
    /// Each sender's fault streams; empty without faults.
    fault_streams: Vec<RadioFaultStreams>,
}

impl SimRadio {
    /// A radio for `robots` robots, `latency` its `config.latency_s` as the world's
    /// check converted it.
    pub fn new(config: RadioConfig, latency: Span, robots: usize) -> Self {
        Self {
            latency: latency.max(Span::ZERO),
            config,
            queues: vec![Vec::new(); robots],
            serials: vec![0; robots],
            injected: 0,
            faults: RadioFaults::default(),
            max_jitter: Span::ZERO,
            fault_streams: Vec::new(),
        }
    }

    /// Injects `faults` (`max_jitter` their `reorder_jitter_s` as the world's check
    /// converted it), drawing each sender's from its own `streams[sender]` (one per
    /// robot). Faults that are off draw nothing.
    pub fn with_faults(
        mut self,
        faults: RadioFaults,
        max_jitter: Span,
        streams: Vec<RadioFaultStreams>,
    ) -> Self {
        assert_eq!(
            streams.len(),
            self.queues.len(),
            "one fault stream per robot"
        );
        self.faults = faults;
        self.max_jitter = max_jitter;
        self.fault_streams = streams;
        self
    }

    /// Sends from robot `from_index` (radio id `from_id`) to every other robot; losses
    /// are drawn from the sender's own generator so the outcome does not depend on
    /// thread order.
    pub fn send(
        &mut self,
        from_index: usize,
        from_id: u8,
        payload: [u8; RADIO_PAYLOAD_LEN],
        now: Time,
        rng: &mut ChaCha8Rng,
    ) {
        for to in 0..self.queues.len() {
            if to != from_index {
                self.send_to(from_index, from_id, to, payload, now, rng);
            }
        }
    }

    /// Sends to one robot, as the radio turret addresses one destination. Returns
    /// whether the frame got through (the turret reports a failed send). A silenced
    /// sender's frame is not sent; the loss is drawn all the same, so a silence does
    /// not shift the sender's later draws.
    pub fn send_to(
        &mut self,
        from_index: usize,
        from_id: u8,
        to_index: usize,
        payload: [u8; RADIO_PAYLOAD_LEN],
        now: Time,
        rng: &mut ChaCha8Rng,
    ) -> bool {
        self.send_message_to(from_index, from_id, to_index, &payload, now, rng)
    }

    /// [`SimRadio::send_to`] for a message of `data.len()` bytes (at most 16; more
    /// are cut), as the radio turret's `S` takes one: its length arrives with it.
    pub fn send_message_to(
        &mut self,
        from_index: usize,
        from_id: u8,
        to_index: usize,
        data: &[u8],
        now: Time,
        rng: &mut ChaCha8Rng,
    ) -> bool {
        let len = data.len().min(RADIO_PAYLOAD_LEN);
        let mut payload = [0u8; RADIO_PAYLOAD_LEN];
        payload[..len].copy_from_slice(&data[..len]);
        let serial = self.serials[from_index];
        self.serials[from_index] += 1;
        let lost = rng.random::<f64>() < self.config.loss_probability;
        let Some(queue) = self.queues.get_mut(to_index) else {
            return false;
        };
        if lost || to_index == from_index || self.faults.silenced(from_id, now.as_secs_f64()) {
            return false;
        }
        let deliver_at = now + self.latency;
        let Some(streams) = self.fault_streams.get_mut(from_index) else {
            queue.push(InFlight {
                deliver_at,
                sent_at: now,
                from_index,
                serial,
                copy: 0,
                packet: RadioPacket {
                    from: from_id,
                    payload,
                },
                len,
            });
            return true;
        };
        let faults = &self.faults;
        let copies = if faults::chance(faults.duplicate_probability, &mut streams.duplicate) {
            2
        } else {
            1
        };
        for copy in 0..copies {
            let mut delivery = InFlight {
                deliver_at,
                sent_at: now,
                from_index,
                serial,
                copy,
                packet: RadioPacket {
                    from: from_id,
                    payload,
                },
                len,
            };
            if faults.reorder_jitter_s > 0.0 {
                let jitter_s = faults.reorder_jitter_s * streams.jitter.random::<f64>();
                // At most the bound, which the world's check converted: it always fits
                // (and would be taken as the bound if not).
                delivery.deliver_at =
                    delivery.deliver_at + Span::from_secs_f64(jitter_s).unwrap_or(self.max_jitter);
            }
            if faults::chance(faults.corrupt_probability, &mut streams.corrupt) {
                faults::corrupt(&mut delivery.packet.payload, &mut streams.corrupt);
            }
            queue.push(delivery);
        }
        true
    }

    /// Puts an attacker's `packet` on its way to robot `to_index`, with the channel's
    /// latency and none of its faults (the attacker's own radio).
    pub fn inject(&mut self, to_index: usize, packet: RadioPacket, now: Time) {
        let serial = self.injected;
        self.injected += 1;
        if let Some(queue) = self.queues.get_mut(to_index) {
            queue.push(InFlight {
                deliver_at: now + self.latency,
                sent_at: now,
                // After every robot in the tie-break: no robot's index.
                from_index: usize::MAX,
                serial,
                copy: 0,
                packet,
                len: RADIO_PAYLOAD_LEN,
            });
        }
    }

    /// Whether a frame for `to_index` has arrived by `now`.
    pub fn has_waiting(&self, to_index: usize, now: Time) -> bool {
        self.queues
            .get(to_index)
            .is_some_and(|q| q.iter().any(|f| deliverable(f, now)))
    }

    /// The next frame for robot `to_index` that has arrived by `now`. A frame sent in
    /// this same instant is never delivered in it, whatever the latency, so the order in
    /// which robots run within a tick cannot matter.
    pub fn receive(&mut self, to_index: usize, now: Time) -> Option<RadioPacket> {
        self.receive_message(to_index, now)
            .map(|(packet, _)| packet)
    }

    /// [`SimRadio::receive`] with the length its sender gave.
    pub fn receive_message(&mut self, to_index: usize, now: Time) -> Option<(RadioPacket, usize)> {
        let queue = &mut self.queues[to_index];
        let position = queue
            .iter()
            .enumerate()
            .filter(|(_, f)| deliverable(f, now))
            .min_by_key(|(_, f)| (f.deliver_at, f.from_index, f.serial, f.copy))
            .map(|(i, _)| i)?;
        let frame = queue.remove(position);
        Some((frame.packet, frame.len))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn at(seconds: f64) -> Time {
        Time::from_secs_f64(seconds).expect("a test time")
    }

    #[test]
    fn frames_arrive_after_the_latency_and_never_in_the_same_instant() {
        let mut radio = SimRadio::new(
            RadioConfig {
                latency_s: 0.0,
                loss_probability: 0.0,
            },
            Span::ZERO,
            2,
        );
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        radio.send(0, 1, [7; RADIO_PAYLOAD_LEN], at(1.0), &mut rng);
        assert!(radio.receive(1, at(1.0)).is_none());
        assert!(radio.receive(0, at(2.0)).is_none(), "no echo to the sender");
        let packet = radio.receive(1, at(1.05)).expect("delivered next tick");
        assert_eq!(packet.from, 1);
        assert_eq!(packet.payload, [7; RADIO_PAYLOAD_LEN]);
        assert!(radio.receive(1, at(1.05)).is_none());
    }

    #[test]
    fn loss_rate_is_what_was_configured() {
        let mut radio = SimRadio::new(
            RadioConfig {
                latency_s: 0.01,
                loss_probability: 0.2,
            },
            Span::from_millis(10),
            2,
        );
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut received = 0;
        for k in 0..10_000 {
            let t = f64::from(k) * 0.05;
            radio.send(0, 1, [0; RADIO_PAYLOAD_LEN], at(t), &mut rng);
            while radio.receive(1, at(t + 0.05)).is_some() {
                received += 1;
            }
        }
        let loss = 1.0 - f64::from(received) / 10_000.0;
        assert!((loss - 0.2).abs() < 0.02, "loss {loss}");
    }

    fn faulty(faults: RadioFaults) -> SimRadio {
        use crate::faults::FaultStreams;
        let streams = (0..2)
            .map(|i| FaultStreams::new(9, i, |s, k| s ^ k.wrapping_mul(0x9E37_79B9)).radio)
            .collect();
        let max_jitter = Span::from_secs_f64(faults.reorder_jitter_s).expect("a test jitter");
        SimRadio::new(
            RadioConfig {
                latency_s: 0.0,
                loss_probability: 0.0,
            },
            Span::ZERO,
            2,
        )
        .with_faults(faults, max_jitter, streams)
    }

    /// Sends one frame a tick from robot 0 for `ticks` ticks and collects what robot 1
    /// receives, with the tick index of its arrival.
    fn exchange(radio: &mut SimRadio, ticks: u8) -> Vec<(u8, [u8; RADIO_PAYLOAD_LEN])> {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut received = Vec::new();
        for k in 0..ticks {
            let t = f64::from(k) * 0.05;
            radio.send(0, 1, [k; RADIO_PAYLOAD_LEN], at(t), &mut rng);
            while let Some(packet) = radio.receive(1, at(t + 0.05)) {
                received.push((k, packet.payload));
            }
        }
        while let Some(packet) = radio.receive(1, at(f64::from(ticks) * 0.05 + 1.0)) {
            received.push((ticks, packet.payload));
        }
        received
    }

    #[test]
    fn duplicates_arrive_twice() {
        let mut radio = faulty(RadioFaults {
            duplicate_probability: 0.3,
            ..RadioFaults::default()
        });
        let received = exchange(&mut radio, 200);
        let extra = received.len() - 200;
        assert!((40..80).contains(&extra), "{extra} duplicates of 200");
    }

    #[test]
    fn jitter_reorders_and_corruption_flips_bits() {
        let mut radio = faulty(RadioFaults {
            reorder_jitter_s: 0.2,
            corrupt_probability: 0.2,
            ..RadioFaults::default()
        });
        let received = exchange(&mut radio, 250);
        // A frame is 16 copies of its index; at most 3 bytes are corrupted.
        let index = |p: &[u8; RADIO_PAYLOAD_LEN]| {
            *p.iter()
                .max_by_key(|&&b| p.iter().filter(|&&c| c == b).count())
                .expect("16 bytes")
        };
        let order: Vec<u8> = received.iter().map(|(_, p)| index(p)).collect();
        assert_eq!(received.len(), 250, "every frame arrives once");
        assert!(order.windows(2).any(|w| w[1] < w[0]), "never reordered");
        let corrupted = received
            .iter()
            .filter(|(_, p)| p.iter().any(|&b| b != index(p)))
            .count();
        assert!((25..75).contains(&corrupted), "{corrupted} corrupted");
    }

    #[test]
    fn a_silenced_sender_sends_nothing_in_its_interval() {
        let mut radio = faulty(RadioFaults {
            silences: vec![crate::faults::Silence {
                robot_id: 1,
                from_s: 1.0,
                to_s: 2.0,
            }],
            ..RadioFaults::default()
        });
        let received = exchange(&mut radio, 100);
        assert_eq!(received.len(), 80);
        assert!(received.iter().all(|&(_, p)| !(20..40).contains(&p[0])));
    }
}
