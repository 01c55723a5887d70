//! Deterministic mutation fuzzing of every parser that reads outside input: radio
//! frames, serial protocol lines (both directions) and configuration files.
//!
//! Inputs are random bytes and mutations of valid inputs (bit flips, byte changes,
//! insertions, deletions, truncations, splices), from a seeded generator, so a failure
//! reproduces from its seed and index. A parser passes if it returns for every input,
//! `Ok` or `Err`, without panicking.

use std::panic::{AssertUnwindSafe, catch_unwind};

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

/// What a fuzzing run did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FuzzStats {
    pub inputs: u64,
    pub accepted: u64,
    pub rejected: u64,
}

/// A parser under test: `Ok(true)` accepted, `Ok(false)` rejected with an error.
pub type Target = fn(&[u8]) -> bool;

/// A panic, with what reproduces it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FuzzFailure {
    pub target: &'static str,
    pub seed: u64,
    pub index: u64,
    pub input: Vec<u8>,
}

fn mutate(rng: &mut ChaCha8Rng, seeds: &[Vec<u8>], max_len: usize) -> Vec<u8> {
    if seeds.is_empty() || rng.random_range(0..8) == 0 {
        let len = rng.random_range(0..=max_len);
        return (0..len).map(|_| rng.random::<u8>()).collect();
    }
    let mut input = seeds[rng.random_range(0..seeds.len())].clone();
    for _ in 0..rng.random_range(1..=4) {
        match rng.random_range(0..7) {
            0 if !input.is_empty() => {
                let i = rng.random_range(0..input.len());
                input[i] ^= 1 << rng.random_range(0..8);
            }
            1 if !input.is_empty() => {
                let i = rng.random_range(0..input.len());
                input[i] = rng.random();
            }
            2 if input.len() < max_len => {
                let i = rng.random_range(0..=input.len());
                // Bytes that matter to these formats more often than chance.
                const INTERESTING: &[u8] = b",\r\n=[]{}\"'-+.0123456789eEzZ\x00\xff";
                let byte = if rng.random() {
                    INTERESTING[rng.random_range(0..INTERESTING.len())]
                } else {
                    rng.random()
                };
                input.insert(i, byte);
            }
            3 if !input.is_empty() => {
                let i = rng.random_range(0..input.len());
                input.remove(i);
            }
            4 => {
                let keep = rng.random_range(0..=input.len());
                input.truncate(keep);
            }
            5 => {
                let other = &seeds[rng.random_range(0..seeds.len())];
                let from = rng.random_range(0..=other.len());
                let at = rng.random_range(0..=input.len());
                input.splice(at..at, other[from..].iter().copied());
                input.truncate(max_len);
            }
            _ => {
                // Repeat a slice: long numbers, long lines.
                if !input.is_empty() {
                    let a = rng.random_range(0..input.len());
                    let b = rng.random_range(a..input.len());
                    let chunk: Vec<u8> = input[a..=b].to_vec();
                    for _ in 0..rng.random_range(1..8) {
                        input.extend_from_slice(&chunk);
                    }
                    input.truncate(max_len);
                }
            }
        }
    }
    input
}

/// Runs `inputs` inputs through `target`; the first panic is returned.
pub fn fuzz(
    name: &'static str,
    target: Target,
    seeds: &[Vec<u8>],
    max_len: usize,
    inputs: u64,
    seed: u64,
) -> Result<FuzzStats, FuzzFailure> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut stats = FuzzStats::default();
    for index in 0..inputs {
        let input = mutate(&mut rng, seeds, max_len);
        match catch_unwind(AssertUnwindSafe(|| target(&input))) {
            Ok(true) => stats.accepted += 1,
            Ok(false) => stats.rejected += 1,
            Err(_) => {
                return Err(FuzzFailure {
                    target: name,
                    seed,
                    index,
                    input,
                });
            }
        }
        stats.inputs += 1;
    }
    Ok(stats)
}

/// The radio frame decoder, on exactly 16 bytes (shorter inputs are zero-padded).
pub fn radio_frame(input: &[u8]) -> bool {
    let mut bytes = [0u8; tracker_core::radio::RADIO_PAYLOAD_LEN];
    let n = input.len().min(bytes.len());
    bytes[..n].copy_from_slice(&input[..n]);
    tracker_core::radio::RadioFrame::decode(&bytes).is_ok()
}

/// A reply line from a robot, as the driver parses it.
pub fn protocol_reply(input: &[u8]) -> bool {
    khepera_protocol::Reply::parse(input).is_ok()
}

/// A command line, as the emulator's firmware parses it.
pub fn protocol_command(input: &[u8]) -> bool {
    khepera_protocol::Command::parse(input).is_ok()
}

/// A scenario or team file, loaded (every check runs), then robot 1's tracker built.
pub fn team_file(input: &[u8]) -> bool {
    let text = String::from_utf8_lossy(input);
    team_file::Team::from_toml(&text, "fuzz")
        .and_then(|team| team.index_of(1).map(|index| team.tracker(index)))
        .is_ok()
}

/// Valid inputs to mutate, per target.
pub fn radio_seeds() -> Vec<Vec<u8>> {
    use tracker_core::geometry::Pose;
    use tracker_core::radio::{FrameFlags, RadioFrame};
    (0..8u8)
        .filter_map(|k| {
            RadioFrame {
                sender: 1 + k % 15,
                sequence: k.wrapping_mul(37),
                time_ms: u16::from(k) * 8191,
                pose: Pose::new(f64::from(k) * 0.1 - 0.3, 0.2, f64::from(k)),
                bearing: (k % 3 != 0).then_some(0.05 * f64::from(k) - 0.2),
                flags: FrameFlags::default(),
            }
            .encode()
            .ok()
            .map(|b| b.to_vec())
        })
        .collect()
}

pub fn reply_seeds() -> Vec<Vec<u8>> {
    let image: Vec<String> = (0..64).map(|i| ((i * 37) % 256).to_string()).collect();
    let radio: Vec<String> = (0..16).map(|i| (i * 13).to_string()).collect();
    [
        "b,6,1\r\n".to_string(),
        "d\r\n".into(),
        "e,4,-5\r\n".into(),
        "h,123456,-2147483648\r\n".into(),
        "k,0,0,0,1,1,-3\r\n".into(),
        "n,0,10,20,1023,5,6,7,8\r\n".into(),
        format!("t,2,n,{}\r\n", image.join(",")),
        "t,2,o,31\r\n".into(),
        "t,2,l,1,44\r\n".into(),
        "t,4,f,3\r\n".into(),
        format!("t,4,r,2,16,{}\r\n", radio.join(",")),
        "Command not found\r\n".into(),
        "z,Protocol error\r\n".into(),
    ]
    .into_iter()
    .map(String::into_bytes)
    .collect()
}

pub fn command_seeds() -> Vec<Vec<u8>> {
    let radio: Vec<String> = (0..16).map(|i| (i * 13).to_string()).collect();
    [
        "B\n".to_string(),
        "D,4,-5\n".into(),
        "G,0,0\n".into(),
        "H\n".into(),
        "L,1,2\n".into(),
        "J,20,64,20,64\n".into(),
        "T,2,N\n".into(),
        "T,2,Q,40\n".into(),
        "T,2,U,5\n".into(),
        format!("T,4,S,2,16,{}\n", radio.join(",")),
        "T,4,R\n".into(),
        "T,7,hello\n".into(),
    ]
    .into_iter()
    .map(String::into_bytes)
    .collect()
}

pub fn scenario_seeds() -> Vec<Vec<u8>> {
    team_file::BUILT_IN
        .iter()
        .map(|(_, text)| text.as_bytes().to_vec())
        .collect()
}

pub fn hardware_seeds() -> Vec<Vec<u8>> {
    vec![include_bytes!("../../config/khepera-pair.toml").to_vec()]
}

/// Every target with its seeds and longest input.
pub fn targets() -> Vec<(&'static str, Target, Vec<Vec<u8>>, usize)> {
    vec![
        ("radio frame", radio_frame as Target, radio_seeds(), 24),
        (
            "protocol reply",
            protocol_reply as Target,
            reply_seeds(),
            1400,
        ),
        (
            "protocol command",
            protocol_command as Target,
            command_seeds(),
            1400,
        ),
        (
            "team file",
            team_file as Target,
            scenario_seeds()
                .into_iter()
                .chain(hardware_seeds())
                .collect(),
            6000,
        ),
    ]
}
