//! A run's output directory: where it is, what goes in it, and the sink that fills it
//! as the run goes (the record, the summary, and the exports asked for).

use std::path::{Path, PathBuf};

use crate::foxglove::McapExport;
use eval::metrics::{Summary, SummaryBuilder};
use eval::outcome::{Outcome, RecordCheck};
pub use eval::write_summary;
use run_record::csv::{CsvExport, Layout};
use run_record::{Entry, Header, RecordError, RecordWriter, RunOutcome, Sink};

pub use run_record::dir::*;

/// Which exports a run writes beside its record and summary.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Exports {
    /// `run.csv` and `run_long.csv`.
    pub csv: bool,
    /// `run.mcap`, for Foxglove.
    pub mcap: bool,
}

type FileCsv = CsvExport<std::io::BufWriter<std::fs::File>>;

/// Everything a run writes, filled entry by entry.
pub struct RunOutputs {
    dir: PathBuf,
    record: RecordWriter,
    summary: SummaryBuilder,
    /// The wide and the long CSV.
    csv: Option<(FileCsv, FileCsv)>,
    mcap: Option<McapExport>,
    /// How the run closed its outputs, once it did; the record's end written or why not.
    closed: Option<(RunOutcome, Result<(), String>)>,
    /// The first write of the record that failed: the record ends there.
    record_failed: Option<String>,
}

impl RunOutputs {
    /// Writes the configuration and opens the record and the exports in `dir`
    /// (already [`prepare`]d).
    pub fn create(
        dir: &Path,
        header: &Header,
        config: &impl serde::Serialize,
        exports: Exports,
    ) -> Result<Self, OutputError> {
        let config_path = dir.join(CONFIG_FILE);
        let text = toml::to_string_pretty(config).map_err(|e| OutputError::Write {
            path: config_path.clone(),
            reason: e.to_string(),
        })?;
        write_whole(&config_path, text.as_bytes())?;
        // Until the run ends, its summary says that it has not: a killed run leaves
        // that, and the room it takes is there for the last summary on a full disk.
        eval::reserve_summary(dir)?;
        let csv = if exports.csv {
            Some((
                CsvExport::create(&dir.join(WIDE_CSV_FILE), Layout::Wide, &header.robot_ids)?,
                CsvExport::create(&dir.join(LONG_CSV_FILE), Layout::Long, &header.robot_ids)?,
            ))
        } else {
            None
        };
        let mcap = if exports.mcap {
            Some(McapExport::create(&dir.join(MCAP_FILE), header)?)
        } else {
            None
        };
        Ok(Self {
            dir: dir.to_path_buf(),
            record: RecordWriter::create(&dir.join(RECORD_FILE))?,
            summary: SummaryBuilder::new(header.expectation.clone(), header.robot_ids.clone()),
            csv,
            mcap,
            closed: None,
            record_failed: None,
        })
    }

    /// Flushes everything and writes the summary of what was recorded (also after a
    /// failed run: the summary covers the cycles that ran, and says how the run ended
    /// and whether its record is whole). The summary is written even when an export
    /// fails to flush; that error is returned after it.
    pub fn finish(mut self) -> Result<Summary, OutputError> {
        let flushed = self.flush().map_err(OutputError::from);
        let flushed = match self.mcap.take() {
            Some(mcap) => flushed.and(mcap.finish().map_err(OutputError::from)),
            None => flushed,
        };
        let mut summary = self.summary.finish();
        let (outcome, ended) = match self.closed.take() {
            Some((outcome, ended)) => (Outcome::from(&outcome), ended),
            None => (
                Outcome::Failed("the run did not close its outputs".into()),
                Err("the run did not end its record".into()),
            ),
        };
        let ended = match self.record_failed.take() {
            Some(why) => Err(why),
            None => ended,
        };
        summary.outcome = Some(match (outcome, &ended) {
            // A run that completed but whose record could not be ended did not succeed.
            (Outcome::Failed(why), _) => Outcome::Failed(why),
            (_, Err(why)) => Outcome::Failed(why.clone()),
            (outcome, Ok(())) => outcome,
        });
        summary.record = Some(RecordCheck::written(ended));
        write_summary(&self.dir, &summary)?;
        flushed.map(|()| summary)
    }
}

impl run_record::RunSink for RunOutputs {
    fn finish(self: Box<Self>) -> Result<(), OutputError> {
        RunOutputs::finish(*self).map(|_summary| ())
    }
}

impl Sink for RunOutputs {
    fn record(&mut self, entry: &Entry) -> Result<(), RecordError> {
        if let Err(error) = self.record.record(entry) {
            self.record_failed.get_or_insert_with(|| error.to_string());
            return Err(error);
        }
        self.summary.record(entry)?;
        if let Some((wide, long)) = &mut self.csv {
            wide.record(entry)?;
            long.record(entry)?;
        }
        if let Some(mcap) = &mut self.mcap {
            mcap.record(entry)?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), RecordError> {
        if let Err(error) = self.record.flush() {
            self.record_failed.get_or_insert_with(|| error.to_string());
            return Err(error);
        }
        if let Some((wide, long)) = &mut self.csv {
            wide.flush()?;
            long.flush()?;
        }
        if let Some(mcap) = &mut self.mcap {
            mcap.flush()?;
        }
        Ok(())
    }

    fn close(&mut self, outcome: &RunOutcome) -> Result<(), RecordError> {
        let closed = self.flush().and_then(|()| self.record.close(outcome));
        let ended = closed.as_ref().map(|_| ()).map_err(ToString::to_string);
        self.closed = Some((outcome.clone(), ended));
        closed
    }
}

/// Writes the exports of the record in run directory `path`, or of the record file
/// `path` (the emulator's truth), beside it (`tracker-app export`), and returns the
/// files written: a run's as `--csv`/`--mcap` name them, a file's named after it
/// (`truth.bin`: `truth.csv`, `truth_long.csv`, `truth.mcap`).
pub fn export(path: &Path, exports: Exports) -> Result<Vec<PathBuf>, OutputError> {
    let (record, [wide, long, mcap_file]) = if path.is_file() {
        let named = |suffix: &str| {
            let stem = path
                .file_stem()
                .map_or_else(|| "record".into(), |s| s.to_string_lossy().into_owned());
            path.with_file_name(format!("{stem}{suffix}"))
        };
        (
            path.to_path_buf(),
            [named(".csv"), named("_long.csv"), named(".mcap")],
        )
    } else {
        (
            path.join(RECORD_FILE),
            [
                path.join(WIDE_CSV_FILE),
                path.join(LONG_CSV_FILE),
                path.join(MCAP_FILE),
            ],
        )
    };
    let mut reader = run_record::RecordReader::open(&record)?;
    let header = reader.header()?;
    // Each export is written to a temporary name and renamed once whole: a failure
    // (a full disk) leaves no part of one, and the old one, if any, stays.
    let mut files = Vec::new();
    if exports.csv {
        files.extend([wide, long]);
    }
    if exports.mcap {
        files.push(mcap_file);
    }
    let temps: Vec<PathBuf> = files.iter().map(|f| temp_path(f)).collect();
    let written = write_exports(&mut reader, &header, exports, &temps);
    if let Err(error) = written {
        for temp in &temps {
            let _ = std::fs::remove_file(temp);
        }
        // A write that failed is named by the export's own name, not its temporary's.
        return Err(match error {
            OutputError::Record(RecordError::Io { path, source }) => {
                match temps.iter().position(|t| *t == path) {
                    Some(i) => OutputError::Write {
                        path: files[i].clone(),
                        reason: format!("{source}; nothing of it was left"),
                    },
                    None => OutputError::Record(RecordError::Io { path, source }),
                }
            }
            other => other,
        });
    }
    for (temp, file) in temps.iter().zip(&files) {
        finish_whole(temp, file, Ok(()))?;
    }
    let status = reader.status();
    if !status.is_complete() {
        eprintln!(
            "warning: {}: {status}; the exports hold what it holds",
            record.display()
        );
    }
    Ok(files)
}

/// Streams the record's entries into the exports at `temps` (the CSVs', then the
/// MCAP's, as asked for), flushed and synced.
fn write_exports<R: std::io::Read>(
    reader: &mut run_record::RecordReader<R>,
    header: &Header,
    exports: Exports,
    temps: &[PathBuf],
) -> Result<(), OutputError> {
    let mut temps = temps.iter();
    let mut next = || {
        temps.next().ok_or_else(|| OutputError::Write {
            path: PathBuf::new(),
            reason: "no file for an export".into(),
        })
    };
    let mut csv = None;
    if exports.csv {
        csv = Some((
            CsvExport::create(next()?, Layout::Wide, &header.robot_ids)?,
            CsvExport::create(next()?, Layout::Long, &header.robot_ids)?,
        ));
    }
    let mut mcap = None;
    if exports.mcap {
        mcap = Some(McapExport::create(next()?, header)?);
    }
    while let Some(entry) = reader.next_entry()? {
        if let Some((wide, long)) = &mut csv {
            wide.record(&entry)?;
            long.record(&entry)?;
        }
        if let Some(mcap) = &mut mcap {
            mcap.record(&entry)?;
        }
    }
    if let Some((mut wide, mut long)) = csv {
        wide.flush()?;
        long.flush()?;
    }
    if let Some(mcap) = mcap {
        mcap.finish()?;
    }
    Ok(())
}
