//! The tracker application as a library, so the integration tests run exactly what
//! the binary runs.

pub mod foxglove;
pub mod outputs;
pub mod plot;

pub use eval::{design, metrics, montecarlo, score};
pub use runner::{
    calibrate, clock, hardware, journal, net_radio, probe, rehearsal, robot_loop, sim_run,
    supervisor,
};
