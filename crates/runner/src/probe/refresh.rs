//! How often the K213's image changes: full images (`T,2,N`) read back to back for a
//! bounded time, stamped on the link's clock, against the period the acquisition id
//! set means by [`khepera_protocol::camera::acquisition_period_ms`] (KiKS's table, one
//! source).
//!
//! Every read returns the latest acquisition, so two reads within one period are
//! equal, and two of different acquisitions differ by the sensor's noise even for a
//! still scene (the emulator draws pixel noise per acquisition). A read never changing
//! means a camera that does not refresh, or a scene without noise.

use hal_khepera::{KheperaError, KheperaRobot, Transport};
use khepera_protocol::{CameraCommand, CameraReply};
use tracker_core::robot::SCAN_PIXELS;
use tracker_core::time::{Span, Time};

use super::checks::{Check, Verdict};

/// The shortest the images are read for.
pub const MIN_WINDOW: Span = Span::from_millis(1500);

/// The images are read for at least this many of the expected periods (20 s for
/// id 7's 5 s), so that a period as set shows a few changes.
pub const WINDOW_PERIODS: i64 = 4;

/// The most images read, whatever the window (a fast link reads one every few ms).
pub const MAX_READS: usize = 200;

/// Reads that fail one after another before the measurement gives up.
const MAX_FAILED_IN_A_ROW: u32 = 3;

/// Within this fraction of the expected period, a measured one agrees.
const RELATIVE_TOLERANCE: f64 = 0.2;

/// When every read changed, periods up to this many read intervals are as likely.
const EVERY_READ_SLACK: f64 = 1.2;

/// One full image and when its command was written, on the link's clock.
#[derive(Debug, Clone)]
pub struct ImageRead {
    pub at: Time,
    pub pixels: [u8; SCAN_PIXELS],
}

/// How long the images are read for when `expected_ms` is the period set.
pub fn window(expected_ms: Option<u32>) -> Span {
    let expected = Span::from_millis(i64::from(expected_ms.unwrap_or(0)));
    expected.times(WINDOW_PERIODS).max(MIN_WINDOW)
}

/// Reads full images back to back until `window` has passed on the link's clock or
/// [`MAX_READS`] were read. A read that fails is left out (and logged); only a port
/// gone, a cancel, or [`MAX_FAILED_IN_A_ROW`] failures end the reading early.
pub fn read_images<T: Transport>(
    robot: &mut KheperaRobot<T>,
    window: Span,
) -> Result<Vec<ImageRead>, KheperaError> {
    let end = robot.link_clock() + window;
    let mut reads = Vec::new();
    let mut failed = 0;
    while reads.len() < MAX_READS && robot.link_clock() < end {
        let at = robot.link_clock();
        match robot.camera(CameraCommand::FullImage) {
            Ok(CameraReply::FullImage(pixels)) => {
                failed = 0;
                reads.push(ImageRead { at, pixels });
            }
            Ok(other) => {
                tracing::warn!(?other, "T,2,N answered with another image");
                failed += 1;
            }
            // The port gone, or Ctrl-C: the probe is over.
            Err(
                error @ (KheperaError::Cancelled
                | KheperaError::Disconnected
                | KheperaError::Superseded
                | KheperaError::Io(_)),
            ) => return Err(error),
            Err(error) => {
                tracing::warn!(%error, "a full image read failed");
                failed += 1;
            }
        }
        if failed >= MAX_FAILED_IN_A_ROW {
            break;
        }
    }
    Ok(reads)
}

/// Whether the image changed at the period `id` sets: `expected_ms` is what the code
/// takes it to be (None for an id the table does not have).
pub fn judge(reads: &[ImageRead], id: u8, expected_ms: Option<u32>) -> Check {
    let expected = match expected_ms {
        Some(ms) => format!("id {id} sets {ms} ms by KiKS's table"),
        None => format!("id {id} is not in KiKS's table"),
    };
    let check = |verdict, detail: String, advice: &str| Check {
        name: "image rate",
        verdict,
        detail,
        advice: advice.to_string(),
    };
    let (Some(first), Some(last)) = (reads.first(), reads.last()) else {
        return check(
            Verdict::Undecided,
            format!("no full image could be read ({expected})"),
            "see why T,2,N fails (the log) and probe again",
        );
    };
    if reads.len() < 3 {
        return check(
            Verdict::Undecided,
            format!("only {} full images read ({expected})", reads.len()),
            "probe again on a steadier line",
        );
    }
    let span = last.at - first.at;
    let read_ms = span.as_secs_f64() * 1e3 / (reads.len() - 1) as f64;
    let changes: Vec<Time> = reads
        .windows(2)
        .filter(|pair| pair[0].pixels != pair[1].pixels)
        .map(|pair| pair[1].at)
        .collect();
    let seen = format!(
        "{} changes in {} reads over {:.2} s, one read every {read_ms:.0} ms",
        changes.len(),
        reads.len(),
        span.as_secs_f64()
    );
    let no_refresh = "point the camera at something moving (or lit unevenly) and probe again; \
         if the image still never changes, the camera does not refresh: report it";
    match changes.len() {
        0 => {
            return check(
                Verdict::Failed,
                format!(
                    "the image did not change in {:.1} s: point the camera at something \
                     moving, or the period cannot be measured ({seen}; {expected})",
                    span.as_secs_f64()
                ),
                no_refresh,
            );
        }
        1 => {
            return check(
                Verdict::Failed,
                format!(
                    "the image changed once in {:.1} s: it refreshes less often than \
                     that, or only when the scene changes ({seen}; {expected})",
                    span.as_secs_f64()
                ),
                no_refresh,
            );
        }
        _ => {}
    }
    let Some(expected_ms) = expected_ms.map(f64::from) else {
        return check(
            Verdict::Undecided,
            format!("{seen} ({expected})"),
            "set link.acquisition_period_id to one of 0 to 7",
        );
    };
    let wrong_period = "set link.acquisition_period_id in the team file to an id whose period \
         fits the control period, and report the measured period (docs/protocol.md \
         has KiKS's table only)";
    if changes.len() == reads.len() - 1 {
        // Every read was of a new acquisition: reads slower than the refresh only give a
        // bound.
        let bound_ms = read_ms * EVERY_READ_SLACK;
        return if expected_ms <= bound_ms {
            check(
                Verdict::Undecided,
                format!(
                    "the image changed at every read, so it refreshes every {read_ms:.0} ms \
                     or faster; consistent, not measured ({seen}; {expected})"
                ),
                "probe at a higher baud rate (the mode switch and --baud) to measure the \
                 period: a full image read must take less than the period",
            )
        } else {
            check(
                Verdict::Failed,
                format!(
                    "the image changed at every read: it refreshes every {read_ms:.0} ms or \
                     faster, not every {expected_ms:.0} ms ({seen}; {expected})"
                ),
                wrong_period,
            )
        };
    }
    let &[first_change, .., last_change] = changes.as_slice() else {
        // Two changes or more by the match above.
        return check(Verdict::Undecided, seen, "probe again");
    };
    let measured_ms = (last_change - first_change).as_secs_f64() * 1e3 / (changes.len() - 1) as f64;
    // Each end of the span of changes is found up to one read late.
    let tolerance_ms =
        (RELATIVE_TOLERANCE * expected_ms).max(2.0 * read_ms / (changes.len() - 1) as f64);
    let detail = format!("changes every {measured_ms:.1} ms ({seen}; {expected})");
    if (measured_ms - expected_ms).abs() <= tolerance_ms {
        check(Verdict::Holds, detail, "")
    } else {
        check(Verdict::Failed, detail, wrong_period)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reads every `read_ms` for `count` reads of a camera that acquires every
    /// `period_ms` (a new image each time).
    fn reads(read_ms: i64, count: i64, period_ms: Option<i64>) -> Vec<ImageRead> {
        (0..count)
            .map(|k| {
                let at = Time::ZERO + Span::from_millis(k * read_ms);
                let acquisition = period_ms.map_or(0, |p| k * read_ms / p);
                let mut pixels = [40u8; SCAN_PIXELS];
                pixels[0] = (acquisition % 200) as u8;
                ImageRead { at, pixels }
            })
            .collect()
    }

    #[test]
    fn a_period_read_faster_than_it_refreshes_is_measured() {
        let check = judge(&reads(23, 65, Some(50)), 1, Some(50));
        assert_eq!(check.verdict, Verdict::Holds, "{}", check.line());
        assert!(
            check.detail.starts_with("changes every 50."),
            "{}",
            check.detail
        );
        let check = judge(&reads(23, 65, Some(100)), 1, Some(50));
        assert_eq!(check.verdict, Verdict::Failed, "{}", check.line());
        assert!(
            check.advice.contains("acquisition_period_id"),
            "{}",
            check.advice
        );
    }

    #[test]
    fn a_frozen_image_is_not_a_period() {
        let check = judge(&reads(23, 65, None), 1, Some(50));
        assert_eq!(check.verdict, Verdict::Failed);
        assert!(
            check
                .detail
                .starts_with("the image did not change in 1.5 s"),
            "{}",
            check.detail
        );
    }

    #[test]
    fn reads_slower_than_the_refresh_give_a_bound_only() {
        // 9600 baud: a full image takes 270 ms, a 50 ms period is not measurable.
        let check = judge(&reads(270, 6, Some(50)), 1, Some(50));
        assert_eq!(check.verdict, Verdict::Undecided, "{}", check.line());
        assert!(check.advice.contains("baud"), "{}", check.advice);
        // But a 1 s period would have left reads unchanged.
        let check = judge(&reads(270, 6, Some(50)), 6, Some(1000));
        assert_eq!(check.verdict, Verdict::Failed, "{}", check.line());
    }

    #[test]
    fn the_window_covers_a_few_periods() {
        assert_eq!(window(Some(50)), MIN_WINDOW);
        assert_eq!(window(Some(5000)), Span::from_secs(20));
        assert_eq!(window(None), MIN_WINDOW);
    }
}
