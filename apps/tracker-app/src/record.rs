//! What a run recorded, tick by tick, and its CSV form.

use std::fmt::Write as _;
use std::io::Write;

use tracker_core::estimation::TargetEstimate;
use tracker_core::geometry::{Point2, Pose};
use tracker_core::planning::EventPlan;
use tracker_core::robot::WheelCommand;
use tracker_core::tracker::{FixRecord, StepOutput, TrackerEvent};

/// One robot's cycle as its tracker saw it.
#[derive(Debug, Clone)]
pub struct RobotTick {
    pub odometry: Pose,
    /// Measured relative bearing alpha, when the camera saw the target.
    pub bearing: Option<f64>,
    pub fixes: Vec<FixRecord>,
    pub estimate: Option<TargetEstimate>,
    /// Where the plan says the robot should be now.
    pub reference: Option<Point2<f64>>,
    pub plan: Option<EventPlan>,
    pub wheels: WheelCommand,
    pub events: Vec<TrackerEvent>,
}

impl RobotTick {
    /// What a tracker cycle's output contributes to the record.
    pub fn from_output(output: StepOutput) -> Self {
        Self {
            odometry: output.pose,
            bearing: output.bearing.ok(),
            fixes: output.fixes,
            estimate: output.estimate,
            reference: output.control.map(|c| c.reference),
            plan: output.plan,
            wheels: output.wheels,
            events: output.events,
        }
    }
}

/// Ground truth at one tick (simulation only).
#[derive(Debug, Clone)]
pub struct Truth {
    pub target: Point2<f64>,
    pub robots: Vec<Pose>,
}

#[derive(Debug, Clone)]
pub struct Tick {
    pub time_s: f64,
    pub truth: Option<Truth>,
    /// Per robot, in scenario order; None when the robot's loop did not run this tick.
    pub robots: Vec<Option<RobotTick>>,
}

#[derive(Debug, Clone, Default)]
pub struct RunRecord {
    pub robot_ids: Vec<u8>,
    pub ticks: Vec<Tick>,
}

fn push_opt(line: &mut String, value: Option<f64>) {
    line.push(',');
    if let Some(v) = value {
        // Fixed precision keeps the file identical for identical runs.
        let _ = write!(line, "{v:.6}");
    }
}

fn push_point(line: &mut String, point: Option<Point2<f64>>) {
    push_opt(line, point.map(|p| p.x));
    push_opt(line, point.map(|p| p.y));
}

fn push_pose(line: &mut String, pose: Option<Pose>) {
    push_point(line, pose.map(|p| p.position));
    push_opt(line, pose.map(|p| p.heading));
}

impl RunRecord {
    pub fn csv_header(&self) -> String {
        let mut header = String::from("time_s,target_x_m,target_y_m");
        for id in &self.robot_ids {
            for column in [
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
            ] {
                let _ = write!(header, ",r{id}_{column}");
            }
        }
        header
    }

    /// Writes the whole run as CSV, one row per control tick.
    pub fn write_csv(&self, out: &mut impl Write) -> std::io::Result<()> {
        writeln!(out, "{}", self.csv_header())?;
        for tick in &self.ticks {
            let mut line = format!("{:.3}", tick.time_s);
            push_point(&mut line, tick.truth.as_ref().map(|t| t.target));
            for (index, robot) in tick.robots.iter().enumerate() {
                let true_pose = tick
                    .truth
                    .as_ref()
                    .and_then(|t| t.robots.get(index))
                    .copied();
                push_pose(&mut line, true_pose);
                let r = robot.as_ref();
                push_pose(&mut line, r.map(|r| r.odometry));
                push_opt(&mut line, r.and_then(|r| r.bearing));
                push_point(&mut line, r.and_then(|r| r.estimate).map(|e| e.position));
                let fix = r.and_then(|r| r.fixes.last());
                push_opt(&mut line, fix.map(|f| f.time_s));
                push_point(&mut line, fix.map(|f| f.position));
                push_point(&mut line, r.and_then(|r| r.reference));
                push_point(
                    &mut line,
                    r.and_then(|r| r.plan).map(|p| p.midpoint_start.position),
                );
                for wheel in [r.map(|r| r.wheels.left), r.map(|r| r.wheels.right)] {
                    line.push(',');
                    if let Some(units) = wheel {
                        let _ = write!(line, "{units}");
                    }
                }
                line.push(',');
                if let Some(r) = r
                    && !r.events.is_empty()
                {
                    // Quoted, with quotes doubled, so any event text is one field.
                    let joined = r
                        .events
                        .iter()
                        .map(|e| e.to_string())
                        .collect::<Vec<_>>()
                        .join("; ")
                        .replace('"', "\"\"");
                    let _ = write!(line, "\"{joined}\"");
                }
            }
            writeln!(out, "{line}")?;
        }
        Ok(())
    }
}
