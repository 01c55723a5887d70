//! Reading a run directory back: the record and `config.toml`.

use std::collections::HashMap;
use std::path::Path;

use team_file::{RobotConfig, Team};
use tracker_core::planning::{FormationConfig, Role};
use tracker_core::tracker::TrackerConfig;

use super::PlotError;
use run_record::{Bearing, CameraView, Entry, EventKind, RecordError, RecordReader, Sink};
use tracker_core::time::{Span, Time};

/// A point in the plane, metres.
pub type P = (f64, f64);

/// One robot's series, one entry per tick.
#[derive(Debug, Clone)]
pub struct RobotSeries {
    pub id: u8,
    /// Ground truth position (simulation only).
    pub truth: Vec<Option<P>>,
    pub true_heading: Vec<Option<f64>>,
    pub odometry: Vec<Option<P>>,
    pub odometry_heading: Vec<Option<f64>>,
    /// The relative bearing alpha the camera gave, when it saw the target.
    pub bearing: Vec<Option<f64>>,
    pub estimate: Vec<Option<P>>,
    pub reference: Vec<Option<P>>,
    /// The row is an event tick t_k (planned or held, or a plan start recorded).
    pub event_tick: Vec<bool>,
}

impl RobotSeries {
    /// The robot's position: ground truth when the run has it, else odometry.
    pub fn position(&self, row: usize) -> Option<P> {
        if self.has_truth() {
            self.truth[row]
        } else {
            self.odometry[row]
        }
    }

    /// The robot's heading, from the same source as [`position`](Self::position).
    pub fn heading(&self, row: usize) -> Option<f64> {
        if self.has_truth() {
            self.true_heading[row]
        } else {
            self.odometry_heading[row]
        }
    }

    pub fn has_truth(&self) -> bool {
        self.truth.iter().any(Option::is_some)
    }
}

/// The whole run, tick by tick.
#[derive(Debug, Clone)]
pub struct Run {
    /// The robots' camera, from the record's header.
    pub camera: CameraView,
    /// Each row's time stamp, exact; `time` is the same in seconds, for drawing.
    pub stamps: Vec<Time>,
    pub time: Vec<f64>,
    pub target: Vec<Option<P>>,
    pub robots: Vec<RobotSeries>,
}

impl Run {
    pub fn has_target_truth(&self) -> bool {
        self.target.iter().any(Option::is_some)
    }

    pub fn duration_s(&self) -> f64 {
        match (self.time.first(), self.time.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        }
    }

    pub fn robot(&self, id: u8) -> Option<&RobotSeries> {
        self.robots.iter().find(|r| r.id == id)
    }

    /// Number of rows within `seconds` of the first (inclusive).
    pub fn rows_within(&self, seconds: f64) -> usize {
        let (Some(&first), Ok(span)) = (self.stamps.first(), Span::from_secs_f64(seconds)) else {
            return 0;
        };
        self.stamps.partition_point(|&t| t <= first + span)
    }

    /// The first row at or after `fraction` of the run (0 to 1) among `rows`.
    pub fn first_row_from(&self, rows: &[usize], fraction: f64) -> Option<usize> {
        let (first, last) = (*self.stamps.first()?, *self.stamps.last()?);
        let goal = first + Span::from_micros(((last - first).as_micros() as f64 * fraction) as i64);
        rows.iter().copied().find(|&i| self.stamps[i] >= goal)
    }
}

/// What the figures need from the configuration.
#[derive(Debug, Clone)]
pub struct Setup {
    pub formation: FormationConfig,
    pub roles: HashMap<u8, Role>,
}

impl Setup {
    /// The robot's role: from the configuration, else left for id 1 and right otherwise.
    pub fn role(&self, id: u8) -> Role {
        self.roles
            .get(&id)
            .copied()
            .unwrap_or(if id == 1 { Role::Left } else { Role::Right })
    }

    fn from_parts(tracker: &TrackerConfig, robots: &[RobotConfig]) -> Self {
        Self {
            formation: tracker.formation,
            roles: robots.iter().map(|r| (r.id, r.role)).collect(),
        }
    }
}

/// Reads `config.toml`, the team file the run wrote. A missing file falls back to the
/// tracker's defaults.
pub fn load_setup(path: &Path) -> Result<Setup, PlotError> {
    if !path.exists() {
        tracing::warn!("{} not found: using the default formation", path.display());
        return Ok(Setup::from_parts(&TrackerConfig::default(), &[]));
    }
    let team = Team::load(path).map_err(|e| PlotError::Config {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    Ok(Setup::from_parts(&team.tracker, &team.robots))
}

/// Gathers the record into per-tick series: one row per tick (one time stamp).
struct RunBuilder {
    robot_ids: Vec<u8>,
    run: Run,
}

impl RunBuilder {
    fn new(robot_ids: Vec<u8>, camera: CameraView) -> Self {
        let robots = robot_ids
            .iter()
            .map(|&id| RobotSeries {
                id,
                truth: Vec::new(),
                true_heading: Vec::new(),
                odometry: Vec::new(),
                odometry_heading: Vec::new(),
                bearing: Vec::new(),
                estimate: Vec::new(),
                reference: Vec::new(),
                event_tick: Vec::new(),
            })
            .collect();
        Self {
            robot_ids,
            run: Run {
                camera,
                stamps: Vec::new(),
                time: Vec::new(),
                target: Vec::new(),
                robots,
            },
        }
    }

    /// The row of `time`, opening a new one when time moves on.
    fn row(&mut self, time: Time) -> usize {
        if self.run.stamps.last() != Some(&time) {
            self.run.stamps.push(time);
            self.run.time.push(time.as_secs_f64());
            self.run.target.push(None);
            for robot in &mut self.run.robots {
                robot.truth.push(None);
                robot.true_heading.push(None);
                robot.odometry.push(None);
                robot.odometry_heading.push(None);
                robot.bearing.push(None);
                robot.estimate.push(None);
                robot.reference.push(None);
                robot.event_tick.push(false);
            }
        }
        self.run.time.len() - 1
    }

    fn robot(&mut self, id: u8) -> Option<&mut RobotSeries> {
        let index = self.robot_ids.iter().position(|&r| r == id)?;
        self.run.robots.get_mut(index)
    }
}

impl Sink for RunBuilder {
    fn record(&mut self, entry: &Entry) -> Result<(), RecordError> {
        let Some(time) = entry.time() else {
            return Ok(());
        };
        let row = self.row(time);
        match entry {
            Entry::Header(_) | Entry::Fix(_) | Entry::Forged(_) => {}
            Entry::Truth(truth) => {
                self.run.target[row] = Some((truth.target[0], truth.target[1]));
                for (robot, pose) in self.run.robots.iter_mut().zip(&truth.robots) {
                    robot.truth[row] = Some((pose[0], pose[1]));
                    robot.true_heading[row] = Some(pose[2]);
                }
            }
            Entry::Cycle(cycle) => {
                if let Some(robot) = self.robot(cycle.robot) {
                    robot.odometry[row] = Some((cycle.odometry[0], cycle.odometry[1]));
                    robot.odometry_heading[row] = Some(cycle.odometry[2]);
                    robot.bearing[row] = match cycle.bearing {
                        Bearing::Seen { alpha_rad, .. } => Some(alpha_rad),
                        Bearing::NotSeen { .. } => None,
                    };
                    robot.estimate[row] = cycle
                        .estimate
                        .as_ref()
                        .map(|e| (e.position[0], e.position[1]));
                    robot.reference[row] = cycle.reference.map(|r| (r[0], r[1]));
                }
            }
            Entry::Plan(plan) => {
                if let Some(robot) = self.robot(plan.robot) {
                    robot.event_tick[row] = true;
                }
            }
            Entry::Event(event) => {
                let at_event = matches!(event.what.kind(), EventKind::Planned | EventKind::Held);
                if let Some(robot) = self.robot(event.robot) {
                    robot.event_tick[row] |= at_event;
                }
            }
        }
        Ok(())
    }
}

/// Reads a run's record into per-tick series.
pub fn load_run(path: &Path) -> Result<Run, PlotError> {
    let mut reader = RecordReader::open(path)?;
    let header = reader.header()?;
    if header.robot_ids.is_empty() {
        return Err(PlotError::NoRobots {
            path: path.to_path_buf(),
        });
    }
    let mut builder = RunBuilder::new(header.robot_ids, header.camera);
    while let Some(entry) = reader.next_entry()? {
        builder.record(&entry)?;
    }
    // Said whatever the log level: figures of a damaged record are not a good run's.
    let status = reader.status();
    if !status.is_complete() {
        eprintln!(
            "warning: {}: {status}; the figures show what it holds",
            path.display()
        );
    }
    if builder.run.time.is_empty() {
        return Err(PlotError::NoRows {
            path: path.to_path_buf(),
        });
    }
    Ok(builder.run)
}
