//! The record as MCAP with Foxglove's well-known schemas, for watching a run in
//! Foxglove (`run.mcap`; `foxglove/layout.json` in the repository arranges the panels).
//!
//! Messages are JSON with JSON-schema schemas, which Foxglove reads without protobuf:
//!
//! - `/scene` (`foxglove.SceneUpdate`), once per tick: the target, each robot (the true
//!   pose in simulation, else the odometry) with its heading, its camera's view wedge
//!   and, when it sees the target, its bearing ray; each robot's estimate of the target
//!   (with its covariance ellipse where the estimator gives one), the tick's fixes,
//!   and the arc each robot's last plan gives it.
//! - `/robot<id>/estimate`, `/robot<id>/bearing` (`tracker.*`): numbers to plot.
//! - `/events` (`foxglove.Log`): the record's events as log lines.
//!
//! Foxglove's JSON-schema reader resolves no `$ref`, so the schemas are written out
//! whole by the helpers below.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use serde_json::{Value, json};
use tracker_core::geometry::Pose;
use tracker_core::planning::{Slot, slot_arc};
use tracker_core::time::Time;

use run_record::{
    Bearing, Cycle, Entry, EventKind, Fix, Happening, Header, Plan, RecordError, Sink, Source,
    Truth,
};
use runner::clock::CLOCK_EPOCH_UNIX_S;

/// Chunks small enough that a run killed while writing loses little (a chunk still
/// open is unreadable).
const CHUNK_BYTES: u64 = 128 * 1024;
/// Points along a planned arc.
const ARC_POINTS: usize = 12;
/// Points on a covariance ellipse.
const ELLIPSE_POINTS: usize = 32;

pub const SCENE_TOPIC: &str = "/scene";
pub const EVENTS_TOPIC: &str = "/events";

fn num() -> Value {
    json!({"type": "number"})
}
fn int() -> Value {
    json!({"type": "integer"})
}
fn boolean() -> Value {
    json!({"type": "boolean"})
}
fn string() -> Value {
    json!({"type": "string"})
}
fn object(title: &str, properties: Value) -> Value {
    json!({"title": title, "type": "object", "properties": properties})
}
fn array(items: Value) -> Value {
    json!({"type": "array", "items": items})
}
fn time_schema(title: &str) -> Value {
    object(title, json!({"sec": int(), "nsec": int()}))
}
fn vector3(title: &str) -> Value {
    object(title, json!({"x": num(), "y": num(), "z": num()}))
}
fn pose_schema() -> Value {
    let quaternion = object(
        "foxglove.Quaternion",
        json!({"x": num(), "y": num(), "z": num(), "w": num()}),
    );
    object(
        "foxglove.Pose",
        json!({"position": vector3("foxglove.Vector3"), "orientation": quaternion}),
    )
}
fn color_schema() -> Value {
    object(
        "foxglove.Color",
        json!({"r": num(), "g": num(), "b": num(), "a": num()}),
    )
}
fn one_of(title: &str, values: &[(&str, u32)]) -> Value {
    let alternatives: Vec<Value> = values
        .iter()
        .map(|(name, value)| json!({"title": name, "const": value}))
        .collect();
    json!({"title": title, "oneOf": alternatives})
}

/// foxglove.SceneUpdate, every field Foxglove's schema lists.
pub fn scene_update_schema() -> Value {
    let sized = |title: &str| {
        object(
            title,
            json!({"pose": pose_schema(), "size": vector3("foxglove.Vector3"), "color": color_schema()}),
        )
    };
    let entity = object(
        "foxglove.SceneEntity",
        json!({
            "timestamp": time_schema("time"),
            "frame_id": string(),
            "id": string(),
            "lifetime": time_schema("duration"),
            "frame_locked": boolean(),
            "metadata": array(object("foxglove.KeyValuePair", json!({"key": string(), "value": string()}))),
            "arrows": array(object("foxglove.ArrowPrimitive", json!({
                "pose": pose_schema(), "shaft_length": num(), "shaft_diameter": num(),
                "head_length": num(), "head_diameter": num(), "color": color_schema(),
            }))),
            "cubes": array(sized("foxglove.CubePrimitive")),
            "spheres": array(sized("foxglove.SpherePrimitive")),
            "cylinders": array(object("foxglove.CylinderPrimitive", json!({
                "pose": pose_schema(), "size": vector3("foxglove.Vector3"),
                "bottom_scale": num(), "top_scale": num(), "color": color_schema(),
            }))),
            "lines": array(object("foxglove.LinePrimitive", json!({
                "type": one_of("foxglove.LineType", &[("LINE_STRIP", 0), ("LINE_LOOP", 1), ("LINE_LIST", 2)]),
                "pose": pose_schema(), "thickness": num(), "scale_invariant": boolean(),
                "points": array(vector3("foxglove.Point3")), "color": color_schema(),
                "colors": array(color_schema()), "indices": array(int()),
            }))),
            "triangles": array(object("foxglove.TriangleListPrimitive", json!({
                "pose": pose_schema(), "points": array(vector3("foxglove.Point3")),
                "color": color_schema(), "colors": array(color_schema()), "indices": array(int()),
            }))),
            "texts": array(object("foxglove.TextPrimitive", json!({
                "pose": pose_schema(), "billboard": boolean(), "font_size": num(),
                "scale_invariant": boolean(), "color": color_schema(), "text": string(),
            }))),
            "models": array(object("foxglove.ModelPrimitive", json!({
                "pose": pose_schema(), "scale": vector3("foxglove.Vector3"), "color": color_schema(),
                "override_color": boolean(), "url": string(), "media_type": string(),
                "data": {"type": "string", "contentEncoding": "base64"},
            }))),
        }),
    );
    let deletion = object(
        "foxglove.SceneEntityDeletion",
        json!({
            "timestamp": time_schema("time"),
            "type": one_of("foxglove.SceneEntityDeletionType", &[("MATCHING_ID", 0), ("ALL", 1)]),
            "id": string(),
        }),
    );
    object(
        "foxglove.SceneUpdate",
        json!({"deletions": array(deletion), "entities": array(entity)}),
    )
}

fn log_schema() -> Value {
    object(
        "foxglove.Log",
        json!({
            "timestamp": time_schema("time"),
            "level": one_of("foxglove.LogLevel", &[("UNKNOWN", 0), ("DEBUG", 1), ("INFO", 2), ("WARNING", 3), ("ERROR", 4), ("FATAL", 5)]),
            "message": string(), "name": string(), "file": string(), "line": int(),
        }),
    )
}

fn estimate_schema() -> Value {
    object(
        "tracker.Estimate",
        json!({
            "timestamp": time_schema("time"), "x": num(), "y": num(), "vx": num(), "vy": num(),
            "cov_xx": num(), "cov_xy": num(), "cov_yy": num(), "error_m": num(),
        }),
    )
}

fn bearing_schema() -> Value {
    object(
        "tracker.Bearing",
        json!({
            "timestamp": time_schema("time"), "seen": boolean(), "alpha_rad": num(),
            "sigma_rad": num(), "desired_rad": num(), "reason": string(),
        }),
    )
}

type Rgba = [f64; 4];
const TARGET: Rgba = [0.85, 0.1, 0.1, 1.0];
const ROBOT_COLOURS: [Rgba; 4] = [
    [0.12, 0.47, 0.71, 1.0],
    [1.0, 0.5, 0.05, 1.0],
    [0.17, 0.63, 0.17, 1.0],
    [0.58, 0.4, 0.74, 1.0],
];

fn colour(c: Rgba) -> Value {
    json!({"r": c[0], "g": c[1], "b": c[2], "a": c[3]})
}
fn faded(c: Rgba, alpha: f64) -> Rgba {
    [c[0], c[1], c[2], alpha]
}
fn point(x: f64, y: f64, z: f64) -> Value {
    json!({"x": x, "y": y, "z": z})
}
fn planar_pose(x: f64, y: f64, z: f64, heading: f64) -> Value {
    let half = 0.5 * heading;
    json!({"position": point(x, y, z), "orientation": {"x": 0.0, "y": 0.0, "z": half.sin(), "w": half.cos()}})
}
fn stamp(nanos: u64) -> Value {
    json!({"sec": nanos / 1_000_000_000, "nsec": nanos % 1_000_000_000})
}
fn line(kind: u32, points: Vec<Value>, thickness: f64, c: Rgba) -> Value {
    json!({
        "type": kind, "pose": planar_pose(0.0, 0.0, 0.0, 0.0), "thickness": thickness,
        "scale_invariant": false, "points": points, "color": colour(c), "colors": [], "indices": [],
    })
}
fn entity(nanos: u64, id: &str) -> serde_json::Map<String, Value> {
    let mut map = serde_json::Map::new();
    map.insert("timestamp".into(), stamp(nanos));
    map.insert("frame_id".into(), json!("world"));
    map.insert("id".into(), json!(id));
    map.insert("lifetime".into(), json!({"sec": 0, "nsec": 0}));
    map.insert("frame_locked".into(), json!(false));
    for key in [
        "metadata",
        "arrows",
        "cubes",
        "spheres",
        "cylinders",
        "lines",
        "triangles",
        "texts",
        "models",
    ] {
        map.insert(key.into(), json!([]));
    }
    map
}
fn push(map: &mut serde_json::Map<String, Value>, key: &str, value: Value) {
    if let Some(Value::Array(list)) = map.get_mut(key) {
        list.push(value);
    }
}

/// One tick's entries, gathered until the next tick starts.
#[derive(Debug, Default)]
struct Tick {
    time: Option<Time>,
    truth: Option<Truth>,
    cycles: Vec<Cycle>,
    fixes: Vec<Fix>,
}

/// Writes the record as MCAP as entries arrive.
pub struct McapExport {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    header: Header,
    scene: u16,
    events: u16,
    estimates: Vec<u16>,
    bearings: Vec<u16>,
    sequence: u32,
    open: Tick,
    /// Each robot's latest plan, drawn until the next.
    plans: Vec<Option<Plan>>,
    /// Nanoseconds added to record times: the wall-clock epoch on hardware.
    epoch_nanos: u64,
}

fn mcap_error(path: &Path, error: impl std::fmt::Display) -> RecordError {
    RecordError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::other(error.to_string()),
    }
}

impl McapExport {
    pub fn create(path: &Path, header: &Header) -> Result<Self, RecordError> {
        let file = File::create(path).map_err(|source| RecordError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let fail = |e| mcap_error(path, e);
        let mut writer = mcap::WriteOptions::new()
            .profile("")
            .chunk_size(Some(CHUNK_BYTES))
            .create(BufWriter::new(file))
            .map_err(fail)?;
        let mut channel = |name: &str, schema: Value, topic: &str| -> Result<u16, RecordError> {
            let bytes = serde_json::to_vec(&schema).map_err(|e| mcap_error(path, e))?;
            let id = writer
                .add_schema(name, "jsonschema", &bytes)
                .map_err(fail)?;
            writer
                .add_channel(id, topic, "json", &BTreeMap::new())
                .map_err(fail)
        };
        let scene = channel("foxglove.SceneUpdate", scene_update_schema(), SCENE_TOPIC)?;
        let events = channel("foxglove.Log", log_schema(), EVENTS_TOPIC)?;
        let mut estimates = Vec::new();
        let mut bearings = Vec::new();
        for id in &header.robot_ids {
            estimates.push(channel(
                "tracker.Estimate",
                estimate_schema(),
                &format!("/robot{id}/estimate"),
            )?);
            bearings.push(channel(
                "tracker.Bearing",
                bearing_schema(),
                &format!("/robot{id}/bearing"),
            )?);
        }
        let epoch_nanos = match header.source {
            Source::Hardware { .. } | Source::EmulatorTruth { .. } => {
                CLOCK_EPOCH_UNIX_S * 1_000_000_000
            }
            Source::Simulation { .. } => 0,
        };
        Ok(Self {
            path: path.to_path_buf(),
            writer,
            plans: vec![None; header.robot_ids.len()],
            header: header.clone(),
            scene,
            events,
            estimates,
            bearings,
            sequence: 0,
            open: Tick::default(),
            epoch_nanos,
        })
    }

    fn nanos(&self, time: Time) -> u64 {
        (time.as_micros().max(0) as u64)
            .saturating_mul(1000)
            .saturating_add(self.epoch_nanos)
    }

    fn index_of(&self, robot: u8) -> Option<usize> {
        self.header.robot_ids.iter().position(|&id| id == robot)
    }

    fn write(&mut self, channel: u16, time: Time, message: &Value) -> Result<(), RecordError> {
        let data = serde_json::to_vec(message).map_err(|e| mcap_error(&self.path, e))?;
        let nanos = self.nanos(time);
        self.sequence = self.sequence.wrapping_add(1);
        self.writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence: self.sequence,
                    log_time: nanos,
                    publish_time: nanos,
                },
                &data,
            )
            .map_err(|e| mcap_error(&self.path, e))
    }

    /// The robot's pose to draw: the truth when the run has it.
    fn pose_of(&self, index: usize, cycle: Option<&Cycle>) -> Option<Pose> {
        let truth = self.open.truth.as_ref().and_then(|t| t.robots.get(index));
        truth
            .or(cycle.map(|c| &c.odometry))
            .map(|p| Pose::new(p[0], p[1], p[2]))
    }

    fn scene(&self, nanos: u64) -> Value {
        let mut entities = Vec::new();
        if let Some(truth) = &self.open.truth {
            let mut target = entity(nanos, "target");
            push(
                &mut target,
                "cylinders",
                json!({
                    "pose": planar_pose(truth.target[0], truth.target[1], 0.02, 0.0),
                    "size": point(0.02, 0.02, 0.04), "bottom_scale": 1.0, "top_scale": 1.0,
                    "color": colour(TARGET),
                }),
            );
            entities.push(Value::Object(target));
        }
        let camera = self.header.camera;
        let half_view = 0.5 * camera.field_of_view_rad;
        for (index, &id) in self.header.robot_ids.iter().enumerate() {
            let cycle = self.open.cycles.iter().find(|c| c.robot == id);
            let Some(pose) = self.pose_of(index, cycle) else {
                continue;
            };
            let c = ROBOT_COLOURS[index % ROBOT_COLOURS.len()];
            let mut robot = entity(nanos, &format!("robot{id}"));
            push(
                &mut robot,
                "cylinders",
                json!({
                    "pose": planar_pose(pose.x(), pose.y(), 0.015, 0.0),
                    "size": point(0.07, 0.07, 0.03), "bottom_scale": 1.0, "top_scale": 1.0,
                    "color": colour(faded(c, 0.8)),
                }),
            );
            push(
                &mut robot,
                "arrows",
                json!({
                    "pose": planar_pose(pose.x(), pose.y(), 0.035, pose.heading),
                    "shaft_length": 0.03, "shaft_diameter": 0.004, "head_length": 0.012,
                    "head_diameter": 0.01, "color": colour(c),
                }),
            );
            let lens = pose.position + camera.mount_offset_m * pose.forward();
            let ray = |angle: f64, length: f64| {
                let a = pose.heading + angle;
                point(lens.x + length * a.cos(), lens.y + length * a.sin(), 0.01)
            };
            let apex = point(lens.x, lens.y, 0.01);
            push(
                &mut robot,
                "lines",
                line(
                    1,
                    vec![
                        apex.clone(),
                        ray(half_view, camera.max_range_m),
                        ray(-half_view, camera.max_range_m),
                    ],
                    0.002,
                    faded(c, 0.5),
                ),
            );
            if let Some(Bearing::Seen { alpha_rad, .. }) = cycle.map(|c| &c.bearing) {
                push(
                    &mut robot,
                    "lines",
                    line(2, vec![apex, ray(*alpha_rad, camera.max_range_m)], 0.003, c),
                );
            }
            if let Some(estimate) = cycle.and_then(|c| c.estimate.as_ref()) {
                let [x, y] = estimate.position;
                push(
                    &mut robot,
                    "spheres",
                    json!({"pose": planar_pose(x, y, 0.02, 0.0), "size": point(0.012, 0.012, 0.012), "color": colour(faded(c, 0.6))}),
                );
                if let Some(ellipse) = estimate.covariance.and_then(|cov| ellipse(x, y, cov)) {
                    push(&mut robot, "lines", line(1, ellipse, 0.0015, c));
                }
            }
            for fix in self.open.fixes.iter().filter(|f| f.robot == id) {
                push(
                    &mut robot,
                    "spheres",
                    json!({"pose": planar_pose(fix.position[0], fix.position[1], 0.02, 0.0), "size": point(0.006, 0.006, 0.006), "color": colour([0.1, 0.1, 0.1, 0.8])}),
                );
            }
            if let Some(plan) = &self.plans[index]
                && let Some(slot) = self.header.expectation.slot(index)
            {
                let points = arc_points(plan, slot);
                push(&mut robot, "lines", line(0, points, 0.002, faded(c, 0.7)));
            }
            entities.push(Value::Object(robot));
        }
        json!({"deletions": [], "entities": entities})
    }

    fn close_tick(&mut self) -> Result<(), RecordError> {
        let Some(time) = self.open.time else {
            return Ok(());
        };
        let nanos = self.nanos(time);
        let scene = self.scene(nanos);
        self.write(self.scene, time, &scene)?;
        let cycles = std::mem::take(&mut self.open.cycles);
        for cycle in &cycles {
            let Some(index) = self.index_of(cycle.robot) else {
                continue;
            };
            let desired = self.header.expectation.desired_bearings.get(index).copied();
            let (seen, alpha, sigma, reason) = match &cycle.bearing {
                Bearing::Seen {
                    alpha_rad,
                    sigma_rad,
                } => (true, Some(*alpha_rad), Some(*sigma_rad), String::new()),
                Bearing::NotSeen { reason } => (
                    false,
                    None,
                    None,
                    reason.map(|r| r.to_string()).unwrap_or_default(),
                ),
            };
            let bearing = json!({
                "timestamp": stamp(nanos), "seen": seen, "alpha_rad": alpha,
                "sigma_rad": sigma, "desired_rad": desired, "reason": reason,
            });
            self.write(self.bearings[index], time, &bearing)?;
            if let Some(estimate) = &cycle.estimate {
                let error = self.open.truth.as_ref().map(|t| {
                    (estimate.position[0] - t.target[0]).hypot(estimate.position[1] - t.target[1])
                });
                let cov = estimate.covariance;
                let message = json!({
                    "timestamp": stamp(nanos),
                    "x": estimate.position[0], "y": estimate.position[1],
                    "vx": estimate.velocity[0], "vy": estimate.velocity[1],
                    "cov_xx": cov.map(|c| c[0]), "cov_xy": cov.map(|c| c[1]), "cov_yy": cov.map(|c| c[2]),
                    "error_m": error,
                });
                self.write(self.estimates[index], time, &message)?;
            }
        }
        self.open = Tick::default();
        Ok(())
    }

    /// Writes the summary and the footer; a file not finished loses its open chunk.
    pub fn finish(mut self) -> Result<(), RecordError> {
        self.close_tick()?;
        self.writer
            .finish()
            .map(|_| ())
            .map_err(|e| mcap_error(&self.path, e))
    }
}

/// Points along the arc a plan gives the robot at `slot`.
fn arc_points(plan: &Plan, slot: Slot) -> Vec<Value> {
    let [x, y, heading] = plan.midpoint_start;
    let arc = slot_arc(
        Pose::new(x, y, heading),
        plan.midpoint_speed_mps,
        plan.midpoint_turn_rate_rad_s,
        (plan.time, plan.period),
        slot,
    );
    let period = plan.period.as_secs_f64();
    (0..=ARC_POINTS)
        .map(|k| {
            let p = arc.position_at(period * k as f64 / ARC_POINTS as f64);
            point(p.x, p.y, 0.005)
        })
        .collect()
}

/// The 2-sigma ellipse of a covariance (xx, xy, yy); None when it is not one.
fn ellipse(x: f64, y: f64, cov: [f64; 3]) -> Option<Vec<Value>> {
    let [a, b, c] = cov;
    let mean = 0.5 * (a + c);
    let spread = (0.25 * (a - c).powi(2) + b * b).sqrt();
    let (major, minor) = (mean + spread, mean - spread);
    if !(minor >= 0.0 && major.is_finite()) {
        return None;
    }
    let angle = 0.5 * (2.0 * b).atan2(a - c);
    let (ra, rb) = (2.0 * major.sqrt(), 2.0 * minor.sqrt());
    Some(
        (0..ELLIPSE_POINTS)
            .map(|k| {
                let t = std::f64::consts::TAU * k as f64 / ELLIPSE_POINTS as f64;
                let (u, v) = (ra * t.cos(), rb * t.sin());
                point(
                    x + u * angle.cos() - v * angle.sin(),
                    y + u * angle.sin() + v * angle.cos(),
                    0.02,
                )
            })
            .collect(),
    )
}

fn event_level(what: &Happening) -> u32 {
    match what.kind() {
        EventKind::TargetLost
        | EventKind::NoFix
        | EventKind::FrameRejected(_)
        | EventKind::TeammatesSilent
        | EventKind::LinkDown => 3,
        EventKind::FrameAccepted => 1,
        _ => 2,
    }
}

impl Sink for McapExport {
    fn record(&mut self, entry: &Entry) -> Result<(), RecordError> {
        let Some(time) = entry.time() else {
            return Ok(());
        };
        if self.open.time.is_some_and(|t| t != time) {
            self.close_tick()?;
        }
        self.open.time = Some(time);
        match entry {
            Entry::Header(_) | Entry::Forged(_) => {}
            Entry::Truth(truth) => self.open.truth = Some(truth.clone()),
            Entry::Cycle(cycle) => self.open.cycles.push(cycle.clone()),
            Entry::Fix(fix) => self.open.fixes.push(fix.clone()),
            Entry::Plan(plan) => {
                if let Some(index) = self.index_of(plan.robot) {
                    self.plans[index] = Some(plan.clone());
                }
            }
            Entry::Event(event) => {
                if event.what.kind() == EventKind::FrameAccepted {
                    return Ok(());
                }
                let message = json!({
                    "timestamp": stamp(self.nanos(time)),
                    "level": event_level(&event.what),
                    "message": run_record::csv::event_text(&event.what).unwrap_or_default(),
                    "name": format!("robot{}", event.robot),
                    "file": "", "line": 0,
                });
                self.write(self.events, time, &message)?;
            }
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), RecordError> {
        self.close_tick()?;
        // Ends the open chunk, so what is written so far survives a kill.
        self.writer.flush().map_err(|e| mcap_error(&self.path, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::outputs::{Exports, RunOutputs};
    use runner::sim_run::{RunOptions, header, run_simulation};
    use team_file::Team;

    #[test]
    fn a_run_reads_back_with_every_channel_schema_and_message() {
        let scenario = Team::built_in("paper-simulation").expect("scenario");
        let dir = tempfile::tempdir().expect("tempdir");
        let head = header(&scenario, 2);
        let mut entries = Vec::new();
        let mut outputs = RunOutputs::create(
            dir.path(),
            &head,
            &scenario,
            Exports {
                csv: false,
                mcap: true,
            },
        )
        .expect("outputs");
        run_simulation(
            &scenario,
            RunOptions {
                seed: 2,
                duration_s: 5.0,
            },
            &mut run_record::Tee(&mut outputs, &mut entries),
        )
        .expect("runs");
        outputs.finish().expect("finished");
        let bytes = std::fs::read(dir.path().join(crate::outputs::MCAP_FILE)).expect("mcap");

        let summary = mcap::Summary::read(&bytes)
            .expect("readable")
            .expect("a summary section");
        let mut topics: Vec<(String, String)> = summary
            .channels
            .values()
            .map(|c| {
                let schema = c.schema.as_ref().map_or("", |s| s.name.as_str());
                (c.topic.clone(), schema.to_string())
            })
            .collect();
        topics.sort();
        assert_eq!(
            topics,
            [
                ("/events", "foxglove.Log"),
                ("/robot1/bearing", "tracker.Bearing"),
                ("/robot1/estimate", "tracker.Estimate"),
                ("/robot2/bearing", "tracker.Bearing"),
                ("/robot2/estimate", "tracker.Estimate"),
                ("/scene", "foxglove.SceneUpdate"),
            ]
            .map(|(t, s)| (t.to_string(), s.to_string()))
        );

        let mut counts: BTreeMap<String, usize> = BTreeMap::new();
        let mut last_scene = Value::Null;
        for message in mcap::MessageStream::new(&bytes).expect("stream") {
            let message = message.expect("a message");
            assert_eq!(message.channel.message_encoding, "json");
            *counts.entry(message.channel.topic.clone()).or_default() += 1;
            if message.channel.topic == SCENE_TOPIC {
                last_scene = serde_json::from_slice(&message.data).expect("JSON");
            }
        }
        let ticks = entries
            .iter()
            .filter(|e| matches!(e, Entry::Truth(_)))
            .count();
        let cycles_of = |id: u8, with_estimate: bool| {
            entries
                .iter()
                .filter(|e| matches!(e, Entry::Cycle(c) if c.robot == id && (!with_estimate || c.estimate.is_some())))
                .count()
        };
        let events = entries
            .iter()
            .filter(|e| matches!(e, Entry::Event(ev) if ev.what.kind() != EventKind::FrameAccepted))
            .count();
        assert_eq!(ticks, 101);
        assert_eq!(counts["/scene"], ticks);
        assert_eq!(counts["/robot1/bearing"], cycles_of(1, false));
        assert_eq!(counts["/robot2/estimate"], cycles_of(2, true));
        assert!(cycles_of(2, true) > 90, "robot 2 estimated the target");
        assert_eq!(counts["/events"], events);

        let ids: Vec<&str> = last_scene["entities"]
            .as_array()
            .expect("entities")
            .iter()
            .filter_map(|e| e["id"].as_str())
            .collect();
        assert_eq!(ids, ["target", "robot1", "robot2"]);
        let robot = &last_scene["entities"][1];
        // The view wedge, the bearing ray, the filter's covariance ellipse and the
        // planned arc.
        assert_eq!(robot["lines"].as_array().map(Vec::len), Some(4), "{robot}");
        assert_eq!(robot["lines"][0]["type"], 1);
        assert_eq!(
            robot["lines"][3]["points"].as_array().map(Vec::len),
            Some(ARC_POINTS + 1)
        );
        assert_eq!(robot["cylinders"].as_array().map(Vec::len), Some(1));
    }

    /// The layout shipped in the repository.
    const LAYOUT: &str = include_str!("../../../foxglove/layout.json");

    fn panel_ids(node: &Value, ids: &mut Vec<String>) {
        match node {
            Value::String(id) => ids.push(id.clone()),
            Value::Object(split) => {
                for side in ["first", "second"] {
                    if let Some(child) = split.get(side) {
                        panel_ids(child, ids);
                    }
                }
            }
            _ => {}
        }
    }

    #[test]
    fn the_shipped_layout_shows_topics_and_fields_the_export_writes() {
        let layout: Value = serde_json::from_str(LAYOUT).expect("layout.json is JSON");
        let configs = layout["configById"].as_object().expect("configById");
        let mut ids = Vec::new();
        panel_ids(&layout["layout"], &mut ids);
        assert_eq!(ids.len(), configs.len(), "every panel is placed once");
        for id in &ids {
            assert!(configs.contains_key(id), "{id} has no configuration");
        }
        let schemas = [
            ("estimate", estimate_schema()),
            ("bearing", bearing_schema()),
        ];
        let mut plotted = 0;
        for (id, config) in configs {
            for path in config["paths"].as_array().into_iter().flatten() {
                let value = path["value"].as_str().expect("a path");
                let (topic, field) = value.split_once('.').expect("topic.field");
                let (robot, kind) = topic
                    .trim_start_matches("/robot")
                    .split_once('/')
                    .expect("/robot<id>/<kind>");
                assert!(["1", "2"].contains(&robot), "{id}: {value}");
                let schema = &schemas.iter().find(|(k, _)| *k == kind).expect(value).1;
                assert!(
                    schema["properties"].get(field).is_some(),
                    "{id}: {value} is not a field of the {kind} schema"
                );
                plotted += 1;
            }
        }
        assert!(plotted >= 4, "the plots show something");
        assert!(configs["3D!scene"]["topics"].get(SCENE_TOPIC).is_some());
        assert_eq!(configs["RosOut!events"]["topicToRender"], EVENTS_TOPIC);
    }

    #[test]
    fn a_covariance_draws_its_two_sigma_ellipse() {
        // 4 mm^2 along x, 1 mm^2 along y: semi-axes 2 * 2 mm and 2 * 1 mm.
        let points = ellipse(1.0, 2.0, [4e-6, 0.0, 1e-6]).expect("an ellipse");
        assert_eq!(points.len(), ELLIPSE_POINTS);
        let x0 = points[0]["x"].as_f64().expect("x");
        let quarter = &points[ELLIPSE_POINTS / 4];
        assert!((x0 - 1.004).abs() < 1e-12, "{x0}");
        assert!((quarter["y"].as_f64().expect("y") - 2.002).abs() < 1e-12);
        assert!(
            ellipse(0.0, 0.0, [1e-6, 2e-6, 1e-6]).is_none(),
            "not positive semi-definite"
        );
    }
}
