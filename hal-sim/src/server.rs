//! The simulated robots' capabilities, and the lockstep that runs them on one thread.
//!
//! A [`SimRobot`] is one robot's view of the world for the length of a cycle: it
//! implements the core's `Wheels`, `LinearCamera` and `TeamRadio` by reading and
//! commanding the [`World`] directly. [`Lockstep`] advances the world to each control
//! tick and hands it to the caller, who runs every robot's cycle in turn. A frame sent
//! at tick t is never delivered within t, so the order in which robots run within a
//! tick cannot change the outcome, and with per-robot random streams a seed gives the
//! same run bit for bit.

use std::ops::ControlFlow;

use thiserror::Error;
use tracker_core::radio::RADIO_PAYLOAD_LEN;
use tracker_core::robot::{
    self, EncoderCounts, ErrorKind, ErrorType, LinearCamera, RadioPacket, Scan, TeamRadio,
    WheelCommand, Wheels,
};
use tracker_core::time::{ReadClock, Span, Time};

use crate::world::{HeldOutput, World};

#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum SimError {
    #[error("the world has no robot {index} (it has {count})")]
    NoSuchRobot { index: usize, count: usize },
    #[error("invalid simulation request: {0}")]
    Invalid(String),
}

impl robot::Error for SimError {
    fn kind(&self) -> ErrorKind {
        ErrorKind::InvalidArgument
    }
}

/// One robot of the world, for one cycle.
pub struct SimRobot<'w> {
    world: &'w mut World,
    index: usize,
}

impl World {
    /// Robot `index`'s capabilities, borrowing the world for the cycle.
    pub fn robot(&mut self, index: usize) -> Result<SimRobot<'_>, SimError> {
        let count = self.robot_count();
        if index >= count {
            return Err(SimError::NoSuchRobot { index, count });
        }
        Ok(SimRobot { world: self, index })
    }
}

impl SimRobot<'_> {
    pub fn radio_id(&self) -> u8 {
        self.world.radio_id(self.index)
    }
}

impl ErrorType for SimRobot<'_> {
    type Error = SimError;
}

impl Wheels for SimRobot<'_> {
    fn read_encoders(&mut self) -> Result<EncoderCounts, SimError> {
        Ok(self.world.encoders(self.index))
    }

    fn set_wheel_speeds(&mut self, command: WheelCommand) -> Result<(), SimError> {
        self.world.output(self.index, HeldOutput::Wheels(command));
        Ok(())
    }
}

impl LinearCamera for SimRobot<'_> {
    fn read_scan(&mut self) -> Result<Scan, SimError> {
        Ok(self.world.scan(self.index))
    }
}

impl TeamRadio for SimRobot<'_> {
    fn send_radio(&mut self, payload: &[u8; RADIO_PAYLOAD_LEN]) -> Result<(), SimError> {
        self.world.output(self.index, HeldOutput::Frame(*payload));
        Ok(())
    }

    fn receive_radio(&mut self) -> Result<Option<RadioPacket>, SimError> {
        Ok(self.world.receive_radio(self.index))
    }
}

/// The world's time is a clock to read; only [`Lockstep`] moves it, stepping the
/// physics.
impl ReadClock for World {
    fn now(&self) -> Time {
        World::now(self)
    }
}

/// The simulated clock: control ticks t_k = k * period for k = 0..=last, the world
/// stepped to each before the robots run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Lockstep {
    period: Span,
    last_tick: u64,
}

impl Lockstep {
    /// Ticks every `control_period` for `duration` (rounded to whole periods).
    pub fn new(control_period: Span, duration: Span) -> Result<Self, SimError> {
        if control_period <= Span::ZERO {
            return Err(SimError::Invalid(format!(
                "control period {control_period} must be positive"
            )));
        }
        if duration < Span::ZERO {
            return Err(SimError::Invalid(format!(
                "duration {duration} must be non-negative"
            )));
        }
        let (period, duration) = (control_period.as_micros(), duration.as_micros());
        let last_tick = ((duration + period / 2) / period) as u64;
        Ok(Self {
            period: control_period,
            last_tick,
        })
    }

    pub fn period(&self) -> Span {
        self.period
    }

    /// How many ticks the run has (the one at t = 0 included).
    pub fn tick_count(&self) -> u64 {
        self.last_tick + 1
    }

    pub fn time_of(&self, tick: u64) -> Time {
        Time::ZERO + self.period.times(tick as i64)
    }

    /// Advances `world` to each tick and calls `each_tick(tick, time, world)`, which
    /// runs the robots' cycles; it stops early when that returns `Break`. Returns the
    /// number of ticks run.
    pub fn run(
        &self,
        world: &mut World,
        mut each_tick: impl FnMut(u64, Time, &mut World) -> ControlFlow<()>,
    ) -> u64 {
        for tick in 0..=self.last_tick {
            let time = self.time_of(tick);
            world.advance_to(time);
            if each_tick(tick, time, world).is_break() {
                return tick + 1;
            }
        }
        self.tick_count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::target::TargetMotion;
    use crate::world::{RobotSpec, WorldConfig};
    use tracker_core::geometry::Pose;

    fn world() -> World {
        World::new(
            WorldConfig::default(),
            &TargetMotion::Line {
                start: [0.0, 0.2],
                heading_rad: 0.0,
                speed_mps: 0.0,
            },
            &[
                RobotSpec {
                    radio_id: 1,
                    start: Pose::new(-0.045, 0.0, 0.0),
                },
                RobotSpec {
                    radio_id: 2,
                    start: Pose::new(0.045, 0.0, 0.0),
                },
            ],
            7,
        )
        .expect("valid world")
    }

    #[test]
    fn a_robot_s_wheel_command_drives_its_encoders_and_no_one_else_s() {
        let mut world = world();
        world
            .robot(0)
            .expect("robot 0")
            .set_wheel_speeds(WheelCommand { left: 5, right: -5 })
            .expect("the command");
        for _ in 0..10 {
            world.step();
        }
        let mut robot = world.robot(0).expect("robot 0");
        let counts = robot.read_encoders().expect("encoders");
        assert!(counts.left > 0 && counts.right < 0, "{counts:?}");
        let other = world
            .robot(1)
            .expect("robot 1")
            .read_encoders()
            .expect("encoders");
        assert_eq!(other, EncoderCounts::default());
    }

    #[test]
    fn ticks_are_whole_periods_and_the_world_is_at_each() {
        let lockstep =
            Lockstep::new(Span::from_millis(100), Span::from_millis(1040)).expect("valid");
        assert_eq!(lockstep.tick_count(), 11);
        let mut world = world();
        let mut seen = Vec::new();
        let ran = lockstep.run(&mut world, |tick, time, world| {
            assert_eq!(world.now(), time, "the world is at the tick");
            seen.push((tick, time));
            ControlFlow::Continue(())
        });
        assert_eq!(ran, 11);
        assert_eq!(seen.last(), Some(&(10, Time::from_millis(1000))));
    }

    #[test]
    fn a_break_ends_the_run() {
        let lockstep = Lockstep::new(Span::from_millis(50), Span::from_millis(1000)).expect("ok");
        let mut world = world();
        let ran = lockstep.run(&mut world, |tick, _, _| {
            if tick == 3 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        });
        assert_eq!(ran, 4);
        assert_eq!(world.now(), Time::from_millis(150));
    }

    #[test]
    fn bad_periods_and_robots_are_refused() {
        assert!(Lockstep::new(Span::ZERO, Span::from_millis(1)).is_err());
        assert!(Lockstep::new(Span::from_millis(1), Span::from_millis(-1)).is_err());
        let mut world = world();
        assert_eq!(
            world.robot(2).err(),
            Some(SimError::NoSuchRobot { index: 2, count: 2 })
        );
    }

    #[test]
    fn a_frame_sent_in_a_tick_arrives_in_a_later_one() {
        let lockstep = Lockstep::new(Span::from_millis(50), Span::from_millis(100)).expect("ok");
        let mut world = world();
        let mut arrivals = Vec::new();
        lockstep.run(&mut world, |tick, _, world| {
            let mut first = world.robot(0).expect("robot 0");
            if tick == 0 {
                first.send_radio(&[9; RADIO_PAYLOAD_LEN]).expect("send");
            }
            let mut second = world.robot(1).expect("robot 1");
            while let Some(packet) = second.receive_radio().expect("receive") {
                arrivals.push((tick, packet.from));
            }
            ControlFlow::Continue(())
        });
        assert_eq!(arrivals, vec![(1, 1)]);
    }
}
