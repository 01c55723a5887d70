//! The simulated world: bodies, target, camera and radio on one fixed-step clock.

use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use thiserror::Error;
use tracker_core::geometry::{Point2, Pose};
use tracker_core::odometry::WheelGeometry;
use tracker_core::radio::RADIO_PAYLOAD_LEN;
use tracker_core::robot::{EncoderCounts, RadioPacket, Scan, WheelCommand};

use crate::body::{Body, SlipConfig};
use crate::camera::{CameraConfigError, CameraModel};
use crate::radio::{RadioConfig, SimRadio};
use crate::target::{TargetConfigError, TargetMotion, TargetPath};

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldConfig {
    /// Fixed physics step; 10 ms is the Khepera's own motor-control period.
    pub physics_step_s: f64,
    /// The robots' true wheel geometry (the tracker's belief may differ).
    pub wheels: WheelGeometry,
    pub slip: SlipConfig,
    pub camera: CameraModel,
    pub radio: RadioConfig,
    /// Where the encoder counters start; near i32::MAX exercises the wrap.
    pub encoder_start: i32,
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self {
            physics_step_s: 0.01,
            wheels: WheelGeometry::default(),
            slip: SlipConfig::default(),
            camera: CameraModel::default(),
            radio: RadioConfig::default(),
            encoder_start: 0,
        }
    }
}

/// A robot placed in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotSpec {
    pub radio_id: u8,
    pub start: Pose,
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum WorldError {
    #[error("world.{field} = {value}: {reason}")]
    Invalid {
        field: &'static str,
        value: f64,
        reason: &'static str,
    },
    #[error("world.camera: {0}")]
    Camera(#[from] CameraConfigError),
    #[error("target: {0}")]
    Target(#[from] TargetConfigError),
    #[error("robots: {0}")]
    Robots(String),
}

/// Per-robot random streams, each seeded from the run seed and the robot's index so a
/// robot's draws never depend on what another robot's thread did first.
#[derive(Debug)]
struct RobotStreams {
    camera: ChaCha8Rng,
    slip: ChaCha8Rng,
    radio: ChaCha8Rng,
}

/// SplitMix64: spreads (seed, stream) into independent generator seeds.
fn derive_seed(seed: u64, stream: u64) -> u64 {
    let mut z = seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

pub struct World {
    config: WorldConfig,
    time_s: f64,
    steps: u64,
    bodies: Vec<Body>,
    ids: Vec<u8>,
    streams: Vec<RobotStreams>,
    /// Every target in the world; `World::new` has exactly one.
    targets: Vec<TargetPath>,
    /// Which target each robot's camera renders (an index into `targets`).
    robot_targets: Vec<usize>,
    /// Each robot's radio channel: frames reach only robots on the sender's channel.
    /// `World::new` puts every robot on channel 0.
    channels: Vec<u16>,
    radio: SimRadio,
    slip: Option<Normal<f64>>,
}

impl World {
    pub fn new(
        config: WorldConfig,
        target: &TargetMotion,
        robots: &[RobotSpec],
        seed: u64,
    ) -> Result<Self, WorldError> {
        let robot_targets = vec![0; robots.len()];
        Self::with_targets(
            config,
            std::slice::from_ref(target),
            robots,
            &robot_targets,
            seed,
        )
    }

    /// A world with several targets: robot `i`'s camera renders target
    /// `robot_targets[i]` and nothing else. Targets do not occlude each other and never
    /// appear in the cameras of robots assigned another target, so place the groups
    /// that track different targets farther apart than the camera's range (25 cm by
    /// default; e.g. 2 m apart) and this is what their cameras would see anyway.
    /// Random streams are derived from the seed and the robot's index exactly as in
    /// [`World::new`], which is this constructor with one target.
    pub fn with_targets(
        config: WorldConfig,
        targets: &[TargetMotion],
        robots: &[RobotSpec],
        robot_targets: &[usize],
        seed: u64,
    ) -> Result<Self, WorldError> {
        let step = config.physics_step_s;
        if !(step.is_finite() && step > 0.0) {
            return Err(WorldError::Invalid {
                field: "physics_step_s",
                value: step,
                reason: "must be a positive finite number",
            });
        }
        let slip_std = config.slip.std_fraction;
        if !(slip_std.is_finite() && (0.0..0.5).contains(&slip_std)) {
            return Err(WorldError::Invalid {
                field: "slip.std_fraction",
                value: slip_std,
                reason: "must be in [0, 0.5)",
            });
        }
        let loss = config.radio.loss_probability;
        if !(0.0..=1.0).contains(&loss) {
            return Err(WorldError::Invalid {
                field: "radio.loss_probability",
                value: loss,
                reason: "must be in [0, 1]",
            });
        }
        let latency = config.radio.latency_s;
        if !(latency.is_finite() && latency >= 0.0) {
            return Err(WorldError::Invalid {
                field: "radio.latency_s",
                value: latency,
                reason: "must be a non-negative number of seconds",
            });
        }
        config.camera.validate()?;
        if robots.is_empty() {
            return Err(WorldError::Robots(
                "the world needs at least one robot".into(),
            ));
        }
        if robot_targets.len() != robots.len() {
            return Err(WorldError::Robots(format!(
                "{} robots but {} target assignments",
                robots.len(),
                robot_targets.len()
            )));
        }
        if let Some(&bad) = robot_targets.iter().find(|&&t| t >= targets.len()) {
            return Err(WorldError::Robots(format!(
                "a robot is assigned target {bad}, but there are only {}",
                targets.len()
            )));
        }
        let targets = targets
            .iter()
            .map(TargetPath::new)
            .collect::<Result<Vec<_>, _>>()?;
        let streams = (0..robots.len() as u64)
            .map(|index| RobotStreams {
                camera: ChaCha8Rng::seed_from_u64(derive_seed(seed, 3 * index)),
                slip: ChaCha8Rng::seed_from_u64(derive_seed(seed, 3 * index + 1)),
                radio: ChaCha8Rng::seed_from_u64(derive_seed(seed, 3 * index + 2)),
            })
            .collect();
        let slip = if slip_std > 0.0 {
            Normal::new(0.0, slip_std).ok()
        } else {
            None
        };
        Ok(Self {
            targets,
            robot_targets: robot_targets.to_vec(),
            channels: vec![0; robots.len()],
            radio: SimRadio::new(config.radio, robots.len()),
            bodies: robots
                .iter()
                .map(|r| Body::new(r.start, config.encoder_start))
                .collect(),
            ids: robots.iter().map(|r| r.radio_id).collect(),
            streams,
            slip,
            time_s: 0.0,
            steps: 0,
            config,
        })
    }

    /// Puts robot `i` on radio channel `channels[i]`: a frame then reaches only the
    /// robots on its sender's channel, so several teams can reuse the same radio ids
    /// (1..=15) in one world. Without it every robot is on channel 0.
    pub fn with_radio_channels(mut self, channels: &[u16]) -> Result<Self, WorldError> {
        if channels.len() != self.bodies.len() {
            return Err(WorldError::Robots(format!(
                "{} robots but {} radio channels",
                self.bodies.len(),
                channels.len()
            )));
        }
        self.channels = channels.to_vec();
        Ok(self)
    }

    pub fn config(&self) -> &WorldConfig {
        &self.config
    }

    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    pub fn robot_count(&self) -> usize {
        self.bodies.len()
    }

    pub fn radio_id(&self, index: usize) -> u8 {
        self.ids[index]
    }

    /// Ground truth, for logging and evaluation only: no tracker sees it.
    pub fn true_pose(&self, index: usize) -> Pose {
        self.bodies[index].pose
    }

    /// The position of the first target (the only one of a [`World::new`] world).
    pub fn target_position(&self) -> Point2<f64> {
        self.targets[0].position(self.time_s)
    }

    /// The first target's path (the only one of a [`World::new`] world).
    pub fn target_path(&self) -> &TargetPath {
        &self.targets[0]
    }

    pub fn target_count(&self) -> usize {
        self.targets.len()
    }

    /// The position of the target robot `index`'s camera renders.
    pub fn robot_target_position(&self, index: usize) -> Point2<f64> {
        self.targets[self.robot_targets[index]].position(self.time_s)
    }

    pub fn encoders(&self, index: usize) -> EncoderCounts {
        self.bodies[index].encoders()
    }

    /// Sets robot `index`'s encoder counters (the firmware's G command).
    pub fn set_encoders(&mut self, index: usize, counts: EncoderCounts) {
        self.bodies[index].set_encoders(counts);
    }

    pub fn command(&self, index: usize) -> WheelCommand {
        self.bodies[index].command
    }

    /// Renders what robot `index`'s camera sees now.
    pub fn scan(&mut self, index: usize) -> Scan {
        let target = self.robot_target_position(index);
        let pose = self.bodies[index].pose;
        self.config
            .camera
            .render(&pose, &target, &mut self.streams[index].camera)
    }

    /// Sets the wheel speeds as the firmware would: clamped to its limit.
    pub fn set_command(&mut self, index: usize, command: WheelCommand) {
        let limit = self.config.wheels.max_speed_units;
        self.bodies[index].command = WheelCommand {
            left: command.left.clamp(-limit, limit),
            right: command.right.clamp(-limit, limit),
        };
    }

    pub fn send_radio(&mut self, index: usize, payload: [u8; RADIO_PAYLOAD_LEN]) {
        let id = self.ids[index];
        let now = self.time_s;
        let channel = self.channels[index];
        if self.channels.iter().all(|&c| c == channel) {
            self.radio
                .send(index, id, payload, now, &mut self.streams[index].radio);
            return;
        }
        // The same per-receiver sends, in the same order, as `SimRadio::send`, but only
        // to the robots on the sender's channel.
        for to in 0..self.bodies.len() {
            if to != index && self.channels[to] == channel {
                self.radio
                    .send_to(index, id, to, payload, now, &mut self.streams[index].radio);
            }
        }
    }

    /// Sends to the robot with radio id `destination`, as the radio turret does;
    /// returns whether it got through (false for an unknown id or a lost frame).
    pub fn send_radio_to(
        &mut self,
        index: usize,
        destination: u8,
        payload: [u8; RADIO_PAYLOAD_LEN],
    ) -> bool {
        let channel = self.channels[index];
        let Some(to) = self
            .ids
            .iter()
            .zip(&self.channels)
            .position(|(&id, &c)| id == destination && c == channel)
        else {
            return false;
        };
        let id = self.ids[index];
        let now = self.time_s;
        self.radio
            .send_to(index, id, to, payload, now, &mut self.streams[index].radio)
    }

    pub fn radio_waiting(&self, index: usize) -> bool {
        self.radio.has_waiting(index, self.time_s)
    }

    pub fn receive_radio(&mut self, index: usize) -> Option<RadioPacket> {
        self.radio.receive(index, self.time_s)
    }

    /// One physics step.
    pub fn step(&mut self) {
        let dt = self.config.physics_step_s;
        for (body, streams) in self.bodies.iter_mut().zip(self.streams.iter_mut()) {
            let slip = match &self.slip {
                Some(normal) => [
                    normal.sample(&mut streams.slip).abs(),
                    normal.sample(&mut streams.slip).abs(),
                ],
                None => [0.0, 0.0],
            };
            body.advance(&self.config.wheels, dt, slip);
        }
        self.steps += 1;
        // Time from the step count, so thousands of steps do not accumulate rounding.
        self.time_s = self.steps as f64 * dt;
    }

    /// Steps until the clock reaches `time_s` (to within half a step).
    pub fn advance_to(&mut self, time_s: f64) {
        while self.time_s + 0.5 * self.config.physics_step_s < time_s {
            self.step();
        }
    }
}
