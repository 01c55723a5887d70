//! The run record: the typed, time-stamped entries a run streams (its header, the
//! ground truth, every robot's cycles, fixes, plans and events), the `record.bin`
//! file they are written to and read from, and the sinks they stream into.
//!
//! It knows the tracker's output types (tracker-core) and nothing that makes a run:
//! no simulator, no serial link, no team file, no summary or score. Runners turn what
//! they do into entries; the evaluation, the plots and the exports read entries back.

pub mod csv;
pub mod dir;
mod entry;
mod expectation;
pub mod file;
pub mod legacy;
mod sink;
pub mod status;

pub use dir::OutputError;
pub use entry::*;
pub use expectation::Expectation;
pub use file::{
    End, RECORD_FILE, RecordError, RecordReader, RecordWriter, RunOutcome, read_record,
    read_record_checked,
};
pub use sink::{RunSink, Sink, Tee};
pub use status::{Damage, DamageKind, Ending, RecordStatus};
