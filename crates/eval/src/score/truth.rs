//! The emulator's ground truth (`khepera-emu --truth FILE`, a rehearsal's `truth.bin`):
//! a record of [`Truth`] samples on the robots' clock, read with the record's reader
//! and sampled at any instant of that clock.

use std::path::{Path, PathBuf};

use run_record::{Entry, Header, RecordError, RecordReader, RecordStatus, Source, Truth};
use thiserror::Error;
use tracker_core::geometry::wrap_angle;
use tracker_core::time::{Span, Time};

#[derive(Debug, Error)]
pub enum TruthError {
    #[error(
        "{path} is not a record: the truth is the record `khepera-emu --truth FILE` writes (a truth CSV of a khepera-emu before record format 6 cannot be scored; record the run again)"
    )]
    NotARecord { path: PathBuf },
    #[error(transparent)]
    Record(RecordError),
    #[error(
        "{path} is the record of a {found}, not a ground truth: give --truth the file `khepera-emu --truth FILE` wrote"
    )]
    NotTruth { path: PathBuf, found: &'static str },
    #[error("{path}: truth sample {index} has {found} robots where the header names {expected}")]
    Robots {
        path: PathBuf,
        index: usize,
        found: usize,
        expected: usize,
    },
    #[error(
        "{path}: truth sample {index} at {time} is not after the one before it at {previous}: the samples must go forward in time"
    )]
    NotForward {
        path: PathBuf,
        index: usize,
        time: Time,
        previous: Time,
    },
    #[error("{path}: no truth samples (did the emulator's world ever start?)")]
    NoSamples { path: PathBuf },
}

impl From<RecordError> for TruthError {
    fn from(error: RecordError) -> Self {
        match error {
            RecordError::NotARecord { path } => TruthError::NotARecord { path },
            other => TruthError::Record(other),
        }
    }
}

/// A truth record, loaded and checked.
#[derive(Debug, Clone)]
pub struct TruthTable {
    path: PathBuf,
    robot_ids: Vec<u8>,
    world_start: Time,
    samples: Vec<Truth>,
    /// The record was cut short (the emulator was killed): it holds the truth up to
    /// its last whole block.
    pub cut_short: bool,
    /// What the reader found in the truth's record (None when not read from a file).
    pub status: Option<RecordStatus>,
}

impl TruthTable {
    pub fn load(path: &Path) -> Result<Self, TruthError> {
        let mut reader = RecordReader::open(path)?;
        let header = reader.header()?;
        let mut samples = Vec::new();
        while let Some(entry) = reader.next_entry()? {
            if let Entry::Truth(truth) = entry {
                samples.push(truth);
            }
        }
        let mut table = Self::new(path, &header, samples, reader.cut_short())?;
        table.status = Some(reader.status());
        Ok(table)
    }

    /// The truth of a record's `header` and `samples`, checked; `path` names it.
    pub fn new(
        path: &Path,
        header: &Header,
        samples: Vec<Truth>,
        cut_short: bool,
    ) -> Result<Self, TruthError> {
        let path = path.to_path_buf();
        let world_start = match header.source {
            Source::EmulatorTruth { world_start } => world_start,
            Source::Simulation { .. } => {
                return Err(TruthError::NotTruth {
                    path,
                    found: "simulated run",
                });
            }
            Source::Hardware { .. } => {
                return Err(TruthError::NotTruth {
                    path,
                    found: "robot's run",
                });
            }
        };
        let expected = header.robot_ids.len();
        for (index, sample) in samples.iter().enumerate() {
            if sample.robots.len() != expected {
                return Err(TruthError::Robots {
                    path,
                    index,
                    found: sample.robots.len(),
                    expected,
                });
            }
            if let Some(previous) = index.checked_sub(1).map(|i| samples[i].time)
                && sample.time <= previous
            {
                return Err(TruthError::NotForward {
                    path,
                    index,
                    time: sample.time,
                    previous,
                });
            }
        }
        if samples.is_empty() {
            return Err(TruthError::NoSamples { path });
        }
        Ok(Self {
            path,
            robot_ids: header.robot_ids.clone(),
            world_start,
            samples,
            cut_short,
            status: None,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The robots the truth has poses for, in its order.
    pub fn robot_ids(&self) -> &[u8] {
        &self.robot_ids
    }

    pub fn samples(&self) -> usize {
        self.samples.len()
    }

    /// The first and last instants on the trackers' clock (there is at least one).
    pub fn clock_range(&self) -> (Time, Time) {
        let first = self.samples.first().map_or(Time::ZERO, |s| s.time);
        let last = self.samples.last().map_or(Time::ZERO, |s| s.time);
        (first, last)
    }

    /// The robots' clock at world time 0: subtracting it puts a clock instant on the
    /// world's time line.
    pub fn world_offset(&self) -> Span {
        self.world_start - Time::ZERO
    }

    /// The truth at `clock`, linear between the samples around it (headings the short
    /// way round); None outside the samples' clock range.
    pub fn at(&self, clock: Time) -> Option<Truth> {
        let after = self.samples.partition_point(|s| s.time <= clock);
        let before = self.samples.get(after.checked_sub(1)?)?;
        if before.time == clock {
            return Some(before.clone());
        }
        let next = self.samples.get(after)?;
        let f = (clock - before.time).as_secs_f64() / (next.time - before.time).as_secs_f64();
        let lerp = |a: f64, b: f64| a + (b - a) * f;
        Some(Truth {
            time: clock,
            target: [
                lerp(before.target[0], next.target[0]),
                lerp(before.target[1], next.target[1]),
            ],
            robots: before
                .robots
                .iter()
                .zip(&next.robots)
                .map(|(a, b)| {
                    [
                        lerp(a[0], b[0]),
                        lerp(a[1], b[1]),
                        a[2] + wrap_angle(b[2] - a[2]) * f,
                    ]
                })
                .collect(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use run_record::{RecordWriter, Sink};

    fn header(source: Source) -> Header {
        Header {
            format: run_record::FORMAT_VERSION,
            scenario: "pair".into(),
            source,
            robot_ids: vec![1, 2],
            control_period: Span::from_millis(50),
            expectation: run_record::Expectation::paper_pair(),
            camera: run_record::CameraView {
                field_of_view_rad: 0.6,
                max_range_m: 0.25,
                mount_offset_m: 0.0,
            },
        }
    }

    fn truth_header() -> Header {
        header(Source::EmulatorTruth {
            world_start: Time::from_millis(1_000_000),
        })
    }

    fn sample(ms: i64, target: [f64; 2], robots: [[f64; 3]; 2]) -> Truth {
        Truth {
            time: Time::from_millis(ms),
            target,
            robots: robots.to_vec(),
        }
    }

    fn good() -> Vec<Truth> {
        vec![
            sample(
                1_000_100,
                [0.4, 0.01],
                [[0.36, -0.19, 3.1], [0.45, -0.2, 1.6]],
            ),
            sample(
                1_000_200,
                [0.38, 0.03],
                [[0.38, -0.17, -3.1], [0.47, -0.2, 1.6]],
            ),
        ]
    }

    fn table(samples: Vec<Truth>) -> Result<TruthTable, TruthError> {
        TruthTable::new(Path::new("truth.bin"), &truth_header(), samples, false)
    }

    /// Writes `samples` under `header` as a record; `end` whether it is ended.
    fn write(path: &Path, header: Header, samples: &[Truth], end: bool) {
        let mut writer = RecordWriter::create(path).expect("create");
        writer.record(&Entry::Header(header)).expect("header");
        for sample in samples {
            writer
                .record(&Entry::Truth(sample.clone()))
                .expect("sample");
            writer.flush().expect("block");
        }
        if end {
            writer.end(run_record::RunOutcome::Completed).expect("end");
        }
    }

    #[test]
    fn a_truth_record_loads_with_its_robots_and_clock() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("truth.bin");
        write(&path, truth_header(), &good(), true);
        let table = TruthTable::load(&path).expect("good");
        assert_eq!(table.robot_ids(), &[1, 2]);
        assert_eq!(table.samples(), 2);
        assert!(!table.cut_short);
        assert_eq!(
            table.clock_range(),
            (Time::from_millis(1_000_100), Time::from_millis(1_000_200))
        );
        assert_eq!(table.world_offset(), Span::from_millis(1_000_000));
        // A killed emulator's record reads up to its last whole block, and says so.
        write(&path, truth_header(), &good(), false);
        let table = TruthTable::load(&path).expect("cut short");
        assert!(table.cut_short);
        assert_eq!(table.samples(), 2);
    }

    #[test]
    fn runs_csv_files_and_bad_samples_are_refused_by_what_is_wrong() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("record.bin");
        write(&path, header(Source::Simulation { seed: 1 }), &good(), true);
        let error = TruthTable::load(&path).expect_err("a run");
        assert!(
            matches!(
                error,
                TruthError::NotTruth {
                    found: "simulated run",
                    ..
                }
            ),
            "{error}"
        );
        let csv = dir.path().join("truth.csv");
        std::fs::write(&csv, "time_s,clock_s,target_x_m\n0.0,,0.4\n").expect("write");
        let error = TruthTable::load(&csv).expect_err("a CSV");
        assert!(matches!(error, TruthError::NotARecord { .. }), "{error}");
        assert!(
            error.to_string().contains("record the run again"),
            "{error}"
        );

        let mut backwards = good();
        backwards[1].time = Time::from_millis(1_000_050);
        assert!(matches!(
            table(backwards),
            Err(TruthError::NotForward { index: 1, .. })
        ));
        let mut short = good();
        short[1].robots.pop();
        assert!(matches!(
            table(short),
            Err(TruthError::Robots {
                index: 1,
                found: 1,
                expected: 2,
                ..
            })
        ));
        assert!(matches!(
            table(Vec::new()),
            Err(TruthError::NoSamples { .. })
        ));
    }

    #[test]
    fn samples_are_linear_between_rows_and_headings_go_the_short_way() {
        let table = table(good()).expect("good");
        let at = |ms: i64| table.at(Time::from_millis(ms));
        let exact = at(1_000_100).expect("a sample");
        assert_eq!(exact.target, [0.4, 0.01]);
        assert_eq!(exact.robots[1], [0.45, -0.2, 1.6]);
        let quarter = at(1_000_125).expect("between samples");
        assert!((quarter.target[0] - 0.395).abs() < 1e-12, "{quarter:?}");
        assert!((quarter.target[1] - 0.015).abs() < 1e-12);
        assert!((quarter.robots[0][1] - -0.185).abs() < 1e-12);
        // 3.1 to -3.1 is 0.083 rad through pi, not 6.2 rad back through 0.
        let step = 2.0 * std::f64::consts::PI - 6.2;
        assert!(
            (quarter.robots[0][2] - (3.1 + step / 4.0)).abs() < 1e-12,
            "{quarter:?}"
        );
        assert_eq!(at(1_000_200).expect("last sample").target, [0.38, 0.03]);
        assert_eq!(at(1_000_099), None, "before the first sample");
        assert_eq!(at(1_000_201), None, "after the last");
    }
}
