//! Whether the K213's short replies lay the image out as the code assumes: the 4-bit
//! image `M` (which nibble of a byte is the first pixel) and the brightest pixel `O`
//! (whether its index counts from 0 or 1), each judged against a full image `N` read
//! just before it.
//!
//! The rounds are read with the longest acquisition period set ([`STILL_PERIOD_ID`]),
//! so that a round's reads are mostly of one acquisition and compare exactly; where
//! they are not, the judges allow the sensor's noise. An image that cannot tell the two
//! readings apart (an even one, a wide flat peak) is said to be undecided rather than
//! passed.

use hal_khepera::{KheperaError, KheperaRobot, Transport};
use khepera_protocol::camera::{EXTREME_PIXEL_INDEX_BASE, FOUR_BIT_SCALE, FOUR_BIT_SHIFT};
use khepera_protocol::{CameraCommand, CameraReply};
use tracker_core::robot::SCAN_PIXELS;

use super::checks::{Check, Verdict};

/// Rounds of `N`, `M`, `O` read: more rounds outweigh the noise between two reads.
pub const ROUNDS: usize = 4;

/// The acquisition period id set while the rounds are read: 5 s by KiKS's table, so
/// that even at 9600 baud (under half a second a round) most rounds see one image.
pub const STILL_PERIOD_ID: u8 = 7;

/// The 4-bit steps a nibble swap must change, over all rounds, to be seen: an even
/// image reads the same in either order.
const MIN_SWAP_EVIDENCE: f64 = 4.0;

/// Above this many 4-bit steps per pixel, `M` matches `N` in neither order.
const MAX_MEAN_STEPS: f64 = 1.5;

/// A full image whose brightest pixel stands fewer grey levels above its darkest has
/// no brightest pixel to speak of (noise only).
const MIN_CONTRAST: u8 = 32;

/// An index base fits when the pixel it names is, on average over the rounds, at most
/// this fraction of the contrast below the brightest (the noise between two reads)...
const BASE_FIT: f64 = 0.15;

/// ... and the other base's pixel at least this much further below.
const BASE_MARGIN: f64 = 0.2;

/// One round's reads: the full image, then `M`'s packed bytes and `O`'s index as sent
/// (None when the read failed).
#[derive(Debug, Clone)]
pub struct Round {
    pub full: [u8; SCAN_PIXELS],
    pub packed: Option<[u8; 32]>,
    pub brightest_wire: Option<i32>,
}

/// Reads [`ROUNDS`] rounds under [`STILL_PERIOD_ID`], then sets `restore_id` again. A
/// failed `M` or `O` is left out of its judge (logged); a failed `N` skips the round;
/// a port gone or a cancel ends the probe.
pub fn read_rounds<T: Transport>(
    robot: &mut KheperaRobot<T>,
    restore_id: u8,
) -> Result<Vec<Round>, KheperaError> {
    // A period that cannot be set only makes the rounds noisier.
    fatal(robot.camera(CameraCommand::AcquisitionPeriod {
        id: STILL_PERIOD_ID,
    }))?;
    let rounds = read_rounds_as_set(robot)?;
    fatal(robot.camera(CameraCommand::AcquisitionPeriod { id: restore_id }))?;
    Ok(rounds)
}

fn read_rounds_as_set<T: Transport>(
    robot: &mut KheperaRobot<T>,
) -> Result<Vec<Round>, KheperaError> {
    let mut rounds = Vec::new();
    for _ in 0..ROUNDS {
        let full = match fatal(robot.camera(CameraCommand::FullImage))? {
            Some(CameraReply::FullImage(full)) => full,
            _ => continue,
        };
        let packed = match fatal(robot.camera(CameraCommand::Image4Bit))? {
            Some(CameraReply::Image4Bit(packed)) => Some(packed),
            _ => None,
        };
        let brightest_wire = match robot.camera(CameraCommand::BrightestPixel) {
            Ok(CameraReply::BrightestPixel(index)) => {
                Some(i32::from(index) + i32::from(EXTREME_PIXEL_INDEX_BASE))
            }
            // An index past the assumed range does not parse; the line still says it.
            Err(KheperaError::Garbled { ref line, .. }) => wire_index(line),
            other => fatal(other)?.and(None),
        };
        rounds.push(Round {
            full,
            packed,
            brightest_wire,
        });
    }
    Ok(rounds)
}

/// A read's reply, None (logged) for a failure that leaves the link usable.
fn fatal(reply: Result<CameraReply, KheperaError>) -> Result<Option<CameraReply>, KheperaError> {
    match reply {
        Ok(reply) => Ok(Some(reply)),
        Err(
            error @ (KheperaError::Cancelled
            | KheperaError::Disconnected
            | KheperaError::Superseded
            | KheperaError::Io(_)),
        ) => Err(error),
        Err(error) => {
            tracing::warn!(%error, "a camera read failed");
            Ok(None)
        }
    }
}

/// The index an `o` line sends, whatever range it is in: `t,2,o,64` gives 64.
fn wire_index(line: &str) -> Option<i32> {
    line.trim().strip_prefix("t,2,o,")?.trim().parse().ok()
}

/// The 4-bit steps by which `decoded` (grey levels as the driver unpacks them) differs
/// from `full` quantised the same way, summed over the pixels.
fn steps_from(full: &[u8; SCAN_PIXELS], decoded: &[u8; SCAN_PIXELS]) -> f64 {
    full.iter()
        .zip(decoded)
        .map(|(&n, &m)| (f64::from(n >> FOUR_BIT_SHIFT) - f64::from(m / FOUR_BIT_SCALE)).abs())
        .sum()
}

/// A full image as a 4-bit one unpacks: each level cut to its high nibble.
fn quantised(full: &[u8; SCAN_PIXELS]) -> [u8; SCAN_PIXELS] {
    full.map(|n| (n >> FOUR_BIT_SHIFT) * FOUR_BIT_SCALE)
}

/// The other nibble order: each pair of pixels swapped.
fn swapped(scan: &[u8; SCAN_PIXELS]) -> [u8; SCAN_PIXELS] {
    let mut out = *scan;
    for pair in out.chunks_exact_mut(2) {
        pair.swap(0, 1);
    }
    out
}

/// Whether `M` agrees with `N` with the first pixel in the high nibble, as
/// [`khepera_protocol::camera::unpack_4bit`] assumes, rather than the low one.
pub fn judge_nibbles(rounds: &[Round]) -> Check {
    let (mut assumed, mut other, mut evidence, mut pairs) = (0.0, 0.0, 0.0, 0usize);
    for round in rounds {
        let Some(packed) = round.packed else { continue };
        let decoded = khepera_protocol::camera::unpack_4bit(&packed);
        assumed += steps_from(&round.full, &decoded);
        other += steps_from(&round.full, &swapped(&decoded));
        // What a swap changes in N itself: nothing where neighbours are equal.
        evidence += steps_from(&round.full, &swapped(&quantised(&round.full)));
        pairs += 1;
    }
    let check = |verdict, detail: String, advice: &str| Check {
        name: "four-bit",
        verdict,
        detail,
        advice: advice.to_string(),
    };
    if pairs == 0 {
        return check(
            Verdict::Undecided,
            "no M image could be read beside an N".into(),
            "see why T,2,M fails (the log); use camera_read = \"full\" until it answers",
        );
    }
    let per_pixel = |steps: f64| steps / (pairs * SCAN_PIXELS) as f64;
    let measured = format!(
        "M is {:.2} 4-bit steps per pixel from N high nibble first (assumed), {:.2} low \
         nibble first ({pairs} pairs)",
        per_pixel(assumed),
        per_pixel(other)
    );
    let report = "use camera_read = \"full\" (not \"four_bit\") on this robot and report \
         the nibble order (khepera_protocol::camera::unpack_4bit assumes high first)";
    if evidence < MIN_SWAP_EVIDENCE {
        return check(
            Verdict::Undecided,
            format!("the image is too even to tell the orders apart; {measured}"),
            "probe again with the target (or an edge) in view",
        );
    }
    if per_pixel(assumed.min(other)) > MAX_MEAN_STEPS {
        return check(
            Verdict::Failed,
            format!("M agrees with N in neither order; {measured}"),
            report,
        );
    }
    if other - assumed >= evidence / 2.0 {
        check(Verdict::Holds, measured, "")
    } else if assumed - other >= evidence / 2.0 {
        check(
            Verdict::Failed,
            format!("the first pixel is in the LOW nibble; {measured}"),
            report,
        )
    } else {
        check(
            Verdict::Undecided,
            format!("neither order fits clearly; {measured}"),
            "probe again with the target in view and still",
        )
    }
}

/// How far below `full`'s brightest level pixel `index` is, as a fraction of the
/// image's contrast (1 for an index outside the image).
fn shortfall(full: &[u8; SCAN_PIXELS], index: i32) -> f64 {
    let (max, min) = (full.iter().max(), full.iter().min());
    let (Some(&max), Some(&min)) = (max, min) else {
        return 1.0;
    };
    let contrast = f64::from(max - min).max(1.0);
    usize::try_from(index)
        .ok()
        .and_then(|i| full.get(i))
        .map_or(1.0, |&level| f64::from(max - level) / contrast)
}

/// Whether `O`'s index names `N`'s brightest pixel counting from 0, as
/// [`EXTREME_PIXEL_INDEX_BASE`] assumes, or from 1 (as KiKS's numbering would).
pub fn judge_index_base(rounds: &[Round]) -> Check {
    let assumed_base = i32::from(EXTREME_PIXEL_INDEX_BASE);
    let other_base = 1 - assumed_base.min(1);
    let (mut assumed, mut other, mut counted, mut flat) = (0.0, 0.0, 0usize, 0usize);
    // Rounds where the base's pixel is exactly N's brightest level: one acquisition.
    let (mut assumed_hits, mut other_hits) = (0usize, 0usize);
    for round in rounds {
        let Some(wire) = round.brightest_wire else {
            continue;
        };
        let (Some(&max), Some(&min)) = (round.full.iter().max(), round.full.iter().min()) else {
            continue;
        };
        if max - min < MIN_CONTRAST {
            flat += 1;
            continue;
        }
        let (a, o) = (
            shortfall(&round.full, wire - assumed_base),
            shortfall(&round.full, wire - other_base),
        );
        assumed_hits += usize::from(a == 0.0);
        other_hits += usize::from(o == 0.0);
        assumed += a;
        other += o;
        counted += 1;
    }
    let check = |verdict, detail: String, advice: &str| Check {
        name: "index base",
        verdict,
        detail,
        advice: advice.to_string(),
    };
    if counted == 0 {
        let why = if flat > 0 {
            format!("no clear brightest pixel in {flat} images (contrast under {MIN_CONTRAST})")
        } else {
            "no O index could be read beside an N".into()
        };
        return check(
            Verdict::Undecided,
            why,
            "probe again with the target (or a bright stripe) in view",
        );
    }
    let (assumed, other) = (assumed / counted as f64, other / counted as f64);
    let measured = format!(
        "O's pixel is N's brightest in {assumed_hits} of {counted} pairs counting from \
         {assumed_base} (assumed), {other_hits} counting from {other_base}; below it by \
         {assumed:.2} and {other:.2} of the contrast"
    );
    // Most rounds of one acquisition: a hit is exact, and only one base hits.
    let half = counted.div_ceil(2);
    let report = format!(
        "do not use camera_read = \"brightest\" on this robot (its bearing would be a pixel \
         off) and report the index base (khepera_protocol::camera::EXTREME_PIXEL_INDEX_BASE \
         = {assumed_base})"
    );
    let fits_assumed = (assumed_hits >= half && assumed_hits > other_hits)
        || (assumed <= BASE_FIT && other - assumed >= BASE_MARGIN);
    let fits_other = (other_hits >= half && other_hits > assumed_hits)
        || (other <= BASE_FIT && assumed - other >= BASE_MARGIN);
    if fits_assumed && !fits_other {
        check(Verdict::Holds, measured, "")
    } else if fits_other && !fits_assumed {
        check(
            Verdict::Failed,
            format!("O counts from {other_base}; {measured}"),
            &report,
        )
    } else if assumed.min(other) > BASE_FIT {
        check(
            Verdict::Failed,
            format!("O names N's brightest pixel in neither base; {measured}"),
            &report,
        )
    } else {
        check(
            Verdict::Undecided,
            format!("the brightest part of the image is wider than a pixel; {measured}"),
            "probe again with a narrow bright stripe in view",
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dark image with a bright, uneven stripe at pixels 30 to 33.
    fn stripe() -> [u8; SCAN_PIXELS] {
        let mut full = [40u8; SCAN_PIXELS];
        full[30..34].copy_from_slice(&[120, 230, 180, 90]);
        full
    }

    fn round(packed: [u8; 32], wire: i32) -> Round {
        Round {
            full: stripe(),
            packed: Some(packed),
            brightest_wire: Some(wire),
        }
    }

    fn low_first(full: &[u8; SCAN_PIXELS]) -> [u8; 32] {
        khepera_protocol::camera::pack_4bit(&swapped(full))
    }

    #[test]
    fn nibble_order_is_told_from_an_uneven_image() {
        let right = round(khepera_protocol::camera::pack_4bit(&stripe()), 31);
        assert_eq!(judge_nibbles(&[right]).verdict, Verdict::Holds);
        let check = judge_nibbles(&[round(low_first(&stripe()), 31)]);
        assert_eq!(check.verdict, Verdict::Failed, "{}", check.line());
        assert!(check.detail.contains("LOW nibble"), "{}", check.detail);
        let even = Round {
            full: [100; SCAN_PIXELS],
            packed: Some([0x66; 32]),
            brightest_wire: Some(0),
        };
        assert_eq!(judge_nibbles(&[even]).verdict, Verdict::Undecided);
    }

    #[test]
    fn index_base_is_told_from_a_narrow_peak() {
        assert_eq!(
            judge_index_base(&[round([0; 32], 31)]).verdict,
            Verdict::Holds
        );
        let check = judge_index_base(&[round([0; 32], 32)]);
        assert_eq!(check.verdict, Verdict::Failed, "{}", check.line());
        assert!(
            check.detail.starts_with("O counts from 1"),
            "{}",
            check.detail
        );
        let check = judge_index_base(&[round([0; 32], 5)]);
        assert_eq!(check.verdict, Verdict::Failed, "{}", check.line());
        assert!(check.detail.contains("neither base"), "{}", check.detail);
    }

    #[test]
    fn an_index_past_the_range_is_read_from_its_line() {
        assert_eq!(wire_index("t,2,o,64"), Some(64));
        assert_eq!(wire_index("t,2,p,64"), None);
    }
}
