//! Radio frame codec: what a robot broadcasts to its teammates in the radio's 16 bytes.
//!
//! | bytes | field      | encoding                                                     |
//! |-------|------------|--------------------------------------------------------------|
//! | 0     | version    | `FRAME_VERSION << 4 \| sender`, sender id in 1..=15          |
//! | 1     | sequence   | u8, wraps                                                    |
//! | 2-3   | time_ms    | u16 LE, sender clock in ms, wraps every 65.536 s             |
//! | 4-5   | x          | i16 LE, units of 0.1 mm (about ±3.27 m)                      |
//! | 6-7   | y          | i16 LE, units of 0.1 mm                                      |
//! | 8-9   | heading    | i16 LE, units of 2 pi / 65536; +pi wraps to `i16::MIN`       |
//! | 10-11 | bearing    | i16 LE, units of 2 pi / 65536; `i16::MIN` = no bearing       |
//! | 12-13 | flags      | u16 LE, see [`FrameFlags`]                                   |
//! | 14-15 | CRC        | u16 BE, CRC-16/CCITT-FALSE of bytes 0-13                     |
//!
//! A CRC still lets random garbage through one time in 65536, so decoding also checks
//! that the contents are plausible (version, sender, flags, bearing in the camera view).
//!
//! This is format 1, unsealed: anyone who knows it can send a frame. With a team key
//! the frames are format 2, sealed with a MAC ([`FrameAuth`], module `sealed`).
//!
//! The CRC is stored big-endian, the order its register shifts out: stored that way it
//! alone catches every burst of up to 16 bits sent most significant bit first (stored
//! little-endian it would miss a dozen bursts that straddle byte 13 and the CRC).

use std::f64::consts::PI;

use crc::{CRC_16_IBM_3740, Crc};
use thiserror::Error;

use crate::geometry::{Pose, wrap_angle};
use crate::time::Time;

mod sealed;
pub use sealed::{FrameAuth, KeyError, SEALED_FRAME_VERSION, TeamKey};

pub const RADIO_PAYLOAD_LEN: usize = 16;
pub const FRAME_VERSION: u8 = 1;

/// CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor.
const CRC16: Crc<u16> = Crc::<u16>::new(&CRC_16_IBM_3740);
/// Bytes covered by the CRC.
const CRC_START: usize = RADIO_PAYLOAD_LEN - 2;
/// Position units per metre (0.1 mm steps).
const POSITION_STEPS_PER_M: f64 = 10_000.0;
/// One angle step in radians.
const ANGLE_STEP: f64 = 2.0 * PI / 65536.0;
/// pi/2 in angle steps: bearings must stay strictly inside it.
const BEARING_LIMIT_STEPS: u16 = 16384;
/// Bearing value meaning "target not seen".
const NO_BEARING: i16 = i16::MIN;
/// The wrap period of `time_ms`, in ms.
const TIME_PERIOD_MS: i64 = 1 << 16;

/// Flags carried in bytes 12-13.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FrameFlags(u16);

impl FrameFlags {
    /// The sender has lost the target (not just missed it in one image).
    pub const TARGET_LOST: FrameFlags = FrameFlags(1 << 0);
    /// Every defined bit; a frame with any other bit set comes from a newer or broken sender.
    pub const KNOWN: FrameFlags = FrameFlags(Self::TARGET_LOST.0);

    pub fn contains(self, other: FrameFlags) -> bool {
        self.0 & other.0 == other.0
    }

    pub fn insert(&mut self, other: FrameFlags) {
        self.0 |= other.0;
    }

    pub fn bits(self) -> u16 {
        self.0
    }

    /// The flags for `bits`, or `None` if a bit outside [`FrameFlags::KNOWN`] is set.
    pub fn from_bits(bits: u16) -> Option<FrameFlags> {
        (bits & !Self::KNOWN.0 == 0).then_some(FrameFlags(bits))
    }
}

/// What a robot tells its teammates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadioFrame {
    /// Robot id, 1..=15.
    pub sender: u8,
    /// Incremented per frame, wraps.
    pub sequence: u8,
    /// Sender clock in ms, wraps; see [`unwrap_time_ms`].
    pub time_ms: u16,
    /// Sender's odometry pose in the shared frame.
    pub pose: Pose,
    /// Relative bearing alpha of the target in rad, `None` if not seen.
    pub bearing: Option<f64>,
    pub flags: FrameFlags,
}

#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum EncodeError {
    #[error("sender id {0} is outside 1..=15")]
    SenderOutOfRange(u8),
    #[error("{axis} = {value_m} m is not a finite position within -3.2768..=3.2767 m")]
    PositionOutOfRange { axis: char, value_m: f64 },
    #[error("heading is not finite")]
    NonFiniteHeading,
    #[error("bearing {0} rad is not finite or not strictly within ±pi/2")]
    BearingOutOfRange(f64),
}

#[derive(Debug, Clone, Copy, PartialEq, Error, serde::Serialize, serde::Deserialize)]
pub enum DecodeError {
    #[error("bad checksum: computed {computed:#06x}, received {received:#06x}")]
    BadChecksum { computed: u16, received: u16 },
    #[error("frame version {0} is not supported (expected {FRAME_VERSION})")]
    UnsupportedVersion(u8),
    #[error("sender id {0} is not a robot id")]
    InvalidSender(u8),
    #[error("flags {0:#06x} have bits outside the known ones")]
    UnknownFlags(u16),
    #[error("bearing {0} rad is not within ±pi/2, outside any camera view")]
    ImplausibleBearing(f64),
    #[error(
        "the MAC does not verify: not sealed with this team's key at this time (forged, another team's, corrupted, or replayed)"
    )]
    BadMac,
    #[error(
        "unsealed frame (format 1, no MAC) but this team has a key: the sender has no key, or is not of this team"
    )]
    Unsealed,
    #[error(
        "sealed frame (format 2) but this robot has no team key: give it the team's key (radio.key_file)"
    )]
    NeedsKey,
}

impl RadioFrame {
    /// The 16 radio bytes, or which field cannot be represented.
    pub fn encode(&self) -> Result<[u8; RADIO_PAYLOAD_LEN], EncodeError> {
        if !(1..=15).contains(&self.sender) {
            return Err(EncodeError::SenderOutOfRange(self.sender));
        }
        let mut out = [0u8; RADIO_PAYLOAD_LEN];
        out[0] = FRAME_VERSION << 4 | self.sender;
        out[1] = self.sequence;
        write_common(self, &mut out)?;
        out[12..14].copy_from_slice(&self.flags.bits().to_le_bytes());
        let crc = CRC16.checksum(&out[..CRC_START]);
        out[CRC_START..].copy_from_slice(&crc.to_be_bytes());
        Ok(out)
    }

    /// The frame in `bytes`, or why they are corrupt or implausible. Never panics.
    pub fn decode(bytes: &[u8; RADIO_PAYLOAD_LEN]) -> Result<RadioFrame, DecodeError> {
        // The CRC first: nothing else in a corrupted frame means anything.
        let computed = CRC16.checksum(&bytes[..CRC_START]);
        let received = u16::from_be_bytes([bytes[CRC_START], bytes[CRC_START + 1]]);
        if computed != received {
            return Err(DecodeError::BadChecksum { computed, received });
        }

        let version = bytes[0] >> 4;
        if version != FRAME_VERSION {
            return Err(DecodeError::UnsupportedVersion(version));
        }
        let sender = bytes[0] & 0x0F;
        if sender == 0 {
            return Err(DecodeError::InvalidSender(sender));
        }
        let flag_bits = u16_at(bytes, 12);
        let flags = FrameFlags::from_bits(flag_bits).ok_or(DecodeError::UnknownFlags(flag_bits))?;
        let (time_ms, pose, bearing) = read_common(bytes)?;
        Ok(RadioFrame {
            sender,
            sequence: bytes[1],
            time_ms,
            pose,
            bearing,
            flags,
        })
    }
}

/// Bytes 2-11, the same in both formats: time stamp, pose and bearing.
fn write_common(frame: &RadioFrame, out: &mut [u8; RADIO_PAYLOAD_LEN]) -> Result<(), EncodeError> {
    let x = encode_position('x', frame.pose.position.x)?;
    let y = encode_position('y', frame.pose.position.y)?;
    let heading = encode_heading(frame.pose.heading)?;
    let bearing = match frame.bearing {
        Some(alpha) => encode_bearing(alpha)?,
        None => NO_BEARING,
    };
    out[2..4].copy_from_slice(&frame.time_ms.to_le_bytes());
    out[4..6].copy_from_slice(&x.to_le_bytes());
    out[6..8].copy_from_slice(&y.to_le_bytes());
    out[8..10].copy_from_slice(&heading.to_le_bytes());
    out[10..12].copy_from_slice(&bearing.to_le_bytes());
    Ok(())
}

/// Reads what [`write_common`] wrote, the bearing checked to lie in a camera's view.
fn read_common(bytes: &[u8; RADIO_PAYLOAD_LEN]) -> Result<(u16, Pose, Option<f64>), DecodeError> {
    let bearing = match i16_at(bytes, 10) {
        NO_BEARING => None,
        steps if steps.unsigned_abs() >= BEARING_LIMIT_STEPS => {
            return Err(DecodeError::ImplausibleBearing(
                f64::from(steps) * ANGLE_STEP,
            ));
        }
        steps => Some(f64::from(steps) * ANGLE_STEP),
    };
    let pose = Pose::new(
        f64::from(i16_at(bytes, 4)) / POSITION_STEPS_PER_M,
        f64::from(i16_at(bytes, 6)) / POSITION_STEPS_PER_M,
        // Pose::new wraps, so i16::MIN (-pi) comes back as +pi.
        f64::from(i16_at(bytes, 8)) * ANGLE_STEP,
    );
    Ok((u16_at(bytes, 2), pose, bearing))
}

/// The time of a wrapped u16 millisecond stamp: the whole millisecond congruent to
/// `wrapped` (mod 65.536 s) nearest to `reference`. Exactly half a period away, the
/// later one is returned.
pub fn unwrap_time_ms(wrapped: u16, reference: Time) -> Time {
    let reference_ms = reference.as_micros().div_euclid(1000);
    let below = reference_ms - (reference_ms - i64::from(wrapped)).rem_euclid(TIME_PERIOD_MS);
    let candidate = if reference.as_micros() - below * 1000 >= TIME_PERIOD_MS * 1000 / 2 {
        below + TIME_PERIOD_MS
    } else {
        below
    };
    Time::from_millis(candidate)
}

/// The sequence number and the 16-bit stamp of a frame of either format, as a
/// receiver would read them, whether or not it verifies (for tools that log what was
/// sent: the simulator's attacker).
pub fn peek_sequence_and_stamp(bytes: &[u8; RADIO_PAYLOAD_LEN]) -> (u8, u16) {
    let sequence = match bytes[0] >> 4 {
        SEALED_FRAME_VERSION => bytes[1] & 0x7F,
        _ => bytes[1],
    };
    (sequence, u16_at(bytes, 2))
}

/// The u16 millisecond stamp of a time (to the nearest millisecond, wrapping).
pub fn wrap_time_ms(time: Time) -> u16 {
    let ms = time.as_micros().saturating_add(500).div_euclid(1000);
    ms.rem_euclid(TIME_PERIOD_MS) as u16
}

fn encode_position(axis: char, value_m: f64) -> Result<i16, EncodeError> {
    let steps = (value_m * POSITION_STEPS_PER_M).round();
    // Written so that NaN fails too.
    if steps >= f64::from(i16::MIN) && steps <= f64::from(i16::MAX) {
        Ok(steps as i16)
    } else {
        Err(EncodeError::PositionOutOfRange { axis, value_m })
    }
}

fn encode_heading(heading: f64) -> Result<i16, EncodeError> {
    if !heading.is_finite() {
        return Err(EncodeError::NonFiniteHeading);
    }
    // In (-pi, pi] the steps are -32768..=32768; only +pi overflows, and wraps to -pi.
    let steps = (wrap_angle(heading) / ANGLE_STEP).round() as i32;
    Ok(i16::try_from(steps).unwrap_or(i16::MIN))
}

fn encode_bearing(alpha: f64) -> Result<i16, EncodeError> {
    let steps = (alpha / ANGLE_STEP).round();
    // Checking the rounded value also rejects the half step below pi/2 that would round
    // onto it, which decode would refuse.
    if alpha.is_finite() && steps.abs() < f64::from(BEARING_LIMIT_STEPS) {
        Ok(steps as i16)
    } else {
        Err(EncodeError::BearingOutOfRange(alpha))
    }
}

fn u16_at(bytes: &[u8; RADIO_PAYLOAD_LEN], at: usize) -> u16 {
    u16::from_le_bytes([bytes[at], bytes[at + 1]])
}

fn i16_at(bytes: &[u8; RADIO_PAYLOAD_LEN], at: usize) -> i16 {
    i16::from_le_bytes([bytes[at], bytes[at + 1]])
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use proptest::prelude::*;
    use std::f64::consts::FRAC_PI_2;

    /// Half a quantisation step, plus room for float rounding.
    const POSITION_TOL_M: f64 = 0.05e-3 + 1e-12;
    const ANGLE_TOL: f64 = PI / 65536.0 + 1e-12;

    fn frame(sender: u8, pose: Pose, bearing: Option<f64>, flags: FrameFlags) -> RadioFrame {
        RadioFrame {
            sender,
            sequence: 200,
            time_ms: 0x1234,
            pose,
            bearing,
            flags,
        }
    }

    fn hand_worked_frame() -> RadioFrame {
        frame(
            3,
            Pose::new(1.23456, -0.5, PI),
            Some(10f64.to_radians()),
            FrameFlags::TARGET_LOST,
        )
    }

    /// A few frames unlike each other, for the exhaustive corruption tests.
    fn sample_frames() -> Vec<RadioFrame> {
        vec![
            hand_worked_frame(),
            frame(
                15,
                Pose::new(-3.2768, 3.2767, -0.3),
                None,
                FrameFlags::default(),
            ),
            frame(
                1,
                Pose::new(0.0, 0.0, 0.0),
                Some(-0.2),
                FrameFlags::default(),
            ),
        ]
    }

    fn encoded(f: &RadioFrame) -> [u8; RADIO_PAYLOAD_LEN] {
        f.encode().expect("test frames are valid")
    }

    /// Recomputes the CRC so that a deliberately edited frame reaches the later checks.
    fn with_crc(mut bytes: [u8; RADIO_PAYLOAD_LEN]) -> [u8; RADIO_PAYLOAD_LEN] {
        let crc = CRC16.checksum(&bytes[..CRC_START]);
        bytes[CRC_START..].copy_from_slice(&crc.to_be_bytes());
        bytes
    }

    /// XORs a burst into the frame seen as 128 bits, transmitted MSB first within each
    /// byte or, with `lsb_first`, LSB first as a UART sends them. `pattern << offset`
    /// counts offsets from the last transmitted bit.
    fn with_burst(
        bytes: &[u8; RADIO_PAYLOAD_LEN],
        pattern: u128,
        offset: u32,
        lsb_first: bool,
    ) -> [u8; RADIO_PAYLOAD_LEN] {
        let order = |b: [u8; RADIO_PAYLOAD_LEN]| {
            if lsb_first {
                b.map(u8::reverse_bits)
            } else {
                b
            }
        };
        let bits = u128::from_be_bytes(order(*bytes)) ^ (pattern << offset);
        order(bits.to_be_bytes())
    }

    #[test]
    fn crc_is_ccitt_false() {
        // The catalogue check value of CRC-16/CCITT-FALSE.
        assert_eq!(CRC16.checksum(b"123456789"), 0x29B1);
    }

    #[test]
    fn hand_worked_frame_encodes_to_expected_bytes() {
        // byte 0:     1 << 4 | 3 = 0x13
        // byte 1:     200 = 0xC8
        // bytes 2-3:  0x1234 -> 34 12
        // bytes 4-5:  x = 1.23456 m = 12345.6 steps -> 12346 = 0x303A -> 3A 30
        // bytes 6-7:  y = -0.5 m = -5000 steps = 65536 - 5000 = 60536 = 0xEC78 -> 78 EC
        // bytes 8-9:  heading pi = 32768 steps, wraps to i16::MIN = 0x8000 -> 00 80
        // bytes 10-11: bearing 10 deg = 65536 * 10 / 360 = 1820.44 -> 1820 = 0x071C -> 1C 07
        // bytes 12-13: TARGET_LOST = 0x0001 -> 01 00
        // bytes 14-15: CRC of bytes 0-13 = 0x4E5C (from an independent bitwise CRC,
        //              checked against the catalogue value) -> 4E 5C, big-endian
        let expected = [
            0x13, 0xC8, 0x34, 0x12, 0x3A, 0x30, 0x78, 0xEC, 0x00, 0x80, 0x1C, 0x07, 0x01, 0x00,
            0x4E, 0x5C,
        ];
        assert_eq!(encoded(&hand_worked_frame()), expected);

        let back = RadioFrame::decode(&expected).expect("valid frame");
        assert_eq!(back.sender, 3);
        assert_eq!(back.sequence, 200);
        assert_eq!(back.time_ms, 0x1234);
        assert_abs_diff_eq!(back.pose.x(), 1.2346, epsilon = 1e-12);
        assert_abs_diff_eq!(back.pose.y(), -0.5, epsilon = 1e-12);
        assert_eq!(back.pose.heading, PI);
        assert_abs_diff_eq!(
            back.bearing.expect("seen"),
            1820.0 * ANGLE_STEP,
            epsilon = 1e-15
        );
        assert!(back.flags.contains(FrameFlags::TARGET_LOST));
    }

    #[test]
    fn flags_accept_only_known_bits() {
        let mut flags = FrameFlags::default();
        assert!(!flags.contains(FrameFlags::TARGET_LOST));
        flags.insert(FrameFlags::TARGET_LOST);
        assert!(flags.contains(FrameFlags::TARGET_LOST));
        assert_eq!(FrameFlags::from_bits(flags.bits()), Some(flags));
        assert_eq!(FrameFlags::from_bits(0b10), None);
        assert_eq!(FrameFlags::from_bits(0x8001), None);
    }

    #[test]
    fn every_single_byte_corruption_is_rejected() {
        for f in sample_frames() {
            let good = encoded(&f);
            for position in 0..RADIO_PAYLOAD_LEN {
                for xor in 1..=255u8 {
                    let mut bad = good;
                    bad[position] ^= xor;
                    assert!(
                        RadioFrame::decode(&bad).is_err(),
                        "byte {position} ^ {xor:#04x} accepted"
                    );
                }
            }
        }
    }

    #[test]
    fn every_burst_of_up_to_16_bits_is_rejected() {
        // Bit order on the air is not pinned down, so both are tried.
        let mut tried = 0u64;
        for f in &sample_frames()[..2] {
            let good = encoded(f);
            for lsb_first in [false, true] {
                for len in 1..=16u32 {
                    let ends = 1u128 | 1 << (len - 1);
                    for middle in 0..1u128 << len.saturating_sub(2) {
                        let pattern = ends | middle << 1;
                        for offset in 0..=128 - len {
                            let bad = with_burst(&good, pattern, offset, lsb_first);
                            assert!(
                                RadioFrame::decode(&bad).is_err(),
                                "burst {pattern:#x} << {offset} (lsb first: {lsb_first}) accepted"
                            );
                            if !lsb_first {
                                // In the CRC's own bit order the CRC alone catches it.
                                assert!(
                                    matches!(
                                        RadioFrame::decode(&bad),
                                        Err(DecodeError::BadChecksum { .. })
                                    ),
                                    "burst {pattern:#x} << {offset} passed the CRC"
                                );
                            }
                            tried += 1;
                        }
                    }
                }
            }
        }
        // Per frame and bit order: sum over L of max(1, 2^(L-2)) * (129 - L) bursts.
        assert_eq!(tried, 4 * 3_735_551);
    }

    #[test]
    fn encode_rejects_each_invalid_field() {
        let ok = hand_worked_frame();
        let with_pose = |x, y, heading| RadioFrame {
            pose: Pose {
                position: crate::geometry::Point2::new(x, y),
                heading,
            },
            ..ok
        };
        let with_bearing = |alpha| RadioFrame {
            bearing: Some(alpha),
            ..ok
        };

        for sender in [0, 16, 255] {
            let f = RadioFrame { sender, ..ok };
            assert_eq!(f.encode(), Err(EncodeError::SenderOutOfRange(sender)));
        }
        for value_m in [3.2768, -3.27685, 10.0, f64::INFINITY] {
            assert_eq!(
                with_pose(value_m, 0.0, 0.0).encode(),
                Err(EncodeError::PositionOutOfRange { axis: 'x', value_m })
            );
            assert_eq!(
                with_pose(0.0, value_m, 0.0).encode(),
                Err(EncodeError::PositionOutOfRange { axis: 'y', value_m })
            );
        }
        assert!(matches!(
            with_pose(f64::NAN, 0.0, 0.0).encode(),
            Err(EncodeError::PositionOutOfRange { axis: 'x', value_m }) if value_m.is_nan()
        ));
        assert!(with_pose(3.2767, -3.2768, 0.0).encode().is_ok());

        for heading in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert_eq!(
                with_pose(0.0, 0.0, heading).encode(),
                Err(EncodeError::NonFiniteHeading)
            );
        }

        let just_below_half_pi = FRAC_PI_2 - 0.25 * ANGLE_STEP;
        for alpha in [FRAC_PI_2, -FRAC_PI_2, just_below_half_pi, PI, f64::INFINITY] {
            assert_eq!(
                with_bearing(alpha).encode(),
                Err(EncodeError::BearingOutOfRange(alpha))
            );
        }
        assert!(matches!(
            with_bearing(f64::NAN).encode(),
            Err(EncodeError::BearingOutOfRange(alpha)) if alpha.is_nan()
        ));
        let largest = 16383.0 * ANGLE_STEP;
        assert!(with_bearing(largest).encode().is_ok());
        assert!(with_bearing(-largest).encode().is_ok());
    }

    #[test]
    fn decode_rejects_bad_checksum_with_both_values() {
        let good = encoded(&hand_worked_frame());
        let mut bad = good;
        bad[15] ^= 0xFF;
        assert_eq!(
            RadioFrame::decode(&bad),
            Err(DecodeError::BadChecksum {
                computed: 0x4E5C,
                received: 0x4EA3
            })
        );
    }

    #[test]
    fn decode_rejects_implausible_contents_behind_a_valid_crc() {
        let good = encoded(&hand_worked_frame());
        let edited = |at: usize, value: &[u8]| {
            let mut bytes = good;
            bytes[at..at + value.len()].copy_from_slice(value);
            RadioFrame::decode(&with_crc(bytes))
        };

        for version in [0u8, 2, 15] {
            assert_eq!(
                edited(0, &[version << 4 | 3]),
                Err(DecodeError::UnsupportedVersion(version))
            );
        }
        assert_eq!(
            edited(0, &[FRAME_VERSION << 4]),
            Err(DecodeError::InvalidSender(0))
        );
        for bits in [0x0002u16, 0x8000, 0xFFFF] {
            assert_eq!(
                edited(12, &bits.to_le_bytes()),
                Err(DecodeError::UnknownFlags(bits))
            );
        }
        for steps in [16384i16, -16384, i16::MAX, i16::MIN + 1] {
            assert_eq!(
                edited(10, &steps.to_le_bytes()),
                Err(DecodeError::ImplausibleBearing(
                    f64::from(steps) * ANGLE_STEP
                ))
            );
        }
        assert_eq!(
            edited(10, &i16::MIN.to_le_bytes()).map(|f| f.bearing),
            Ok(None)
        );
    }

    #[test]
    fn unwrap_time_ms_near_wrap_boundaries() {
        let ms = Time::from_millis;
        assert_eq!(unwrap_time_ms(10, ms(65_500)), ms(65_546));
        assert_eq!(unwrap_time_ms(65530, ms(10)), ms(-6));
        assert_eq!(unwrap_time_ms(65530, ms(65_540)), ms(65_530));
        assert_eq!(unwrap_time_ms(0, ms(131_000)), ms(131_072));
        assert_eq!(unwrap_time_ms(1000, ms(-64_000)), ms(-64_536));
        // Exactly half a period from both candidates: the later one.
        assert_eq!(unwrap_time_ms(0, ms(32_768)), ms(65_536));
        assert_eq!(unwrap_time_ms(0, Time::from_micros(32_767_999)), ms(0));
        assert_eq!(wrap_time_ms(ms(65_546)), 10);
        assert_eq!(wrap_time_ms(ms(-6)), 65530);
        assert_eq!(wrap_time_ms(Time::from_micros(65_536_400)), 0);
        assert_eq!(wrap_time_ms(Time::from_micros(400)), 0);
        assert_eq!(wrap_time_ms(Time::from_micros(500)), 1);
        assert_eq!(wrap_time_ms(Time::from_micros(-500)), 0);
    }

    fn valid_frame() -> impl Strategy<Value = RadioFrame> {
        let position = -3.2768f64..=3.2767;
        let bearing = prop::option::of(-16383.0 * ANGLE_STEP..=16383.0 * ANGLE_STEP);
        (
            1u8..=15,
            any::<u8>(),
            any::<u16>(),
            (position.clone(), position, -PI..=PI),
            bearing,
            any::<bool>(),
        )
            .prop_map(|(sender, sequence, time_ms, (x, y, h), bearing, lost)| {
                let mut flags = FrameFlags::default();
                if lost {
                    flags.insert(FrameFlags::TARGET_LOST);
                }
                RadioFrame {
                    sender,
                    sequence,
                    time_ms,
                    pose: Pose::new(x, y, h),
                    bearing,
                    flags,
                }
            })
    }

    proptest! {
        #[test]
        fn round_trip_is_exact_up_to_quantisation(f in valid_frame()) {
            let bytes = f.encode().expect("strategy makes valid frames");
            let back = RadioFrame::decode(&bytes).expect("own frames decode");
            prop_assert_eq!(back.sender, f.sender);
            prop_assert_eq!(back.sequence, f.sequence);
            prop_assert_eq!(back.time_ms, f.time_ms);
            prop_assert_eq!(back.flags, f.flags);
            prop_assert!((back.pose.x() - f.pose.x()).abs() <= POSITION_TOL_M);
            prop_assert!((back.pose.y() - f.pose.y()).abs() <= POSITION_TOL_M);
            prop_assert!(wrap_angle(back.pose.heading - f.pose.heading).abs() <= ANGLE_TOL);
            match (back.bearing, f.bearing) {
                (None, None) => {}
                (Some(b), Some(a)) => prop_assert!((b - a).abs() <= ANGLE_TOL),
                other => prop_assert!(false, "bearing changed: {:?}", other),
            }
            // A decoded frame is already quantised, so it re-encodes to the same bytes.
            prop_assert_eq!(back.encode(), Ok(bytes));
        }

        #[test]
        fn random_bursts_are_rejected(
            f in valid_frame(),
            len in 1u32..=16,
            middle in any::<u16>(),
            offset_seed in any::<u32>(),
            lsb_first in any::<bool>(),
        ) {
            let ends = 1u128 | 1 << (len - 1);
            let middle_mask = (1u128 << len.saturating_sub(2)) - 1;
            let pattern = ends | (u128::from(middle) & middle_mask) << 1;
            let offset = offset_seed % (129 - len);
            let bad = with_burst(&f.encode().expect("valid"), pattern, offset, lsb_first);
            prop_assert!(RadioFrame::decode(&bad).is_err());
        }

        #[test]
        fn decode_never_panics_on_arbitrary_bytes(bytes in any::<[u8; RADIO_PAYLOAD_LEN]>()) {
            let _ = RadioFrame::decode(&bytes);
        }

        #[test]
        fn checksummed_garbage_is_rejected_or_reencodes_exactly(
            bytes in any::<[u8; RADIO_PAYLOAD_LEN]>(),
        ) {
            // Garbage that passes the CRC must still be a well-formed frame.
            let bytes = with_crc(bytes);
            if let Ok(f) = RadioFrame::decode(&bytes) {
                prop_assert_eq!(f.encode(), Ok(bytes));
            }
        }

        #[test]
        fn wrap_then_unwrap_returns_the_time(
            time_us in -100_000_000_000i64..100_000_000_000,
            offset_us in -30_000_000i64..=30_000_000,
        ) {
            let time = Time::from_micros(time_us);
            let reference = Time::from_micros(time_us + offset_us);
            let back = unwrap_time_ms(wrap_time_ms(time), reference);
            // Off only by the rounding to whole ms.
            prop_assert!((back - time).abs().as_micros() <= 500, "{:?} -> {:?}", time, back);
        }
    }
}
