//! One integration-test binary: the tracker against the simulated Khepera II.

mod attacks;
mod camera_convention;
mod closed_loop;
mod faults;
mod fuzz_parsers;
mod link_stalls;
mod search;
mod teams;
