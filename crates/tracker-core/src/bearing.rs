//! Bearing extraction from one K213 scan: find the target's blob, take its sub-pixel
//! centre, and map that centre to a relative bearing alpha through a calibration table.
//!
//! Pixel conventions (shared with the simulator): pixel `i` covers `[i, i + 1)` in pixel
//! coordinates and its centre is `i + 0.5`, so a sub-pixel centre `c` lies in `[0, 64)`.
//! Pixel 0 is at the left of the view and left is positive alpha (counter-clockwise).

use crate::robot::{SCAN_PIXELS, Scan};

/// The scan width as a coordinate: the right edge of the last pixel.
const SCAN_WIDTH_PX: f64 = SCAN_PIXELS as f64;

/// Index of the last pixel.
const LAST_PIXEL: usize = SCAN_PIXELS - 1;

/// The K213's field of view, "about 36 degrees" in the sources (an **assumed** value:
/// correct it, or replace the whole lens model with [`PixelCalibration::from_table`],
/// against a real robot).
pub const DEFAULT_FIELD_OF_VIEW_RAD: f64 = 36.0 * std::f64::consts::PI / 180.0;

/// How many pixels either side of the thresholded blob also enter the centroid.
///
/// A coverage-rendered target's end pixel can be covered less than `blob_fraction`, so
/// it falls out of the thresholded run; dropping it would bias the centre by up to about
/// 0.15 px towards the other end. One pixel catches it, because only the two end pixels
/// of a box are partially covered. Pixels at or below the background weigh nothing.
pub const CENTROID_MARGIN_PX: usize = 1;

/// Why a calibration table was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    #[error("a calibration table needs at least 2 points, got {count}")]
    TooFewPoints { count: usize },
    #[error("calibration point {index} is not finite")]
    NonFinite { index: usize },
    #[error("calibration point {index} has pixel centre {centre_px}, outside [0, 64]")]
    PixelOutOfRange { index: usize, centre_px: f64 },
    #[error("calibration point {index} does not increase in pixel centre")]
    NotIncreasingInPixel { index: usize },
    #[error(
        "calibration point {index} does not decrease in angle (pixel 0 is the left, positive, side)"
    )]
    NotDecreasingInAngle { index: usize },
}

/// Pixel-to-angle calibration: a table of (pixel centre c, alpha rad) points, strictly
/// increasing in c and strictly decreasing in alpha, linearly interpolated, linearly
/// extrapolated from the end segments.
///
/// A table rather than a formula because whether the real optics are linear in angle or
/// in tangent is an assumption the sources do not settle.
#[derive(Debug, Clone, PartialEq)]
pub struct PixelCalibration {
    /// At least two points, checked monotone (or built by [`Self::linear`]).
    points: Vec<(f64, f64)>,
}

impl PixelCalibration {
    /// The linear lens: alpha = (32 - c) * (fov / 64), i.e. the two points
    /// (0, +fov/2) and (64, -fov/2).
    ///
    /// `field_of_view_rad` should be finite and positive; anything else gives a degenerate
    /// table whose results are not finite (use [`Self::from_table`] for a checked table).
    pub fn linear(field_of_view_rad: f64) -> Self {
        let half = field_of_view_rad / 2.0;
        Self {
            points: vec![(0.0, half), (SCAN_WIDTH_PX, -half)],
        }
    }

    /// A checked table: at least 2 points, all finite, pixel centres within [0, 64],
    /// strictly increasing in pixel centre and strictly decreasing in angle.
    pub fn from_table(points: Vec<(f64, f64)>) -> Result<Self, CalibrationError> {
        if points.len() < 2 {
            return Err(CalibrationError::TooFewPoints {
                count: points.len(),
            });
        }
        for (index, &(centre_px, alpha)) in points.iter().enumerate() {
            if !centre_px.is_finite() || !alpha.is_finite() {
                return Err(CalibrationError::NonFinite { index });
            }
            if !(0.0..=SCAN_WIDTH_PX).contains(&centre_px) {
                return Err(CalibrationError::PixelOutOfRange { index, centre_px });
            }
        }
        for (offset, pair) in points.windows(2).enumerate() {
            let index = offset + 1;
            if pair[1].0 <= pair[0].0 {
                return Err(CalibrationError::NotIncreasingInPixel { index });
            }
            if pair[1].1 >= pair[0].1 {
                return Err(CalibrationError::NotDecreasingInAngle { index });
            }
        }
        Ok(Self { points })
    }

    /// The table's points, (pixel centre, alpha rad), increasing in pixel centre.
    pub fn points(&self) -> &[(f64, f64)] {
        &self.points
    }

    /// Relative bearing alpha (rad) of sub-pixel centre `centre_px`.
    pub fn angle_at(&self, centre_px: f64) -> f64 {
        // Segment k runs from point k to point k + 1; counting the interior points left
        // of the query picks it, and clamps to an end segment outside the table.
        let interior = &self.points[1..self.points.len() - 1];
        let k = interior.iter().take_while(|p| p.0 < centre_px).count();
        let (c0, a0) = self.points[k];
        let (c1, a1) = self.points[k + 1];
        a0 + (centre_px - c0) * (a1 - a0) / (c1 - c0)
    }

    /// The inverse of [`Self::angle_at`]: the sub-pixel centre that sees `alpha_rad`.
    pub fn pixel_at(&self, alpha_rad: f64) -> f64 {
        // Angles decrease along the table, so the interior points above the query pick
        // the segment.
        let interior = &self.points[1..self.points.len() - 1];
        let k = interior.iter().take_while(|p| p.1 > alpha_rad).count();
        let (c0, a0) = self.points[k];
        let (c1, a1) = self.points[k + 1];
        c0 + (alpha_rad - a0) * (c1 - c0) / (a1 - a0)
    }

    /// Half the field of view: the larger |alpha| at the view's edges c = 0 and c = 64.
    pub fn half_field_of_view(&self) -> f64 {
        self.angle_at(0.0)
            .abs()
            .max(self.angle_at(SCAN_WIDTH_PX).abs())
    }
}

impl Default for PixelCalibration {
    /// The linear lens with the 36 degree view.
    fn default() -> Self {
        Self::linear(DEFAULT_FIELD_OF_VIEW_RAD)
    }
}

/// Thresholds for calling a bright blob the target.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct BearingConfig {
    /// Peak minus background (grey levels) needed to call it a target. A contrast of 0 is
    /// never a target, even with 0 here.
    pub min_contrast: u8,
    /// A pixel belongs to the blob if it is above background + fraction * (peak -
    /// background). Used clamped to [0, 1]; NaN keeps only the peak pixel.
    pub blob_fraction: f64,
    /// A blob wider than this (pixels) is not the target: a wall, a lamp.
    pub max_blob_width_px: usize,
    /// A blob touching pixel 0 or 63 is clipped by the edge of the view, so its centre is
    /// biased towards the inside (by up to half its width, about 12 mrad for the
    /// simulator's default target at 20 cm). Off by default: with an 18 degree half view
    /// and 12.7 degree desired bearings, a biased bearing costs far less than none (at a
    /// 500 ms control period rejecting them lost the target in 30% of the steps).
    pub reject_edge_blobs: bool,
}

impl Default for BearingConfig {
    fn default() -> Self {
        Self {
            min_contrast: 40,
            blob_fraction: 0.25,
            max_blob_width_px: 24,
            reject_edge_blobs: false,
        }
    }
}

/// A detected target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bearing {
    /// Relative bearing, positive to the left (counter-clockwise).
    pub alpha_rad: f64,
    /// Sub-pixel centre of the blob, in [0, 64).
    pub centre_px: f64,
    /// Peak minus background, grey levels.
    pub contrast: u8,
    /// Pixels in the thresholded blob (the centroid also reads one flank pixel each side).
    pub width_px: usize,
}

/// Why a scan gave no bearing.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, thiserror::Error, serde::Serialize, serde::Deserialize,
)]
pub enum NoTarget {
    #[error(
        "no target: the brightest pixel is only {contrast} grey levels above the background, {required} needed"
    )]
    LowContrast { contrast: u8, required: u8 },
    #[error(
        "no target: the bright blob is {width_px} pixels wide, more than the {max} a target may be (a wall or a lamp?)"
    )]
    TooWide { width_px: usize, max: usize },
    #[error(
        "no target: the blob touches edge pixel {pixel}, so it is clipped and its centre biased"
    )]
    AtEdge { pixel: usize },
    #[error("no target: more than half of the scan is saturated at 255")]
    Saturated,
}

/// Turns scans into bearings.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BearingExtractor {
    pub config: BearingConfig,
    pub calibration: PixelCalibration,
}

impl BearingExtractor {
    pub fn new(config: BearingConfig, calibration: PixelCalibration) -> Self {
        Self {
            config,
            calibration,
        }
    }

    /// Finds the target's blob in `scan` and returns its bearing.
    ///
    /// - Saturation first: with more than half the pixels at 255 the median is 255 and
    ///   the contrast meaningless.
    /// - Background: the median of the 64 pixels (the lower of the two middle values,
    ///   so it is an actual grey level), which a blob narrower than half the view cannot
    ///   move off the background.
    /// - Peak: the brightest pixel, the first on ties; contrast = peak - background.
    /// - Blob: the contiguous run around the peak above
    ///   background + `blob_fraction` * contrast; its length is `width_px`.
    /// - Centre: the centroid of (v - background), clamped at 0, over the blob and
    ///   [`CENTROID_MARGIN_PX`] flank pixels each side, each pixel at i + 0.5.
    ///
    /// Why the centroid is unbiased: the simulator renders a target as a box of width w
    /// with coverage-weighted pixels, v_i - background = A * overlap_i, so the centroid
    /// is sum(overlap_i * (i + 0.5)) / w. Fully covered pixels are exact; the two
    /// partially covered end pixels are placed at their centres instead of at the middle
    /// of their covered part, errors of l(1 - l)/2 and r(1 - r)/2 of opposite sign for
    /// end coverages l and r. When w is a whole number of pixels, r = 1 - l and they
    /// cancel: the centroid is exact up to grey-level rounding. Otherwise the residual
    /// is at most 1/(8w) px (0.05 px at w = 2.5, about 0.5 mrad), far below the bearing
    /// noise. A blob clipped by the edge of the view has lost part of its weight, which
    /// is why `reject_edge_blobs` exists.
    ///
    /// Never panics, whatever the scan and the configuration.
    pub fn extract(&self, scan: &Scan) -> Result<Bearing, NoTarget> {
        let pixels = &scan.0;

        let saturated = pixels.iter().filter(|&&v| v == u8::MAX).count();
        if saturated > SCAN_PIXELS / 2 {
            return Err(NoTarget::Saturated);
        }

        let background = lower_median(pixels);
        let (peak_index, peak) = brightest(pixels);
        // The peak is the maximum, so it is never below the median.
        let contrast = peak.saturating_sub(background);
        let required = self.config.min_contrast.max(1);
        if contrast < required {
            return Err(NoTarget::LowContrast { contrast, required });
        }

        let (first, last) = blob_run(pixels, peak_index, background, contrast, &self.config);
        let width_px = last - first + 1;
        if width_px > self.config.max_blob_width_px {
            return Err(NoTarget::TooWide {
                width_px,
                max: self.config.max_blob_width_px,
            });
        }
        if self.config.reject_edge_blobs {
            if first == 0 {
                return Err(NoTarget::AtEdge { pixel: 0 });
            }
            if last == LAST_PIXEL {
                return Err(NoTarget::AtEdge { pixel: LAST_PIXEL });
            }
        }

        let centre_px = centroid(
            pixels,
            background,
            first.saturating_sub(CENTROID_MARGIN_PX),
            (last + CENTROID_MARGIN_PX).min(LAST_PIXEL),
        );
        Ok(Bearing {
            alpha_rad: self.calibration.angle_at(centre_px),
            centre_px,
            contrast,
            width_px,
        })
    }
}

/// The lower of the two middle values of the 64 pixels, by counting: cheaper than a
/// sort for bytes.
fn lower_median(pixels: &[u8; SCAN_PIXELS]) -> u8 {
    let mut counts = [0u8; 256];
    for &p in pixels {
        counts[usize::from(p)] += 1;
    }
    // The ((64 - 1) / 2 + 1)-th smallest value.
    let rank = (SCAN_PIXELS - 1) / 2 + 1;
    let mut seen = 0usize;
    for (value, &count) in counts.iter().enumerate() {
        seen += usize::from(count);
        if seen >= rank {
            return value as u8;
        }
    }
    u8::MAX
}

/// Index and value of the brightest pixel, the first one on ties.
fn brightest(pixels: &[u8; SCAN_PIXELS]) -> (usize, u8) {
    pixels.iter().enumerate().fold(
        (0, pixels[0]),
        |best, (i, &v)| if v > best.1 { (i, v) } else { best },
    )
}

/// First and last pixel of the contiguous run around the peak above the blob threshold.
/// The peak itself always belongs, so the run is never empty.
fn blob_run(
    pixels: &[u8; SCAN_PIXELS],
    peak_index: usize,
    background: u8,
    contrast: u8,
    config: &BearingConfig,
) -> (usize, usize) {
    // clamp keeps NaN as NaN, and every comparison with NaN is false: peak only.
    let fraction = config.blob_fraction.clamp(0.0, 1.0);
    let threshold = f64::from(background) + fraction * f64::from(contrast);
    let above = |i: usize| f64::from(pixels[i]) > threshold;
    let mut first = peak_index;
    while first > 0 && above(first - 1) {
        first -= 1;
    }
    let mut last = peak_index;
    while last < LAST_PIXEL && above(last + 1) {
        last += 1;
    }
    (first, last)
}

/// Centroid of (v - background), clamped at 0, over pixels `first..=last`, each at
/// i + 0.5. The window holds the peak, whose weight is the (non-zero) contrast, so the
/// total weight is positive.
fn centroid(pixels: &[u8; SCAN_PIXELS], background: u8, first: usize, last: usize) -> f64 {
    let (moment, total) = pixels[first..=last].iter().enumerate().fold(
        (0.0, 0.0),
        |(moment, total), (offset, &v)| {
            let weight = f64::from(v.saturating_sub(background));
            let position = (first + offset) as f64 + 0.5;
            (moment + weight * position, total + weight)
        },
    );
    moment / total
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use proptest::prelude::*;

    const BG: u8 = 60;

    fn scan_with(background: u8, blob: &[(usize, u8)]) -> Scan {
        let mut pixels = [background; SCAN_PIXELS];
        for &(i, v) in blob {
            pixels[i] = v;
        }
        Scan(pixels)
    }

    fn extractor() -> BearingExtractor {
        BearingExtractor::default()
    }

    /// The linear lens formula from the protocol note, in radians.
    fn linear_alpha(centre_px: f64) -> f64 {
        ((32.0 - centre_px) * 36.0 / 64.0).to_radians()
    }

    /// Renders a box [centre - w/2, centre + w/2] of amplitude 140 onto background 60,
    /// each pixel weighted by the fraction of it the box covers, rounded to u8: the way
    /// the simulator draws a target.
    fn render_box(centre_px: f64, width_px: f64) -> Scan {
        let (start, end) = (centre_px - width_px / 2.0, centre_px + width_px / 2.0);
        let mut pixels = [0u8; SCAN_PIXELS];
        for (i, p) in pixels.iter_mut().enumerate() {
            let lo = i as f64;
            let coverage = (end.min(lo + 1.0) - start.max(lo)).clamp(0.0, 1.0);
            *p = (60.0 + 140.0 * coverage).round() as u8;
        }
        Scan(pixels)
    }

    // --- hand-worked blobs ---

    #[test]
    fn symmetric_three_pixel_blob_centres_on_middle_pixel() {
        let scan = scan_with(BG, &[(10, BG + 20), (11, BG + 40), (12, BG + 20)]);
        let bearing = extractor().extract(&scan).expect("a target");
        assert_abs_diff_eq!(bearing.centre_px, 11.5, epsilon = 1e-12);
        assert_abs_diff_eq!(bearing.alpha_rad, linear_alpha(11.5), epsilon = 1e-12);
        // (32 - 11.5) * 36/64 = 11.53125 degrees.
        assert_abs_diff_eq!(
            bearing.alpha_rad,
            11.531_25_f64.to_radians(),
            epsilon = 1e-12
        );
        assert_eq!(bearing.contrast, 40);
        assert_eq!(bearing.width_px, 3);
    }

    #[test]
    fn asymmetric_blob_centroid_matches_hand_computation() {
        // Weights 40, 80, 60 at 30.5, 31.5, 32.5: (1220 + 2520 + 1950) / 180 = 5690 / 180.
        let scan = scan_with(BG, &[(30, BG + 40), (31, BG + 80), (32, BG + 60)]);
        let bearing = extractor().extract(&scan).expect("a target");
        assert_abs_diff_eq!(bearing.centre_px, 5690.0 / 180.0, epsilon = 1e-12);
        assert_abs_diff_eq!(
            bearing.alpha_rad,
            linear_alpha(5690.0 / 180.0),
            epsilon = 1e-12
        );
        assert_eq!(bearing.width_px, 3);
    }

    #[test]
    fn faint_flank_pixel_is_kept_in_the_centroid() {
        // Box [9.8, 11.8]: pixel 9 covered 0.2 (88, under the threshold 95), pixel 10
        // fully (200), pixel 11 covered 0.8 (172). Weights 28, 140, 112:
        // (28 * 9.5 + 140 * 10.5 + 112 * 11.5) / 280 = 3024 / 280 = 10.8, the true
        // centre; the run alone (pixels 10, 11) would give 10.944.
        let scan = render_box(10.8, 2.0);
        assert_eq!(&scan.0[8..13], &[60, 88, 200, 172, 60]);
        let bearing = extractor().extract(&scan).expect("a target");
        assert_eq!(bearing.width_px, 2);
        assert_abs_diff_eq!(bearing.centre_px, 10.8, epsilon = 1e-12);
    }

    #[test]
    fn target_on_left_gives_positive_alpha_and_low_pixel() {
        // Pins the sign convention: a target on the robot's left lands on low pixel
        // indices and has positive (counter-clockwise) alpha.
        let scan = scan_with(BG, &[(8, 150), (9, 200), (10, 150)]);
        let bearing = extractor().extract(&scan).expect("a target");
        assert!(bearing.centre_px < 32.0);
        assert!(bearing.alpha_rad > 0.0);
    }

    #[test]
    fn target_on_right_gives_negative_alpha() {
        let scan = scan_with(BG, &[(50, 150), (51, 200), (52, 150)]);
        let bearing = extractor().extract(&scan).expect("a target");
        assert!(bearing.centre_px > 32.0);
        assert!(bearing.alpha_rad < 0.0);
    }

    #[test]
    fn first_of_two_equal_peaks_is_the_target() {
        let scan = scan_with(BG, &[(10, 200), (40, 200)]);
        let bearing = extractor().extract(&scan).expect("a target");
        assert_abs_diff_eq!(bearing.centre_px, 10.5, epsilon = 1e-12);
    }

    #[test]
    fn background_is_the_median_not_the_minimum() {
        // One dark pixel must not lower the background: contrast is 200 - 60.
        let scan = scan_with(BG, &[(3, 0), (20, 200)]);
        let bearing = extractor().extract(&scan).expect("a target");
        assert_eq!(bearing.contrast, 140);
    }

    // --- no target ---

    #[test]
    fn flat_scan_is_low_contrast() {
        let err = extractor().extract(&Scan([100; SCAN_PIXELS])).unwrap_err();
        assert_eq!(
            err,
            NoTarget::LowContrast {
                contrast: 0,
                required: 40
            }
        );
    }

    #[test]
    fn faint_bump_is_low_contrast() {
        let scan = scan_with(BG, &[(30, BG + 39)]);
        assert_eq!(
            extractor().extract(&scan),
            Err(NoTarget::LowContrast {
                contrast: 39,
                required: 40
            })
        );
    }

    #[test]
    fn zero_min_contrast_still_rejects_a_flat_scan() {
        let config = BearingConfig {
            min_contrast: 0,
            ..BearingConfig::default()
        };
        let extractor = BearingExtractor::new(config, PixelCalibration::default());
        assert_eq!(
            extractor.extract(&Scan([0; SCAN_PIXELS])),
            Err(NoTarget::LowContrast {
                contrast: 0,
                required: 1
            })
        );
    }

    #[test]
    fn bright_half_is_too_wide() {
        // 32 pixels at 200, 32 at 50: the median stays on 50 and the blob is the whole
        // bright half, which is a wall, not a target.
        let mut pixels = [50u8; SCAN_PIXELS];
        pixels[..32].fill(200);
        assert_eq!(
            extractor().extract(&Scan(pixels)),
            Err(NoTarget::TooWide {
                width_px: 32,
                max: 24
            })
        );
    }

    #[test]
    fn wide_blob_inside_the_view_is_too_wide() {
        let mut pixels = [BG; SCAN_PIXELS];
        pixels[20..45].fill(200);
        assert_eq!(
            extractor().extract(&Scan(pixels)),
            Err(NoTarget::TooWide {
                width_px: 25,
                max: 24
            })
        );
        // One pixel narrower is accepted.
        pixels[44] = BG;
        assert!(extractor().extract(&Scan(pixels)).is_ok());
    }

    #[test]
    fn mostly_saturated_scan_is_saturated() {
        let mut pixels = [50u8; SCAN_PIXELS];
        pixels[..33].fill(255);
        assert_eq!(extractor().extract(&Scan(pixels)), Err(NoTarget::Saturated));
        assert_eq!(
            extractor().extract(&Scan([255; SCAN_PIXELS])),
            Err(NoTarget::Saturated)
        );
        // Exactly half saturated is a (too wide) blob, not saturation.
        pixels[32] = 50;
        assert_eq!(
            extractor().extract(&Scan(pixels)),
            Err(NoTarget::TooWide {
                width_px: 32,
                max: 24
            })
        );
    }

    #[test]
    fn edge_blobs_are_rejected_when_asked() {
        let rejecting = BearingExtractor::new(
            BearingConfig {
                reject_edge_blobs: true,
                ..BearingConfig::default()
            },
            PixelCalibration::default(),
        );
        let left = scan_with(BG, &[(0, 200), (1, 200), (2, 150)]);
        assert_eq!(rejecting.extract(&left), Err(NoTarget::AtEdge { pixel: 0 }));
        let right = scan_with(BG, &[(61, 150), (62, 200), (63, 200)]);
        assert_eq!(
            rejecting.extract(&right),
            Err(NoTarget::AtEdge { pixel: 63 })
        );
    }

    #[test]
    fn edge_blobs_are_accepted_when_rejection_is_off() {
        let config = BearingConfig {
            reject_edge_blobs: false,
            ..BearingConfig::default()
        };
        let extractor = BearingExtractor::new(config, PixelCalibration::default());
        // Weights 140, 140, 90 at 0.5, 1.5, 2.5: (70 + 210 + 225) / 370 = 505 / 370.
        let left = scan_with(BG, &[(0, 200), (1, 200), (2, 150)]);
        let bearing = extractor.extract(&left).expect("accepted");
        assert_abs_diff_eq!(bearing.centre_px, 505.0 / 370.0, epsilon = 1e-12);
        assert!(bearing.alpha_rad > 0.0);
        let right = scan_with(BG, &[(61, 150), (62, 200), (63, 200)]);
        let bearing = extractor.extract(&right).expect("accepted");
        assert_abs_diff_eq!(bearing.centre_px, 64.0 - 505.0 / 370.0, epsilon = 1e-12);
        assert!(bearing.alpha_rad < 0.0);
    }

    #[test]
    fn no_target_messages_say_what_was_seen() {
        let low = NoTarget::LowContrast {
            contrast: 12,
            required: 40,
        }
        .to_string();
        assert!(low.contains("12") && low.contains("40"), "{low}");
        let wide = NoTarget::TooWide {
            width_px: 30,
            max: 24,
        }
        .to_string();
        assert!(wide.contains("30") && wide.contains("24"), "{wide}");
        let edge = NoTarget::AtEdge { pixel: 63 }.to_string();
        assert!(edge.contains("63"), "{edge}");
        assert!(NoTarget::Saturated.to_string().contains("255"));
    }

    #[test]
    fn config_deserializes_with_defaults_and_rejects_unknown_fields() {
        use serde::Deserialize;
        use serde::de::value::{Error, MapDeserializer};

        let partial = MapDeserializer::<_, Error>::new([("min_contrast", 55u8)].into_iter());
        let config = BearingConfig::deserialize(partial).expect("valid");
        assert_eq!(
            config,
            BearingConfig {
                min_contrast: 55,
                ..BearingConfig::default()
            }
        );
        let unknown = MapDeserializer::<_, Error>::new([("min_contrst", 55u8)].into_iter());
        assert!(BearingConfig::deserialize(unknown).is_err());
    }

    // --- calibration ---

    #[test]
    fn linear_calibration_matches_the_lens_formula() {
        let calibration = PixelCalibration::linear(36f64.to_radians());
        for c in [0.0, 0.5, 11.5, 32.0, 40.25, 63.5, 64.0] {
            assert_abs_diff_eq!(calibration.angle_at(c), linear_alpha(c), epsilon = 1e-12);
        }
        assert_abs_diff_eq!(calibration.angle_at(32.0), 0.0, epsilon = 1e-15);
        assert_abs_diff_eq!(
            calibration.half_field_of_view(),
            18f64.to_radians(),
            epsilon = 1e-12
        );
    }

    #[test]
    fn default_calibration_is_linear_36_degrees() {
        assert_eq!(
            PixelCalibration::default(),
            PixelCalibration::linear(36f64.to_radians())
        );
    }

    #[test]
    fn linear_calibration_inverse_round_trips() {
        let calibration = PixelCalibration::default();
        for c in [-3.0, 0.0, 7.3, 32.0, 55.5, 64.0, 70.0] {
            assert_abs_diff_eq!(
                calibration.pixel_at(calibration.angle_at(c)),
                c,
                epsilon = 1e-9
            );
        }
        for degrees in [-18.0, -5.0, 0.0, 9.0, 18.0] {
            let alpha = f64::to_radians(degrees);
            assert_abs_diff_eq!(
                calibration.angle_at(calibration.pixel_at(alpha)),
                alpha,
                epsilon = 1e-12
            );
        }
    }

    /// Points of a tangent-law (pinhole) lens with the same 18 degree half view:
    /// alpha = atan((32 - c) / f), f = 32 / tan(18 degrees).
    fn tangent_points() -> Vec<(f64, f64)> {
        let focal = 32.0 / 18f64.to_radians().tan();
        (0..=8)
            .map(|k| {
                let c = 8.0 * f64::from(k);
                (c, ((32.0 - c) / focal).atan())
            })
            .collect()
    }

    #[test]
    fn tangent_table_interpolates_between_points() {
        let points = tangent_points();
        let calibration = PixelCalibration::from_table(points.clone()).expect("valid table");
        for &(c, alpha) in &points {
            assert_abs_diff_eq!(calibration.angle_at(c), alpha, epsilon = 1e-12);
        }
        // Between points 1 (c = 8) and 2 (c = 16), a quarter of the way: linear in the
        // segment, and close to the tangent law itself.
        let expected = points[1].1 + 0.25 * (points[2].1 - points[1].1);
        assert_abs_diff_eq!(calibration.angle_at(10.0), expected, epsilon = 1e-12);
        let focal = 32.0 / 18f64.to_radians().tan();
        assert_abs_diff_eq!(
            calibration.angle_at(10.0),
            (22.0 / focal).atan(),
            epsilon = 1e-3
        );
        assert_abs_diff_eq!(calibration.pixel_at(expected), 10.0, epsilon = 1e-9);
        assert_abs_diff_eq!(
            calibration.half_field_of_view(),
            18f64.to_radians(),
            epsilon = 1e-12
        );
    }

    #[test]
    fn table_extrapolates_from_the_end_segments() {
        let calibration =
            PixelCalibration::from_table(vec![(10.0, 0.2), (32.0, 0.0), (50.0, -0.3)])
                .expect("valid table");
        // Left segment slope -0.2/22 per pixel, right segment -0.3/18.
        assert_abs_diff_eq!(
            calibration.angle_at(0.0),
            0.2 + 10.0 * 0.2 / 22.0,
            epsilon = 1e-12
        );
        assert_abs_diff_eq!(
            calibration.angle_at(64.0),
            -0.3 - 14.0 * 0.3 / 18.0,
            epsilon = 1e-12
        );
        assert_abs_diff_eq!(
            calibration.pixel_at(0.5),
            10.0 - 0.3 * 22.0 / 0.2,
            epsilon = 1e-9
        );
        assert_abs_diff_eq!(
            calibration.half_field_of_view(),
            0.3 + 14.0 * 0.3 / 18.0,
            epsilon = 1e-12
        );
    }

    #[test]
    fn from_table_rejects_bad_tables() {
        use CalibrationError::*;
        assert_eq!(
            PixelCalibration::from_table(vec![]),
            Err(TooFewPoints { count: 0 })
        );
        assert_eq!(
            PixelCalibration::from_table(vec![(32.0, 0.0)]),
            Err(TooFewPoints { count: 1 })
        );
        assert_eq!(
            PixelCalibration::from_table(vec![(0.0, 0.3), (f64::NAN, 0.0), (64.0, -0.3)]),
            Err(NonFinite { index: 1 })
        );
        assert_eq!(
            PixelCalibration::from_table(vec![(0.0, f64::INFINITY), (64.0, -0.3)]),
            Err(NonFinite { index: 0 })
        );
        assert_eq!(
            PixelCalibration::from_table(vec![(0.0, 0.3), (64.5, -0.3)]),
            Err(PixelOutOfRange {
                index: 1,
                centre_px: 64.5
            })
        );
        assert_eq!(
            PixelCalibration::from_table(vec![(-1.0, 0.3), (64.0, -0.3)]),
            Err(PixelOutOfRange {
                index: 0,
                centre_px: -1.0
            })
        );
        assert_eq!(
            PixelCalibration::from_table(vec![(0.0, 0.3), (40.0, 0.0), (30.0, -0.3)]),
            Err(NotIncreasingInPixel { index: 2 })
        );
        assert_eq!(
            PixelCalibration::from_table(vec![(0.0, 0.3), (0.0, 0.0), (64.0, -0.3)]),
            Err(NotIncreasingInPixel { index: 1 })
        );
        // Increasing angle: a sign slip (pixel 0 must be the positive, left side).
        assert_eq!(
            PixelCalibration::from_table(vec![(0.0, -0.3), (64.0, 0.3)]),
            Err(NotDecreasingInAngle { index: 1 })
        );
        assert_eq!(
            PixelCalibration::from_table(vec![(0.0, 0.3), (32.0, 0.0), (64.0, 0.0)]),
            Err(NotDecreasingInAngle { index: 2 })
        );
    }

    // --- properties ---

    fn any_config() -> impl Strategy<Value = BearingConfig> {
        (
            any::<u8>(),
            prop_oneof![
                -1.0f64..2.0,
                Just(f64::NAN),
                Just(f64::INFINITY),
                Just(f64::NEG_INFINITY)
            ],
            0usize..80,
            any::<bool>(),
        )
            .prop_map(
                |(min_contrast, blob_fraction, max_blob_width_px, reject_edge_blobs)| {
                    BearingConfig {
                        min_contrast,
                        blob_fraction,
                        max_blob_width_px,
                        reject_edge_blobs,
                    }
                },
            )
    }

    proptest! {
        #[test]
        fn the_counted_median_is_the_sorted_one(
            pixels in any::<[u8; SCAN_PIXELS]>(),
            narrow in any::<[u8; SCAN_PIXELS]>().prop_map(|p| p.map(|v| v % 4)),
        ) {
            for scan in [pixels, narrow] {
                let mut sorted = scan;
                sorted.sort_unstable();
                prop_assert_eq!(lower_median(&scan), sorted[31]);
            }
        }

        #[test]
        fn extract_never_panics_and_results_are_consistent(
            pixels in any::<[u8; SCAN_PIXELS]>(),
            config in any_config(),
        ) {
            let extractor = BearingExtractor::new(config.clone(), PixelCalibration::default());
            if let Ok(bearing) = extractor.extract(&Scan(pixels)) {
                prop_assert!((0.0..SCAN_WIDTH_PX).contains(&bearing.centre_px));
                prop_assert!(bearing.alpha_rad.is_finite());
                prop_assert!(bearing.alpha_rad.abs() <= 18f64.to_radians() + 1e-12);
                prop_assert!(bearing.contrast >= config.min_contrast.max(1));
                prop_assert!(bearing.width_px >= 1);
                prop_assert!(bearing.width_px <= config.max_blob_width_px);
            }
        }

        #[test]
        fn extract_never_panics_on_default_config(pixels in any::<[u8; SCAN_PIXELS]>()) {
            let _ = extractor().extract(&Scan(pixels));
        }

        #[test]
        fn coverage_box_of_whole_width_is_centred_within_0_05_px(
            width in 2u32..=10,
            position in 0.0f64..1.0,
        ) {
            let width = f64::from(width);
            // Keep the box at least 1.5 px from either edge of the view.
            let lowest = width / 2.0 + 1.5;
            let centre = lowest + position * (SCAN_WIDTH_PX - 2.0 * lowest);
            let bearing = extractor().extract(&render_box(centre, width)).expect("a target");
            prop_assert!((bearing.centre_px - centre).abs() < 0.05,
                "true {centre}, extracted {}", bearing.centre_px);
            prop_assert!((bearing.alpha_rad - linear_alpha(centre)).abs() < 0.05 * 36f64.to_radians() / 64.0);
        }

        #[test]
        fn coverage_box_of_any_width_is_within_the_pixel_centre_bound(
            width in 2.0f64..10.0,
            position in 0.0f64..1.0,
        ) {
            let lowest = width / 2.0 + 1.5;
            let centre = lowest + position * (SCAN_WIDTH_PX - 2.0 * lowest);
            let bearing = extractor().extract(&render_box(centre, width)).expect("a target");
            // 1/(8w) from placing the partial end pixels at their centres, plus a little
            // for rounding to grey levels.
            let bound = 1.0 / (8.0 * width) + 0.01;
            prop_assert!((bearing.centre_px - centre).abs() < bound,
                "width {width}, true {centre}, extracted {}", bearing.centre_px);
        }

        #[test]
        fn tangent_table_round_trips(c in -5.0f64..69.0) {
            let calibration = PixelCalibration::from_table(tangent_points()).expect("valid table");
            prop_assert!((calibration.pixel_at(calibration.angle_at(c)) - c).abs() < 1e-9);
        }
    }
}
