//! Lockstep between the world and robot threads.
//!
//! Each robot's tracker runs in its own thread and reaches the world only through a
//! [`SimRobot`], which implements the core's `Robot` trait. The world advances to each
//! control tick, lets every robot run one cycle, and moves on only when all have
//! finished: the simulated clock is slaved to physics, and with per-robot random
//! streams and same-instant radio delivery ruled out, a seed gives the same run bit for
//! bit however the threads interleave.

use crossbeam_channel::{Receiver, Sender, bounded, unbounded};
use thiserror::Error;
use tracker_core::radio::RADIO_PAYLOAD_LEN;
use tracker_core::robot::{self, EncoderCounts, ErrorKind, RadioPacket, Robot, Scan, WheelCommand};

use crate::world::World;

#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum SimError {
    #[error("the simulated world has shut down")]
    WorldGone,
    #[error("robot {0} called the world outside a control tick")]
    OutsideTick(u8),
    #[error("invalid simulation request: {0}")]
    Invalid(String),
}

impl robot::Error for SimError {
    fn kind(&self) -> ErrorKind {
        match self {
            SimError::WorldGone => ErrorKind::Disconnected,
            SimError::OutsideTick(_) | SimError::Invalid(_) => ErrorKind::InvalidArgument,
        }
    }
}

#[derive(Debug)]
enum Request {
    Encoders,
    Scan,
    SetWheels(WheelCommand),
    Send([u8; RADIO_PAYLOAD_LEN]),
    Receive,
    EndTick,
    Detach,
}

#[derive(Debug)]
enum Reply {
    Encoders(EncoderCounts),
    Scan(Box<Scan>),
    Packet(Option<RadioPacket>),
    Done,
}

/// One robot's connection to the simulated world.
pub struct SimRobot {
    index: usize,
    radio_id: u8,
    requests: Sender<(usize, Request)>,
    replies: Receiver<Reply>,
    ticks: Receiver<f64>,
    in_tick: bool,
}

impl SimRobot {
    pub fn radio_id(&self) -> u8 {
        self.radio_id
    }

    /// Blocks until the world reaches the next control tick and returns its time, or
    /// `None` when the run is over.
    pub fn wait_tick(&mut self) -> Option<f64> {
        let time = self.ticks.recv().ok()?;
        self.in_tick = true;
        Some(time)
    }

    /// Ends this robot's cycle; the world moves on once every robot has.
    pub fn end_tick(&mut self) -> Result<(), SimError> {
        self.call(Request::EndTick)?;
        self.in_tick = false;
        Ok(())
    }

    fn call(&mut self, request: Request) -> Result<Reply, SimError> {
        if !self.in_tick {
            return Err(SimError::OutsideTick(self.radio_id));
        }
        self.requests
            .send((self.index, request))
            .map_err(|_| SimError::WorldGone)?;
        self.replies.recv().map_err(|_| SimError::WorldGone)
    }

    fn unexpected(reply: Reply) -> SimError {
        SimError::Invalid(format!("unexpected reply {reply:?}"))
    }
}

impl Drop for SimRobot {
    fn drop(&mut self) {
        // The world stops waiting for a robot whose thread has ended. Its wheels keep
        // their last command, as a real robot's would: stopping is the driver's job.
        let _ = self.requests.send((self.index, Request::Detach));
    }
}

impl Robot for SimRobot {
    type Error = SimError;

    fn read_encoders(&mut self) -> Result<EncoderCounts, SimError> {
        match self.call(Request::Encoders)? {
            Reply::Encoders(counts) => Ok(counts),
            other => Err(Self::unexpected(other)),
        }
    }

    fn read_scan(&mut self) -> Result<Scan, SimError> {
        match self.call(Request::Scan)? {
            Reply::Scan(scan) => Ok(*scan),
            other => Err(Self::unexpected(other)),
        }
    }

    fn set_wheel_speeds(&mut self, command: WheelCommand) -> Result<(), SimError> {
        self.call(Request::SetWheels(command)).map(|_| ())
    }

    fn send_radio(&mut self, payload: &[u8; RADIO_PAYLOAD_LEN]) -> Result<(), SimError> {
        self.call(Request::Send(*payload)).map(|_| ())
    }

    fn receive_radio(&mut self) -> Result<Option<RadioPacket>, SimError> {
        match self.call(Request::Receive)? {
            Reply::Packet(packet) => Ok(packet),
            other => Err(Self::unexpected(other)),
        }
    }
}

/// Owns the world and serves the robots' requests tick by tick.
pub struct Simulation {
    world: World,
    requests: Receiver<(usize, Request)>,
    replies: Vec<Sender<Reply>>,
    ticks: Vec<Sender<f64>>,
    attached: Vec<bool>,
}

impl Simulation {
    /// The simulation and one handle per robot, in the world's robot order.
    pub fn new(world: World) -> (Self, Vec<SimRobot>) {
        let (request_tx, request_rx) = unbounded();
        let mut replies = Vec::new();
        let mut ticks = Vec::new();
        let mut handles = Vec::new();
        for index in 0..world.robot_count() {
            let (reply_tx, reply_rx) = bounded(1);
            let (tick_tx, tick_rx) = bounded(1);
            replies.push(reply_tx);
            ticks.push(tick_tx);
            handles.push(SimRobot {
                index,
                radio_id: world.radio_id(index),
                requests: request_tx.clone(),
                replies: reply_rx,
                ticks: tick_rx,
                in_tick: false,
            });
        }
        let attached = vec![true; world.robot_count()];
        let simulation = Self {
            world,
            requests: request_rx,
            replies,
            ticks,
            attached,
        };
        (simulation, handles)
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    /// Runs control ticks at t = k * `control_period_s` for k = 0..=duration/period.
    /// `observe` sees the world at each tick before the robots act (ground truth for
    /// logging), and the robots' threads see `None` from `wait_tick` afterwards.
    pub fn run(
        mut self,
        control_period_s: f64,
        duration_s: f64,
        mut observe: impl FnMut(u64, &World),
    ) -> Result<World, SimError> {
        if !(control_period_s.is_finite() && control_period_s > 0.0) {
            return Err(SimError::Invalid(format!(
                "control period {control_period_s} s must be positive"
            )));
        }
        if !(duration_s.is_finite() && duration_s >= 0.0) {
            return Err(SimError::Invalid(format!(
                "duration {duration_s} s must be non-negative"
            )));
        }
        let ticks = (duration_s / control_period_s).round() as u64;
        for tick in 0..=ticks {
            let time = tick as f64 * control_period_s;
            self.world.advance_to(time);
            observe(tick, &self.world);
            if !self.run_tick(time) {
                break;
            }
        }
        // Dropping the tick senders ends every robot's wait.
        Ok(self.world)
    }

    /// One tick: wake every attached robot and serve it until it ends its cycle.
    /// Returns false once no robot is left.
    fn run_tick(&mut self, time: f64) -> bool {
        let mut pending = vec![false; self.ticks.len()];
        for (index, tick) in self.ticks.iter().enumerate() {
            if self.attached[index] {
                pending[index] = tick.send(time).is_ok();
                self.attached[index] = pending[index];
            }
        }
        while pending.iter().any(|&p| p) {
            let Ok((index, request)) = self.requests.recv() else {
                return false;
            };
            let reply = match request {
                Request::Encoders => Reply::Encoders(self.world.encoders(index)),
                Request::Scan => Reply::Scan(Box::new(self.world.scan(index))),
                Request::SetWheels(command) => {
                    self.world.set_command(index, command);
                    Reply::Done
                }
                Request::Send(payload) => {
                    self.world.send_radio(index, payload);
                    Reply::Done
                }
                Request::Receive => Reply::Packet(self.world.receive_radio(index)),
                Request::EndTick => {
                    pending[index] = false;
                    Reply::Done
                }
                Request::Detach => {
                    self.attached[index] = false;
                    pending[index] = false;
                    continue;
                }
            };
            if self.replies[index].send(reply).is_err() {
                self.attached[index] = false;
                pending[index] = false;
            }
        }
        self.attached.iter().any(|&a| a)
    }
}
