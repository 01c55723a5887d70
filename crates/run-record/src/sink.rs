//! Where entries go, and the sinks every user of the record shares.

use crate::file::RunOutcome;
use crate::{Entry, OutputError, RecordError};

/// Where entries go: a file, the summary being computed, a viewer export, or several.
pub trait Sink {
    fn record(&mut self, entry: &Entry) -> Result<(), RecordError>;

    /// Makes what was recorded durable (a file flushes); the default does nothing.
    fn flush(&mut self) -> Result<(), RecordError> {
        Ok(())
    }

    /// The run ended so: a file writes the record's end ([`crate::file::End`]); the
    /// default flushes.
    fn close(&mut self, _outcome: &RunOutcome) -> Result<(), RecordError> {
        self.flush()
    }
}

impl<S: Sink + ?Sized> Sink for &mut S {
    fn record(&mut self, entry: &Entry) -> Result<(), RecordError> {
        S::record(self, entry)
    }
    fn flush(&mut self) -> Result<(), RecordError> {
        S::flush(self)
    }
    fn close(&mut self, outcome: &RunOutcome) -> Result<(), RecordError> {
        S::close(self, outcome)
    }
}

/// Nothing to record into (an optional sink that is absent).
impl<S: Sink> Sink for Option<S> {
    fn record(&mut self, entry: &Entry) -> Result<(), RecordError> {
        self.as_mut().map_or(Ok(()), |sink| sink.record(entry))
    }
    fn flush(&mut self) -> Result<(), RecordError> {
        self.as_mut().map_or(Ok(()), |sink| sink.flush())
    }
    fn close(&mut self, outcome: &RunOutcome) -> Result<(), RecordError> {
        self.as_mut().map_or(Ok(()), |sink| sink.close(outcome))
    }
}

impl<S: Sink + ?Sized> Sink for Box<S> {
    fn record(&mut self, entry: &Entry) -> Result<(), RecordError> {
        S::record(self, entry)
    }
    fn flush(&mut self) -> Result<(), RecordError> {
        S::flush(self)
    }
    fn close(&mut self, outcome: &RunOutcome) -> Result<(), RecordError> {
        S::close(self, outcome)
    }
}

/// Keeps every entry: for tests and for short runs read whole.
impl Sink for Vec<Entry> {
    fn record(&mut self, entry: &Entry) -> Result<(), RecordError> {
        self.push(entry.clone());
        Ok(())
    }
}

/// Each entry to both sinks.
pub struct Tee<A, B>(pub A, pub B);

impl<A: Sink, B: Sink> Sink for Tee<A, B> {
    fn record(&mut self, entry: &Entry) -> Result<(), RecordError> {
        self.0.record(entry)?;
        self.1.record(entry)
    }
    fn flush(&mut self) -> Result<(), RecordError> {
        self.0.flush()?;
        self.1.flush()
    }
    fn close(&mut self, outcome: &RunOutcome) -> Result<(), RecordError> {
        self.0.close(outcome)?;
        self.1.close(outcome)
    }
}

/// Records nothing.
impl Sink for () {
    fn record(&mut self, _: &Entry) -> Result<(), RecordError> {
        Ok(())
    }
}

/// A sink a run hands over and the caller closes: a run directory's files, which a
/// runner that makes several runs at once (one per rehearsed robot) opens through
/// its caller and ends when the run ends.
pub trait RunSink: Sink + Send {
    /// Flushes and closes what the sink writes.
    fn finish(self: Box<Self>) -> Result<(), OutputError>;
}
