//! The arithmetic of calibration, apart from any robot: what a turn on the spot says
//! about the wheel base, and which lens map and camera offset explain a sweep.

use std::f64::consts::TAU;

/// The wheel base that turns `pulses` of wheel-counter difference (right minus left)
/// into a rotation of `turned_rad`, at `pulses_per_m` per metre of wheel travel.
pub fn wheel_base_m(pulses: i64, turned_rad: f64, pulses_per_m: f64) -> f64 {
    pulses as f64 / (pulses_per_m * turned_rad)
}

/// The rotation counter-clockwise that took a still target from relative bearing
/// `alpha_before` to `alpha_after`, given that it was about `whole_turns` turns.
pub fn rotation_rad(whole_turns: u32, alpha_before: f64, alpha_after: f64) -> f64 {
    // Turning left by theta moves a still target right by theta in the view.
    f64::from(whole_turns) * TAU + alpha_before - alpha_after
}

/// Pulses each wheel turns, in opposite directions, to rotate by `angle_rad` on the
/// spot with wheel base `wheel_base_m`.
pub fn pulses_per_wheel(angle_rad: f64, wheel_base_m: f64, pulses_per_m: f64) -> i32 {
    (0.5 * angle_rad * wheel_base_m * pulses_per_m).round() as i32
}

/// One sample of a camera sweep: the robot's rotation from facing the target, the
/// target's range from the turning axis, and where the blob's centre was.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepSample {
    pub rotation_rad: f64,
    pub range_m: f64,
    pub centre_px: f64,
    /// The blob's width in pixels: how wide the target looks from this range.
    pub width_px: f64,
}

/// What a sweep fit found: the lens map `c = a0 + a1 alpha + a2 alpha^2 + a3 alpha^3`
/// from the angle at the lens to the pixel centre, and the lens's offset ahead of the
/// turning axis.
#[derive(Debug, Clone, PartialEq)]
pub struct LensFit {
    pub coefficients: [f64; 4],
    pub mount_offset_m: f64,
    /// Root mean square residual of the samples, in pixels.
    pub rms_px: f64,
}

/// Largest offset searched: the body's radius.
const MAX_OFFSET_M: f64 = 0.035;

/// The angle at a lens `offset_m` ahead of the turning axis to a target straight
/// ahead at `range_m` once the robot has turned `rotation_rad` to the left.
pub fn lens_angle(rotation_rad: f64, range_m: f64, offset_m: f64) -> f64 {
    let theta = -rotation_rad;
    (range_m * theta.sin()).atan2(range_m * theta.cos() - offset_m)
}

impl LensFit {
    /// The pixel centre at lens angle `alpha`.
    pub fn centre_at(&self, alpha: f64) -> f64 {
        let [a0, a1, a2, a3] = self.coefficients;
        a0 + alpha * (a1 + alpha * (a2 + alpha * a3))
    }

    /// The calibration table, [pixel centre, alpha] points with the centre rising:
    /// the map sampled over the view and a little past it, where it is monotonic.
    pub fn table(&self, points: usize, half_view_rad: f64) -> Vec<[f64; 2]> {
        let span = 1.15 * half_view_rad;
        let mut table: Vec<[f64; 2]> = (0..points)
            .map(|i| {
                let alpha = span - 2.0 * span * i as f64 / (points - 1).max(1) as f64;
                [self.centre_at(alpha), alpha]
            })
            .collect();
        // Keep the part that covers the scan and falls in angle as the centre rises.
        table.retain(|p| (0.0..=64.0).contains(&p[0]));
        let mut monotonic: Vec<[f64; 2]> = Vec::with_capacity(table.len());
        for point in table {
            if monotonic
                .last()
                .is_none_or(|last| point[0] > last[0] && point[1] < last[1])
            {
                monotonic.push(point);
            }
        }
        monotonic
    }
}

/// Why a sweep could not be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("{found} samples at {ranges} ranges; the fit needs at least 8 at 2 ranges")]
    TooFewSamples { found: usize, ranges: usize },
    #[error("the samples do not determine the lens map (singular least squares)")]
    Singular,
}

/// Fits the lens map and the mount offset to sweeps taken at two or more ranges (at
/// one range an offset cannot be told from the lens's scale): for each offset the
/// map is linear least squares, and the offset is the one with the least residual.
pub fn fit_lens(samples: &[SweepSample]) -> Result<LensFit, FitError> {
    let mut ranges: Vec<f64> = Vec::new();
    for sample in samples {
        if !ranges.iter().any(|r| (r - sample.range_m).abs() < 1e-3) {
            ranges.push(sample.range_m);
        }
    }
    if samples.len() < 8 || ranges.len() < 2 {
        return Err(FitError::TooFewSamples {
            found: samples.len(),
            ranges: ranges.len(),
        });
    }
    let residual = |offset: f64| fit_map(samples, offset).map(|(c, rms)| (c, rms, offset));
    // A coarse grid, then golden-section search around the best cell.
    let grid = 70;
    let step = 2.0 * MAX_OFFSET_M / grid as f64;
    let mut best = residual(-MAX_OFFSET_M)?;
    for i in 1..=grid {
        let candidate = residual(-MAX_OFFSET_M + i as f64 * step)?;
        if candidate.1 < best.1 {
            best = candidate;
        }
    }
    let (mut low, mut high) = (best.2 - step, best.2 + step);
    let ratio = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..60 {
        let a = high - ratio * (high - low);
        let b = low + ratio * (high - low);
        if residual(a)?.1 < residual(b)?.1 {
            high = b;
        } else {
            low = a;
        }
    }
    let (coefficients, rms_px, mount_offset_m) = residual(0.5 * (low + high))?;
    Ok(LensFit {
        coefficients,
        mount_offset_m,
        rms_px,
    })
}

/// Nominal angular width of one pixel, for the blob's half width.
const NOMINAL_PIXEL_RAD: f64 = 36.0 / 64.0 * std::f64::consts::PI / 180.0;

/// The cubic lens map for one offset by least squares, and its rms residual.
///
/// A blob is the image of the target's two edges, alpha +- h, so its centre is the
/// mean of the map there: g(alpha) + g''(alpha) h^2 / 2, which for a cubic is
/// a0 + a1 alpha + a2 (alpha^2 + h^2) + a3 (alpha^3 + 3 alpha h^2): still linear in
/// the coefficients. Without it a bending lens seen at two ranges (two blob widths)
/// biases the offset. h comes from the mean blob width at each range.
fn fit_map(samples: &[SweepSample], offset_m: f64) -> Result<([f64; 4], f64), FitError> {
    let half_width = |range: f64| {
        let same: Vec<f64> = samples
            .iter()
            .filter(|s| (s.range_m - range).abs() < 1e-3)
            .map(|s| s.width_px)
            .collect();
        0.5 * NOMINAL_PIXEL_RAD * same.iter().sum::<f64>() / same.len().max(1) as f64
    };
    let rows: Vec<([f64; 4], f64)> = samples
        .iter()
        .map(|s| {
            let a = lens_angle(s.rotation_rad, s.range_m, offset_m);
            let h2 = half_width(s.range_m).powi(2);
            ([1.0, a, a * a + h2, a * a * a + 3.0 * a * h2], s.centre_px)
        })
        .collect();
    let mut normal = nalgebra::Matrix4::<f64>::zeros();
    let mut rhs = nalgebra::Vector4::<f64>::zeros();
    for (x, y) in &rows {
        let x = nalgebra::Vector4::from_column_slice(x);
        normal += x * x.transpose();
        rhs += x * *y;
    }
    let solution = normal.lu().solve(&rhs).ok_or(FitError::Singular)?;
    let coefficients = [solution[0], solution[1], solution[2], solution[3]];
    let squares: f64 = rows
        .iter()
        .map(|(x, y)| (x.iter().zip(&coefficients).map(|(x, a)| x * a).sum::<f64>() - y).powi(2))
        .sum();
    Ok((coefficients, (squares / rows.len() as f64).sqrt()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_turn_and_its_pulses_give_the_wheel_base() {
        let pulses_per_m = 12_000.0;
        let b = 0.0545;
        let p = pulses_per_wheel(3.0 * TAU, b, pulses_per_m);
        let measured = wheel_base_m(2 * i64::from(p), 3.0 * TAU, pulses_per_m);
        // Whole pulses: within a hundredth of a millimetre.
        assert!((measured - b).abs() < 1e-5, "{measured}");
        // A target 10 degrees left, after a turn 5 degrees short of whole, is 15 left.
        let short = rotation_rad(1, 10f64.to_radians(), 15f64.to_radians());
        assert!((short - (TAU - 5f64.to_radians())).abs() < 1e-12);
    }

    #[test]
    fn an_offset_lens_sees_a_turned_target_further_off_axis() {
        assert_eq!(lens_angle(0.0, 0.15, 0.02), 0.0);
        let alpha = lens_angle(0.2, 0.15, 0.02);
        assert!(alpha < -0.2, "{alpha}");
        // About (e / r) sin theta further, as the issue says.
        let extra = -alpha - 0.2;
        assert!((extra - 0.02 / 0.15 * 0.2f64.sin()).abs() < 0.01, "{extra}");
    }

    #[test]
    fn the_lens_angle_is_the_bearing_from_the_lens_of_a_turned_robot() {
        // Independently: the robot turned left by psi, its lens e ahead along the new
        // heading, the target r straight ahead of the old one.
        for (psi, r, e) in [(0.2, 0.15, 0.02), (-0.3, 0.1, 0.015), (0.05, 0.25, -0.01)] {
            let (lens_x, lens_y) = (e * f64::cos(psi), e * f64::sin(psi));
            let expected = (-lens_y).atan2(r - lens_x) - psi;
            let alpha = lens_angle(psi, r, e);
            assert!(
                (alpha - expected).abs() < 1e-12,
                "{psi} {r} {e}: {alpha} vs {expected}"
            );
        }
    }

    #[test]
    fn the_map_is_its_cubic_and_the_table_samples_it() {
        let fit = LensFit {
            coefficients: [32.0, -100.0, 0.5, 40.0],
            mount_offset_m: 0.0,
            rms_px: 0.0,
        };
        let alpha: f64 = 0.2;
        let by_hand = 32.0 - 100.0 * alpha + 0.5 * alpha.powi(2) + 40.0 * alpha.powi(3);
        assert!((fit.centre_at(alpha) - by_hand).abs() < 1e-12);
        assert!((fit.centre_at(-alpha) - (32.0 + 20.0 + 0.02 - 0.32)).abs() < 1e-12);
        // 21 angles from +0.345 down in steps of 0.0345; at +0.345 the centre is
        // below pixel 0, so the table starts one step in.
        let table = fit.table(21, 0.3);
        assert!(fit.centre_at(0.345) < 0.0);
        assert_eq!(table.len(), 19);
        assert!((table[0][1] - 0.3105).abs() < 1e-12, "{:?}", table[0]);
        for [c, a] in &table {
            assert!((c - fit.centre_at(*a)).abs() < 1e-12);
        }
    }

    #[test]
    fn a_synthetic_sweep_gives_back_its_lens_and_offset() {
        // Off the coarse grid's 1 mm points, so the fine search has work to do.
        let truth = LensFit {
            coefficients: [32.3, -101.0, 0.0, 40.0],
            mount_offset_m: 0.01837,
            rms_px: 0.0,
        };
        let mut samples = Vec::new();
        for range in [0.12, 0.2] {
            for i in 0..=20 {
                let rotation = -0.28 + 0.028 * f64::from(i);
                let alpha = lens_angle(rotation, range, truth.mount_offset_m);
                samples.push(SweepSample {
                    rotation_rad: rotation,
                    range_m: range,
                    centre_px: truth.centre_at(alpha),
                    width_px: 0.0,
                });
            }
        }
        let fit = fit_lens(&samples).expect("fits");
        assert!(
            (fit.mount_offset_m - 0.01837).abs() < 1e-6,
            "{}",
            fit.mount_offset_m
        );
        assert!(fit.rms_px < 1e-6, "{}", fit.rms_px);
        let table = fit.table(41, 18f64.to_radians());
        assert!(table.len() > 30);
        assert!(
            table
                .windows(2)
                .all(|w| w[1][0] > w[0][0] && w[1][1] < w[0][1])
        );
        // Eight samples at two ranges are enough, seven are not.
        let few: Vec<_> = samples.iter().copied().step_by(5).take(8).collect();
        assert_eq!(few.iter().filter(|s| s.range_m > 0.15).count(), 3);
        assert!(fit_lens(&few).is_ok());
        assert!(matches!(
            fit_lens(&few[..7]),
            Err(FitError::TooFewSamples {
                found: 7,
                ranges: 2
            })
        ));
        // One range cannot tell the offset from the lens's scale.
        let one_range: Vec<_> = samples
            .iter()
            .copied()
            .filter(|s| s.range_m < 0.15)
            .collect();
        assert!(matches!(
            fit_lens(&one_range),
            Err(FitError::TooFewSamples { ranges: 1, .. })
        ));
    }
}
