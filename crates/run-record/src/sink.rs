//! Where entries go, and the sinks every user of the record shares.

use crate::{Entry, OutputError, RecordError};

/// Where entries go: a file, the summary being computed, a viewer export, or several.
pub trait Sink {
    fn record(&mut self, entry: &Entry) -> Result<(), RecordError>;

    /// Makes what was recorded durable (a file flushes); the default does nothing.
    fn flush(&mut self) -> Result<(), RecordError> {
        Ok(())
    }
}

impl<S: Sink + ?Sized> Sink for &mut S {
    fn record(&mut self, entry: &Entry) -> Result<(), RecordError> {
        S::record(self, entry)
    }
    fn flush(&mut self) -> Result<(), RecordError> {
        S::flush(self)
    }
}

/// Keeps every entry: for tests and for short runs read whole.
/// Nothing to record into (an optional sink that is absent).
impl<S: Sink> Sink for Option<S> {
    fn record(&mut self, entry: &Entry) -> Result<(), RecordError> {
        self.as_mut().map_or(Ok(()), |sink| sink.record(entry))
    }
    fn flush(&mut self) -> Result<(), RecordError> {
        self.as_mut().map_or(Ok(()), |sink| sink.flush())
    }
}

impl<S: Sink + ?Sized> Sink for Box<S> {
    fn record(&mut self, entry: &Entry) -> Result<(), RecordError> {
        S::record(self, entry)
    }
    fn flush(&mut self) -> Result<(), RecordError> {
        S::flush(self)
    }
}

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
