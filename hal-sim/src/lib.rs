//! A deterministic simulated Khepera II world.
//!
//! Physics lives here and nowhere else. The world hands the tracker raw readings, integer
//! encoder counters and 64-pixel grey scans, through the same `Robot` trait a real robot
//! implements, so the conversion code that runs in simulation is the code that runs on
//! hardware.

pub mod attack;
pub mod body;
pub mod camera;
pub mod faults;
pub mod motor;
pub mod radio;
pub mod server;
pub mod world;

pub use server::{Lockstep, SimError, SimRobot};
/// The target's motions are the scenario file's (`team_file::target`).
pub use team_file::target;
/// The world's description is the scenario file's (`team_file::world`).
pub use team_file::world::WorldConfigError;
pub use world::{RobotSpec, TeamWorld, World, WorldConfig, WorldError};
