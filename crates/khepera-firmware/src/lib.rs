//! The Khepera II firmware, emulated: a `hal-sim` world whose robots answer the serial
//! protocol (with the K213 camera and radio turrets), in memory on a simulated clock
//! (the driver's tests, the rehearsal) or on pseudo-terminals in real time (the
//! `khepera-emu` command), so the real driver (`hal-khepera`) can be tested end to end
//! without hardware.
//!
//! It knows the robot's side of the line and nothing of the tracker that drives it: it
//! depends on the protocol codec and the simulator, never on the driver or a runner.
//!
//! - [`firmware`]: what one robot answers to each command, against the world.
//! - [`proximity`]: the assumed infrared model behind the proximity sensors.
//! - [`session`]: one robot's byte stream: line framing, answers, injected faults.
//! - [`quirks`]: a fake robot's variants of the answers, for the driver's tests.
//! - [`faults`]: the faults, random (seeded) or scripted per reply.
//! - [`emulator`]: the world in real time, one pty and thread per robot.
//! - [`truth`]: the ground truth the emulator records, as a record.
//!
//! The wire format is the `khepera-protocol` codec's alone; physics is `hal-sim`'s.

pub mod emulator;
pub mod faults;
pub mod firmware;
pub mod inbox;
pub mod proximity;
pub mod quirks;
pub mod session;
pub mod truth;

pub use emulator::{EmuError, Emulator, EmulatorConfig};
pub use faults::{Fault, FaultConfig, FaultConfigError, FaultInjector};
pub use firmware::Firmware;
pub use inbox::TimedInbox;
pub use quirks::Quirks;
pub use session::{Output, Session};
pub use truth::TruthRecording;
