//! What the tracker's unit tests share: a pair of robots' trackers, scans of a target,
//! one step and the frame it sends.

use super::{RobotIdentity, RobotTracker, StepInput, StepOutput, TrackerConfig};
use crate::bearing::PixelCalibration;
use crate::geometry::{Point2, Pose};
use crate::planning::Role;
use crate::robot::{EncoderCounts, RadioPacket, Scan};
use crate::time::Time;

/// A scan with a 5-pixel coverage-weighted blob where the linear lens puts `alpha`.
pub(super) fn scan_at(alpha: f64) -> Scan {
    let centre = PixelCalibration::default().pixel_at(alpha);
    let (lo, hi) = (centre - 2.5, centre + 2.5);
    let mut pixels = [60u8; 64];
    for (i, pixel) in pixels.iter_mut().enumerate() {
        let overlap = (hi.min(i as f64 + 1.0) - lo.max(i as f64)).clamp(0.0, 1.0);
        *pixel = (60.0 + 140.0 * overlap).round() as u8;
    }
    Scan(pixels)
}

pub(super) fn flat_scan() -> Scan {
    Scan([60; 64])
}

pub(super) fn tracker(id: u8, role: Role, start: Pose, mate: (u8, Role)) -> RobotTracker {
    tracker_with(TrackerConfig::default(), id, role, start, mate)
}

pub(super) fn tracker_with(
    config: TrackerConfig,
    id: u8,
    role: Role,
    start: Pose,
    mate: (u8, Role),
) -> RobotTracker {
    config
        .check(RobotIdentity {
            id,
            role,
            start,
            teammates: vec![mate],
        })
        .map(RobotTracker::new)
        .expect("valid configuration")
}

pub(super) fn pair() -> (RobotTracker, RobotTracker) {
    let left = tracker(1, Role::Left, Pose::new(-0.045, 0.0, 0.0), (2, Role::Right));
    let right = tracker(2, Role::Right, Pose::new(0.045, 0.0, 0.0), (1, Role::Left));
    (left, right)
}

pub(super) fn step(
    tracker: &mut RobotTracker,
    time_s: f64,
    scan: &Scan,
    radio: &[RadioPacket],
) -> StepOutput {
    tracker
        .step(StepInput {
            time: Time::from_secs_f64(time_s).expect("a test time"),
            encoders: EncoderCounts::default(),
            scan,
            radio,
        })
        .expect("step")
}

pub(super) fn packet(from: u8, output: &StepOutput) -> RadioPacket {
    RadioPacket {
        from,
        payload: output.radio,
    }
}

/// Robots 9 cm apart facing +y.
pub(super) fn facing_pair() -> (RobotTracker, RobotTracker) {
    let heading = std::f64::consts::FRAC_PI_2;
    let left = tracker(
        1,
        Role::Left,
        Pose::new(-0.045, 0.0, heading),
        (2, Role::Right),
    );
    let right = tracker(
        2,
        Role::Right,
        Pose::new(0.045, 0.0, heading),
        (1, Role::Left),
    );
    (left, right)
}

/// What [`facing_pair`]'s cameras see of a target at `target`.
pub(super) fn scans_towards(target: Point2<f64>) -> (Scan, Scan) {
    let heading = std::f64::consts::FRAC_PI_2;
    let seen = |x: f64| scan_at(Pose::new(x, 0.0, heading).relative_bearing_to(&target));
    (seen(-0.045), seen(0.045))
}
