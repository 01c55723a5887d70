//! The real Khepera II backend: the core's `Robot` trait over a serial link, using the
//! D, H, G, E and B commands and the K213 camera (turret 2) and radio (turret 4).
//!
//! The link drains the boot banner, checks every reply's letter, re-synchronises on a
//! wrong or partial line, retries a bounded number of times, and times out with a typed
//! error: it never blocks forever. Dropping a robot commands its wheels to stop.

pub mod camera;
pub mod cycle;
pub mod error;
pub mod guard;
pub mod link;
pub mod relay;
pub mod reply_timer;
pub mod robot;
pub mod transport;

pub use camera::CameraRead;
pub use cycle::CycleOnTheWire;
pub use error::KheperaError;
pub use guard::{BeatLine, LoopLine, NoLoopLine, SupervisorGuard, SupervisorLost, TakeOver};
pub use link::{Link, LinkConfig, LinkStats};
pub use relay::{RelayConfig, RelayReport, relay};
pub use robot::{DEFAULT_WHEELS_REFRESH, FINAL_STOP_BUDGET, KheperaConfig, KheperaRobot, Versions};
pub use transport::{HostClock, SerialTransport, SharedClock, StreamTransport, Transport};
