//! Fault injection on the serial link: what a noisy cable, a busy robot or a pulled
//! plug does to the replies, either at random (seeded) or scripted per reply number.

use std::time::Duration;

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

/// One fault, applied to one reply.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Fault {
    /// Flip the top bit of the reply letter and of up to [`GARBLE_EXTRA_BYTES`] more
    /// bytes; the CR LF stays, so the line still ends. A set top bit never occurs in
    /// the ASCII protocol, so the driver can see the damage.
    Garble,
    /// Send nothing (the command was still carried out).
    Drop,
    /// Wait this long before sending the reply.
    Stall(Duration),
    /// Send the first half of the reply only, without its CR LF.
    Partial,
    /// Send a stale line (the previous reply, or another that does not answer this
    /// command) before the real reply.
    Interleave,
    /// Answer `Command not found` instead, as if the command had been garbled on the
    /// way in (so it is not carried out).
    CommandNotFound,
    /// Close the port instead of replying.
    Close,
    /// Reset the robot instead of replying, as a brown-out or the reset button does:
    /// the command is lost, the wheels stop, the counters are zeroed, the settings
    /// return to their power-on values and the boot banner is printed.
    Reset,
}

/// Bytes flipped by a garble besides the reply letter.
pub const GARBLE_EXTRA_BYTES: usize = 2;

/// What `stall_ms` is unless set: long enough to outlast a driver's time-out.
pub const DEFAULT_STALL_MS: u64 = 1000;

/// Which faults a session injects. Everything is off by default.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultConfig {
    /// Chance that a reply is garbled ([`Fault::Garble`]).
    pub garble_probability: f64,
    /// Chance that a reply is dropped ([`Fault::Drop`]).
    pub drop_probability: f64,
    /// Chance that a reply is delayed by `stall_ms` ([`Fault::Stall`]).
    pub stall_probability: f64,
    pub stall_ms: u64,
    /// Chance that only the first half of a reply is sent ([`Fault::Partial`]).
    pub partial_probability: f64,
    /// Chance that a stale line comes before the reply ([`Fault::Interleave`]).
    pub interleave_probability: f64,
    /// Chance that the robot answers `Command not found` ([`Fault::CommandNotFound`]).
    pub not_found_probability: f64,
    /// Close the port instead of sending reply number N (counting from 0).
    pub close_after_replies: Option<u64>,
    /// Reset the robot instead of sending reply number N (counting from 0), once.
    pub reset_at_reply: Option<u64>,
    /// Random faults start with reply number N (counting from 0): a clean start,
    /// to tell how a run that is already tracking copes.
    pub random_from_reply: u64,
    /// Seeds the random faults; each session derives its own stream from it.
    pub seed: u64,
    /// Faults for given reply numbers (counting from 0), applied instead of any
    /// random fault.
    pub script: Vec<(u64, Fault)>,
}

impl Default for FaultConfig {
    fn default() -> Self {
        Self {
            garble_probability: 0.0,
            drop_probability: 0.0,
            stall_probability: 0.0,
            stall_ms: DEFAULT_STALL_MS,
            partial_probability: 0.0,
            interleave_probability: 0.0,
            not_found_probability: 0.0,
            close_after_replies: None,
            reset_at_reply: None,
            random_from_reply: 0,
            seed: 0,
            script: Vec::new(),
        }
    }
}

/// A fault configuration that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FaultConfigError {
    #[error("{name} = {value}: a probability must be in [0, 1]")]
    Probability { name: &'static str, value: f64 },
}

impl FaultConfig {
    /// A configuration with only `script` faults.
    pub fn scripted(script: Vec<(u64, Fault)>) -> Self {
        Self {
            script,
            ..Self::default()
        }
    }

    /// Checks that every probability is one.
    pub fn validate(&self) -> Result<(), FaultConfigError> {
        let probabilities = [
            ("garble_probability", self.garble_probability),
            ("drop_probability", self.drop_probability),
            ("stall_probability", self.stall_probability),
            ("partial_probability", self.partial_probability),
            ("interleave_probability", self.interleave_probability),
            ("not_found_probability", self.not_found_probability),
        ];
        for (name, value) in probabilities {
            if !(0.0..=1.0).contains(&value) {
                return Err(FaultConfigError::Probability { name, value });
            }
        }
        Ok(())
    }
}

/// SplitMix64 finaliser: spreads (seed, session) into independent generator seeds.
fn session_seed(seed: u64, session: u64) -> u64 {
    let mut z = seed ^ session.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Decides, reply by reply, which fault (if any) one session injects.
#[derive(Debug)]
pub struct FaultInjector {
    config: FaultConfig,
    rng: ChaCha8Rng,
}

impl FaultInjector {
    /// The injector of session number `session` (the robot index): each session has
    /// its own stream, so one robot's traffic never changes another's faults.
    pub fn new(config: FaultConfig, session: u64) -> Self {
        let rng = ChaCha8Rng::seed_from_u64(session_seed(config.seed, session));
        Self { config, rng }
    }

    pub fn config(&self) -> &FaultConfig {
        &self.config
    }

    /// The fault for reply number `reply`, or None.
    pub fn fault_for(&mut self, reply: u64) -> Option<Fault> {
        if self.config.close_after_replies.is_some_and(|n| reply >= n) {
            return Some(Fault::Close);
        }
        if self.config.reset_at_reply == Some(reply) {
            return Some(Fault::Reset);
        }
        // Always three draws, so switching one fault on does not reshuffle the others.
        let drop = self.rng.random::<f64>() < self.config.drop_probability;
        let stall = self.rng.random::<f64>() < self.config.stall_probability;
        let garble = self.rng.random::<f64>() < self.config.garble_probability;
        // The later kinds draw only when enabled, so existing seeds keep their faults.
        let mut maybe = |p: f64| p > 0.0 && self.rng.random::<f64>() < p;
        let partial = maybe(self.config.partial_probability);
        let interleave = maybe(self.config.interleave_probability);
        let not_found = maybe(self.config.not_found_probability);
        let scripted = self
            .config
            .script
            .iter()
            .find(|(n, _)| *n == reply)
            .map(|(_, fault)| fault.clone());
        if reply < self.config.random_from_reply {
            return scripted;
        }
        scripted.or(if drop {
            Some(Fault::Drop)
        } else if stall {
            Some(Fault::Stall(Duration::from_millis(self.config.stall_ms)))
        } else if garble {
            Some(Fault::Garble)
        } else if partial {
            Some(Fault::Partial)
        } else if interleave {
            Some(Fault::Interleave)
        } else if not_found {
            Some(Fault::CommandNotFound)
        } else {
            None
        })
    }

    /// Garbles a reply line in place as [`Fault::Garble`] says.
    pub fn garble(&mut self, line: &mut [u8]) {
        let terminator = line.iter().rev().take_while(|&&b| b == b'\r' || b == b'\n');
        let content = line.len() - terminator.count();
        if content == 0 {
            return;
        }
        line[0] ^= 0x80;
        for _ in 0..GARBLE_EXTRA_BYTES {
            let at = self.rng.random_range(0..content);
            // Flipping the letter twice would undo the damage.
            if at != 0 {
                line[at] ^= 0x80;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn off_by_default_and_probabilities_checked() {
        let mut injector = FaultInjector::new(FaultConfig::default(), 0);
        assert!((0..1000).all(|n| injector.fault_for(n).is_none()));
        let bad = FaultConfig {
            drop_probability: 1.5,
            ..FaultConfig::default()
        };
        assert!(bad.validate().is_err());
        assert!(FaultConfig::default().validate().is_ok());
    }

    #[test]
    fn script_and_close_after_apply_to_their_reply_numbers() {
        let config = FaultConfig {
            close_after_replies: Some(5),
            ..FaultConfig::scripted(vec![(2, Fault::Drop), (3, Fault::Partial)])
        };
        let mut injector = FaultInjector::new(config, 0);
        let faults: Vec<_> = (0..6).map(|n| injector.fault_for(n)).collect();
        assert_eq!(
            faults,
            [
                None,
                None,
                Some(Fault::Drop),
                Some(Fault::Partial),
                None,
                Some(Fault::Close)
            ]
        );
    }

    #[test]
    fn random_faults_are_seeded_per_session_at_the_configured_rate() {
        let config = FaultConfig {
            drop_probability: 0.2,
            seed: 7,
            ..FaultConfig::default()
        };
        let run = |session| {
            let mut injector = FaultInjector::new(config.clone(), session);
            (0..5000)
                .map(|n| injector.fault_for(n).is_some())
                .collect::<Vec<_>>()
        };
        let first = run(0);
        assert_eq!(first, run(0), "same seed, same faults");
        assert_ne!(first, run(1), "each session has its own stream");
        let rate = first.iter().filter(|&&f| f).count() as f64 / 5000.0;
        assert!((rate - 0.2).abs() < 0.03, "drop rate {rate}");
    }

    #[test]
    fn random_faults_can_start_late_and_keep_their_reply_numbers() {
        let config = FaultConfig {
            stall_probability: 0.3,
            seed: 3,
            ..FaultConfig::default()
        };
        let faults = |config: &FaultConfig| {
            let mut injector = FaultInjector::new(config.clone(), 0);
            (0..400)
                .map(|n| injector.fault_for(n).is_some())
                .collect::<Vec<_>>()
        };
        let from_start = faults(&config);
        let late = faults(&FaultConfig {
            random_from_reply: 100,
            ..config.clone()
        });
        assert!(late[..100].iter().all(|f| !f));
        // From reply 100 on, the same faults as a run faulty from the start.
        assert_eq!(late[100..], from_start[100..]);
        assert!(from_start[..100].iter().any(|&f| f));
    }

    #[test]
    fn truncation_interleaving_and_not_found_come_at_their_rates() {
        for (config, wanted) in [
            (
                FaultConfig {
                    partial_probability: 0.3,
                    ..FaultConfig::default()
                },
                Fault::Partial,
            ),
            (
                FaultConfig {
                    interleave_probability: 0.3,
                    ..FaultConfig::default()
                },
                Fault::Interleave,
            ),
            (
                FaultConfig {
                    not_found_probability: 0.3,
                    ..FaultConfig::default()
                },
                Fault::CommandNotFound,
            ),
        ] {
            let mut injector = FaultInjector::new(config, 0);
            let faults: Vec<Option<Fault>> = (0..5000).map(|n| injector.fault_for(n)).collect();
            let hits = faults
                .iter()
                .filter(|f| f.as_ref() == Some(&wanted))
                .count();
            let others = faults.iter().filter(|f| f.is_some()).count() - hits;
            let rate = hits as f64 / 5000.0;
            assert!((rate - 0.3).abs() < 0.03, "{wanted:?} rate {rate}");
            assert_eq!(others, 0, "{wanted:?}: other faults appeared");
        }
        let bad = FaultConfig {
            not_found_probability: 1.5,
            ..FaultConfig::default()
        };
        assert!(bad.validate().is_err());
    }

    #[test]
    fn garble_keeps_the_terminator_and_breaks_the_letter() {
        let mut injector = FaultInjector::new(FaultConfig::default(), 0);
        let mut line = b"h,120,-4\r\n".to_vec();
        injector.garble(&mut line);
        assert_eq!(line.len(), 10);
        assert_eq!(line[0], b'h' ^ 0x80);
        assert!(line.ends_with(b"\r\n"));
    }
}
