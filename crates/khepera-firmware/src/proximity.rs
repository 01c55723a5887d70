//! The proximity sensors (`N`): an assumed infrared model of the other robots' bodies.
//!
//! The world has no obstacles but the robots, so each sensor reads the strongest echo
//! from another robot's body within range and beam. Every number is assumed.

use std::f64::consts::FRAC_PI_2;

use hal_sim::World;
use khepera_protocol::reply::{SENSOR_COUNT, SENSOR_RANGE};
use tracker_core::geometry::{Pose, wrap_angle};
use tracker_core::nalgebra::Vector2;

/// The robot body's radius: 70 mm in diameter (sure). Proximity sensors sit on it.
pub const BODY_RADIUS_M: f64 = 0.035;

/// Assumed: where each proximity sensor looks, relative to the heading, in the `N`
/// order: left, front-left, front, front, front-right, right, rear-right, rear-left.
pub const SENSOR_DIRECTIONS_RAD: [f64; SENSOR_COUNT] = {
    const DEG: f64 = std::f64::consts::PI / 180.0;
    [
        90.0 * DEG,
        45.0 * DEG,
        10.0 * DEG,
        -10.0 * DEG,
        -45.0 * DEG,
        -90.0 * DEG,
        -170.0 * DEG,
        170.0 * DEG,
    ]
};

/// Assumed: a proximity sensor reads 0 when the nearest body is this far from it or
/// farther (the real sensors see about 5 cm).
pub const PROXIMITY_RANGE_M: f64 = 0.05;

/// Assumed: half the width of a proximity sensor's beam; bodies outside it are not seen.
pub const PROXIMITY_HALF_BEAM_RAD: f64 = 30.0 * std::f64::consts::PI / 180.0;

/// Assumed: the infrared proximity model. A body `gap_m` from the sensor and
/// `off_axis_rad` off its axis reads the full scale at contact, falling with the square
/// of the gap to 0 at [`PROXIMITY_RANGE_M`], and as a cosine to 0 at the beam's edge.
pub fn proximity_reading(gap_m: f64, off_axis_rad: f64) -> u16 {
    let off_axis = off_axis_rad.abs();
    if !(gap_m < PROXIMITY_RANGE_M && off_axis < PROXIMITY_HALF_BEAM_RAD) {
        return 0;
    }
    let closeness = 1.0 - gap_m.max(0.0) / PROXIMITY_RANGE_M;
    let beam = (off_axis / PROXIMITY_HALF_BEAM_RAD * FRAC_PI_2).cos();
    let full = f64::from(*SENSOR_RANGE.end());
    // In 0..=1023 by the clamp, so the conversion is exact.
    (full * closeness * closeness * beam)
        .round()
        .clamp(0.0, full) as u16
}

/// The 8 proximity readings of robot `index`: for each sensor the strongest echo from
/// any other robot's body.
pub fn proximity(world: &World, index: usize) -> [u16; SENSOR_COUNT] {
    let me = world.true_pose(index);
    let others: Vec<Pose> = (0..world.robot_count())
        .filter(|&j| j != index)
        .map(|j| world.true_pose(j))
        .collect();
    std::array::from_fn(|s| {
        let direction = wrap_angle(me.heading + SENSOR_DIRECTIONS_RAD[s]);
        let axis = Vector2::new(direction.cos(), direction.sin());
        let sensor = me.position + axis * BODY_RADIUS_M;
        others
            .iter()
            .map(|other| {
                let to_centre = other.position - sensor;
                let gap = to_centre.norm() - BODY_RADIUS_M;
                let off_axis = wrap_angle(to_centre.y.atan2(to_centre.x) - direction);
                proximity_reading(gap, off_axis)
            })
            .max()
            .unwrap_or(0)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn proximity_model_falls_with_distance_and_angle() {
        assert_eq!(proximity_reading(0.0, 0.0), 1023);
        assert_eq!(proximity_reading(-0.01, 0.0), 1023);
        assert_eq!(proximity_reading(PROXIMITY_RANGE_M, 0.0), 0);
        assert_eq!(proximity_reading(0.01, PROXIMITY_HALF_BEAM_RAD), 0);
        assert!(proximity_reading(0.01, 0.0) > proximity_reading(0.02, 0.0));
        assert!(proximity_reading(0.01, 0.0) > proximity_reading(0.01, 0.3));
    }
}
