//! Fault injection for the simulated world: radio duplicates, reordering, corruption
//! and silences, camera occlusions, outlier bearings, flat and saturated scans, and
//! serial-link stalls that hold a robot's last command while its loop waits.
//!
//! Every fault is off by default, and a fault that is off draws nothing, so a run with
//! no fault enabled is the same bit for bit as before faults existed. Each fault that
//! needs randomness draws from its own per-robot stream ([`FaultStreams`]), seeded from
//! the run seed and the robot's index and separate from the camera, slip and radio
//! streams: enabling one fault never shifts the draws of another, nor the normal noise.
//! (Loss and latency live in [`crate::radio::RadioConfig`], wheel slip in
//! [`crate::body::SlipConfig`], the counter wrap in `WorldConfig::encoder_start`.)

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use tracker_core::radio::RADIO_PAYLOAD_LEN;

/// The faults' description is the scenario file's (`team_file::faults`).
pub use team_file::faults::{
    CameraFaults, FaultConfigError, LinkFaults, Occlusion, RadioFaults, Silence, SimFaults,
};

/// Offset of the fault streams' numbers, far above the `3 * index + k` of the camera,
/// slip and radio streams, so no fault stream ever coincides with one of them.
const FAULT_STREAM_BASE: u64 = 1 << 40;
/// Stream numbers reserved per robot.
const FAULT_STREAMS_PER_ROBOT: u64 = 16;

/// One robot's fault streams, one per randomised fault.
#[derive(Debug)]
pub struct FaultStreams {
    pub radio: RadioFaultStreams,
    pub camera: CameraFaultStreams,
    pub link_stall: ChaCha8Rng,
    /// Where a stall falls (a stream of its own, so that turning it on keeps the
    /// stalls' times).
    pub link_stall_place: ChaCha8Rng,
}

#[derive(Debug)]
pub struct RadioFaultStreams {
    pub duplicate: ChaCha8Rng,
    pub jitter: ChaCha8Rng,
    pub corrupt: ChaCha8Rng,
}

#[derive(Debug)]
pub struct CameraFaultStreams {
    pub outlier: ChaCha8Rng,
    pub flat: ChaCha8Rng,
    pub saturated: ChaCha8Rng,
}

impl FaultStreams {
    /// Robot `index`'s fault streams, from the run seed through `derive`, the world's
    /// (seed, stream number) -> generator seed function.
    pub fn new(seed: u64, index: u64, derive: impl Fn(u64, u64) -> u64) -> Self {
        let stream = |k: u64| {
            ChaCha8Rng::seed_from_u64(derive(
                seed,
                FAULT_STREAM_BASE + FAULT_STREAMS_PER_ROBOT * index + k,
            ))
        };
        Self {
            radio: RadioFaultStreams {
                duplicate: stream(0),
                jitter: stream(1),
                corrupt: stream(2),
            },
            camera: CameraFaultStreams {
                outlier: stream(3),
                flat: stream(4),
                saturated: stream(5),
            },
            link_stall: stream(6),
            link_stall_place: stream(7),
        }
    }
}

/// Draws `true` with probability `p`, drawing nothing when `p` is zero.
pub(crate) fn chance(p: f64, rng: &mut ChaCha8Rng) -> bool {
    p > 0.0 && rng.random::<f64>() < p
}

/// Flips 1 to 3 distinct random bits of `payload`.
pub(crate) fn corrupt(payload: &mut [u8; RADIO_PAYLOAD_LEN], rng: &mut ChaCha8Rng) {
    let count = rng.random_range(1..=3usize);
    let mut flipped: Vec<usize> = Vec::with_capacity(count);
    while flipped.len() < count {
        let bit = rng.random_range(0..RADIO_PAYLOAD_LEN * 8);
        if !flipped.contains(&bit) {
            flipped.push(bit);
            payload[bit / 8] ^= 1 << (bit % 8);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corruption_flips_one_to_three_bits() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut counts = [0usize; 4];
        for _ in 0..1000 {
            let mut payload = [0u8; RADIO_PAYLOAD_LEN];
            corrupt(&mut payload, &mut rng);
            let ones: u32 = payload.iter().map(|b| b.count_ones()).sum();
            counts[ones as usize] += 1;
        }
        assert_eq!(counts[0], 0);
        assert!(counts[1..].iter().all(|&c| c > 250), "{counts:?}");
    }

    #[test]
    fn a_zero_probability_draws_nothing() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut before = ChaCha8Rng::seed_from_u64(5);
        assert!(!chance(0.0, &mut rng));
        assert_eq!(rng.random::<u64>(), before.random::<u64>());
    }
}
