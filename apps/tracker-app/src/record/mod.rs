//! The run record (crate `run-record`), and what this program adds: the CSV export
//! and the truth of a simulated world.

pub mod csv;

pub use run_record::*;

/// The ground truth of a world at its current time.
pub fn truth_of(world: &hal_sim::World) -> Truth {
    let target = world.target_position();
    Truth {
        time: world.now(),
        target: [target.x, target.y],
        robots: (0..world.robot_count())
            .map(|i| xyh(&world.true_pose(i)))
            .collect(),
    }
}
