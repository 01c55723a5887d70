//! The per-robot tracker: one robot's readings and its teammates' messages in, wheel
//! commands and its own message out. It knows only what that robot could know.
//!
//! [`RobotTracker::step`] runs one control cycle through parts that each keep their
//! own state between cycles:
//! - `sightings`: whether this robot's camera sees the target, and since when it
//!   does not;
//! - `radio_watch`: teammates' frames in (checked by `teammates`), what they tell
//!   about the team's radio, and this robot's frame out;
//! - `fusion`: this robot's and its teammates' bearings into the estimator, as fixes
//!   or as starts without one;
//! - `plan`: the formation re-planned at each event;
//! - `search`: what a robot drives that does not see the target, or sees it before
//!   any plan;
//! - `steering`: the plan's arc followed, and the wheel command.

mod config;
mod events;
mod fusion;
mod hold;
mod plan;
mod radio_watch;
mod search;
mod sightings;
mod steering;
mod team_ids;
mod teammates;

pub use config::{
    CONTROL_PERIOD_RANGE_S, CameraConfig, CheckedConfig, ConfigError, MAX_TIME_SETTING_S,
    RobotIdentity, Timing, TrackerConfig,
};
pub use events::TrackerEvent;
pub use fusion::FixRecord;
pub use hold::{HOLD_MEMORY, HoldEstimate};
pub use radio_watch::SILENT_TEAMMATES_AFTER;
pub use team_ids::TeamIds;
pub use teammates::{
    Disagreement, FrameRejection, RadioCounters, RadioPolicy, TeammateReport, Teammates, Witness,
};

use crate::bearing::{BearingExtractor, NoTarget};
use crate::control::ControlOutput;
use crate::estimation::{FilterCounters, TargetEstimate, TargetEstimator};
use crate::geometry::Pose;
use crate::odometry::Odometry;
use crate::planning::{EventPlan, Slot};
use crate::radio::{EncodeError, FrameAuth, RADIO_PAYLOAD_LEN};
use crate::robot::{EncoderCounts, RadioPacket, Scan, WheelCommand};
use crate::time::{Span, Time};

use fusion::{Fusion, OwnSample};
use plan::Planning;
use radio_watch::RadioWatch;
use search::Search;
use sightings::Sightings;
use steering::Drive;

/// One control cycle's inputs, all read from the robot by the caller.
#[derive(Debug, Clone, Copy)]
pub struct StepInput<'a> {
    /// This robot's clock.
    pub time: Time,
    pub encoders: EncoderCounts,
    pub scan: &'a Scan,
    /// Radio packets received since the previous cycle.
    pub radio: &'a [RadioPacket],
}

/// The vectors of a step's output, handed back for the next step so that a step in a
/// loop allocates nothing ([`StepOutput::into_buffers`], [`RobotTracker::step_with`]).
#[derive(Debug, Default)]
pub struct StepBuffers {
    fixes: Vec<FixRecord>,
    events: Vec<TrackerEvent>,
}

/// What one cycle computed, for the caller to act on and to log.
#[derive(Debug, Clone)]
pub struct StepOutput {
    /// The time the readings were stamped with (the step's input time).
    pub time: Time,
    pub wheels: WheelCommand,
    /// The frame to broadcast to the teammates.
    pub radio: [u8; RADIO_PAYLOAD_LEN],
    /// The encoder counters this cycle read, as the robot reported them.
    pub encoders: EncoderCounts,
    pub pose: Pose,
    pub bearing: Result<f64, NoTarget>,
    pub fixes: Vec<FixRecord>,
    /// The target estimate at this cycle's time.
    pub estimate: Option<TargetEstimate>,
    /// The plan made this cycle, if an event fell in it.
    pub plan: Option<EventPlan>,
    pub control: Option<ControlOutput>,
    pub events: Vec<TrackerEvent>,
}

impl StepOutput {
    /// This output's vectors, for the next step to empty and fill.
    pub fn into_buffers(self) -> StepBuffers {
        StepBuffers {
            fixes: self.fixes,
            events: self.events,
        }
    }
}

/// What estimation refused, for the summary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EstimationCounters {
    /// Fixes beyond the camera's range from a robot whose bearing made them.
    pub fixes_out_of_range: u64,
    /// The filter's counts; None for the fix-based estimators.
    pub filter: Option<FilterCounters>,
}

#[derive(Debug, Clone, thiserror::Error)]
pub enum TrackerError {
    #[error("cannot encode this robot's radio frame: {0}")]
    Encode(#[from] EncodeError),
    #[error("time went backwards: {now} after {previous}")]
    TimeWentBackwards { now: Time, previous: Time },
}

/// When this tracker's cycles ran, and so how long a command may stand.
struct Cycles {
    /// The first cycle's time: the run's start.
    first: Option<Time>,
    /// The previous cycle's time.
    last: Option<Time>,
    /// How long a command may stand: the longest recent gap between cycles.
    hold: HoldEstimate,
}

/// Where one cycle stands in the run.
#[derive(Debug, Clone, Copy)]
struct Cycle {
    /// Since the previous cycle; zero at the first.
    dt: Span,
    /// The first cycle's time (this one's, at the first).
    started: Time,
    is_first: bool,
}

impl Cycles {
    fn new(control_period: Span) -> Self {
        Self {
            first: None,
            last: None,
            hold: HoldEstimate::new(control_period),
        }
    }

    /// Takes the cycle at `now`; one before the previous is refused.
    fn advance(&mut self, now: Time) -> Result<Cycle, TrackerError> {
        let dt = match self.last {
            Some(previous) if now < previous => {
                return Err(TrackerError::TimeWentBackwards { now, previous });
            }
            Some(previous) => now - previous,
            None => Span::ZERO,
        };
        if self.last.is_some() {
            self.hold.observe(dt);
        }
        self.last = Some(now);
        let is_first = self.first.is_none();
        let started = *self.first.get_or_insert(now);
        Ok(Cycle {
            dt,
            started,
            is_first,
        })
    }
}

pub struct RobotTracker {
    config: TrackerConfig,
    timing: Timing,
    identity: RobotIdentity,
    slot: Slot,
    desired_bearing_rad: f64,
    extractor: BearingExtractor,
    odometry: Odometry,
    estimator: Box<dyn TargetEstimator>,
    teammates: Teammates,
    cycles: Cycles,
    sightings: Sightings,
    fusion: Fusion,
    plan: Planning,
    search: Search,
    drive: Drive,
    radio_watch: RadioWatch,
    /// The sequence number of this robot's next frame.
    sequence: u8,
}

impl RobotTracker {
    /// Builds a tracker from a checked configuration ([`TrackerConfig::check`]).
    pub fn new(checked: CheckedConfig) -> Self {
        let (config, identity, timing, calibration) = checked.into_parts();
        let slot = identity.role.slot(&config.formation);
        Self {
            desired_bearing_rad: config.formation.desired_bearing(slot),
            extractor: BearingExtractor::new(config.bearing.clone(), calibration),
            odometry: Odometry::new(config.wheels, identity.start),
            estimator: {
                let mut estimator = config.estimator.build_with(timing.estimator_window);
                estimator.set_camera_range(config.camera.max_range_m);
                estimator
            },
            teammates: Teammates::new(
                &identity.teammates,
                RadioPolicy {
                    max_skew: timing.max_clock_skew,
                    max_age: timing.max_frame_age,
                    replay_window: timing.replay_window,
                    restart_silence: timing.restart_silence,
                    max_teammate_speed_mps: config.max_teammate_speed_mps,
                    trusted_ahead: timing.pairing_tolerance,
                },
            ),
            cycles: Cycles::new(timing.control_period),
            sightings: Sightings::default(),
            fusion: Fusion::new(&timing),
            plan: Planning::default(),
            search: Search::new(&identity),
            drive: Drive::default(),
            radio_watch: RadioWatch::default(),
            sequence: 0,
            timing,
            slot,
            config,
            identity,
        }
    }

    /// Before the first step: carry on from `pose` at encoder `counts` rather than the
    /// configured start (a restarted process that found its journal).
    pub fn resume(&mut self, pose: Pose, counts: EncoderCounts) {
        self.odometry.resume(pose, counts);
    }

    pub fn id(&self) -> u8 {
        self.identity.id
    }

    /// Replaces the target estimator the configuration built (a research hook: the
    /// rehearsal's `--oracle` gives the tracker the world's truth through it, to
    /// measure what the rest of the loop achieves with a perfect estimate).
    pub fn replace_estimator(&mut self, mut estimator: Box<dyn TargetEstimator>) {
        estimator.set_camera_range(self.config.camera.max_range_m);
        self.estimator = estimator;
    }

    pub fn config(&self) -> &TrackerConfig {
        &self.config
    }

    /// The configuration's times, as the tracker schedules with them.
    pub fn timing(&self) -> Timing {
        self.timing
    }

    pub fn desired_bearing(&self) -> f64 {
        self.desired_bearing_rad
    }

    pub fn radio_counters(&self) -> RadioCounters {
        self.teammates.counters
    }

    /// Seals this robot's frames with, and opens its teammates' with, `auth` (the
    /// team's key; without one frames are unauthenticated, format 1).
    pub fn set_frame_auth(&mut self, auth: FrameAuth) {
        self.teammates.set_auth(auth);
    }

    /// Whether this robot's frames carry the team key's MAC.
    pub fn frames_authenticated(&self) -> bool {
        self.teammates.auth().is_keyed()
    }

    /// What the estimator refused so far: fixes beyond range, and the filter's counts.
    pub fn estimation_counters(&self) -> EstimationCounters {
        EstimationCounters {
            fixes_out_of_range: self.fusion.fixes_out_of_range(),
            filter: self.estimator.filter_counters(),
        }
    }

    /// Whether `packet` is a frame already too old to use (`tracker.max_frame_age_s`)
    /// at the previous step's time, so certainly by the next: a backlog that built up
    /// in the turret while the link stalled. The step still receives and counts it.
    pub fn frame_is_stale(&self, packet: &RadioPacket) -> bool {
        self.cycles
            .last
            .is_some_and(|previous| self.teammates.is_stale(packet, previous))
    }

    /// Whether `packet` will be refused by the first checks, as of the previous
    /// step's time: it does not decode or fails the team key's check (a forgery), or
    /// is stale ([`RobotTracker::frame_is_stale`]). Before the first step, no. The step
    /// still receives, refuses and counts it.
    pub fn frame_is_refused_early(&self, packet: &RadioPacket) -> bool {
        self.cycles
            .last
            .is_some_and(|previous| self.teammates.is_refused_early(packet, previous))
    }

    /// One control cycle. Sensors -> estimation -> planning -> control -> wheels.
    pub fn step(&mut self, input: StepInput<'_>) -> Result<StepOutput, TrackerError> {
        self.step_with(input, StepBuffers::default())
    }

    /// [`RobotTracker::step`], filling the vectors of an earlier output
    /// ([`StepOutput::into_buffers`]) rather than new ones.
    pub fn step_with(
        &mut self,
        input: StepInput<'_>,
        buffers: StepBuffers,
    ) -> Result<StepOutput, TrackerError> {
        let StepBuffers {
            mut fixes,
            mut events,
        } = buffers;
        fixes.clear();
        events.clear();
        let now = input.time;
        let cycle = self.cycles.advance(now)?;

        let pose = self.odometry.update(input.encoders);
        let bearing = self.look(now, pose, input.scan, &mut events);
        let own_ray = bearing.as_ref().ok().map(|&alpha| self.ray(&pose, alpha));
        self.receive_frames(now, own_ray, input.radio, &mut events);
        self.report_silent_teammates(now, cycle, &mut events);
        self.triangulate_fresh(now, &mut fixes, &mut events);
        self.start_alone(now);

        let plan = self.plan_if_due(now, pose, &mut events);
        let estimate = self.estimator.estimate_at(now);
        let control = self.control(
            now,
            cycle.dt,
            &pose,
            &bearing,
            estimate.as_ref(),
            &mut events,
        );
        let wheels = self.wheel_command(&pose, &bearing, control, estimate.as_ref());

        let radio = self.outgoing_frame(now, pose, &bearing)?;
        Ok(StepOutput {
            time: input.time,
            wheels,
            radio,
            encoders: input.encoders,
            pose,
            bearing,
            fixes,
            estimate,
            plan,
            control,
            events,
        })
    }

    /// This robot's bearing of the target in `scan`: a loss or a return said, a
    /// bearing given to the estimator, and remembered with the pose either way to pair
    /// with teammates' late ones.
    fn look(
        &mut self,
        now: Time,
        pose: Pose,
        scan: &Scan,
        events: &mut Vec<TrackerEvent>,
    ) -> Result<f64, NoTarget> {
        let bearing = self.extractor.extract(scan).map(|b| b.alpha_rad);
        self.sightings
            .track(now, &bearing, &self.fusion.own, events);
        self.search.note_start_heading(pose.heading);
        if let Ok(alpha) = bearing {
            let ray = self.ray(&pose, alpha);
            self.sightings.saw(ray);
            self.observe_bearing(now, ray, self.identity.id, events);
        }
        self.fusion.own.remember(OwnSample {
            time: now,
            pose,
            bearing: bearing.ok(),
        });
        bearing
    }

    /// This robot's distance to the target in formation, m.
    fn formation_range_m(&self) -> f64 {
        self.config.formation.desired_range(self.slot)
    }
}

#[cfg(test)]
mod test_support;

#[cfg(test)]
mod tests {
    use super::test_support::*;
    use super::*;
    use crate::geometry::Point2;
    use crate::nalgebra::Vector2;

    /// An estimator that always says the target is at (1, 2), standing.
    struct Fixed;

    impl TargetEstimator for Fixed {
        fn observe_fix(&mut self, _time: Time, _position: Point2<f64>) {}
        fn estimate_at(&self, time: Time) -> Option<TargetEstimate> {
            Some(TargetEstimate {
                time,
                position: Point2::new(1.0, 2.0),
                velocity: Vector2::zeros(),
                position_covariance: None,
                velocity_covariance: None,
            })
        }
        fn last_fix_time(&self) -> Option<Time> {
            Some(Time::ZERO)
        }
        fn reset(&mut self) {}
    }

    #[test]
    fn a_replaced_estimator_is_the_one_the_tracker_asks() {
        let (mut left, _) = pair();
        left.replace_estimator(Box::new(Fixed));
        let out = step(&mut left, 0.0, &flat_scan(), &[]);
        let estimate = out.estimate.expect("the replacement's");
        assert_eq!(estimate.position, Point2::new(1.0, 2.0));
    }

    #[test]
    fn time_going_backwards_is_an_error() {
        let (mut left, _) = pair();
        step(&mut left, 1.0, &flat_scan(), &[]);
        let result = left.step(StepInput {
            time: Time::from_millis(500),
            encoders: EncoderCounts::default(),
            scan: &flat_scan(),
            radio: &[],
        });
        assert!(matches!(
            result,
            Err(TrackerError::TimeWentBackwards { .. })
        ));
    }
}
