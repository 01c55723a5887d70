//! A deterministic simulated Khepera II world.
pub mod camera;
pub mod target;
