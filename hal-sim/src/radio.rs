//! The simulated radio: every frame is broadcast to the other robots, delayed by the
//! latency and dropped with the loss probability.

use rand::RngExt;
use rand::rngs::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tracker_core::radio::RADIO_PAYLOAD_LEN;
use tracker_core::robot::RadioPacket;

#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct RadioConfig {
    pub latency_s: f64,
    /// Probability that one frame does not reach one receiver.
    pub loss_probability: f64,
}

impl Default for RadioConfig {
    fn default() -> Self {
        Self {
            latency_s: 0.02,
            loss_probability: 0.0,
        }
    }
}

#[derive(Debug, Clone)]
struct InFlight {
    deliver_at_s: f64,
    sent_at_s: f64,
    from_index: usize,
    /// Per-sender counter: with the fields above, a total order that does not depend
    /// on which robot thread happened to send first.
    serial: u64,
    packet: RadioPacket,
}

/// A frame sent in the same instant is never delivered in it, whatever the latency.
fn deliverable(frame: &InFlight, now_s: f64) -> bool {
    frame.deliver_at_s <= now_s + 1e-9 && frame.sent_at_s < now_s
}

#[derive(Debug, Clone)]
pub struct SimRadio {
    config: RadioConfig,
    queues: Vec<Vec<InFlight>>,
    serials: Vec<u64>,
}

impl SimRadio {
    pub fn new(config: RadioConfig, robots: usize) -> Self {
        Self {
            config,
            queues: vec![Vec::new(); robots],
            serials: vec![0; robots],
        }
    }

    /// Sends from robot `from_index` (radio id `from_id`) to every other robot; losses
    /// are drawn from the sender's own generator so the outcome does not depend on
    /// thread order.
    pub fn send(
        &mut self,
        from_index: usize,
        from_id: u8,
        payload: [u8; RADIO_PAYLOAD_LEN],
        now_s: f64,
        rng: &mut ChaCha8Rng,
    ) {
        for to in 0..self.queues.len() {
            if to != from_index {
                self.send_to(from_index, from_id, to, payload, now_s, rng);
            }
        }
    }

    /// Sends to one robot, as the radio turret addresses one destination. Returns
    /// whether the frame got through (the turret reports a failed send).
    pub fn send_to(
        &mut self,
        from_index: usize,
        from_id: u8,
        to_index: usize,
        payload: [u8; RADIO_PAYLOAD_LEN],
        now_s: f64,
        rng: &mut ChaCha8Rng,
    ) -> bool {
        let serial = self.serials[from_index];
        self.serials[from_index] += 1;
        let lost = rng.random::<f64>() < self.config.loss_probability;
        let Some(queue) = self.queues.get_mut(to_index) else {
            return false;
        };
        if lost || to_index == from_index {
            return false;
        }
        queue.push(InFlight {
            deliver_at_s: now_s + self.config.latency_s,
            sent_at_s: now_s,
            from_index,
            serial,
            packet: RadioPacket {
                from: from_id,
                payload,
            },
        });
        true
    }

    /// Whether a frame for `to_index` has arrived by `now_s`.
    pub fn has_waiting(&self, to_index: usize, now_s: f64) -> bool {
        self.queues
            .get(to_index)
            .is_some_and(|q| q.iter().any(|f| deliverable(f, now_s)))
    }

    /// The next frame for robot `to_index` that has arrived by `now_s`. A frame sent in
    /// this same instant is never delivered in it, whatever the latency, so the order in
    /// which robots run within a tick cannot matter.
    pub fn receive(&mut self, to_index: usize, now_s: f64) -> Option<RadioPacket> {
        let queue = &mut self.queues[to_index];
        let position = queue
            .iter()
            .enumerate()
            .filter(|(_, f)| deliverable(f, now_s))
            .min_by(|(_, a), (_, b)| {
                a.deliver_at_s
                    .total_cmp(&b.deliver_at_s)
                    .then(a.from_index.cmp(&b.from_index))
                    .then(a.serial.cmp(&b.serial))
            })
            .map(|(i, _)| i)?;
        Some(queue.remove(position).packet)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn frames_arrive_after_the_latency_and_never_in_the_same_instant() {
        let mut radio = SimRadio::new(
            RadioConfig {
                latency_s: 0.0,
                loss_probability: 0.0,
            },
            2,
        );
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        radio.send(0, 1, [7; RADIO_PAYLOAD_LEN], 1.0, &mut rng);
        assert!(radio.receive(1, 1.0).is_none());
        assert!(radio.receive(0, 2.0).is_none(), "no echo to the sender");
        let packet = radio.receive(1, 1.05).expect("delivered next tick");
        assert_eq!(packet.from, 1);
        assert_eq!(packet.payload, [7; RADIO_PAYLOAD_LEN]);
        assert!(radio.receive(1, 1.05).is_none());
    }

    #[test]
    fn loss_rate_is_what_was_configured() {
        let mut radio = SimRadio::new(
            RadioConfig {
                latency_s: 0.01,
                loss_probability: 0.2,
            },
            2,
        );
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut received = 0;
        for k in 0..10_000 {
            let t = f64::from(k) * 0.05;
            radio.send(0, 1, [0; RADIO_PAYLOAD_LEN], t, &mut rng);
            while radio.receive(1, t + 0.05).is_some() {
                received += 1;
            }
        }
        let loss = 1.0 - f64::from(received) / 10_000.0;
        assert!((loss - 0.2).abs() < 0.02, "loss {loss}");
    }
}
