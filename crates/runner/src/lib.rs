//! The runners: everything that makes a run happen. One robot's control loop
//! (`robot_loop`), the clocks that pace it, the simulated team in lockstep
//! (`sim_run`), one real robot over its serial link (`hardware`), the supervisor that
//! owns the port and stops the wheels whatever happens to the loop (`supervisor`), the
//! journal a restarted robot resumes from (`journal`), the hardware flow rehearsed
//! against the emulated firmware in simulated time (`rehearsal`), the team radio over
//! the network (`net_radio`), and the robot-driving tools `probe` and `calibrate`.
//!
//! Runs stream their record into a sink the caller gives (`run_record::Sink`); this
//! crate does not know what the caller makes of it: no summary, no scoring, no export,
//! no command line.

pub mod calibrate;
pub mod clock;
pub mod hardware;
pub mod journal;
pub mod net_radio;
pub mod probe;
pub mod rehearsal;
pub mod robot_loop;
pub mod sim_run;
pub mod supervisor;

use run_record::Expectation;
use tracker_core::planning::Slot;

/// The expectation of a team file's formation (see [`Expectation::new`]).
pub fn expectation_of_team(
    team: &team_file::Team,
    bearing_sigma_rad: f64,
    lens_offset_m: f64,
) -> Expectation {
    let formation = team.tracker.formation;
    let slots: Vec<Slot> = team
        .robots
        .iter()
        .map(|r| r.role.slot(&formation))
        .collect();
    let event_period = team.timing(0).event_period;
    Expectation::new(
        formation,
        &slots,
        event_period,
        bearing_sigma_rad,
        lens_offset_m,
    )
}
