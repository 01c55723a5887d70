//! Sealed frames (format 2): the same 16 bytes, a keyed MAC in place of the CRC, so
//! that only robots holding the team's key can send a frame its teammates accept.
//!
//! | bytes | field      | encoding                                                     |
//! |-------|------------|--------------------------------------------------------------|
//! | 0     | version    | `SEALED_FRAME_VERSION << 4 \| sender`, sender id in 1..=15   |
//! | 1     | sequence   | bits 0-6: sequence (wraps at 128); bit 7: target lost        |
//! | 2-11  | time, pose, bearing | as in format 1 ([`super`])                          |
//! | 12-15 | MAC        | the low 32 bits of SipHash-2-4, little-endian (below)        |
//!
//! The MAC is SipHash-2-4 under the team's 128-bit key of
//! `"khepera-tracker/frame/2" || len(team) || team || full_ms || bytes 0-11`, where
//! `full_ms` is the sender's whole time in milliseconds (i64, little-endian), not only
//! the 16 bits sent: the receiver rebuilds it from its own clock, so a frame replayed
//! one wrap of the stamp later (65.536 s), or any multiple, does not verify. The team's
//! name is in it so that two teams given one key still cannot hear each other.
//!
//! A MAC that verifies makes the CRC redundant (a random error passes one time in
//! 2^32). 32 bits is the tag length of SRTP's `HMAC_SHA1_32` and IEEE 802.15.4's
//! MIC-32 for links of this kind: a forger must try about 2^31 frames per success,
//! and each failure is counted where the team can see it.
//!
//! The flags shrink to the one defined (target lost) and the sequence to 7 bits; the
//! replay check keys on the sequence and the time stamp together.

use std::hash::Hasher as _;

use siphasher::sip::SipHasher24;

use super::{
    DecodeError, EncodeError, FrameFlags, RADIO_PAYLOAD_LEN, RadioFrame, read_common, write_common,
};
use crate::time::Time;

/// The version nibble of a sealed frame.
pub const SEALED_FRAME_VERSION: u8 = 2;
/// The bytes the MAC covers (the rest of the frame is the MAC).
const MAC_START: usize = RADIO_PAYLOAD_LEN - 4;
const DOMAIN: &[u8] = b"khepera-tracker/frame/2";
const LOST_BIT: u8 = 0x80;
const SEQUENCE_BITS: u8 = 0x7F;

/// A team's shared secret: 128 bits. Its `Debug` does not show it.
#[derive(Clone, PartialEq, Eq)]
pub struct TeamKey([u8; 16]);

impl std::fmt::Debug for TeamKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("TeamKey(<secret>)")
    }
}

/// Why a team key was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    #[error(
        "a team key is 32 hexadecimal digits (128 bits), {0} were given (make one with `tracker-app team-key`)"
    )]
    Length(usize),
    #[error("a team key is hexadecimal: {0:?} is not a hexadecimal digit")]
    NotHex(char),
    #[error("the team key is all zeros: make a random one with `tracker-app team-key`")]
    AllZero,
}

impl TeamKey {
    pub fn from_bytes(bytes: [u8; 16]) -> Self {
        Self(bytes)
    }

    /// Reads 32 hexadecimal digits; white space around them (a key file's newline)
    /// is ignored. An all-zero key is refused: it is a placeholder, not a secret.
    pub fn from_hex(text: &str) -> Result<Self, KeyError> {
        let digits = text.trim();
        let count = digits.chars().count();
        if count != 32 {
            return Err(KeyError::Length(count));
        }
        let mut bytes = [0u8; 16];
        let mut nibbles = digits
            .chars()
            .map(|c| c.to_digit(16).map(|d| d as u8).ok_or(KeyError::NotHex(c)));
        for byte in &mut bytes {
            // 32 characters, checked above: both nibbles are there.
            let high = nibbles.next().unwrap_or(Err(KeyError::Length(count)))?;
            let low = nibbles.next().unwrap_or(Err(KeyError::Length(count)))?;
            *byte = high << 4 | low;
        }
        if bytes == [0; 16] {
            return Err(KeyError::AllZero);
        }
        Ok(Self(bytes))
    }

    /// The key as 32 lower-case hexadecimal digits (for a key file).
    pub fn to_hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }

    fn mac(&self, team: &str, full_ms: i64, covered: &[u8]) -> [u8; 4] {
        let mut hasher = SipHasher24::new_with_key(&self.0);
        hasher.write(DOMAIN);
        // Team names are checked to be short; a longer one is cut, still keyed.
        let team = &team.as_bytes()[..team.len().min(255)];
        hasher.write(&[team.len() as u8]);
        hasher.write(team);
        hasher.write(&full_ms.to_le_bytes());
        hasher.write(covered);
        let tag = hasher.finish().to_le_bytes();
        [tag[0], tag[1], tag[2], tag[3]]
    }
}

/// How a team's frames are written and checked: unsealed (format 1, a CRC, anyone
/// can send them) or sealed with the team's key (format 2).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum FrameAuth {
    #[default]
    Unauthenticated,
    Keyed {
        key: TeamKey,
        team: String,
    },
}

impl FrameAuth {
    pub fn is_keyed(&self) -> bool {
        matches!(self, FrameAuth::Keyed { .. })
    }

    /// The 16 bytes of `frame` sent at `time` (its `time_ms` is the stamp of `time`).
    pub fn seal(
        &self,
        frame: &RadioFrame,
        time: Time,
    ) -> Result<[u8; RADIO_PAYLOAD_LEN], EncodeError> {
        let full_ms = whole_millis(time);
        let frame = RadioFrame {
            time_ms: full_ms.rem_euclid(1 << 16) as u16,
            ..*frame
        };
        let FrameAuth::Keyed { key, team } = self else {
            return frame.encode();
        };
        if !(1..=15).contains(&frame.sender) {
            return Err(EncodeError::SenderOutOfRange(frame.sender));
        }
        let mut out = [0u8; RADIO_PAYLOAD_LEN];
        out[0] = SEALED_FRAME_VERSION << 4 | frame.sender;
        let lost = if frame.flags.contains(FrameFlags::TARGET_LOST) {
            LOST_BIT
        } else {
            0
        };
        out[1] = frame.sequence & SEQUENCE_BITS | lost;
        write_common(&frame, &mut out)?;
        let tag = key.mac(team, full_ms, &out[..MAC_START]);
        out[MAC_START..].copy_from_slice(&tag);
        Ok(out)
    }

    /// The frame in `bytes`, received at `now` on this robot's clock (which rebuilds
    /// the sender's full time for the MAC), or why it is refused. Never panics.
    pub fn open(
        &self,
        bytes: &[u8; RADIO_PAYLOAD_LEN],
        now: Time,
    ) -> Result<RadioFrame, DecodeError> {
        let version = bytes[0] >> 4;
        let FrameAuth::Keyed { key, team } = self else {
            return match version {
                SEALED_FRAME_VERSION => Err(DecodeError::NeedsKey),
                _ => RadioFrame::decode(bytes),
            };
        };
        let stamp = u16::from_le_bytes([bytes[2], bytes[3]]);
        let full_ms = super::unwrap_time_ms(stamp, now)
            .as_micros()
            .div_euclid(1000);
        let expected = key.mac(team, full_ms, &bytes[..MAC_START]);
        // Constant time, out of habit: the radio leaks no timing, a network might.
        let differs = expected
            .iter()
            .zip(&bytes[MAC_START..])
            .fold(0u8, |acc, (a, b)| acc | (a ^ b));
        if differs != 0 {
            return Err(match (version, RadioFrame::decode(bytes)) {
                (super::FRAME_VERSION, Ok(_)) => DecodeError::Unsealed,
                _ => DecodeError::BadMac,
            });
        }
        if version != SEALED_FRAME_VERSION {
            // Only a holder of the key could make this: a newer format.
            return Err(DecodeError::UnsupportedVersion(version));
        }
        let sender = bytes[0] & 0x0F;
        if sender == 0 {
            return Err(DecodeError::InvalidSender(sender));
        }
        let (time_ms, pose, bearing) = read_common(bytes)?;
        let mut flags = FrameFlags::default();
        if bytes[1] & LOST_BIT != 0 {
            flags.insert(FrameFlags::TARGET_LOST);
        }
        Ok(RadioFrame {
            sender,
            sequence: bytes[1] & SEQUENCE_BITS,
            time_ms,
            pose,
            bearing,
            flags,
        })
    }
}

/// A time to the nearest whole millisecond, as the stamp rounds it.
fn whole_millis(time: Time) -> i64 {
    time.as_micros().saturating_add(500).div_euclid(1000)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose;

    fn key(byte: u8) -> TeamKey {
        TeamKey::from_bytes([byte; 16])
    }

    fn keyed(byte: u8, team: &str) -> FrameAuth {
        FrameAuth::Keyed {
            key: key(byte),
            team: team.into(),
        }
    }

    fn frame() -> RadioFrame {
        RadioFrame {
            sender: 3,
            sequence: 201,
            time_ms: 0,
            pose: Pose::new(0.25, -0.5, 1.0),
            bearing: Some(0.1),
            flags: FrameFlags::TARGET_LOST,
        }
    }

    fn at(ms: i64) -> Time {
        Time::from_millis(ms)
    }

    #[test]
    fn siphash_is_the_reference_function() {
        // The reference paper's test vector: key 00..0f, message 00..0e.
        let key: [u8; 16] = std::array::from_fn(|i| i as u8);
        let message: Vec<u8> = (0..15).collect();
        let mut hasher = SipHasher24::new_with_key(&key);
        hasher.write(&message);
        assert_eq!(hasher.finish(), 0xa129_ca61_49be_45e5);
    }

    #[test]
    fn a_sealed_frame_opens_with_the_key_at_the_same_time() {
        let auth = keyed(7, "pair");
        let sent = at(100_123);
        let bytes = auth.seal(&frame(), sent).expect("valid");
        assert_eq!(bytes[0], 0x23);
        // Sequence 201 keeps its low 7 bits (73), the lost flag is bit 7.
        assert_eq!(bytes[1], 73 | 0x80);
        assert_eq!(
            u16::from_le_bytes([bytes[2], bytes[3]]),
            (100_123 % 65_536) as u16
        );
        let back = auth.open(&bytes, at(100_400)).expect("opens");
        assert_eq!(back.sender, 3);
        assert_eq!(back.sequence, 73);
        assert_eq!(back.time_ms, (100_123 % 65_536) as u16);
        assert!(back.flags.contains(FrameFlags::TARGET_LOST));
        assert!((back.pose.x() - 0.25).abs() < 1e-4);
        assert!((back.bearing.expect("seen") - 0.1).abs() < 1e-4);
    }

    #[test]
    fn a_frame_without_the_lost_flag_opens_without_it() {
        let auth = keyed(7, "pair");
        assert!(auth.is_keyed());
        assert!(!FrameAuth::Unauthenticated.is_keyed());
        let seen = RadioFrame {
            flags: FrameFlags::default(),
            sequence: 5,
            ..frame()
        };
        let bytes = auth.seal(&seen, at(1_000)).expect("valid");
        assert_eq!(bytes[1], 5);
        let back = auth.open(&bytes, at(1_010)).expect("opens");
        assert!(!back.flags.contains(FrameFlags::TARGET_LOST));
        assert_eq!(back.sequence, 5);
    }

    #[test]
    fn every_bit_flip_is_refused() {
        let auth = keyed(7, "pair");
        let bytes = auth.seal(&frame(), at(5_000)).expect("valid");
        for bit in 0..128 {
            let mut bad = bytes;
            bad[bit / 8] ^= 1 << (bit % 8);
            assert!(auth.open(&bad, at(5_010)).is_err(), "bit {bit} accepted");
        }
    }

    #[test]
    fn a_tag_wrong_in_two_bytes_is_refused_even_when_the_errors_cancel_out() {
        let auth = keyed(7, "pair");
        let mut bytes = auth.seal(&frame(), at(5_000)).expect("valid");
        // The same bit wrong in two bytes of the tag: their XORs cancel.
        bytes[12] ^= 0x10;
        bytes[13] ^= 0x10;
        assert_eq!(auth.open(&bytes, at(5_010)), Err(DecodeError::BadMac));
    }

    #[test]
    fn a_wrong_key_or_another_team_does_not_verify() {
        let bytes = keyed(7, "pair").seal(&frame(), at(5_000)).expect("valid");
        assert_eq!(
            keyed(8, "pair").open(&bytes, at(5_010)),
            Err(DecodeError::BadMac)
        );
        assert_eq!(
            keyed(7, "pair2").open(&bytes, at(5_010)),
            Err(DecodeError::BadMac)
        );
    }

    #[test]
    fn a_replay_one_or_more_stamp_wraps_later_does_not_verify() {
        let auth = keyed(7, "pair");
        let bytes = auth.seal(&frame(), at(5_000)).expect("valid");
        assert!(auth.open(&bytes, at(5_900)).is_ok());
        for wraps in 1..=3 {
            let later = at(5_000 + wraps * 65_536 + 20);
            assert_eq!(
                auth.open(&bytes, later),
                Err(DecodeError::BadMac),
                "{wraps} wraps"
            );
        }
    }

    #[test]
    fn unsealed_and_sealed_frames_say_which_side_lacks_the_key() {
        let unsealed = frame().encode().expect("valid");
        assert_eq!(
            keyed(7, "pair").open(&unsealed, at(0)),
            Err(DecodeError::Unsealed)
        );
        let sealed = keyed(7, "pair").seal(&frame(), at(0)).expect("valid");
        assert_eq!(
            FrameAuth::Unauthenticated.open(&sealed, at(0)),
            Err(DecodeError::NeedsKey)
        );
        // Without a key, format 1 is today's.
        let plain = FrameAuth::Unauthenticated
            .seal(&frame(), at(0x1234))
            .expect("valid");
        assert_eq!(
            plain,
            RadioFrame {
                time_ms: 0x1234,
                ..frame()
            }
            .encode()
            .expect("valid")
        );
        assert_eq!(
            FrameAuth::Unauthenticated.open(&plain, at(0x1234)),
            RadioFrame::decode(&plain)
        );
    }

    #[test]
    fn keys_are_32_hex_digits_and_not_zero() {
        let hex = "00112233445566778899aabbccddeeff";
        let key = TeamKey::from_hex(&format!("  {hex}\n")).expect("valid");
        assert_eq!(key.to_hex(), hex);
        assert_eq!(TeamKey::from_hex("abc"), Err(KeyError::Length(3)));
        assert_eq!(
            TeamKey::from_hex("00112233445566778899aabbccddeefg"),
            Err(KeyError::NotHex('g'))
        );
        assert_eq!(TeamKey::from_hex(&"0".repeat(32)), Err(KeyError::AllZero));
        assert_eq!(format!("{key:?}"), "TeamKey(<secret>)");
    }

    proptest::proptest! {
        #[test]
        fn opening_arbitrary_bytes_never_panics_and_never_verifies(
            bytes in proptest::prelude::any::<[u8; RADIO_PAYLOAD_LEN]>(),
            now_ms in -10_000_000i64..10_000_000,
        ) {
            // Forging a 32-bit tag at random: one in 2^32; a proptest run never gets one.
            let opened = keyed(7, "pair").open(&bytes, at(now_ms));
            proptest::prop_assert!(opened.is_err());
        }
    }

    #[test]
    fn a_sealed_sender_must_be_a_robot_id() {
        let auth = keyed(7, "pair");
        for sender in [0, 16] {
            let bad = RadioFrame { sender, ..frame() };
            assert_eq!(
                auth.seal(&bad, at(0)),
                Err(EncodeError::SenderOutOfRange(sender))
            );
        }
    }
}
