//! The tracker application as a library, so the integration tests run exactly what
//! the binary runs.

pub mod calibrate;
pub mod clock;
pub mod design;
pub mod foxglove;
pub mod hardware;
pub mod journal;
pub mod metrics;
pub mod montecarlo;
pub mod net_radio;
pub mod outputs;
pub mod plot;
pub mod probe;
pub mod record;
pub mod rehearsal;
pub mod robot_loop;
pub mod score;
pub mod sim_run;
pub mod supervisor;
