//! The run record (crate `run-record`), and what this program adds: the CSV export.

pub mod csv;

pub use run_record::*;
