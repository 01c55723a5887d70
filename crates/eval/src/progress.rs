//! Progress bars that log lines do not break. A bar shown with [`show`] is known to
//! [`LogWriter`], the writer the program's log goes through: while a bar is on the
//! screen, each log line is printed above it (the bar is cleared and drawn again), not
//! through it.

use std::io::{self, Write};
use std::sync::{Mutex, PoisonError};

use indicatif::ProgressBar;

/// The bars on the screen, newest last.
static SHOWN: Mutex<Vec<ProgressBar>> = Mutex::new(Vec::new());

/// Keeps `bar` known to the log until dropped, which also clears it.
pub struct Shown(ProgressBar);

impl Shown {
    pub fn bar(&self) -> &ProgressBar {
        &self.0
    }
}

impl Drop for Shown {
    fn drop(&mut self) {
        self.0.finish_and_clear();
        let mut shown = SHOWN.lock().unwrap_or_else(PoisonError::into_inner);
        shown.retain(|b| !b.is_finished());
    }
}

/// Shows `bar` with the log printing above it.
pub fn show(bar: ProgressBar) -> Shown {
    SHOWN
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
        .push(bar.clone());
    Shown(bar)
}

/// Standard error, around whatever bar is shown: `tracing_subscriber`'s writer
/// (`.with_writer(|| LogWriter)`).
#[derive(Debug, Clone, Copy, Default)]
pub struct LogWriter;

impl Write for LogWriter {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let bar = SHOWN
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .last()
            .cloned();
        match bar {
            Some(bar) => bar.suspend(|| io::stderr().write_all(buf))?,
            None => io::stderr().write_all(buf)?,
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        io::stderr().flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shown_bar_is_known_to_the_log_until_dropped() {
        let count = || SHOWN.lock().map(|s| s.len()).unwrap_or(0);
        let before = count();
        let shown = show(ProgressBar::hidden());
        assert_eq!(count(), before + 1);
        // Writing through it works with a bar shown (hidden here: no terminal).
        assert_eq!(LogWriter.write(b"").expect("writes"), 0);
        drop(shown);
        assert_eq!(count(), before);
    }
}
