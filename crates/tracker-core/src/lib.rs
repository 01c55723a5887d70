//! The tracking core: everything a robot's tracker computes, and nothing else.
//!
//! No I/O, no threads, no clock reads: every function takes the time it needs as an
//! argument, and the hardware is reached only through the [`robot::Robot`] trait by
//! code outside this crate. Data flows one way through the modules:
//! sensors ([`bearing`], [`odometry`]) -> [`estimation`] -> [`planning`] -> [`control`]
//! -> wheels, with [`tracker`] tying them together for one robot and [`radio`] carrying
//! what teammates share.

pub mod bearing;
pub mod control;
pub mod driver;
pub mod estimation;
pub mod geometry;
pub mod odometry;
pub mod planning;
pub mod radio;
pub mod robot;
pub mod time;
pub mod tracker;

pub use nalgebra;
