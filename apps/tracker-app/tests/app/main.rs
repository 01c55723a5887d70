//! One integration-test binary: the `tracker-app` binary as users run it.

mod cli;
mod emulated_robots;
