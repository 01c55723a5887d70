//! The ground truth CSV `khepera-emu --truth FILE` writes, read back and sampled at
//! any instant of the trackers' clock.
//!
//! The header is `time_s,clock_s,target_x_m,target_y_m` then, per robot,
//! `r<id>_x_m,r<id>_y_m,r<id>_heading_rad,r<id>_in_view`; one row per 0.1 s of world
//! time. `clock_s` is the same instant on the trackers' clock (seconds since
//! `ROBOT_CLOCK_EPOCH_UNIX_S`), empty in rows written before the world started.
//! Columns are found by name, so their order does not matter.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use thiserror::Error;
use tracker_core::geometry::wrap_angle;
use tracker_core::time::{Span, Time};

use run_record::{Xy, Xyh};

#[derive(Debug, Error)]
pub enum TruthError {
    #[error("cannot read the truth file {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: no complete header line (an empty file, or not a truth CSV)")]
    NoHeader { path: PathBuf },
    #[error("{path}:1: {reason} (is it a khepera-emu --truth file?)")]
    Header { path: PathBuf, reason: String },
    #[error("{path}:{line}: {found} cells where the header has {expected}")]
    Cells {
        path: PathBuf,
        line: usize,
        found: usize,
        expected: usize,
    },
    #[error("{path}:{line}: column {column}: '{text}' {reason}")]
    Cell {
        path: PathBuf,
        line: usize,
        column: String,
        text: String,
        reason: &'static str,
    },
    #[error(
        "{path}:{line}: clock_s {clock} is not after the previous row's {previous}: the rows must go forward in time"
    )]
    NotForward {
        path: PathBuf,
        line: usize,
        clock: Time,
        previous: Time,
    },
    #[error(
        "{path}: no row has a clock_s value ({rows} rows): without the trackers' clock the truth cannot be lined up with the records (a khepera-emu older than the clock_s column, or the world never started)"
    )]
    NoClock { path: PathBuf, rows: usize },
}

/// One row with a clock: robots in the file's robot order.
#[derive(Debug, Clone, PartialEq)]
struct Row {
    clock: Time,
    time_s: f64,
    target: Xy,
    robots: Vec<Xyh>,
}

/// The truth at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    pub target: Xy,
    /// In the file's robot order (see [`TruthTable::robot_ids`]).
    pub robots: Vec<Xyh>,
}

/// A truth file, loaded and checked.
#[derive(Debug, Clone)]
pub struct TruthTable {
    path: PathBuf,
    robot_ids: Vec<u8>,
    rows: Vec<Row>,
    /// Rows skipped because their clock_s was empty (before the world started).
    pub rows_without_clock: usize,
    /// The line number of a last line cut short (no newline), which was ignored.
    pub partial_last_line: Option<usize>,
}

/// Where a robot's four columns are.
#[derive(Debug, Clone, Copy)]
struct RobotColumns {
    x: usize,
    y: usize,
    heading: usize,
    in_view: usize,
}

impl TruthTable {
    pub fn load(path: &Path) -> Result<Self, TruthError> {
        let bytes = std::fs::read(path).map_err(|source| TruthError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        // Lossy: a stray byte then shows in the error of the cell that holds it.
        Self::parse(path, &String::from_utf8_lossy(&bytes))
    }

    /// Parses the text of a truth file; `path` names it in errors.
    pub fn parse(path: &Path, text: &str) -> Result<Self, TruthError> {
        let mut lines: Vec<&str> = text.split('\n').collect();
        // A file ending in a newline splits into a last empty piece; one that does not
        // ends in a line the emulator was killed while writing, which is dropped.
        let partial_last_line = match lines.pop() {
            Some(last) if !last.is_empty() => Some(lines.len() + 1),
            _ => None,
        };
        let Some(header) = lines.first() else {
            return Err(TruthError::NoHeader {
                path: path.to_path_buf(),
            });
        };
        let names: Vec<&str> = header.trim_end_matches('\r').split(',').collect();
        let header_error = |reason: String| TruthError::Header {
            path: path.to_path_buf(),
            reason,
        };
        let mut index: HashMap<&str, usize> = HashMap::new();
        for (i, name) in names.iter().enumerate() {
            if index.insert(name.trim(), i).is_some() {
                return Err(header_error(format!("column {name} appears twice")));
            }
        }
        let column = |name: &str| {
            index
                .get(name)
                .copied()
                .ok_or_else(|| header_error(format!("no {name} column")))
        };
        let (time_col, clock_col) = (column("time_s")?, column("clock_s")?);
        let target_cols = [column("target_x_m")?, column("target_y_m")?];
        let mut robot_ids = Vec::new();
        let mut robot_cols = Vec::new();
        for name in &names {
            let Some(id) = name
                .trim()
                .strip_prefix('r')
                .and_then(|rest| rest.strip_suffix("_x_m"))
            else {
                continue;
            };
            let id: u8 = id
                .parse()
                .map_err(|_| header_error(format!("column {name}: '{id}' is not a robot id")))?;
            robot_cols.push(RobotColumns {
                x: column(&format!("r{id}_x_m"))?,
                y: column(&format!("r{id}_y_m"))?,
                heading: column(&format!("r{id}_heading_rad"))?,
                in_view: column(&format!("r{id}_in_view"))?,
            });
            robot_ids.push(id);
        }
        if robot_ids.is_empty() {
            return Err(header_error("no robot columns (r<id>_x_m, ...)".into()));
        }

        let mut rows: Vec<Row> = Vec::new();
        let mut rows_without_clock = 0;
        for (number, line) in lines.iter().enumerate().skip(1) {
            let line_no = number + 1;
            let line = line.trim_end_matches('\r');
            // Blank lines carry nothing (an editor's trailing newline).
            if line.trim().is_empty() {
                continue;
            }
            let cells: Vec<&str> = line.split(',').collect();
            if cells.len() != names.len() {
                return Err(TruthError::Cells {
                    path: path.to_path_buf(),
                    line: line_no,
                    found: cells.len(),
                    expected: names.len(),
                });
            }
            let cell_error = |col: usize, reason: &'static str| TruthError::Cell {
                path: path.to_path_buf(),
                line: line_no,
                column: names[col].to_string(),
                text: cells[col].chars().take(40).collect(),
                reason,
            };
            let number = |col: usize| -> Result<f64, TruthError> {
                match cells[col].trim().parse::<f64>() {
                    Ok(v) if v.is_finite() => Ok(v),
                    _ => Err(cell_error(col, "is not a finite number")),
                }
            };
            let time_s = number(time_col)?;
            let target = [number(target_cols[0])?, number(target_cols[1])?];
            let mut robots = Vec::with_capacity(robot_cols.len());
            for cols in &robot_cols {
                robots.push([number(cols.x)?, number(cols.y)?, number(cols.heading)?]);
                if !matches!(cells[cols.in_view].trim(), "0" | "1") {
                    return Err(cell_error(cols.in_view, "is not 0 or 1"));
                }
            }
            if cells[clock_col].trim().is_empty() {
                rows_without_clock += 1;
                continue;
            }
            let clock = Time::from_secs_f64(number(clock_col)?)
                .map_err(|_| cell_error(clock_col, "is not a time the clock can hold"))?;
            if let Some(previous) = rows.last()
                && clock <= previous.clock
            {
                return Err(TruthError::NotForward {
                    path: path.to_path_buf(),
                    line: line_no,
                    clock,
                    previous: previous.clock,
                });
            }
            rows.push(Row {
                clock,
                time_s,
                target,
                robots,
            });
        }
        if rows.is_empty() {
            return Err(TruthError::NoClock {
                path: path.to_path_buf(),
                rows: rows_without_clock,
            });
        }
        Ok(Self {
            path: path.to_path_buf(),
            robot_ids,
            rows,
            rows_without_clock,
            partial_last_line,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The robots the file has columns for, in its order.
    pub fn robot_ids(&self) -> &[u8] {
        &self.robot_ids
    }

    /// Rows with a clock.
    pub fn samples(&self) -> usize {
        self.rows.len()
    }

    /// The first and last instants on the trackers' clock (there is at least one row).
    pub fn clock_range(&self) -> (Time, Time) {
        let first = self.rows.first().map_or(Time::ZERO, |r| r.clock);
        let last = self.rows.last().map_or(Time::ZERO, |r| r.clock);
        (first, last)
    }

    /// Clock minus world time at the first row: subtracting it puts a clock instant on
    /// the world's time line (0 when the world started).
    pub fn world_offset(&self) -> Span {
        self.rows.first().map_or(Span::ZERO, |row| {
            row.clock - Time::from_secs_f64(row.time_s).unwrap_or(Time::ZERO)
        })
    }

    /// The truth at `clock`, linear between the rows around it (headings the short way
    /// round); None outside the rows' clock range.
    pub fn at(&self, clock: Time) -> Option<Sample> {
        let after = self.rows.partition_point(|r| r.clock <= clock);
        let before = self.rows.get(after.checked_sub(1)?)?;
        if before.clock == clock {
            return Some(Sample {
                target: before.target,
                robots: before.robots.clone(),
            });
        }
        let next = self.rows.get(after)?;
        let f = (clock - before.clock).as_secs_f64() / (next.clock - before.clock).as_secs_f64();
        let lerp = |a: f64, b: f64| a + (b - a) * f;
        Some(Sample {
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

    const HEADER: &str = "time_s,clock_s,target_x_m,target_y_m,r1_x_m,r1_y_m,r1_heading_rad,r1_in_view,r2_x_m,r2_y_m,r2_heading_rad,r2_in_view";

    fn parse(text: &str) -> Result<TruthTable, TruthError> {
        TruthTable::parse(Path::new("truth.csv"), text)
    }

    fn good() -> String {
        format!(
            "{HEADER}\n\
             0.000,,0.4,0.0,0.36,-0.2,1.5,1,0.45,-0.2,1.6,1\n\
             0.100,1000.100000,0.4,0.01,0.36,-0.19,3.1,1,0.45,-0.2,1.6,0\n\
             0.200,1000.200000,0.38,0.03,0.38,-0.17,-3.1,1,0.47,-0.2,1.6,1\n"
        )
    }

    #[test]
    fn a_good_file_reads_with_its_robots_and_clock() {
        let table = parse(&good()).expect("good");
        assert_eq!(table.robot_ids(), &[1, 2]);
        assert_eq!(table.samples(), 2);
        assert_eq!(
            table.rows_without_clock, 1,
            "the row before the world started"
        );
        assert_eq!(table.partial_last_line, None);
        assert_eq!(
            table.clock_range(),
            (Time::from_millis(1_000_100), Time::from_millis(1_000_200))
        );
        assert_eq!(table.world_offset(), Span::from_millis(1_000_000));
        // Columns are found by name: the same file with the robots' groups swapped.
        let swapped = good().replace(
            "r1_x_m,r1_y_m,r1_heading_rad,r1_in_view,r2_x_m,r2_y_m,r2_heading_rad,r2_in_view",
            "r2_x_m,r2_y_m,r2_heading_rad,r2_in_view,r1_x_m,r1_y_m,r1_heading_rad,r1_in_view",
        );
        let table = parse(&swapped).expect("swapped");
        assert_eq!(table.robot_ids(), &[2, 1]);
    }

    #[test]
    fn a_last_line_cut_short_is_ignored_but_a_bad_line_before_it_is_not() {
        let cut = format!("{}0.300,1000.3000", good());
        let table = parse(&cut).expect("a killed emulator's file");
        assert_eq!(table.samples(), 2);
        assert_eq!(table.partial_last_line, Some(5));
        // A cut number that still parses is dropped too: no newline, no row.
        let cut_cleanly = format!(
            "{}0.300,1000.3,0.4,0.1,0.3,-0.1,1.5,1,0.4,-0.2,1.6,1",
            good()
        );
        assert_eq!(parse(&cut_cleanly).expect("cut").samples(), 2);
        // The same short line with its newline is an error naming the line.
        let short = format!("{}0.300,1000.3000\n", good());
        let error = parse(&short).expect_err("short row");
        assert!(
            matches!(
                error,
                TruthError::Cells {
                    line: 5,
                    found: 2,
                    expected: 12,
                    ..
                }
            ),
            "{error}"
        );
        assert!(error.to_string().starts_with("truth.csv:5: "), "{error}");
    }

    #[test]
    fn a_bad_cell_is_named_by_line_and_column() {
        let bad = good().replace("0.38,-0.17", "0.38,abc");
        let error = parse(&bad).expect_err("bad cell");
        assert_eq!(
            error.to_string(),
            "truth.csv:4: column r1_y_m: 'abc' is not a finite number"
        );
        let bad_view = good().replace("1.6,0\n", "1.6,yes\n");
        let error = parse(&bad_view).expect_err("bad in-view");
        assert!(
            error.to_string().contains("truth.csv:3: column r2_in_view"),
            "{error}"
        );
        let backwards = good().replace("0.200,1000.200000", "0.200,1000.050000");
        assert!(matches!(
            parse(&backwards),
            Err(TruthError::NotForward { line: 4, .. })
        ));
        let nan = good().replace("1000.200000", "NaN");
        assert!(matches!(parse(&nan), Err(TruthError::Cell { line: 4, .. })));
    }

    #[test]
    fn a_file_without_clock_values_or_header_columns_is_refused() {
        let no_clock = format!(
            "{HEADER}\n0.000,,0.4,0.0,0.36,-0.2,1.5,1,0.45,-0.2,1.6,1\n0.100,,0.4,0.0,0.36,-0.2,1.5,1,0.45,-0.2,1.6,1\n"
        );
        let error = parse(&no_clock).expect_err("no clock");
        assert!(
            matches!(error, TruthError::NoClock { rows: 2, .. }),
            "{error}"
        );
        assert!(error.to_string().contains("clock_s"), "{error}");
        let old = good().replace("time_s,clock_s,", "time_s,");
        let error = parse(&old).expect_err("no clock column");
        assert!(error.to_string().contains("no clock_s column"), "{error}");
        let half = good().replace(",r2_heading_rad", ",r2_heading");
        let error = parse(&half).expect_err("a robot without its heading");
        assert!(error.to_string().contains("r2_heading_rad"), "{error}");
        assert!(matches!(parse(""), Err(TruthError::NoHeader { .. })));
        assert!(matches!(parse(HEADER), Err(TruthError::NoHeader { .. })));
    }

    #[test]
    fn samples_are_linear_between_rows_and_headings_go_the_short_way() {
        let table = parse(&good()).expect("good");
        let at = |ms: i64| table.at(Time::from_millis(ms));
        let exact = at(1_000_100).expect("a row");
        assert_eq!(exact.target, [0.4, 0.01]);
        assert_eq!(exact.robots[1], [0.45, -0.2, 1.6]);
        let quarter = at(1_000_125).expect("between rows");
        assert!((quarter.target[0] - 0.395).abs() < 1e-12, "{quarter:?}");
        assert!((quarter.target[1] - 0.015).abs() < 1e-12);
        assert!((quarter.robots[0][1] - -0.185).abs() < 1e-12);
        // 3.1 to -3.1 is 0.083 rad through pi, not 6.2 rad back through 0.
        let step = 2.0 * std::f64::consts::PI - 6.2;
        assert!(
            (quarter.robots[0][2] - (3.1 + step / 4.0)).abs() < 1e-12,
            "{quarter:?}"
        );
        assert_eq!(at(1_000_200).expect("last row").target, [0.38, 0.03]);
        assert_eq!(at(1_000_099), None, "before the first clocked row");
        assert_eq!(at(1_000_201), None, "after the last");
    }
}
