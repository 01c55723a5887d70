//! `tracker-app calibrate`: measures a robot's wheel base and fits its camera's
//! pixel-to-angle table, by moving it with the firmware's position control (`C`) while
//! it looks at a still target. Both print the lines to paste into the team file.

pub mod fit;

use std::f64::consts::TAU;
use tracker_core::time::Span;

use hal_khepera::{KheperaError, KheperaRobot, Transport};
use thiserror::Error;
use tracker_core::bearing::{Bearing, BearingExtractor};
use tracker_core::robot::{EncoderCounts, LinearCamera, Wheels};

use fit::{FitError, SweepSample};

/// How the robot moves and looks while it calibrates.
#[derive(Debug, Clone)]
pub struct Motion {
    /// The `J` profile: maximum speed (pulses per 10 ms) and acceleration.
    pub max_speed: i32,
    pub acceleration: i32,
    /// Encoder pulses per metre of wheel travel.
    pub pulses_per_m: f64,
    /// Scans averaged for one bearing.
    pub samples: usize,
    /// Wait between two scans: longer than the camera's acquisition period.
    pub sample_gap: Span,
    /// Longest wait for one position move.
    pub move_timeout: Span,
}

impl Default for Motion {
    fn default() -> Self {
        Self {
            max_speed: 20,
            acceleration: 64,
            pulses_per_m: 12_000.0,
            samples: 8,
            // The driver sets a 50 ms acquisition period for calibration.
            sample_gap: Span::from_millis(60),
            move_timeout: Span::from_secs(30),
        }
    }
}

/// K213 acquisition period id the calibration asks for: 50 ms (KiKS's table).
pub const CALIBRATION_ACQUISITION_ID: u8 = 1;

#[derive(Debug, Error)]
pub enum CalibrationError {
    #[error(transparent)]
    Robot(#[from] KheperaError),
    #[error(
        "no target in view {when}: put a bright stripe (the target) 10 to 20 cm straight ahead of the robot"
    )]
    NotInView { when: String },
    #[error(
        "the target did not come back into view within {searched_deg:.0} degrees of the nominal turn: is the wheel base within 15 % of {nominal_mm:.1} mm?"
    )]
    Lost { searched_deg: f64, nominal_mm: f64 },
    #[error("camera fit: {0}")]
    Fit(#[from] FitError),
    #[error("{0}")]
    Invalid(String),
}

/// The average of `samples` scans' bearings, if at least half of them see the target.
fn look<T: Transport>(
    robot: &mut KheperaRobot<T>,
    extractor: &BearingExtractor,
    motion: &Motion,
) -> Result<Option<Bearing>, KheperaError> {
    let mut seen: Vec<Bearing> = Vec::new();
    for _ in 0..motion.samples.max(1) {
        // Also before the first: the image must be taken after the move ended.
        robot.pause(motion.sample_gap)?;
        if let Ok(bearing) = extractor.extract(&robot.read_scan()?) {
            seen.push(bearing);
        }
    }
    if seen.len() * 2 < motion.samples.max(1) {
        return Ok(None);
    }
    let n = seen.len() as f64;
    let mut mean = seen[0];
    mean.alpha_rad = seen.iter().map(|b| b.alpha_rad).sum::<f64>() / n;
    mean.centre_px = seen.iter().map(|b| b.centre_px).sum::<f64>() / n;
    Ok(Some(mean))
}

/// Moves both wheels to these counters and waits until they are there.
fn go<T: Transport>(
    robot: &mut KheperaRobot<T>,
    counts: EncoderCounts,
    motion: &Motion,
) -> Result<EncoderCounts, KheperaError> {
    robot.move_to(counts)?;
    robot.wait_on_target(motion.move_timeout)?;
    robot.read_encoders()
}

/// A turn on the spot by `pulses` per wheel from `from` (positive is to the left).
fn turned(from: EncoderCounts, pulses: i32) -> EncoderCounts {
    EncoderCounts {
        left: from.left.wrapping_sub(pulses),
        right: from.right.wrapping_add(pulses),
    }
}

/// What the wheel-base calibration measured.
#[derive(Debug, Clone, PartialEq)]
pub struct WheelBase {
    pub wheel_base_m: f64,
    /// From the first turn alone.
    pub first_estimate_m: f64,
    /// How far the first, nominal turn ended from a whole turn.
    pub first_turn_error_rad: f64,
    /// Whole turns the final value comes from.
    pub turns: u32,
    /// Right minus left counter difference over them.
    pub pulses: i64,
}

impl WheelBase {
    /// What `tracker-app calibrate wheel-base` prints: the measure and the team-file
    /// line to paste.
    pub fn report(&self) -> String {
        format!(
            "wheel base: {:.2} mm over {} turns ({} pulses of counter difference); the first, nominal turn ended {:.1} degrees from a whole turn\n\
             paste under this robot's [[robots]] entry in the team file:\n\
             wheel_base_m = {:.5}",
            self.wheel_base_m * 1e3,
            self.turns,
            self.pulses,
            self.first_turn_error_rad.to_degrees(),
            self.wheel_base_m
        )
    }
}

/// Options of the wheel-base calibration.
#[derive(Debug, Clone)]
pub struct WheelBaseOptions {
    pub nominal_m: f64,
    /// Whole turns of the refining move (after the first).
    pub turns: u32,
    /// How far past the nominal turn the search for the target goes, either way.
    pub search_limit_rad: f64,
    pub search_step_rad: f64,
}

impl Default for WheelBaseOptions {
    fn default() -> Self {
        Self {
            nominal_m: 0.053,
            turns: 3,
            // A real 52 to 56 mm against 53 mm nominal ends the turn up to 20 degrees
            // off; the view is only 36 degrees wide.
            search_limit_rad: 30f64.to_radians(),
            search_step_rad: 4f64.to_radians(),
        }
    }
}

/// Turns `pulses` from `from`, then searches around it, in widening steps, for the
/// target; returns where it was found and its bearing there.
fn turn_and_find<T: Transport>(
    robot: &mut KheperaRobot<T>,
    extractor: &BearingExtractor,
    motion: &Motion,
    options: &WheelBaseOptions,
    from: EncoderCounts,
    pulses: i32,
) -> Result<(EncoderCounts, Bearing), CalibrationError> {
    let step = fit::pulses_per_wheel(
        options.search_step_rad,
        options.nominal_m,
        motion.pulses_per_m,
    );
    let tries = (options.search_limit_rad / options.search_step_rad).ceil() as i32;
    // 0, +1, -1, +2, -2, ... steps past the nominal end of the turn.
    for k in 0..=2 * tries {
        let offset = if k % 2 == 1 { (k + 1) / 2 } else { -(k / 2) };
        let at = go(robot, turned(from, pulses + offset * step), motion)?;
        if let Some(bearing) = look(robot, extractor, motion)? {
            return Ok((at, bearing));
        }
        tracing::info!(
            offset_deg = f64::from(offset) * options.search_step_rad.to_degrees(),
            "not in view yet"
        );
    }
    Err(CalibrationError::Lost {
        searched_deg: options.search_limit_rad.to_degrees(),
        nominal_mm: options.nominal_m * 1e3,
    })
}

/// Brings the target back to bearing `alpha_goal` with a small turn (whose size needs
/// only a rough wheel base) and looks again, so that every bearing the result rests
/// on is read at the same place in the image.
fn centre_on<T: Transport>(
    robot: &mut KheperaRobot<T>,
    extractor: &BearingExtractor,
    motion: &Motion,
    wheel_base_m: f64,
    at: EncoderCounts,
    bearing: Bearing,
    alpha_goal: f64,
) -> Result<(EncoderCounts, Bearing), CalibrationError> {
    let pulses = fit::pulses_per_wheel(
        bearing.alpha_rad - alpha_goal,
        wheel_base_m,
        motion.pulses_per_m,
    );
    let at = go(robot, turned(at, pulses), motion)?;
    let bearing = look(robot, extractor, motion)?.ok_or_else(|| CalibrationError::NotInView {
        when: "after centring it again".into(),
    })?;
    Ok((at, bearing))
}

/// Measures the wheel base: one nominal turn, a search for the target (the first turn
/// can end 20 degrees off), then `turns` whole turns with the refined value; the
/// rotation is whole turns plus the change in the target's bearing, and the wheel
/// base is the counter difference over it.
pub fn wheel_base<T: Transport>(
    robot: &mut KheperaRobot<T>,
    extractor: &BearingExtractor,
    motion: &Motion,
    options: &WheelBaseOptions,
) -> Result<WheelBase, CalibrationError> {
    if options.turns == 0 || !(0.03..0.08).contains(&options.nominal_m) {
        return Err(CalibrationError::Invalid(format!(
            "need at least one refining turn and a nominal wheel base of 30 to 80 mm (got {} turns, {} m)",
            options.turns, options.nominal_m
        )));
    }
    robot.set_profile(motion.max_speed, motion.acceleration)?;
    robot.set_counters(0, 0)?;
    let start = robot.read_encoders()?;
    let first = look(robot, extractor, motion)?.ok_or_else(|| CalibrationError::NotInView {
        when: "before turning".into(),
    })?;
    let alpha_goal = first.alpha_rad;
    let one_turn = fit::pulses_per_wheel(TAU, options.nominal_m, motion.pulses_per_m);
    let (found_at, found) = turn_and_find(robot, extractor, motion, options, start, one_turn)?;
    let (at, bearing) = centre_on(
        robot,
        extractor,
        motion,
        options.nominal_m,
        found_at,
        found,
        alpha_goal,
    )?;
    let difference = |a: EncoderCounts, b: EncoderCounts| {
        i64::from(b.right.wrapping_sub(a.right)) - i64::from(b.left.wrapping_sub(a.left))
    };
    let first_rotation = fit::rotation_rad(1, alpha_goal, bearing.alpha_rad);
    let first_estimate =
        fit::wheel_base_m(difference(start, at), first_rotation, motion.pulses_per_m);
    // What the nominal turn really turned, by the first estimate, less a whole turn.
    let first_turn_error = f64::from(2 * one_turn) / motion.pulses_per_m / first_estimate - TAU;
    tracing::info!(
        first_estimate_mm = first_estimate * 1e3,
        "after the first turn"
    );

    let pulses = fit::pulses_per_wheel(
        f64::from(options.turns) * TAU,
        first_estimate,
        motion.pulses_per_m,
    );
    let refine = WheelBaseOptions {
        search_limit_rad: options.search_limit_rad / 3.0,
        search_step_rad: options.search_step_rad / 2.0,
        nominal_m: first_estimate,
        ..options.clone()
    };
    let (found_at, found) = turn_and_find(robot, extractor, motion, &refine, at, pulses)?;
    let (end, last) = centre_on(
        robot,
        extractor,
        motion,
        first_estimate,
        found_at,
        found,
        alpha_goal,
    )?;
    let turns = options.turns + 1;
    let rotation = fit::rotation_rad(turns, alpha_goal, last.alpha_rad);
    let total = difference(start, end);
    Ok(WheelBase {
        wheel_base_m: fit::wheel_base_m(total, rotation, motion.pulses_per_m),
        first_estimate_m: first_estimate,
        first_turn_error_rad: first_turn_error,
        turns,
        pulses: total,
    })
}

/// Options of the camera calibration.
#[derive(Debug, Clone)]
pub struct CameraOptions {
    /// The target's distance from the turning axis at the start, measured by the user.
    pub range_m: f64,
    /// How far the robot backs away, straight, for the second sweep.
    pub back_off_m: f64,
    /// This robot's wheel base (calibrate it first).
    pub wheel_base_m: f64,
    /// Rotations per sweep, spread over the view.
    pub steps: usize,
    /// Half the sweep: the rotation at its ends.
    pub sweep_half_rad: f64,
    /// Points in the table written.
    pub table_points: usize,
    /// The camera's nominal half view, over which the table is sampled.
    pub half_view_rad: f64,
}

impl Default for CameraOptions {
    fn default() -> Self {
        Self {
            range_m: 0.15,
            back_off_m: 0.08,
            wheel_base_m: 0.053,
            steps: 15,
            // Within the view with room for a lens offset's parallax and a wide lens.
            sweep_half_rad: 14f64.to_radians(),
            table_points: 25,
            half_view_rad: 18f64.to_radians(),
        }
    }
}

/// Samples whose blob comes this close to either end of the scan are not used.
const EDGE_PX: f64 = 1.5;

/// What the camera calibration fitted.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraCalibration {
    pub table: Vec<[f64; 2]>,
    pub mount_offset_m: f64,
    pub rms_px: f64,
    pub samples: Vec<SweepSample>,
}

impl CameraCalibration {
    /// What `tracker-app calibrate camera` prints: the fit and the team-file lines to
    /// paste, the robot's table and the team's lens offset.
    pub fn report(&self) -> String {
        format!(
            "camera: {} samples at two ranges, fit residual {:.3} px; lens {:.1} mm ahead of the turning axis\n\
             paste under this robot's [[robots]] entry in the team file:\n\
             {}\n\
             and, for the team (the same turret on every robot), under [tracker.camera]:\n\
             mount_offset_m = {:.4}",
            self.samples.len(),
            self.rms_px,
            self.mount_offset_m * 1e3,
            table_toml(&self.table),
            self.mount_offset_m
        )
    }
}

/// Fits the camera: with the target straight ahead at `range_m`, the robot turns
/// through known rotations across the view and records where the blob's centre is;
/// then it backs away straight by `back_off_m` and sweeps again (at one range the
/// camera's offset from the turning axis cannot be told from the lens's scale).
pub fn camera<T: Transport>(
    robot: &mut KheperaRobot<T>,
    extractor: &BearingExtractor,
    motion: &Motion,
    options: &CameraOptions,
) -> Result<CameraCalibration, CalibrationError> {
    if !(0.05..=0.5).contains(&options.range_m) || options.steps < 5 {
        return Err(CalibrationError::Invalid(format!(
            "the target must be 5 to 50 cm away (got {} m) and a sweep needs 5 steps or more",
            options.range_m
        )));
    }
    robot.set_profile(motion.max_speed, motion.acceleration)?;
    robot.set_counters(0, 0)?;
    look(robot, extractor, motion)?.ok_or_else(|| CalibrationError::NotInView {
        when: "before the sweep".into(),
    })?;
    let mut samples = Vec::new();
    let mut base = robot.read_encoders()?;
    for (sweep, range_m) in [options.range_m, options.range_m + options.back_off_m]
        .into_iter()
        .enumerate()
    {
        if sweep > 0 {
            let back = (options.back_off_m * motion.pulses_per_m).round() as i32;
            base = go(
                robot,
                EncoderCounts {
                    left: base.left.wrapping_sub(back),
                    right: base.right.wrapping_sub(back),
                },
                motion,
            )?;
        }
        for k in 0..options.steps {
            let rotation = -options.sweep_half_rad
                + 2.0 * options.sweep_half_rad * k as f64 / (options.steps - 1) as f64;
            let pulses = fit::pulses_per_wheel(rotation, options.wheel_base_m, motion.pulses_per_m);
            let at = go(robot, turned(base, pulses), motion)?;
            let counted = f64::from(at.right.wrapping_sub(base.right))
                - f64::from(at.left.wrapping_sub(base.left));
            // A blob cut by the edge of the scan has its centre pulled inwards.
            let clear_of_edges = |b: &Bearing| {
                let margin = 0.5 * b.width_px as f64 + EDGE_PX;
                (margin..=64.0 - margin).contains(&b.centre_px)
            };
            if let Some(bearing) = look(robot, extractor, motion)?.filter(clear_of_edges) {
                samples.push(SweepSample {
                    rotation_rad: counted / motion.pulses_per_m / options.wheel_base_m,
                    range_m,
                    centre_px: bearing.centre_px,
                    width_px: bearing.width_px as f64,
                });
            }
        }
        // Face the target again before backing away.
        go(robot, base, motion)?;
    }
    let lens = fit::fit_lens(&samples)?;
    Ok(CameraCalibration {
        table: lens.table(options.table_points, options.half_view_rad),
        mount_offset_m: lens.mount_offset_m,
        rms_px: lens.rms_px,
        samples,
    })
}

/// The team-file lines for a calibration table.
pub fn table_toml(table: &[[f64; 2]]) -> String {
    let points: Vec<String> = table
        .iter()
        .map(|[c, alpha]| format!("[{c:.3}, {alpha:.5}]"))
        .collect();
    format!("calibration_table = [{}]", points.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reports_give_the_lines_to_paste() {
        let wheel_base = WheelBase {
            wheel_base_m: 0.053_12,
            first_estimate_m: 0.053,
            first_turn_error_rad: -0.1,
            turns: 3,
            pulses: 1234,
        };
        assert_eq!(
            wheel_base.report(),
            "wheel base: 53.12 mm over 3 turns (1234 pulses of counter difference); the first, nominal turn ended -5.7 degrees from a whole turn\n\
             paste under this robot's [[robots]] entry in the team file:\n\
             wheel_base_m = 0.05312"
        );
        let camera = CameraCalibration {
            table: vec![[0.0, -0.5], [63.5, 0.25]],
            mount_offset_m: 0.0123,
            rms_px: 0.4567,
            samples: Vec::new(),
        };
        assert_eq!(
            camera.report(),
            "camera: 0 samples at two ranges, fit residual 0.457 px; lens 12.3 mm ahead of the turning axis\n\
             paste under this robot's [[robots]] entry in the team file:\n\
             calibration_table = [[0.000, -0.50000], [63.500, 0.25000]]\n\
             and, for the team (the same turret on every robot), under [tracker.camera]:\n\
             mount_offset_m = 0.0123"
        );
    }
}
