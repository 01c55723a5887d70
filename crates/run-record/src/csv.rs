//! CSV exports of the record: `run.csv`, wide (one row per tick, every robot's columns
//! side by side, as spreadsheets like it), and `run_long.csv`, long (one row per robot
//! and tick, as pandas or Stone Soup like it). Both stream: a tick is written when the
//! next one starts.

use std::fmt::Write as _;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::{Bearing, Cycle, Entry, Happening, RecordError, Sink, Truth, Xy, Xyh};
use tracker_core::time::Time;

/// One robot's part of a tick.
#[derive(Debug, Clone, Default)]
struct RobotPart {
    cycle: Option<Cycle>,
    /// The tick's last fix: (bearing time, position).
    fix: Option<(Time, Xy)>,
    plan_start: Option<Xy>,
    events: Vec<String>,
}

#[derive(Debug, Clone)]
struct TickRows {
    time: Time,
    truth: Option<Truth>,
    robots: Vec<RobotPart>,
}

/// Which of the two shapes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    Wide,
    Long,
}

/// Writes a CSV export as entries arrive.
pub struct CsvExport<W: Write> {
    layout: Layout,
    path: PathBuf,
    out: W,
    robot_ids: Vec<u8>,
    open: Option<TickRows>,
    line: String,
}

const ROBOT_COLUMNS: [&str; 19] = [
    "true_x_m",
    "true_y_m",
    "true_heading_rad",
    "odo_x_m",
    "odo_y_m",
    "odo_heading_rad",
    "alpha_rad",
    "estimate_x_m",
    "estimate_y_m",
    "fix_time_s",
    "fix_x_m",
    "fix_y_m",
    "reference_x_m",
    "reference_y_m",
    "plan_start_x_m",
    "plan_start_y_m",
    "wheel_left",
    "wheel_right",
    "events",
];

fn push_opt(line: &mut String, value: Option<f64>) {
    line.push(',');
    if let Some(v) = value {
        // Fixed precision keeps the file identical for identical runs.
        let _ = write!(line, "{v:.6}");
    }
}

fn push_xy(line: &mut String, xy: Option<Xy>) {
    push_opt(line, xy.map(|p| p[0]));
    push_opt(line, xy.map(|p| p[1]));
}

fn push_xyh(line: &mut String, pose: Option<Xyh>) {
    push_xy(line, pose.map(|p| [p[0], p[1]]));
    push_opt(line, pose.map(|p| p[2]));
}

/// The event text of a record entry, for the CSV's last column.
pub fn event_text(what: &Happening) -> Option<String> {
    what.text()
}

impl CsvExport<std::io::BufWriter<std::fs::File>> {
    pub fn create(path: &Path, layout: Layout, robot_ids: &[u8]) -> Result<Self, RecordError> {
        let file = std::fs::File::create(path).map_err(|source| RecordError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        CsvExport::new(path, std::io::BufWriter::new(file), layout, robot_ids)
    }
}

impl<W: Write> CsvExport<W> {
    /// Writes the header line at once; `path` names the output in errors.
    pub fn new(path: &Path, out: W, layout: Layout, robot_ids: &[u8]) -> Result<Self, RecordError> {
        let mut export = Self {
            layout,
            path: path.to_path_buf(),
            out,
            robot_ids: robot_ids.to_vec(),
            open: None,
            line: String::new(),
        };
        let mut header = String::new();
        match layout {
            Layout::Wide => {
                header.push_str("time_s,target_x_m,target_y_m");
                for id in robot_ids {
                    for column in ROBOT_COLUMNS {
                        let _ = write!(header, ",r{id}_{column}");
                    }
                }
            }
            Layout::Long => {
                header.push_str("time_s,robot,target_x_m,target_y_m");
                for column in ROBOT_COLUMNS {
                    let _ = write!(header, ",{column}");
                    if column == "alpha_rad" {
                        header.push_str(",sigma_rad");
                    }
                    if column == "estimate_y_m" {
                        header.push_str(concat!(
                            ",estimate_vx_mps,estimate_vy_mps",
                            ",estimate_xx_m2,estimate_xy_m2,estimate_yy_m2"
                        ));
                    }
                }
            }
        }
        export.write_line(&header)?;
        Ok(export)
    }

    fn write_line(&mut self, line: &str) -> Result<(), RecordError> {
        writeln!(self.out, "{line}").map_err(|source| RecordError::Io {
            path: self.path.clone(),
            source,
        })
    }

    fn part(&mut self, time: Time, robot: u8) -> Option<&mut RobotPart> {
        let index = self.robot_ids.iter().position(|&id| id == robot)?;
        Some(&mut self.tick(time).ok()?.robots[index])
    }

    fn tick(&mut self, time: Time) -> Result<&mut TickRows, RecordError> {
        if self.open.as_ref().is_some_and(|t| t.time != time) {
            self.close_tick()?;
        }
        let robots = self.robot_ids.len();
        Ok(self.open.get_or_insert_with(|| TickRows {
            time,
            truth: None,
            robots: vec![RobotPart::default(); robots],
        }))
    }

    fn robot_fields(line: &mut String, tick: &TickRows, index: usize, sigma: bool) {
        let true_pose = tick
            .truth
            .as_ref()
            .and_then(|t| t.robots.get(index))
            .copied();
        push_xyh(line, true_pose);
        let part = &tick.robots[index];
        let cycle = part.cycle.as_ref();
        push_xyh(line, cycle.map(|c| c.odometry));
        let seen = cycle.and_then(|c| match c.bearing {
            Bearing::Seen {
                alpha_rad,
                sigma_rad,
            } => Some((alpha_rad, sigma_rad)),
            Bearing::NotSeen { .. } => None,
        });
        push_opt(line, seen.map(|s| s.0));
        if sigma {
            push_opt(line, seen.map(|s| s.1));
        }
        let estimate = cycle.and_then(|c| c.estimate.as_ref());
        push_xy(line, estimate.map(|e| e.position));
        if sigma {
            // The long layout is the one analyses read: the filter's velocity and
            // covariance say what it believed and how sure it was, to check against
            // the truth.
            push_xy(line, estimate.map(|e| e.velocity));
            let covariance = estimate.and_then(|e| e.covariance);
            for entry in 0..3 {
                push_opt(line, covariance.map(|c| c[entry]));
            }
        }
        push_opt(line, part.fix.map(|(t, _)| t.as_secs_f64()));
        push_xy(line, part.fix.map(|(_, p)| p));
        push_xy(line, cycle.and_then(|c| c.reference));
        push_xy(line, part.plan_start);
        for wheel in [cycle.map(|c| c.wheels[0]), cycle.map(|c| c.wheels[1])] {
            line.push(',');
            if let Some(units) = wheel {
                let _ = write!(line, "{units}");
            }
        }
        line.push(',');
        if !part.events.is_empty() {
            // Quoted, with quotes doubled, so any event text is one field.
            let joined = part.events.join("; ").replace('"', "\"\"");
            let _ = write!(line, "\"{joined}\"");
        }
    }

    fn close_tick(&mut self) -> Result<(), RecordError> {
        let Some(tick) = self.open.take() else {
            return Ok(());
        };
        let mut line = std::mem::take(&mut self.line);
        let result = match self.layout {
            Layout::Wide => {
                line.clear();
                let _ = write!(line, "{:.3}", tick.time.as_secs_f64());
                push_xy(&mut line, tick.truth.as_ref().map(|t| t.target));
                for index in 0..tick.robots.len() {
                    Self::robot_fields(&mut line, &tick, index, false);
                }
                self.write_line(&line)
            }
            Layout::Long => (0..tick.robots.len())
                .filter(|&i| tick.robots[i].cycle.is_some())
                .try_for_each(|index| {
                    line.clear();
                    let _ = write!(
                        line,
                        "{:.3},{}",
                        tick.time.as_secs_f64(),
                        self.robot_ids[index]
                    );
                    push_xy(&mut line, tick.truth.as_ref().map(|t| t.target));
                    Self::robot_fields(&mut line, &tick, index, true);
                    self.write_line(&line)
                }),
        };
        self.line = line;
        result
    }
}

impl<W: Write> Sink for CsvExport<W> {
    fn record(&mut self, entry: &Entry) -> Result<(), RecordError> {
        let Some(time) = entry.time() else {
            return Ok(());
        };
        match entry {
            Entry::Header(_) | Entry::Forged(_) => {}
            Entry::Truth(truth) => self.tick(time)?.truth = Some(truth.clone()),
            Entry::Cycle(cycle) => {
                self.tick(time)?;
                if let Some(part) = self.part(time, cycle.robot) {
                    part.cycle = Some(cycle.clone());
                }
            }
            Entry::Fix(fix) => {
                self.tick(time)?;
                if let Some(part) = self.part(time, fix.robot) {
                    part.fix = Some((fix.fix_time, fix.position));
                }
            }
            Entry::Plan(plan) => {
                self.tick(time)?;
                if let Some(part) = self.part(time, plan.robot) {
                    part.plan_start = Some([plan.midpoint_start[0], plan.midpoint_start[1]]);
                }
            }
            Entry::Event(event) => {
                self.tick(time)?;
                if let (Some(text), Some(part)) =
                    (event_text(&event.what), self.part(time, event.robot))
                {
                    part.events.push(text);
                }
            }
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), RecordError> {
        self.close_tick()?;
        self.out.flush().map_err(|source| RecordError::Io {
            path: self.path.clone(),
            source,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Event, Fix};

    fn cycle(robot: u8, time: Time, alpha: Option<f64>) -> Entry {
        Entry::Cycle(Cycle {
            robot,
            time,
            encoders: [0, 0],
            odometry: [0.1, 0.2, 0.3],
            bearing: match alpha {
                Some(alpha_rad) => Bearing::Seen {
                    alpha_rad,
                    sigma_rad: 0.01,
                },
                None => Bearing::NotSeen {
                    reason: Some(tracker_core::bearing::NoTarget::Saturated),
                },
            },
            estimate: None,
            reference: None,
            wheels: [3, -4],
        })
    }

    /// The cycle with an estimate whose covariance entries are 1, 2 and 3 mm^2.
    fn with_estimate(mut entry: Entry) -> Entry {
        if let Entry::Cycle(cycle) = &mut entry {
            cycle.estimate = Some(crate::Estimate {
                time: cycle.time,
                position: [0.002, 0.198],
                velocity: [0.0, 0.01],
                covariance: Some([1e-6, 2e-6, 3e-6]),
            });
        }
        entry
    }

    fn export(layout: Layout, entries: &[Entry]) -> String {
        let mut out = Vec::new();
        let mut csv =
            CsvExport::new(Path::new("test.csv"), &mut out, layout, &[1, 2]).expect("header");
        for entry in entries {
            csv.record(entry).expect("record");
        }
        csv.flush().expect("flush");
        drop(csv);
        String::from_utf8(out).expect("UTF-8")
    }

    fn run() -> Vec<Entry> {
        let t0 = Time::ZERO;
        let t1 = Time::from_millis(50);
        vec![
            Entry::Truth(Truth {
                time: t0,
                target: [0.0, 0.2],
                robots: vec![[-0.045, 0.0, 0.0], [0.045, 0.0, 0.0]],
            }),
            cycle(1, t0, Some(0.2)),
            cycle(2, t0, None),
            Entry::Truth(Truth {
                time: t1,
                target: [0.0, 0.21],
                robots: vec![[-0.045, 0.0, 0.0], [0.045, 0.0, 0.0]],
            }),
            with_estimate(cycle(1, t1, Some(0.21))),
            Entry::Fix(Fix {
                robot: 1,
                time: t1,
                fix_time: t0,
                position: [0.001, 0.199],
                robots: vec![1, 2],
            }),
            Entry::Event(Event {
                robot: 1,
                time: t1,
                // Text with quotes in it, as an earlier record may hold.
                what: Happening::Earlier(crate::legacy::Happening::TargetLost {
                    reason: "say \"no\"".into(),
                }),
            }),
        ]
    }

    #[test]
    fn wide_has_one_row_per_tick_and_every_robots_columns() {
        let text = export(Layout::Wide, &run());
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3, "{text}");
        assert_eq!(lines[0].split(',').count(), 3 + 2 * ROBOT_COLUMNS.len());
        assert!(lines[0].starts_with("time_s,target_x_m,target_y_m,r1_true_x_m"));
        assert!(
            lines[1].starts_with("0.000,0.000000,0.200000,-0.045000"),
            "{}",
            lines[1]
        );
        // Robot 2 did not run at t1: its cycle columns are empty, its truth is not.
        assert!(
            lines[2].contains(",0.000000,0.001000,0.199000,"),
            "fix at t0: {}",
            lines[2]
        );
        assert!(lines[2].ends_with(",,,,,,,,,,,,,,,,"), "{}", lines[2]);
        assert!(text.contains("\"target lost: say \"\"no\"\"\""), "{text}");
    }

    #[test]
    fn long_has_one_row_per_robot_cycle_with_sigma() {
        let text = export(Layout::Long, &run());
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 4, "{text}");
        assert_eq!(
            lines[0].split(',').count(),
            4 + ROBOT_COLUMNS.len() + 6,
            "{}",
            lines[0]
        );
        assert!(lines[0].contains(",alpha_rad,sigma_rad,"));
        assert!(lines[0].contains(
            ",estimate_x_m,estimate_y_m,estimate_vx_mps,estimate_vy_mps,estimate_xx_m2,"
        ));
        assert!(lines[0].contains(",estimate_yy_m2,fix_time_s,"));
        // No estimate: its seven columns are empty; with one, its velocity and
        // covariance follow it.
        assert!(lines[1].contains(",0.010000,,,,,,,,"), "{}", lines[1]);
        assert!(
            lines[3].contains(",0.002000,0.198000,0.000000,0.010000,0.000001,0.000002,0.000003,"),
            "{}",
            lines[3]
        );
        assert!(lines[1].starts_with("0.000,1,"));
        assert!(lines[1].contains(",0.200000,0.010000,"), "{}", lines[1]);
        assert!(lines[2].starts_with("0.000,2,"));
        assert!(lines[3].starts_with("0.050,1,"));
    }
}
