//! One integration-test binary: the `tracker-app` binary as users run it.

mod cli;
mod emulated_robots;
mod options;
mod score;

use std::sync::{Mutex, MutexGuard};

/// The tests on pseudo-terminals and the wall clock run one at a time.
static SERIAL_TESTS: Mutex<()> = Mutex::new(());

fn serial_test_lock() -> MutexGuard<'static, ()> {
    SERIAL_TESTS
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}
