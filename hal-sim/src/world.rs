//! The simulated world: bodies, target, camera and radio on one fixed-step clock.

use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use thiserror::Error;
use tracker_core::geometry::{Point2, Pose};
use tracker_core::radio::RADIO_PAYLOAD_LEN;
use tracker_core::robot::{EncoderCounts, RadioPacket, SCAN_PIXELS, Scan, WheelCommand};
use tracker_core::time::{Span, Time};

use crate::attack::{self, Attacker, Injection};
use crate::body::{BODY_RADIUS_M, Body};
use crate::camera::{BearingNoise, CameraModel, Render};
use crate::faults::{self, CameraFaultStreams, FaultStreams};
use crate::motor::Profile;
use crate::radio::SimRadio;
use crate::target::{TargetConfigError, TargetMotion, TargetPath};
pub use team_file::world::{PHYSICS_STEP_RANGE_S, WorldConfig, WorldConfigError};

/// A robot placed in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotSpec {
    pub radio_id: u8,
    pub start: Pose,
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum WorldError {
    #[error(transparent)]
    Config(#[from] WorldConfigError),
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
    /// The camera faults' own streams (the radio faults' live in the radio).
    camera_faults: CameraFaultStreams,
    link_stall: ChaCha8Rng,
    link_stall_place: ChaCha8Rng,
    /// The loop waits on a stalled link until then ([`World::link_carries_cycle`]).
    link_stalled_until: Time,
    /// A stall inside the cycle holds its outputs until then, in the order given.
    outputs_held_until: Option<Time>,
    held_outputs: Vec<HeldOutput>,
}

/// A cycle's output that a stall inside it holds back ([`World::link_carries_cycle`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HeldOutput {
    Wheels(WheelCommand),
    Frame([u8; RADIO_PAYLOAD_LEN]),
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
    /// The physics step, and the clock: `now = steps * step`, exact.
    step: Span,
    /// How long a link stall lasts (`faults.link.stall_s`).
    link_stall: Span,
    now: Time,
    time_s: f64,
    steps: u64,
    /// The targets' own clock, in seconds since they were released: a world can hold
    /// its targets still while the robots already obey their commands (the emulator
    /// waits for every tracker to start before the target moves). Scheduled faults
    /// (occlusions) run on it too: they belong to the run, not to the robots' power-up.
    target_time_s: f64,
    /// The step at which the targets were released; None while they are held.
    target_released_at: Option<u64>,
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
    /// The radio attacker, if the faults have one, and what it sent.
    attacker: Option<Attacker>,
    injections: Vec<Injection>,
    slip: Option<Normal<f64>>,
    /// Per robot: the camera's acquisition period in steps, if it has one.
    camera_periods: Vec<Option<u64>>,
    /// Per robot: the last acquisition and its world time.
    acquisitions: Vec<Option<(Scan, Time)>>,
}

/// One wheel's motion controller state, as the firmware's `K` reports it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AxisMotion {
    pub on_target: bool,
    pub position_mode: bool,
    /// Pulses from the counter to the target.
    pub error_pulses: f64,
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
        let targets = targets
            .iter()
            .map(TargetPath::new)
            .collect::<Result<Vec<_>, _>>()?;
        Self::with_paths(config, targets, robots, robot_targets, seed)
    }

    /// [`World::with_targets`] with the targets' paths already built (a random curve's
    /// table takes a while; a configuration checked at load keeps its path).
    pub fn with_paths(
        config: WorldConfig,
        targets: Vec<TargetPath>,
        robots: &[RobotSpec],
        robot_targets: &[usize],
        seed: u64,
    ) -> Result<Self, WorldError> {
        if robots.is_empty() {
            return Err(WorldError::Robots(
                "the world needs at least one robot".into(),
            ));
        }
        let radio_ids: Vec<u8> = robots.iter().map(|r| r.radio_id).collect();
        let timing = config.validate(&radio_ids)?;
        let step = timing.physics_step;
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
        let (streams, radio_fault_streams): (Vec<_>, Vec<_>) = (0..robots.len() as u64)
            .map(|index| {
                let faults = FaultStreams::new(seed, index, derive_seed);
                let streams = RobotStreams {
                    camera: ChaCha8Rng::seed_from_u64(derive_seed(seed, 3 * index)),
                    slip: ChaCha8Rng::seed_from_u64(derive_seed(seed, 3 * index + 1)),
                    radio: ChaCha8Rng::seed_from_u64(derive_seed(seed, 3 * index + 2)),
                    camera_faults: faults.camera,
                    link_stall: faults.link_stall,
                    link_stall_place: faults.link_stall_place,
                    link_stalled_until: Time::ZERO,
                    outputs_held_until: None,
                    held_outputs: Vec::new(),
                };
                (streams, faults.radio)
            })
            .unzip();
        let slip_std = config.slip.std_fraction;
        let slip = if slip_std > 0.0 {
            Normal::new(0.0, slip_std).ok()
        } else {
            None
        };
        Ok(Self {
            targets,
            robot_targets: robot_targets.to_vec(),
            channels: vec![0; robots.len()],
            radio: SimRadio::new(config.radio, timing.radio_latency, robots.len()).with_faults(
                config.faults.radio.clone(),
                timing.faults.reorder_jitter,
                radio_fault_streams,
            ),
            attacker: config
                .faults
                .radio
                .attack
                .clone()
                .zip(timing.faults.attack)
                .map(|(attack, timing)| Attacker::new(attack, timing)),
            link_stall: timing.faults.link_stall,
            injections: Vec::new(),
            bodies: robots
                .iter()
                .map(|r| Body::new(r.start, config.encoder_start))
                .collect(),
            ids: robots.iter().map(|r| r.radio_id).collect(),
            streams,
            slip,
            camera_periods: vec![None; robots.len()],
            acquisitions: vec![None; robots.len()],
            step,
            now: Time::ZERO,
            time_s: 0.0,
            steps: 0,
            target_time_s: 0.0,
            target_released_at: Some(0),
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

    /// The world clock.
    pub fn now(&self) -> Time {
        self.now
    }

    /// The world clock in seconds, for the physics.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Holds the targets (and the scheduled faults) at their time 0 until
    /// [`World::release_targets`], while the robots' bodies go on obeying their
    /// commands. A world is built with its targets released at time 0.
    pub fn hold_targets(&mut self) {
        self.target_released_at = None;
        self.target_time_s = 0.0;
    }

    /// Starts the targets' clock now, if they are held.
    pub fn release_targets(&mut self) {
        if self.target_released_at.is_none() {
            self.target_released_at = Some(self.steps);
        }
    }

    /// Whether the targets move: released, or never held.
    pub fn targets_released(&self) -> bool {
        self.target_released_at.is_some()
    }

    /// The targets' clock, seconds since they were released (0 while held): the
    /// world clock of a world that never held them.
    pub fn target_time_s(&self) -> f64 {
        self.target_time_s
    }

    /// The physics step.
    pub fn physics_step(&self) -> Span {
        self.step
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
        self.targets[0].position(self.target_time_s)
    }

    pub fn target_count(&self) -> usize {
        self.targets.len()
    }

    /// The position of the target robot `index`'s camera renders.
    pub fn robot_target_position(&self, index: usize) -> Point2<f64> {
        self.targets[self.robot_targets[index]].position(self.target_time_s)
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

    /// Renders what robot `index`'s camera sees now, with the configured camera faults.
    ///
    /// The normal scan is always rendered from the camera stream, so its draws are the
    /// same whatever faults are on; an occlusion renders it without the target (the
    /// same draws: rendering consumes the stream the same way whatever the geometry),
    /// and an outlier, flat or saturated scan replaces it, drawn from its own stream.
    pub fn scan(&mut self, index: usize) -> Scan {
        let target = self.robot_target_position(index);
        let pose = self.bodies[index].pose;
        let faults = &self.config.faults.camera;
        let camera = &self.config.camera;
        let streams = &mut self.streams[index];
        let lens = camera.lens_pose(&pose).position;
        // A teammate's body between the lens and the target hides it (whole or not at
        // all: the target is small beside a body).
        let hidden_by_teammate =
            self.bodies.iter().enumerate().any(|(other, body)| {
                other != index && blocks_sight(body.pose.position, lens, target)
            });
        let occluded = faults.occluded(self.ids[index], self.target_time_s) || hidden_by_teammate;
        let shown = if occluded {
            // Beyond the range in front of the camera: never drawn.
            pose.position + (2.0 * camera.max_range_m + 1.0) * pose.forward()
        } else {
            target
        };
        let mut scan = camera.render(&pose, &shown, &mut streams.camera);
        let fault_streams = &mut streams.camera_faults;
        if faults::chance(faults.outlier_probability, &mut fault_streams.outlier) && !occluded {
            let outlier = CameraModel {
                bearing_noise: BearingNoise::Uniform {
                    half_width_rad: faults.outlier_max_rad,
                },
                ..camera.clone()
            };
            scan = outlier.render(&pose, &target, &mut fault_streams.outlier);
        }
        if faults::chance(faults.flat_probability, &mut fault_streams.flat) {
            // `as u8` after the clamp is exact.
            scan = Scan([camera.background_level.round().clamp(0.0, 255.0) as u8; SCAN_PIXELS]);
        }
        if faults::chance(faults.saturated_probability, &mut fault_streams.saturated) {
            scan = Scan([u8::MAX; SCAN_PIXELS]);
        }
        scan
    }

    /// Sets the wheel speeds as the firmware would: clamped to its limit, and in speed
    /// mode (a position move ends).
    pub fn set_command(&mut self, index: usize, command: WheelCommand) {
        let limit = self.config.wheels.max_speed_units;
        self.bodies[index].set_speed(WheelCommand {
            left: command.left.clamp(-limit, limit),
            right: command.right.clamp(-limit, limit),
        });
    }

    /// Starts a position move (the firmware's `C`): each wheel goes to its target
    /// counter value along its profile, its speed capped at the firmware limit.
    pub fn move_to(&mut self, index: usize, targets: [i32; 2], profiles: [Profile; 2]) {
        let limit = f64::from(self.config.wheels.max_speed_units);
        let capped = profiles.map(|p| Profile {
            max_speed: p.max_speed.min(limit),
            ..p
        });
        self.bodies[index].move_to(targets, capped);
    }

    /// Each wheel's motion controller state: on target, in position mode, and the
    /// position error in pulses (zero in speed mode).
    pub fn motion_status(&self, index: usize) -> [AxisMotion; 2] {
        let body = &self.bodies[index];
        match (&body.position_move, body.position_errors()) {
            (Some(axes), Some(errors)) => [0, 1].map(|wheel| AxisMotion {
                on_target: axes[wheel].on_target,
                position_mode: true,
                error_pulses: errors[wheel],
            }),
            _ => [AxisMotion::default(); 2],
        }
    }

    /// The wheel speeds in pulses per 10 ms, as the firmware measures them.
    pub fn wheel_speeds(&self, index: usize) -> [f64; 2] {
        self.bodies[index].wheel_speeds()
    }

    /// Makes robot `index`'s camera acquire a scan every `period_s` of world time (on
    /// the steps where the period ends) rather than whenever it is read; `None` renders
    /// on every read. A period shorter than a physics step acquires on every step.
    pub fn set_camera_period(&mut self, index: usize, period: Option<Span>) {
        let step = self.step.as_micros();
        // Rounded to whole steps; at least one.
        let steps = period.map(|p| ((p.as_micros() + step / 2) / step).max(1) as u64);
        if self.camera_periods[index] != steps {
            self.camera_periods[index] = steps;
            self.acquisitions[index] = None;
        }
    }

    /// The latest scan robot `index`'s camera acquired, and the world time it was
    /// acquired; with no period set, a scan rendered now.
    pub fn latest_scan(&mut self, index: usize) -> (Scan, Time) {
        if self.camera_periods[index].is_none() {
            return (self.scan(index), self.now);
        }
        if let Some(acquired) = self.acquisitions[index] {
            return acquired;
        }
        // The period was just set: the first acquisition is now.
        let acquired = (self.scan(index), self.now);
        self.acquisitions[index] = Some(acquired);
        acquired
    }

    pub fn send_radio(&mut self, index: usize, payload: [u8; RADIO_PAYLOAD_LEN]) {
        let id = self.ids[index];
        let now = self.now;
        self.overheard(id, payload);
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
        self.send_radio_message_to(index, destination, &payload)
    }

    /// [`World::send_radio_to`] for a turret message of `data.len()` bytes (at most
    /// 16): the receiver's turret reports that length ([`World::receive_radio_message`]).
    pub fn send_radio_message_to(&mut self, index: usize, destination: u8, data: &[u8]) -> bool {
        let mut payload = [0u8; RADIO_PAYLOAD_LEN];
        let len = data.len().min(RADIO_PAYLOAD_LEN);
        payload[..len].copy_from_slice(&data[..len]);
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
        let now = self.now;
        self.overheard(id, payload);
        self.radio.send_message_to(
            index,
            id,
            to,
            &data[..len],
            now,
            &mut self.streams[index].radio,
        )
    }

    /// The attacker hears every frame on the channel.
    fn overheard(&mut self, sender: u8, payload: [u8; RADIO_PAYLOAD_LEN]) {
        if let Some(attacker) = self.attacker.as_mut()
            && attacker.impersonates() == sender
        {
            attacker.overhear(payload, self.now);
        }
    }

    /// The attacker's frames due now, sent to every robot but the one it claims to be.
    fn attack(&mut self) {
        let Some(attacker) = self.attacker.as_mut() else {
            return;
        };
        let claimed = attacker.impersonates();
        let Some(victim) = self.ids.iter().position(|&id| id == claimed) else {
            return;
        };
        let target = self.targets[self.robot_targets[victim]].position(self.target_time_s);
        let mount = self.config.camera.mount_offset_m;
        let frames = attacker.frames_due(self.now, self.bodies[victim].pose, target, mount);
        for payload in frames {
            let (sequence, stamp) = attack::read_back(&payload, self.now);
            for to_index in (0..self.ids.len()).filter(|&i| i != victim) {
                let packet = RadioPacket {
                    from: claimed,
                    payload,
                };
                self.radio.inject(to_index, packet, self.now);
                self.injections.push(Injection {
                    to_index,
                    sender: claimed,
                    sequence,
                    stamp,
                    sent_at: self.now,
                });
            }
        }
    }

    /// The attacker's frames sent since the last call, oldest first.
    pub fn take_injections(&mut self) -> Vec<Injection> {
        std::mem::take(&mut self.injections)
    }

    pub fn radio_waiting(&self, index: usize) -> bool {
        self.radio.has_waiting(index, self.now)
    }

    pub fn receive_radio(&mut self, index: usize) -> Option<RadioPacket> {
        self.radio.receive(index, self.now)
    }

    /// The next message for robot `index` and the length its sender gave.
    pub fn receive_radio_message(&mut self, index: usize) -> Option<(RadioPacket, usize)> {
        self.radio.receive_message(index, self.now)
    }

    /// Whether robot `index`'s serial link lets its loop run a cycle now. Ask once per
    /// cycle slot: a slot that gets `true` may draw a stall ([`crate::faults::LinkFaults`])
    /// that makes the slots of the next `stall_s` get `false`. A stall inside the
    /// cycle also holds this cycle's outputs ([`World::output`]) until it ends.
    pub fn link_carries_cycle(&mut self, index: usize) -> bool {
        self.release_held_outputs(index);
        let link = &self.config.faults.link;
        let streams = &mut self.streams[index];
        if self.now < streams.link_stalled_until {
            return false;
        }
        if faults::chance(link.stall_probability, &mut streams.link_stall) {
            let stall = self.link_stall;
            streams.link_stalled_until = self.now + stall;
            if faults::chance(link.stall_inside_share, &mut streams.link_stall_place) {
                streams.outputs_held_until = Some(self.now + stall);
            }
        }
        true
    }

    /// Robot `index`'s loop commands its wheels or sends its frame: now, or when the
    /// stall inside this cycle ends.
    pub fn output(&mut self, index: usize, output: HeldOutput) {
        let streams = &mut self.streams[index];
        if streams.outputs_held_until.is_some() {
            streams.held_outputs.push(output);
            return;
        }
        self.apply(index, output);
    }

    fn apply(&mut self, index: usize, output: HeldOutput) {
        match output {
            HeldOutput::Wheels(command) => self.set_command(index, command),
            HeldOutput::Frame(payload) => self.send_radio(index, payload),
        }
    }

    /// Robot `index`'s held outputs go out, in their order, once their stall ended.
    fn release_held_outputs(&mut self, index: usize) {
        let streams = &mut self.streams[index];
        if streams
            .outputs_held_until
            .is_none_or(|until| self.now < until)
        {
            return;
        }
        streams.outputs_held_until = None;
        let mut held = std::mem::take(&mut streams.held_outputs);
        for output in held.drain(..) {
            self.apply(index, output);
        }
        // Back, for its allocation.
        self.streams[index].held_outputs = held;
    }

    /// One physics step.
    pub fn step(&mut self) {
        for index in 0..self.streams.len() {
            self.release_held_outputs(index);
        }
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
        self.now = Time::ZERO + self.step.times(self.steps as i64);
        self.time_s = self.now.as_secs_f64();
        if let Some(released) = self.target_released_at {
            // From the step count as the world clock is, so it is exact too.
            self.target_time_s = self
                .step
                .times((self.steps - released) as i64)
                .as_secs_f64();
        }
        self.attack();
        for index in 0..self.bodies.len() {
            if let Some(period) = self.camera_periods[index]
                && self.steps.is_multiple_of(period)
            {
                self.acquisitions[index] = Some((self.scan(index), self.now));
            }
        }
    }

    /// Steps until the clock reaches `time`: to the first step at or after it.
    pub fn advance_to(&mut self, time: Time) {
        while self.now < time {
            self.step();
        }
    }
}

/// Whether a body centred at `centre` stands between `lens` and `target`: its centre
/// projects strictly between them (a body behind the lens would overlap the camera's
/// own) and lies within a body's radius of the line.
fn blocks_sight(centre: Point2<f64>, lens: Point2<f64>, target: Point2<f64>) -> bool {
    let sight = target - lens;
    let length_sq = sight.norm_squared();
    if length_sq == 0.0 {
        return false;
    }
    let along = (centre - lens).dot(&sight) / length_sq;
    let across = (centre - lens).perp(&sight).abs() / length_sq.sqrt();
    along > 0.0 && along < 1.0 && across < BODY_RADIUS_M
}

/// The world a team file describes.
pub trait TeamWorld {
    /// The simulated world this file describes, its random streams seeded by `seed`.
    fn build_world(&self, seed: u64) -> Result<World, team_file::TeamError>;

    /// The robots as the world places them: their radio ids and starts.
    fn robot_specs(&self) -> Vec<RobotSpec>;
}

impl TeamWorld for team_file::Team {
    fn build_world(&self, seed: u64) -> Result<World, team_file::TeamError> {
        let path = self.target_path()?.clone();
        let robots = self.robot_specs();
        World::with_paths(
            self.world.clone(),
            vec![path],
            &robots,
            &vec![0; robots.len()],
            seed,
        )
        .map_err(|e: WorldError| team_file::TeamError::Invalid {
            origin: self.origin().to_string(),
            reason: e.to_string(),
        })
    }

    fn robot_specs(&self) -> Vec<RobotSpec> {
        self.robots
            .iter()
            .map(|r| RobotSpec {
                radio_id: r.id,
                start: r.true_start_pose(),
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_placement_error_moves_the_body_not_the_start_the_tracker_believes() {
        let team = team_file::Team::built_in(team_file::DEFAULT_SCENARIO).expect("built in");
        let mut file = team.file().clone();
        let error = team_file::PoseConfig {
            x_m: 0.01,
            y_m: -0.008,
            heading_rad: 0.05,
        };
        file.robots[0].placement_error = Some(error);
        let misplaced = team_file::Team::new(file.clone(), "test").expect("within bounds");
        let believed = misplaced.robots[0].start_pose();
        assert_eq!(believed, team.robots[0].start_pose());
        let body = misplaced.build_world(1).expect("a world").true_pose(0);
        assert!((body.x() - believed.x() - 0.01).abs() < 1e-12);
        assert!((body.y() - believed.y() + 0.008).abs() < 1e-12);
        assert!((body.heading - believed.heading - 0.05).abs() < 1e-12);
        for (x_m, heading_rad) in [(0.2, 0.0), (0.0, 1.0), (f64::NAN, 0.0)] {
            file.robots[0].placement_error = Some(team_file::PoseConfig {
                x_m,
                y_m: 0.0,
                heading_rad,
            });
            let refused = team_file::Team::new(file.clone(), "test").expect_err("out of bounds");
            assert!(refused.to_string().contains("placement_error"), "{refused}");
        }
    }

    #[test]
    fn every_built_in_scenario_builds_its_world_and_a_team_without_a_target_none() {
        for (name, _) in team_file::BUILT_IN {
            let team = team_file::Team::built_in(name).expect("built in");
            let world = team.build_world(7).expect("the checked world builds");
            assert_eq!(world.robot_count(), team.robots.len(), "{name}");
            assert_eq!(team.robot_specs()[0].start, team.robots[0].start_pose());
        }
        let text = team_file::BUILT_IN[0].1;
        let at = text.find("[target]").expect("a target");
        let end = text[at + 1..]
            .find("\n[")
            .map_or(text.len(), |i| at + 1 + i + 1);
        let without = format!("{}{}", &text[..at], &text[end..]);
        let team = team_file::Team::from_toml(&without, "no target").expect("loads");
        assert!(matches!(
            team.build_world(1),
            Err(team_file::TeamError::NoTarget { .. })
        ));
    }
    use crate::faults::Occlusion;

    fn world(config: WorldConfig) -> Result<World, WorldError> {
        let target = TargetMotion::Line {
            start: [0.15, 0.0],
            heading_rad: 0.0,
            speed_mps: 0.0,
        };
        let robots = [1, 2].map(|radio_id| RobotSpec {
            radio_id,
            start: Pose::new(0.0, 0.0, 0.0),
        });
        World::new(config, &target, &robots, 4)
    }

    #[test]
    fn held_targets_stand_while_the_robots_obey_and_start_from_their_beginning() {
        let target = TargetMotion::Line {
            start: [0.15, 0.0],
            heading_rad: 0.0,
            speed_mps: 0.1,
        };
        let robots = [1].map(|radio_id| RobotSpec {
            radio_id,
            start: Pose::new(0.0, 0.0, 0.0),
        });
        let mut world = World::new(WorldConfig::default(), &target, &robots, 4).expect("a world");
        assert!(world.targets_released(), "built with its targets moving");
        world.hold_targets();
        world.set_command(0, WheelCommand { left: 5, right: 5 });
        let one_second = Time::ZERO + Span::from_secs(1);
        world.advance_to(one_second);
        assert!(!world.targets_released());
        assert_eq!(world.target_time_s(), 0.0);
        assert_eq!(world.target_position(), Point2::new(0.15, 0.0));
        assert!(world.true_pose(0).position.x > 0.02, "the robot drove");
        world.release_targets();
        assert!(world.targets_released());
        world.advance_to(one_second + Span::from_millis(1500));
        // 1.5 s of the target's own time, not 2.5 of the world's.
        assert!(
            (world.target_time_s() - 1.5).abs() < 1e-9,
            "{}",
            world.target_time_s()
        );
        assert!((world.target_position().x - 0.30).abs() < 1e-9);
    }

    #[test]
    fn a_stalled_link_skips_the_cycles_of_its_stall_and_only_that_robot_s() {
        let mut config = WorldConfig::default();
        config.faults.link.stall_probability = 1.0;
        config.faults.link.stall_s = 0.3;
        let mut stalling = world(config).expect("a valid world");
        let step = stalling.physics_step();
        let mut carried = Vec::new();
        while stalling.now() < Time::ZERO + step.times(70) {
            carried.push(stalling.link_carries_cycle(0));
            stalling.step();
        }
        // Every carried cycle stalls the next 0.3 s: 30 steps off, then one on.
        let on: Vec<usize> = (0..carried.len()).filter(|&i| carried[i]).collect();
        assert_eq!(on, [0, 30, 60], "{carried:?}");
        // Robot 2 never asked: its link is fresh.
        assert!(stalling.link_carries_cycle(1));
        // Off by default: every cycle runs.
        let mut clean = world(WorldConfig::default()).expect("a valid world");
        assert!((0..50).all(|_| {
            let carried = clean.link_carries_cycle(0);
            clean.step();
            carried
        }));
    }

    #[test]
    fn a_stall_inside_the_cycle_holds_its_command_and_its_frame_until_it_ends() {
        let mut config = WorldConfig::default();
        config.faults.link.stall_probability = 1.0;
        config.faults.link.stall_s = 0.3;
        config.faults.link.stall_inside_share = 1.0;
        let mut stalling = world(config.clone()).expect("a valid world");
        let stall_ends = Time::ZERO + Span::from_millis(300);
        assert!(stalling.link_carries_cycle(0));
        let drive = WheelCommand { left: 5, right: 5 };
        stalling.output(0, HeldOutput::Wheels(drive));
        stalling.output(0, HeldOutput::Frame([7; RADIO_PAYLOAD_LEN]));
        let start = stalling.encoders(0);
        while stalling.now() < stall_ends {
            stalling.step();
            assert_eq!(stalling.encoders(0), start, "at {}", stalling.now());
            assert!(stalling.receive_radio(1).is_none(), "at {}", stalling.now());
        }
        // The stall ends: the step from its end drives the wheels, and the frame leaves
        // then, to arrive after the radio's latency.
        stalling.step();
        assert_ne!(stalling.encoders(0), start);
        let latency = Span::from_secs_f64(stalling.config().radio.latency_s).expect("a span");
        while stalling.now() < stall_ends + latency {
            assert!(stalling.receive_radio(1).is_none(), "at {}", stalling.now());
            stalling.step();
        }
        let frame = stalling.receive_radio(1).expect("the frame went out");
        assert_eq!(frame.payload, [7; RADIO_PAYLOAD_LEN]);
        // The same stall between cycles: the outputs go out at once.
        config.faults.link.stall_inside_share = 0.0;
        let mut between = world(config).expect("a valid world");
        assert!(between.link_carries_cycle(0));
        between.output(0, HeldOutput::Wheels(drive));
        between.output(0, HeldOutput::Frame([7; RADIO_PAYLOAD_LEN]));
        for _ in 0..10 {
            between.step();
        }
        assert_ne!(between.encoders(0), start);
        assert!(between.receive_radio(1).is_some());
        assert!(!between.link_carries_cycle(0), "the next cycle still waits");
    }

    fn bright_pixels(scan: &Scan) -> usize {
        scan.0.iter().filter(|&&p| p > 150).count()
    }

    #[test]
    fn fault_errors_name_the_field() {
        let mut config = WorldConfig::default();
        config.faults.radio.duplicate_probability = 1.5;
        let error = world(config).err().expect("rejected");
        assert_eq!(
            error.to_string(),
            "world.faults.radio.duplicate_probability = 1.5: must be in [0, 1]"
        );
    }

    #[test]
    fn camera_faults_hide_flatten_and_saturate_the_scan() {
        let mut plain = world(WorldConfig::default()).expect("valid");
        assert!(bright_pixels(&plain.scan(0)) > 0, "the target is in view");
        let mut config = WorldConfig::default();
        config.faults.camera.occlusions.push(Occlusion {
            robot_id: Some(1),
            from_s: 0.0,
            to_s: 1.0,
        });
        let mut occluded = world(config).expect("valid");
        assert_eq!(bright_pixels(&occluded.scan(0)), 0);
        assert!(
            bright_pixels(&occluded.scan(1)) > 0,
            "robot 2 still sees it"
        );
        for (field, level) in [(0, 60), (1, 255)] {
            let mut config = WorldConfig::default();
            if field == 0 {
                config.faults.camera.flat_probability = 1.0;
            } else {
                config.faults.camera.saturated_probability = 1.0;
            }
            let mut faulty = world(config).expect("valid");
            assert_eq!(faulty.scan(0), Scan([level; SCAN_PIXELS]));
        }
    }

    #[test]
    fn a_teammate_between_the_camera_and_the_target_hides_it() {
        // Robot 1 at the origin looks at the target 0.15 m ahead; robot 2 stands at
        // 0.08 m, 0.02 m off the line of sight (inside a body's radius), then 0.05 m off.
        let target = TargetMotion::Line {
            start: [0.15, 0.0],
            heading_rad: 0.0,
            speed_mps: 0.0,
        };
        let scan_with_teammate_at = |y_m: f64| {
            let robots = [
                RobotSpec {
                    radio_id: 1,
                    start: Pose::new(0.0, 0.0, 0.0),
                },
                RobotSpec {
                    radio_id: 2,
                    start: Pose::new(0.08, y_m, 0.0),
                },
            ];
            let mut world = World::new(WorldConfig::default(), &target, &robots, 4).expect("valid");
            world.scan(0)
        };
        assert_eq!(bright_pixels(&scan_with_teammate_at(0.02)), 0);
        assert!(bright_pixels(&scan_with_teammate_at(0.05)) > 0);
        // Behind the camera or beyond the target, a body hides nothing.
        let lens = Point2::new(0.0, 0.0);
        let at = Point2::new(0.15, 0.0);
        assert!(!blocks_sight(Point2::new(-0.01, 0.0), lens, at));
        assert!(!blocks_sight(Point2::new(0.16, 0.0), lens, at));
        assert!(blocks_sight(Point2::new(0.14, 0.034), lens, at));
        assert!(!blocks_sight(Point2::new(0.14, 0.036), lens, at));
    }

    #[test]
    fn faults_that_are_off_leave_every_scan_unchanged() {
        // Faults that never fire (an occlusion in the past, a zero probability) draw
        // nothing from the normal streams.
        let mut config = WorldConfig::default();
        config.faults.camera.occlusions.push(Occlusion {
            robot_id: None,
            from_s: -2.0,
            to_s: -1.0,
        });
        let mut plain = world(WorldConfig::default()).expect("valid");
        let mut faulty = world(config).expect("valid");
        for _ in 0..20 {
            assert_eq!(plain.scan(0), faulty.scan(0));
            plain.step();
            faulty.step();
        }
    }
}
