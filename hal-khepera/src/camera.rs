//! How the driver reads the K213, and how each reply becomes a 64-pixel scan for the
//! core's bearing extractor.

use khepera_protocol::CameraReply;
use tracker_core::robot::{SCAN_PIXELS, Scan};

/// The read modes are the protocol's (`khepera_protocol::camera::CameraRead`).
pub use khepera_protocol::camera::CameraRead;

/// Grey level of the synthetic blob drawn for a brightest-pixel read.
const BRIGHTEST_LEVEL: u8 = 255;

/// The pixels of the `R` window read around the brightest pixel.
pub const BRIGHTEST_WINDOW: usize = 16;

/// Where the `R` window around pixel `brightest` starts: centred on it, kept inside
/// the 64 pixels.
pub fn window_start(brightest: u8) -> u8 {
    let last_start = (SCAN_PIXELS - BRIGHTEST_WINDOW) as u8;
    brightest
        .saturating_sub((BRIGHTEST_WINDOW / 2) as u8 - 1)
        .min(last_start)
}

/// The scan a window read stands for: its 16 pixels where they are, every other pixel
/// at the window's darkest level (the background beside the blob), so that the
/// extractor's contrast test and centroid work on it as on a full image.
pub fn scan_from_window(start: u8, values: &[u8; BRIGHTEST_WINDOW]) -> Scan {
    let background = values.iter().copied().min().unwrap_or(0);
    let mut pixels = [background; SCAN_PIXELS];
    let start = usize::from(start).min(SCAN_PIXELS - BRIGHTEST_WINDOW);
    pixels[start..start + BRIGHTEST_WINDOW].copy_from_slice(values);
    Scan(pixels)
}

/// The 64-pixel scan a camera reply stands for, or None if the reply is of another kind.
pub fn scan_from_reply(reply: &CameraReply) -> Option<Scan> {
    match reply {
        CameraReply::FullImage(pixels) => Some(Scan(*pixels)),
        CameraReply::Image4Bit(packed) => Some(Scan(khepera_protocol::camera::unpack_4bit(packed))),
        CameraReply::Subsampled2(values) => Some(expand(values)),
        CameraReply::Subsampled4(values) => Some(expand(values)),
        CameraReply::BrightestPixel(index) => {
            let mut pixels = [0u8; SCAN_PIXELS];
            // One lit pixel: the extractor's centroid lands on its centre.
            pixels[usize::from(*index).min(SCAN_PIXELS - 1)] = BRIGHTEST_LEVEL;
            Some(Scan(pixels))
        }
        _ => None,
    }
}

/// Spreads sub-sampled values back over 64 pixels by linear interpolation between the
/// centres of the pixels they were taken from (the protocol crate's assumed layout),
/// so the blob's centroid stays where it was.
fn expand<const N: usize>(values: &[u8; N]) -> Scan {
    let factor = SCAN_PIXELS / N;
    let source_centre = |k: usize| {
        let pixels = khepera_protocol::camera::SUBSAMPLE_LAYOUT.source_pixels(factor, k);
        (pixels.start + pixels.end) as f64 / 2.0
    };
    let mut pixels = [0u8; SCAN_PIXELS];
    for (i, pixel) in pixels.iter_mut().enumerate() {
        let centre = i as f64 + 0.5;
        // The two samples around this pixel's centre (clamped at the ends).
        let mut k = 0;
        while k + 1 < N && source_centre(k + 1) <= centre {
            k += 1;
        }
        let (c0, c1) = (source_centre(k), source_centre((k + 1).min(N - 1)));
        let (v0, v1) = (f64::from(values[k]), f64::from(values[(k + 1).min(N - 1)]));
        let w = if c1 > c0 {
            ((centre - c0) / (c1 - c0)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        *pixel = (v0 + w * (v1 - v0)).round().clamp(0.0, 255.0) as u8;
    }
    Scan(pixels)
}

#[cfg(test)]
mod tests {
    use super::*;
    use tracker_core::bearing::BearingExtractor;

    #[test]
    fn brightest_pixel_becomes_a_bearing_at_its_centre() {
        let scan = scan_from_reply(&CameraReply::BrightestPixel(20)).expect("a scan");
        let bearing = BearingExtractor::default().extract(&scan).expect("seen");
        assert!((bearing.centre_px - 20.5).abs() < 1e-9);
    }

    #[test]
    fn subsampled_blob_keeps_its_centre_within_a_pixel() {
        // A blob centred at 30.5 (pixels 28..=32 lit), sampled every 2nd pixel.
        let mut full = [60u8; SCAN_PIXELS];
        for p in &mut full[28..=32] {
            *p = 200;
        }
        let sampled = khepera_protocol::camera::subsample2(&full);
        let scan = scan_from_reply(&CameraReply::Subsampled2(sampled)).expect("a scan");
        let bearing = BearingExtractor::default().extract(&scan).expect("seen");
        assert!(
            (bearing.centre_px - 30.5).abs() < 1.0,
            "{}",
            bearing.centre_px
        );
    }

    #[test]
    fn a_window_with_the_blob_gives_its_bearing_and_a_flat_one_is_a_loss() {
        // A blob at pixels 40..=43 in a background of 60.
        let mut full = [60u8; SCAN_PIXELS];
        for p in &mut full[40..=43] {
            *p = 200;
        }
        let start = window_start(41);
        assert_eq!(start, 34);
        let mut values = [0u8; BRIGHTEST_WINDOW];
        values.copy_from_slice(&full[34..50]);
        let extractor = BearingExtractor::default();
        let seen = extractor
            .extract(&scan_from_window(start, &values))
            .expect("seen");
        let whole = extractor.extract(&Scan(full)).expect("seen");
        assert!((seen.centre_px - whole.centre_px).abs() < 1e-9);
        // The target hidden: the brightest pixel is wherever the noise put it, and
        // its window is flat.
        let flat = [61u8; BRIGHTEST_WINDOW];
        assert!(extractor.extract(&scan_from_window(20, &flat)).is_err());
    }

    #[test]
    fn the_window_stays_inside_the_image() {
        assert_eq!(window_start(0), 0);
        assert_eq!(window_start(7), 0);
        assert_eq!(window_start(8), 1);
        assert_eq!(window_start(63), 48);
    }

    #[test]
    fn other_replies_are_not_scans() {
        assert!(scan_from_reply(&CameraReply::LightLevel(3)).is_none());
    }
}
