//! One control cycle against any `Robot`: the generic driver both backends share.
//!
//! It only calls the trait; when and how often it runs (the clock) is the caller's.

use crate::robot::{Robot, WheelCommand};
use crate::tracker::{RobotTracker, StepInput, StepOutput, TrackerError};

/// Radio messages taken per cycle at most; the rest wait for the next cycle, so a
/// flooded radio cannot stall the control loop.
pub const MAX_RADIO_PER_CYCLE: usize = 16;

#[derive(Debug, thiserror::Error)]
pub enum CycleError<E: std::error::Error + 'static> {
    #[error("robot: {0}")]
    Robot(#[source] E),
    #[error("tracker: {0}")]
    Tracker(#[from] TrackerError),
}

/// Reads the robot, steps the tracker, commands the wheels and broadcasts. On any
/// failure the wheels are commanded to stop before the error is returned.
pub fn run_cycle<R: Robot>(
    robot: &mut R,
    tracker: &mut RobotTracker,
    time_s: f64,
) -> Result<StepOutput, CycleError<R::Error>> {
    let result = cycle(robot, tracker, time_s);
    if result.is_err() {
        // Best effort: the original error is the one worth reporting.
        let _ = robot.set_wheel_speeds(WheelCommand::STOP);
    }
    result
}

fn cycle<R: Robot>(
    robot: &mut R,
    tracker: &mut RobotTracker,
    time_s: f64,
) -> Result<StepOutput, CycleError<R::Error>> {
    let encoders = robot.read_encoders().map_err(CycleError::Robot)?;
    let scan = robot.read_scan().map_err(CycleError::Robot)?;
    let mut radio = Vec::new();
    while radio.len() < MAX_RADIO_PER_CYCLE {
        match robot.receive_radio().map_err(CycleError::Robot)? {
            Some(packet) => radio.push(packet),
            None => break,
        }
    }
    let output = tracker.step(StepInput {
        time_s,
        encoders,
        scan: &scan,
        radio: &radio,
    })?;
    robot
        .set_wheel_speeds(output.wheels)
        .map_err(CycleError::Robot)?;
    robot.send_radio(&output.radio).map_err(CycleError::Robot)?;
    Ok(output)
}
