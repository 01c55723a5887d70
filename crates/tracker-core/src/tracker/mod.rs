//! The per-robot tracker: one robot's readings and its teammates' messages in, wheel
//! commands and its own message out. It knows only what that robot could know.

mod config;
mod hold;
mod teammates;

use std::collections::VecDeque;

pub use config::{
    CONTROL_PERIOD_RANGE_S, CameraConfig, CheckedConfig, ConfigError, MAX_TIME_SETTING_S,
    RobotIdentity, Timing, TrackerConfig,
};
pub use teammates::{
    FrameRejection, RadioCounters, RadioPolicy, TeammateReport, Teammates, Witness,
};

use crate::bearing::{BearingExtractor, NoTarget};
use crate::control::{ControlInput, ControlOutput, VirtualVehicle, WheelQuantizer};
use crate::estimation::{
    BearingOutcome, BearingRay, FilterCounters, NoFix, RangePrior, TargetEstimate, TargetEstimator,
    triangulate_least_squares, triangulate_pair,
};
use crate::geometry::{Point2, Pose, direction, unit, wrap_angle};
use crate::odometry::Odometry;
use crate::planning::search::{along_ray, around_estimate, around_sighting};
use crate::planning::{
    EventPlan, ReferenceArc, SearchBasis, SearchGoal, Slot, Sweep, TeammatePosition, plan_event,
};
use crate::radio::{
    EncodeError, FrameAuth, FrameFlags, RADIO_PAYLOAD_LEN, RadioFrame, wrap_time_ms,
};
use crate::robot::{EncoderCounts, RadioPacket, Scan, WheelCommand};
use crate::time::{Span, Time};
pub use hold::{HOLD_MEMORY, HoldEstimate};

/// How long the robot remembers its own bearings, to pair them with late messages, at
/// least: a teammate's frame as old as `tracker.max_frame_age_s` must still find its
/// partner.
const OWN_HISTORY: Span = Span::from_millis(2000);
/// A teammate's first frame is checked against the estimate only if a fix updated it
/// this recently ...
const WITNESS_ESTIMATE_AGE: Span = Span::from_millis(1000);
/// ... and it is this sure of the target's position (1 sigma): a vaguer one could
/// refuse a teammate that is right.
const WITNESS_MAX_SIGMA_M: f64 = 0.1;
/// How far a robot that sees the target before any plan closes in on it (by its
/// odometry, so a world that waits for the team to start, or wheels that do not turn,
/// do not use it up), and at what share of the search's approach speed (4 cm/s by
/// default: 2 s of it).
const CREEP_DISTANCE_M: f64 = 0.08;
const CREEP_SHARE: f64 = 0.5;
/// A searching robot drives towards a prediction it faces farther than this share of
/// its camera's range (10 cm of 25): facing it and not seeing it, the target is
/// most likely farther than predicted (a single robot's bearings leave the range to
/// the prior), and the view's near part is where it is not.
const APPROACH_BEYOND: f64 = 0.4;
/// Before a plan, a drive to keep the formation's distance to an estimate stops
/// short of this share of that distance if held for [`SAFE_HOLD`].
const APPROACH_TO_SHARE: f64 = 0.5;
/// A faulty serial line was seen to leave 3.2 s between cycles, and a command held
/// 3 s at the approach speed would cross the whole camera range.
const SAFE_HOLD: Span = Span::from_millis(3000);
/// Past this many control periods of hold (a stalling link), wheel commands are
/// rounded to stand on their own rather than dithered over cycles that may not come.
const LONG_HOLD_PERIODS: f64 = 2.0;
/// A command held on a stalling link may stand for its own hold and, when a stall
/// falls inside the next cycle (after its readings, before its command), one more.
/// Its turn keeps a seen target in view for one: sized for two, no turn outwards fits
/// in one wheel unit, the formation narrows until a teammate's body hides the target,
/// and rehearsed on the harsh mix one hold keeps the target in both views 2 to 5
/// points more of the time (seeds 1 to 7200; half a hold loses it by angle instead).
const KEEP_IN_VIEW_HOLDS: f64 = 1.0;
/// ... short of the view's edge by this much, rad (1 degree: the bearing noise).
const KEEP_IN_VIEW_SLACK_RAD: f64 = 0.0175;
/// Before a plan, commands are sized as if held at least this long.
const CAUTIOUS_HOLD: Span = Span::from_millis(1000);
/// A search turns at most this share of the camera's view in one command's hold.
const SWEEP_PER_HOLD: f64 = 0.5;
/// This robot's own bearings refused in a row after which the estimate is dropped.
const OWN_REFUSALS_TO_RESTART: u32 = 3;
/// Refinement passes of the N-robot least-squares fix.
const LEAST_SQUARES_ITERATIONS: usize = 2;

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

/// A triangulated fix and the bearings it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct FixRecord {
    pub time: Time,
    pub position: Point2<f64>,
    /// Radio ids whose bearings went into it, own first.
    pub robots: TeamIds,
}

/// Distinct radio ids, at most one team's worth (ids are 1..=15), in the order they
/// were added; held inline, so a fix allocates nothing.
#[derive(Clone, Copy, PartialEq, Eq, Default)]
pub struct TeamIds {
    ids: [u8; TeamIds::CAPACITY],
    len: u8,
}

impl TeamIds {
    pub const CAPACITY: usize = 15;

    /// Adds `id` unless it is there already or the set is full; whether it was added.
    pub fn insert(&mut self, id: u8) -> bool {
        if self.contains(id) || usize::from(self.len) == Self::CAPACITY {
            return false;
        }
        self.ids[usize::from(self.len)] = id;
        self.len += 1;
        true
    }

    pub fn contains(&self, id: u8) -> bool {
        self.as_slice().contains(&id)
    }

    pub fn as_slice(&self) -> &[u8] {
        &self.ids[..usize::from(self.len)]
    }
}

impl std::fmt::Debug for TeamIds {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.as_slice()).finish()
    }
}

/// The vectors of a step's output, handed back for the next step so that a step in a
/// loop allocates nothing ([`StepOutput::into_buffers`], [`RobotTracker::step_with`]).
#[derive(Debug, Default)]
pub struct StepBuffers {
    fixes: Vec<FixRecord>,
    events: Vec<TrackerEvent>,
}

/// Something worth a line in the log.
#[derive(Debug, Clone, PartialEq)]
pub enum TrackerEvent {
    /// A planner event t_k.
    Planned {
        index: i64,
    },
    /// The planner had no usable estimate and held the robot.
    Held {
        index: i64,
    },
    /// This robot's camera lost the target; the tracker predicts it from now on.
    TargetLost {
        reason: NoTarget,
    },
    /// Seen again after `after`.
    TargetReacquired {
        after: Span,
    },
    /// This robot does not see the target and searches, on this basis (said when the
    /// basis changes).
    Searching {
        basis: SearchBasis,
    },
    /// The filter refused a bearing (robot `robot`'s, taken at `time`).
    BearingRefused {
        robot: u8,
        time: Time,
        outcome: BearingOutcome,
    },
    /// Bearings that did not triangulate, or whose fix was refused.
    NoFix {
        time: Time,
        reason: NoFix,
    },
    /// A teammate's frame passed every check.
    FrameAccepted {
        sender: u8,
        sequence: u8,
        /// Its time stamp, unwrapped onto this robot's clock.
        stamp: Time,
    },
    FrameRejected(FrameRejection),
    /// No frame came from these teammates in the run's first `after`: a radio that
    /// hears nobody, or ids that do not match (`strangers` sent frames instead).
    TeammatesSilent {
        missing: TeamIds,
        strangers: TeamIds,
        /// Frames carrying this robot's own id arrived.
        own_id_heard: bool,
        /// Frames from these radio ids came, but failed the team key's check.
        unauthenticated: TeamIds,
        after: Span,
    },
    /// At the first step of a team with no radio key: any radio on the channel can
    /// send frames these robots accept.
    FramesUnauthenticated,
    /// Teammate `sender`'s frames are stamped `ahead` (at least) of this robot's clock,
    /// more than the pairing tolerance: their bearings pair with the wrong own ones.
    TeammateClockAhead {
        sender: u8,
        ahead: Span,
        tolerance: Span,
    },
}

/// How long a tracker waits for its first frame from each teammate before it says
/// that some never came.
pub const SILENT_TEAMMATES_AFTER: Span = Span::from_millis(3000);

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

impl std::fmt::Display for TrackerEvent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TrackerEvent::Planned { index } => write!(f, "event {index} planned"),
            TrackerEvent::Held { index } => write!(f, "event {index} held: no usable estimate"),
            TrackerEvent::TargetLost { reason } => write!(f, "target lost: {reason}"),
            TrackerEvent::TargetReacquired { after } => {
                write!(f, "target reacquired after {after}")
            }
            TrackerEvent::Searching { basis } => write!(f, "searching {basis}"),
            TrackerEvent::NoFix { time, reason } => {
                write!(f, "no fix at {time}: {reason}")
            }
            TrackerEvent::BearingRefused {
                robot,
                time,
                outcome,
            } => match outcome {
                BearingOutcome::TooLate => write!(
                    f,
                    "bearing of robot {robot} at {time} refused: older than the filter's window (estimator.lag_s)"
                ),
                _ => write!(
                    f,
                    "bearing of robot {robot} at {time} refused: inconsistent with the estimate (estimator.gate_sigmas)"
                ),
            },
            TrackerEvent::FrameAccepted {
                sender,
                sequence,
                stamp,
            } => write!(
                f,
                "frame {sequence} from robot {sender} of {stamp} accepted"
            ),
            TrackerEvent::FrameRejected(rejection) => write!(f, "frame rejected: {rejection}"),
            TrackerEvent::FramesUnauthenticated => write!(
                f,
                "radio frames are unauthenticated (no team key): any radio on the channel can send frames this robot accepts; give the team a key ([radio] key_file, `tracker-app team-key`)"
            ),
            TrackerEvent::TeammateClockAhead {
                sender,
                ahead,
                tolerance,
            } => write!(
                f,
                "robot {sender}'s clock runs at least {ahead} ahead of this robot's (frames stamped ahead of their arrival), more than the {tolerance} bearings are paired within: synchronise the hosts' clocks (NTP or PTP)"
            ),
            TrackerEvent::TeammatesSilent {
                missing,
                strangers,
                own_id_heard,
                unauthenticated,
                after,
            } => {
                write!(
                    f,
                    "no frame from teammates {missing:?} in the first {after}"
                )?;
                if !unauthenticated.as_slice().is_empty() {
                    write!(
                        f,
                        "; frames from radio ids {unauthenticated:?} came but failed the team key's check: give every robot the same radio key (or none)"
                    )
                } else if *own_id_heard {
                    write!(
                        f,
                        "; frames came with this robot's own id: another robot runs with the same --robot-id"
                    )
                } else if strangers.as_slice().is_empty() {
                    write!(
                        f,
                        ": is their radio turret on, and are they running? (check the radio ids in the team file)"
                    )
                } else {
                    write!(
                        f,
                        "; frames came from {strangers:?}, which are not teammates: the team file's ids or --robot-id do not match the turrets' id switches"
                    )
                }
            }
        }
    }
}

/// This robot's place among the team's radio ids in ascending order.
fn place_in_team(identity: &RobotIdentity) -> usize {
    identity
        .teammates
        .iter()
        .filter(|(id, _)| *id < identity.id)
        .count()
}

/// The larger standard deviation of a 2x2 covariance: the square root of its larger
/// eigenvalue.
fn largest_sigma(covariance: &nalgebra::Matrix2<f64>) -> f64 {
    let (a, b, c) = (covariance[(0, 0)], covariance[(0, 1)], covariance[(1, 1)]);
    let half_gap = ((a - c) / 2.0).hypot(b);
    ((a + c) / 2.0 + half_gap).max(0.0).sqrt()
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

#[derive(Debug, Clone, Copy)]
struct OwnSample {
    time: Time,
    pose: Pose,
    bearing: Option<f64>,
}

pub struct RobotTracker {
    config: TrackerConfig,
    timing: Timing,
    identity: RobotIdentity,
    slot: Slot,
    desired_bearing_rad: f64,
    /// How far the current plan's path heads off the formation's heading (zero side by
    /// side): the bearing to steer on is the desired one less this.
    heading_offset_rad: f64,
    extractor: BearingExtractor,
    odometry: Odometry,
    estimator: Box<dyn TargetEstimator>,
    teammates: Teammates,
    history: VecDeque<OwnSample>,
    vehicle: VirtualVehicle,
    quantizer: WheelQuantizer,
    arc: Option<ReferenceArc>,
    next_event: i64,
    last_time: Option<Time>,
    /// How long a command may stand: the longest recent gap between cycles.
    hold: HoldEstimate,
    lost_since: Option<Time>,
    fixes_out_of_range: u64,
    /// The last event found no estimate good enough to plan on.
    holding: bool,
    /// Where this robot was when it first saw the target while the events hold.
    seen_while_holding_from: Option<Point2<f64>>,
    /// This robot's camera has seen the target (at any time).
    ever_seen: bool,
    /// This robot's own bearings the estimator refused in a row.
    own_refusals_in_a_row: u32,
    /// An event has planned the formation (at any time): the start is over.
    ever_planned: bool,
    /// The heading of the first step: where the initial search starts from.
    start_heading: Option<f64>,
    /// The ray of this robot's newest bearing: where a search with nothing better
    /// looks first.
    last_sighting: Option<BearingRay>,
    /// What the current search looks around, while this robot searches.
    searching: Option<SearchBasis>,
    sweep: Sweep,
    sequence: u8,
    /// When the first step ran, which teammates have been heard, which strangers sent
    /// frames, and whether the silence of the others has been reported.
    first_time: Option<Time>,
    /// Since when a bearing (own or a teammate's) has been at hand with no estimate.
    sighted_unstarted_since: Option<Time>,
    heard: TeamIds,
    strangers: TeamIds,
    own_id_heard: bool,
    /// Radio ids whose frames failed the team key's check.
    unauthenticated_from: TeamIds,
    /// Teammates whose clock lead has been reported.
    clock_ahead_reported: TeamIds,
    silence_reported: bool,
    /// Scratch space kept between steps: fresh teammate reports, one fix's rays and
    /// one plan's robot positions.
    fresh: Vec<TeammateReport>,
    rays: Vec<BearingRay>,
    positions: Vec<TeammatePosition>,
}

impl RobotTracker {
    /// Builds a tracker from a checked configuration ([`TrackerConfig::check`]).
    pub fn new(checked: CheckedConfig) -> Self {
        let (config, identity, timing, calibration) = checked.into_parts();
        let slot = identity.role.slot(&config.formation);
        Self {
            desired_bearing_rad: config.formation.desired_bearing(slot),
            heading_offset_rad: 0.0,
            extractor: BearingExtractor::new(config.bearing.clone(), calibration),
            odometry: Odometry::new(config.wheels, identity.start),
            estimator: {
                let mut estimator = config.estimator.build();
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
            history: VecDeque::new(),
            vehicle: VirtualVehicle::default(),
            quantizer: WheelQuantizer::default(),
            arc: None,
            next_event: 0,
            last_time: None,
            hold: HoldEstimate::new(timing.control_period),
            lost_since: None,
            fixes_out_of_range: 0,
            holding: true,
            ever_seen: false,
            own_refusals_in_a_row: 0,
            ever_planned: false,
            seen_while_holding_from: None,
            start_heading: None,
            last_sighting: None,
            searching: None,
            sweep: Sweep::new(place_in_team(&identity)),
            sequence: 0,
            first_time: None,
            sighted_unstarted_since: None,
            heard: TeamIds::default(),
            strangers: TeamIds::default(),
            own_id_heard: false,
            unauthenticated_from: TeamIds::default(),
            clock_ahead_reported: TeamIds::default(),
            silence_reported: false,
            fresh: Vec::new(),
            rays: Vec::new(),
            positions: Vec::new(),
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

    /// What this robot sees now, for checking a teammate's first frame: its own ray
    /// (if it sees the target) and its estimate, if one was updated within the
    /// pairing of a few cycles and is confident.
    fn witness(&self, now: Time, own_ray: Option<BearingRay>) -> Witness {
        let estimate = self
            .estimator
            .estimate_at(now)
            .filter(|_| {
                self.estimator
                    .last_fix_time()
                    .is_some_and(|fix| now - fix <= WITNESS_ESTIMATE_AGE)
            })
            .and_then(|e| {
                let covariance = e.position_covariance?;
                let sigma_m = covariance.trace().max(0.0).sqrt();
                (sigma_m <= WITNESS_MAX_SIGMA_M).then_some((e.position, sigma_m))
            });
        Witness {
            own_ray,
            estimate,
            max_range_m: self.config.camera.max_range_m,
            mount_offset_m: self.config.camera.mount_offset_m,
            bearing_sigma_rad: self.config.bearing_sigma_rad,
        }
    }

    /// Whether `packet` is a frame already too old to use (`tracker.max_frame_age_s`)
    /// at the previous step's time, so certainly by the next: a backlog that built up
    /// in the turret while the link stalled. The step still receives and counts it.
    pub fn frame_is_stale(&self, packet: &RadioPacket) -> bool {
        self.last_time
            .is_some_and(|previous| self.teammates.is_stale(packet, previous))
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
        let dt = match self.last_time {
            Some(previous) if now < previous => {
                return Err(TrackerError::TimeWentBackwards { now, previous });
            }
            Some(previous) => now - previous,
            None => Span::ZERO,
        };
        if self.last_time.is_some() {
            self.hold.observe(dt);
        }
        self.last_time = Some(now);

        let pose = self.odometry.update(input.encoders);
        let bearing = self.extractor.extract(input.scan).map(|b| b.alpha_rad);
        self.track_visibility(now, &bearing, &mut events);
        self.start_heading.get_or_insert(pose.heading);
        if let Ok(alpha) = bearing {
            self.ever_seen = true;
            let ray = self.ray(&pose, alpha);
            self.last_sighting = Some(ray);
            self.observe_bearing(now, ray, self.identity.id, &mut events);
        }
        self.remember(OwnSample {
            time: now,
            pose,
            bearing: bearing.ok(),
        });

        let own_ray = bearing.as_ref().ok().map(|&alpha| self.ray(&pose, alpha));
        let witness = self.witness(now, own_ray);
        for packet in input.radio {
            let event = match self.teammates.receive(packet, now, &witness) {
                Ok(report) => {
                    self.heard.insert(report.id);
                    self.check_clock_lead(report.id, &mut events);
                    TrackerEvent::FrameAccepted {
                        sender: report.id,
                        sequence: report.frame.sequence,
                        stamp: report.time,
                    }
                }
                Err(FrameRejection::UnknownSender { sender }) if sender == self.identity.id => {
                    self.own_id_heard = true;
                    TrackerEvent::FrameRejected(FrameRejection::OwnId { sender })
                }
                Err(rejection) => {
                    if let FrameRejection::UnknownSender { sender } = rejection {
                        self.strangers.insert(sender);
                    }
                    if rejection.is_unauthenticated() {
                        self.unauthenticated_from.insert(packet.from);
                    }
                    TrackerEvent::FrameRejected(rejection)
                }
            };
            events.push(event);
        }
        self.report_silent_teammates(now, &mut events);
        self.triangulate_fresh(now, &mut fixes, &mut events);
        self.start_alone(now);

        let plan = self.plan_if_due(now, pose, &mut events);
        let estimate = self.estimator.estimate_at(now);
        let search = self.search_turn(now, &pose, &bearing, estimate.as_ref(), &mut events);
        let control = search.map(|(speed_mps, turn_rate_rad_s)| ControlOutput {
            speed_mps,
            turn_rate_rad_s,
            reference: pose.position,
            tracking_error_m: 0.0,
        });
        let control = control.or_else(|| {
            self.arc.map(|arc| {
                let bearing_error = self.bearing_error(now, &pose, &bearing, estimate.as_ref());
                self.vehicle.step(
                    &self.config.controller,
                    &arc,
                    &ControlInput {
                        pose,
                        dt_s: dt.as_secs_f64(),
                        period_s: self.hold.seconds(),
                        bearing_error_rad: bearing_error,
                        target_heading: estimate.map(|e| crate::geometry::direction(&e.velocity)),
                    },
                )
            })
        });
        // Without a plan the commands are few and slow: each must stand on its own.
        let held_long = self.holding
            || self.hold.seconds() > LONG_HOLD_PERIODS * self.timing.control_period.as_secs_f64();
        let wheels = match control {
            Some(out) if held_long => {
                let keeps_in_view = bearing.as_ref().ok().map(|&alpha| {
                    self.turns_keeping(&pose, alpha, out.speed_mps, estimate.as_ref())
                });
                self.quantizer.command_to_hold_within(
                    &self.config.wheels,
                    out.speed_mps,
                    out.turn_rate_rad_s,
                    keeps_in_view,
                )
            }
            Some(out) => {
                self.quantizer
                    .command(&self.config.wheels, out.speed_mps, out.turn_rate_rad_s)
            }
            None => WheelCommand::STOP,
        };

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

    /// Once per teammate: its clock runs ahead of ours by more than the pairing
    /// tolerance.
    fn check_clock_lead(&mut self, sender: u8, events: &mut Vec<TrackerEvent>) {
        let tolerance = self.timing.pairing_tolerance;
        if let Some(ahead) = self.teammates.clock_lead(sender)
            && ahead > tolerance
            && !self.clock_ahead_reported.contains(sender)
        {
            self.clock_ahead_reported.insert(sender);
            events.push(TrackerEvent::TeammateClockAhead {
                sender,
                ahead,
                tolerance,
            });
        }
    }

    /// Once, [`SILENT_TEAMMATES_AFTER`] into the run: the teammates never heard from.
    fn report_silent_teammates(&mut self, now: Time, events: &mut Vec<TrackerEvent>) {
        if self.first_time.is_none() && !self.teammates.auth().is_keyed() {
            events.push(TrackerEvent::FramesUnauthenticated);
        }
        let first = *self.first_time.get_or_insert(now);
        if self.silence_reported || now - first < SILENT_TEAMMATES_AFTER {
            return;
        }
        self.silence_reported = true;
        let mut missing = TeamIds::default();
        for &(id, _) in &self.identity.teammates {
            if !self.heard.contains(id) {
                missing.insert(id);
            }
        }
        if !missing.as_slice().is_empty() {
            events.push(TrackerEvent::TeammatesSilent {
                missing,
                strangers: self.strangers,
                own_id_heard: self.own_id_heard,
                unauthenticated: self.unauthenticated_from,
                after: now - first,
            });
        }
    }

    fn track_visibility(
        &mut self,
        now: Time,
        bearing: &Result<f64, NoTarget>,
        events: &mut Vec<TrackerEvent>,
    ) {
        match (bearing, self.lost_since) {
            (Err(reason), None) if self.last_seen_ever() => {
                self.lost_since = Some(now);
                events.push(TrackerEvent::TargetLost { reason: *reason });
            }
            (Ok(_), Some(since)) => {
                self.lost_since = None;
                events.push(TrackerEvent::TargetReacquired { after: now - since });
            }
            _ => {}
        }
    }

    fn own_history(&self) -> Span {
        OWN_HISTORY.max(self.timing.max_frame_age + self.timing.pairing_tolerance)
    }

    /// A robot that has never seen the target has not lost it.
    fn last_seen_ever(&self) -> bool {
        self.history.iter().any(|s| s.bearing.is_some())
    }

    fn remember(&mut self, sample: OwnSample) {
        self.history.push_back(sample);
        while let Some(oldest) = self.history.front() {
            if sample.time - oldest.time > self.own_history() {
                self.history.pop_front();
            } else {
                break;
            }
        }
    }

    /// Own sample nearest to `time`, if within the pairing tolerance; else the two
    /// around it interpolated to `time`, if close enough together and both saw the
    /// target.
    fn own_sample_at(&self, time: Time) -> Option<OwnSample> {
        self.history
            .iter()
            .min_by_key(|s| (s.time - time).abs())
            .filter(|s| (s.time - time).abs() <= self.timing.pairing_tolerance)
            .copied()
            .or_else(|| self.interpolated_sample_at(time))
    }

    fn interpolated_sample_at(&self, time: Time) -> Option<OwnSample> {
        // The history is in time order.
        let after_index = self.history.iter().position(|s| s.time > time)?;
        let before = self.history.get(after_index.checked_sub(1)?)?;
        let after = self.history.get(after_index)?;
        let gap = after.time - before.time;
        if gap > self.timing.interpolation_gap {
            return None;
        }
        let (Some(from), Some(to)) = (before.bearing, after.bearing) else {
            return None;
        };
        let w = (time - before.time).as_secs_f64() / gap.as_secs_f64();
        let position = before.pose.position + w * (after.pose.position - before.pose.position);
        let heading =
            before.pose.heading + w * wrap_angle(after.pose.heading - before.pose.heading);
        Some(OwnSample {
            time,
            pose: Pose::new(position.x, position.y, wrap_angle(heading)),
            bearing: Some(from + w * wrap_angle(to - from)),
        })
    }

    /// The bearing as a ray from the lens, which sits ahead of the turning axis.
    fn ray(&self, pose: &Pose, alpha: f64) -> BearingRay {
        BearingRay {
            origin: pose.position + self.config.camera.mount_offset_m * pose.forward(),
            bearing_rad: wrap_angle(pose.heading + alpha),
            sigma_rad: self.config.bearing_sigma_rad,
        }
    }

    /// Pairs each teammate bearing that just arrived with this robot's bearing taken at
    /// the same time (and with any other teammate's of that time) into a fix.
    fn triangulate_fresh(
        &mut self,
        now: Time,
        fixes: &mut Vec<FixRecord>,
        events: &mut Vec<TrackerEvent>,
    ) {
        let mut fresh = std::mem::take(&mut self.fresh);
        let mut rays = std::mem::take(&mut self.rays);
        self.teammates.take_fresh_into(&mut fresh, now);
        fresh.sort_by_key(|report| report.time);
        // Every bearing goes to the filter before any fix: a fix starts it only when
        // it has not started, and its rays must then not be fused a second time.
        for report in &fresh {
            if let Some(alpha) = report.frame.bearing {
                let ray = self.ray(&report.frame.pose, alpha);
                self.observe_bearing(report.time, ray, report.id, events);
            }
        }
        let tolerance = self.timing.pairing_tolerance;
        for report in &fresh {
            if fixes
                .iter()
                .any(|f| (f.time - report.time).abs() <= tolerance)
            {
                continue;
            }
            let Some(own) = self.own_sample_at(report.time) else {
                continue;
            };
            let Some(own_alpha) = own.bearing else {
                continue;
            };
            rays.clear();
            rays.push(self.ray(&own.pose, own_alpha));
            let mut robots = TeamIds::default();
            robots.insert(self.identity.id);
            // This report, then any other teammate's of the same time (from this batch
            // or its newest frame), one each.
            let same_time = std::iter::once(report)
                .chain(fresh.iter())
                .chain(self.teammates.reports())
                .filter(|other| (other.time - report.time).abs() <= tolerance);
            for other in same_time {
                if robots.contains(other.id) {
                    continue;
                }
                if let Some(alpha) = other.frame.bearing
                    && robots.insert(other.id)
                {
                    rays.push(self.ray(&other.frame.pose, alpha));
                }
            }
            if rays.len() < 2 {
                continue;
            }
            let result = if rays.len() == 2 {
                triangulate_pair(&rays[0], &rays[1], self.config.min_crossing_sin)
                    .map(|fix| fix.position)
            } else {
                triangulate_least_squares(
                    &rays,
                    self.config.min_crossing_sin,
                    LEAST_SQUARES_ITERATIONS,
                )
            };
            let result = result.and_then(|position| self.within_range(&rays, position));
            match result {
                Ok(position) => {
                    self.estimator.observe_fix_rays(own.time, position, &rays);
                    fixes.push(FixRecord {
                        time: own.time,
                        position,
                        robots,
                    });
                }
                Err(reason) => events.push(TrackerEvent::NoFix {
                    time: own.time,
                    reason,
                }),
            }
        }
        if fixes.is_empty() {
            self.start_from_bearings_apart(&fresh, &mut rays);
        }
        fresh.clear();
        self.fresh = fresh;
        self.rays = rays;
    }

    /// Starts an estimate that has not started from the teammate bearing and own
    /// bearing nearest each other in time, within `start_pairing_gap`
    /// ([`TrackerConfig::start_pairing_gap_s`]).
    fn start_from_bearings_apart(&mut self, fresh: &[TeammateReport], rays: &mut Vec<BearingRay>) {
        let gap = self.timing.start_pairing_gap;
        let Some(newest) = fresh.last() else {
            return;
        };
        if gap == Span::ZERO || self.estimator.has_estimate_at(newest.time) {
            return;
        }
        let nearest = fresh
            .iter()
            .filter_map(|report| Some((report, report.frame.bearing?)))
            .filter_map(|(report, alpha)| {
                let own = self
                    .history
                    .iter()
                    .filter(|s| s.bearing.is_some())
                    .min_by_key(|s| (s.time - report.time).abs())?;
                let apart = (own.time - report.time).abs();
                (apart <= gap).then_some((report, alpha, *own, apart))
            })
            .min_by_key(|(_, _, _, apart)| *apart);
        let Some((report, alpha, own, apart)) = nearest else {
            return;
        };
        let Some(own_alpha) = own.bearing else {
            return;
        };
        rays.clear();
        rays.push(self.ray(&own.pose, own_alpha));
        rays.push(self.ray(&report.frame.pose, alpha));
        let position = triangulate_pair(&rays[0], &rays[1], self.config.min_crossing_sin)
            .ok()
            .map(|fix| fix.position)
            .filter(|&position| self.beyond_range(rays, position).is_none());
        if let Some(position) = position {
            // At the newer of the two: the bearings after it are fused onto it.
            let time = own.time.max(report.time);
            self.estimator
                .start_from_rays_apart(time, position, rays, apart);
        }
    }

    /// Starts an estimate that nothing else started from the newest bearing alone, own
    /// or a teammate's ([`TrackerConfig::start_alone_after_s`]): its range the
    /// formation's distance, spread over the camera's range.
    fn start_alone(&mut self, now: Time) {
        let wait = self.timing.start_alone_after;
        if wait == Span::ZERO || self.estimator.has_estimate_at(now) {
            self.sighted_unstarted_since = None;
            return;
        }
        let own = self
            .history
            .iter()
            .filter_map(|s| Some((s.time, self.ray(&s.pose, s.bearing?))))
            .max_by_key(|(time, _)| *time);
        let teammate = self
            .teammates
            .reports()
            .filter_map(|r| Some((r.time, self.ray(&r.frame.pose, r.frame.bearing?))))
            .max_by_key(|(time, _)| *time);
        // The newer of the two; this robot's own on a tie.
        let newest = match (own, teammate) {
            (Some(own), Some(mate)) => Some(if mate.0 > own.0 { mate } else { own }),
            (own, mate) => own.or(mate),
        };
        let Some((time, ray)) = newest else {
            return;
        };
        let since = *self.sighted_unstarted_since.get_or_insert(now);
        if now - since < wait {
            return;
        }
        let camera = &self.config.camera;
        let range = RangePrior {
            mean_m: self
                .formation_range_m()
                .clamp(camera.min_range_m, camera.max_range_m),
            // A range uniform over the camera's.
            sigma_m: (camera.max_range_m - camera.min_range_m) / 12f64.sqrt(),
        };
        self.estimator.start_from_one_ray(time, &ray, range);
    }

    /// The fix, or why it is refused: it lies beyond the camera's range (with the
    /// gate's slack) from a robot whose bearing made it, which no camera could see.
    fn within_range(
        &mut self,
        rays: &[BearingRay],
        position: Point2<f64>,
    ) -> Result<Point2<f64>, NoFix> {
        if let Some(refusal) = self.beyond_range(rays, position) {
            self.fixes_out_of_range += 1;
            return Err(refusal);
        }
        Ok(position)
    }

    /// Why a crossing of these rays lies where no camera of theirs could see, if it does.
    fn beyond_range(&self, rays: &[BearingRay], position: Point2<f64>) -> Option<NoFix> {
        let limit = self.config.camera.max_range_m * self.config.range_gate_factor;
        let farthest = rays
            .iter()
            .map(|ray| (position - ray.origin).norm())
            .fold(0.0, f64::max);
        (farthest > limit).then_some(NoFix::BeyondRange {
            range_m: farthest,
            limit_m: limit,
        })
    }

    /// Gives the estimator one bearing; one the filter refuses is said.
    fn observe_bearing(
        &mut self,
        time: Time,
        ray: BearingRay,
        robot: u8,
        events: &mut Vec<TrackerEvent>,
    ) {
        let outcome = self.estimator.observe_bearing(time, ray);
        if robot == self.identity.id {
            if outcome == BearingOutcome::Gated {
                self.own_refusals_in_a_row += 1;
                if self.own_refusals_in_a_row >= OWN_REFUSALS_TO_RESTART {
                    self.estimator.reset();
                    self.own_refusals_in_a_row = 0;
                }
            } else if outcome == BearingOutcome::Taken {
                self.own_refusals_in_a_row = 0;
            }
        }
        if matches!(outcome, BearingOutcome::Gated | BearingOutcome::TooLate) {
            events.push(TrackerEvent::BearingRefused {
                robot,
                time,
                outcome,
            });
        }
    }

    /// What the estimator refused so far: fixes beyond range, and the filter's counts.
    pub fn estimation_counters(&self) -> EstimationCounters {
        EstimationCounters {
            fixes_out_of_range: self.fixes_out_of_range,
            filter: self.estimator.filter_counters(),
        }
    }

    /// At each event time t_k = k * period, re-plans the formation.
    fn plan_if_due(
        &mut self,
        now: Time,
        pose: Pose,
        events: &mut Vec<TrackerEvent>,
    ) -> Option<EventPlan> {
        let period = self.timing.event_period;
        if now < Time::ZERO + period.times(self.next_event) {
            return None;
        }
        let index = self.next_event;
        // Skip events a stalled loop missed rather than replaying them. The timing
        // check keeps the period positive, so periods() is Some.
        self.next_event = now.periods(period).map_or(index, |k| k.saturating_add(1));
        self.vehicle.restart();
        let search = &self.config.search;
        let estimate = self.placed_estimate(now).filter(|estimate| {
            estimate
                .velocity_covariance
                .is_none_or(|c| largest_sigma(&c) <= search.plan_below_speed_sigma_mps)
        });
        let Some(estimate) = estimate else {
            self.arc = Some(ReferenceArc::hold(pose, now, period));
            self.holding = true;
            events.push(TrackerEvent::Held { index });
            return None;
        };
        self.holding = false;
        self.ever_planned = true;
        let mut robots = std::mem::take(&mut self.positions);
        robots.clear();
        robots.push(TeammatePosition {
            position: pose.position,
            slot: self.slot,
        });
        for report in self.teammates.recent(now, self.timing.teammate_timeout) {
            // The report is up to a control period old. In formation the two robots
            // move alike, so carry the teammate forward by this robot's own motion
            // since then rather than plan from where it was.
            let moved = self
                .own_sample_at(report.time)
                .map_or(Default::default(), |then| {
                    pose.position - then.pose.position
                });
            robots.push(TeammatePosition {
                position: report.frame.pose.position + moved,
                slot: report.role.slot(&self.config.formation),
            });
        }
        let plan = plan_event(
            &self.config.planner,
            &self.config.formation,
            &estimate,
            &robots,
            now,
            period,
        );
        self.positions = robots;
        self.arc = Some(plan.arc_for(self.slot));
        self.heading_offset_rad = plan.heading_offset_for(self.slot);
        events.push(TrackerEvent::Planned { index });
        Some(plan)
    }

    /// The estimate at `now` if its newest fix or bearing is recent enough to act on.
    fn usable_estimate(&self, now: Time) -> Option<TargetEstimate> {
        self.estimator
            .last_fix_time()
            .filter(|&t| now - t <= self.timing.estimate_timeout)
            .and_then(|_| self.estimator.estimate_at(now))
    }

    /// The turn rates (rad/s, lowest first) that, held for [`KEEP_IN_VIEW_HOLDS`]
    /// holds with the robot driving at `speed_mps`, leave a target seen at `alpha`
    /// inside the view with [`KEEP_IN_VIEW_SLACK_RAD`] to spare. The bearing drifts at
    /// `(v sin alpha + u_across) / r - g w`: the robot's own drive swings it outwards,
    /// the target's motion across the line of sight (the estimate's) carries it, and
    /// the turn takes it back (`g` counts a lens ahead of the axis). Without an
    /// estimate the target is taken to stand at the formation's distance.
    fn turns_keeping(
        &self,
        pose: &Pose,
        alpha: f64,
        speed_mps: f64,
        estimate: Option<&TargetEstimate>,
    ) -> (f64, f64) {
        let edge = 0.5 * self.config.camera.field_of_view_rad - KEEP_IN_VIEW_SLACK_RAD;
        let hold_s = KEEP_IN_VIEW_HOLDS * self.hold.seconds();
        let sight = unit(pose.heading + alpha);
        let lens = pose.position + self.config.camera.mount_offset_m * pose.forward();
        let (range_m, across_mps) = estimate.map_or((self.formation_range_m(), 0.0), |e| {
            (
                (e.position - lens)
                    .norm()
                    .max(self.config.camera.min_range_m),
                sight.perp(&e.velocity),
            )
        });
        // Driving at the target shortens the range over the hold, which speeds the
        // drift up: the mean of 1 / r over a range falling linearly.
        let final_range_m =
            (range_m - speed_mps * hold_s * alpha.cos()).max(self.config.camera.min_range_m);
        let mean_inverse_range = if (range_m - final_range_m).abs() < 1e-6 {
            1.0 / range_m
        } else {
            (range_m / final_range_m).ln() / (range_m - final_range_m)
        };
        let drift = (speed_mps * alpha.sin() + across_mps) * mean_inverse_range;
        // The drive's swing grows with the bearing it swings (d/dt (v sin b / r) =
        // k (db/dt), k = v cos b / r), so a bearing error grows as e^{k t}: what the
        // turn must undo over the hold takes (e^{k H} - 1) / k seconds, not H.
        let growth = speed_mps * alpha.cos() * mean_inverse_range;
        let effective_s = if growth.abs() < 1e-9 {
            hold_s
        } else {
            (growth * hold_s).exp_m1() / growth
        };
        // A lens ahead of the axis swings sideways as the robot turns, which turns
        // the bearing further: by `1 + offset cos(alpha) / r` per unit of turn.
        let turn_gain = 1.0 + self.config.camera.mount_offset_m * alpha.cos() * mean_inverse_range;
        (
            ((alpha - edge) / effective_s + drift) / turn_gain,
            ((alpha + edge) / effective_s + drift) / turn_gain,
        )
    }

    /// This robot's distance to the target in formation, m.
    fn formation_range_m(&self) -> f64 {
        self.config.formation.desired_range(self.slot)
    }

    /// The fastest drive towards an estimate `range_m` away that, held for the longer
    /// of `hold_s` and [`SAFE_HOLD`], stops [`APPROACH_TO_SHARE`] of the formation's
    /// distance short of it.
    fn safe_approach_mps(&self, range_m: f64, hold_s: f64) -> f64 {
        let closest = APPROACH_TO_SHARE * self.formation_range_m();
        (range_m - closest).max(0.0) / hold_s.max(SAFE_HOLD.as_secs_f64())
    }

    /// The usable estimate if its position is known well enough to plan on.
    fn placed_estimate(&self, now: Time) -> Option<TargetEstimate> {
        self.usable_estimate(now).filter(|estimate| {
            estimate
                .position_covariance
                .is_none_or(|c| largest_sigma(&c) <= self.config.search.plan_below_sigma_m)
        })
    }

    /// Speed and turn rate while this robot searches (see [`crate::planning::search`]),
    /// or while it sees the target before there is a plan; None when the plan steers.
    fn search_turn(
        &mut self,
        now: Time,
        pose: &Pose,
        bearing: &Result<f64, NoTarget>,
        estimate: Option<&TargetEstimate>,
        events: &mut Vec<TrackerEvent>,
    ) -> Option<(f64, f64)> {
        let mut config = self.config.search;
        if !config.enabled {
            return None;
        }
        // A turn that may stand for a whole stall must not sweep the view past
        // directions it never looked in, nor swing far past its aim.
        let hold_s = self.hold.seconds();
        config.turn_rate_rad_s = config
            .turn_rate_rad_s
            .min(SWEEP_PER_HOLD * self.config.camera.field_of_view_rad / hold_s);
        let rate = config.turn_rate_rad_s;
        if let Ok(alpha) = bearing {
            self.searching = None;
            // Seen, with no plan yet: keep the target in view while the team's
            // estimate forms. Before any fix, close in slowly for a moment: the robots
            // start behind the target, which may be about to leave the camera's range.
            // Only for a moment: without a fix the range is unknown, and a target that
            // stands still must not be driven into.
            if !self.holding {
                self.seen_while_holding_from = None;
                return None;
            }
            // Aim at the middle of the view, not at the formation's bearing: with no
            // plan there is no formation to keep, and the middle leaves half the view
            // either side for a turn that a stalled link holds longer than meant.
            // Sized for a stall the loop may not have met yet: this is the start (or
            // a restart), and one held turn must not carry the target out of view.
            let cautious_s = hold_s.max(CAUTIOUS_HOLD.as_secs_f64());
            let (_, bearing_gain) =
                VirtualVehicle::gains_for_period(&self.config.controller, cautious_s);
            let turn = (bearing_gain * alpha).clamp(-rate, rate);
            // Placed but with no velocity yet: keep the formation's distance to it,
            // never backing away (a target coming closer passes by). Closing to the
            // middle of the camera's range instead leaves more room for a stall, but
            // the formation then has to fall back once planned, which costs more.
            if let Some(estimate) = self.placed_estimate(now) {
                let offset = estimate.position - pose.position;
                let range = offset.norm();
                let wanted = self.formation_range_m();
                // The velocity is too uncertain to plan on, and the filter's estimate
                // of it lags a target that walks off: the creep is assumed instead,
                // since the robots were set out behind the target. Kept on the distance
                // alone, the robot would trail a 3 cm/s target by its speed over the
                // gain (6 cm), out of the camera's range.
                // Against a target that stands, it settles nearer than the formation's
                // distance (by the creep over the gain) until the velocity is known.
                // Only at the start: a target lost later may be going anywhere.
                let feed_forward = if self.ever_planned {
                    0.0
                } else {
                    CREEP_SHARE * config.approach_speed_mps
                };
                let gain =
                    VirtualVehicle::along_gain_for_period(&self.config.controller, cautious_s);
                let speed = (gain * (range - wanted) + feed_forward)
                    .min(self.safe_approach_mps(range, hold_s))
                    .clamp(0.0, config.approach_speed_mps);
                return Some((speed, turn));
            }
            let from = *self.seen_while_holding_from.get_or_insert(pose.position);
            // Even when a teammate sees it too: its bearings may come too late to pair.
            let creep = if (pose.position - from).norm() < CREEP_DISTANCE_M {
                CREEP_SHARE * config.approach_speed_mps
            } else {
                0.0
            };
            return Some((creep, turn));
        }
        // A plan on a usable estimate steers on its prediction (pulled onto a
        // teammate's bearing line): the filter keeps it good while anyone sees the
        // target, and once nobody does its covariance grows until the events hold.
        if !self.holding {
            self.searching = None;
            return None;
        }
        let lost_for = self.lost_since.map(|since| (now - since).as_secs_f64());
        let lens = pose.position + self.config.camera.mount_offset_m * pose.forward();
        let teammate_ray = self
            .teammates
            .recent(now, self.timing.teammate_timeout)
            .filter_map(|r| r.frame.bearing.map(|alpha| self.ray(&r.frame.pose, alpha)))
            .next();
        // A prediction is searched around however old, while its uncertainty is
        // still smaller than the area a sweep covers.
        let fresh = estimate.filter(|e| {
            e.position_covariance.map_or_else(
                || self.usable_estimate(now).is_some(),
                |c| largest_sigma(&c) <= config.max_sigma_m,
            )
        });
        let (basis, goal) = match (fresh, teammate_ray) {
            (Some(estimate), _) => (
                SearchBasis::Estimate,
                around_estimate(
                    &config,
                    lens,
                    estimate.position,
                    estimate
                        .position_covariance
                        .map_or(0.0, |c| largest_sigma(&c)),
                    lost_for.unwrap_or(0.0),
                ),
            ),
            (None, Some(ray)) => (
                SearchBasis::TeammateBearing,
                along_ray(
                    lens,
                    ray.origin,
                    ray.bearing_rad,
                    self.config.camera.min_range_m,
                    self.config.camera.max_range_m,
                ),
            ),
            // Never seen by anyone yet: the robots were set out behind the target, so
            // it is most likely where the formation puts it, at the desired bearing
            // from the start heading; the sweep widens from there at half the turn
            // rate, to all round.
            (None, None) if !self.ever_seen => {
                let start_heading = *self.start_heading.get_or_insert(pose.heading);
                let since_start = self
                    .first_time
                    .map_or(0.0, |first| (now - first).as_secs_f64());
                (
                    SearchBasis::Sweep,
                    SearchGoal::Around {
                        centre_rad: wrap_angle(start_heading + self.desired_bearing_rad),
                        half_width_rad: (0.5 * rate * since_start).min(std::f64::consts::PI),
                    },
                )
            }
            (None, None) => match (self.last_sighting, lost_for) {
                (Some(seen), Some(lost_for)) => (
                    SearchBasis::OwnSighting,
                    around_sighting(
                        &config,
                        lens,
                        seen.origin,
                        seen.bearing_rad,
                        self.formation_range_m(),
                        lost_for,
                    ),
                ),
                _ => (
                    SearchBasis::Sweep,
                    SearchGoal::Sweep {
                        sense: self.sweep.sense(),
                    },
                ),
            },
        };
        if self.searching != Some(basis) {
            self.searching = Some(basis);
            self.sweep.aim(pose, goal);
            events.push(TrackerEvent::Searching { basis });
        }
        let turn = self.sweep.turn_rate(&config, pose, goal);
        // Where the target most likely is: the prediction, or the middle of the stretch
        // of a teammate's ray its camera reaches. Beyond this camera's reach it is
        // driven towards (while the robot faces it), not only looked at.
        let camera = &self.config.camera;
        let likely = fresh.map(|estimate| estimate.position).or_else(|| {
            teammate_ray.map(|ray| {
                ray.origin + 0.5 * (camera.min_range_m + camera.max_range_m) * unit(ray.bearing_rad)
            })
        });
        let approach = likely
            .filter(|point| {
                let offset = point - lens;
                let facing = wrap_angle(direction(&offset) - pose.heading).abs()
                    <= 0.5 * camera.field_of_view_rad;
                facing && offset.norm() > APPROACH_BEYOND * camera.max_range_m
            })
            .map_or(0.0, |_| config.approach_speed_mps);
        Some((approach, turn))
    }

    /// The bearing the plan keeps the target at: the desired one, less how far the
    /// plan's path heads off the formation's heading.
    fn steering_bearing_rad(&self) -> f64 {
        wrap_angle(self.desired_bearing_rad - self.heading_offset_rad)
    }

    /// alpha - alpha_desired from the camera, or while the target is lost, from where the
    /// prediction (pulled onto a teammate's bearing line when one sees it) says it is.
    fn bearing_error(
        &self,
        now: Time,
        pose: &Pose,
        bearing: &Result<f64, NoTarget>,
        estimate: Option<&TargetEstimate>,
    ) -> Option<f64> {
        if let Ok(alpha) = bearing {
            return Some(wrap_angle(alpha - self.steering_bearing_rad()));
        }
        let mut predicted = estimate?.position;
        let seen_by_teammate = self
            .teammates
            .recent(
                now,
                self.timing.control_period.times(2) + self.timing.pairing_tolerance,
            )
            .filter_map(|r| r.frame.bearing.map(|alpha| (r.frame.pose, alpha)))
            .next();
        if let Some((mate, alpha)) = seen_by_teammate {
            let direction = unit(mate.heading + alpha);
            let along = (predicted - mate.position).dot(&direction);
            if along > 0.0 {
                predicted = mate.position + along * direction;
            }
        }
        let limit = self.config.lost_bearing_error_limit_rad;
        Some(
            wrap_angle(pose.relative_bearing_to(&predicted) - self.steering_bearing_rad())
                .clamp(-limit, limit),
        )
    }

    fn outgoing_frame(
        &mut self,
        now: Time,
        pose: Pose,
        bearing: &Result<f64, NoTarget>,
    ) -> Result<[u8; RADIO_PAYLOAD_LEN], TrackerError> {
        let mut flags = FrameFlags::default();
        if self.lost_since.is_some() {
            flags.insert(FrameFlags::TARGET_LOST);
        }
        let frame = RadioFrame {
            sender: self.identity.id,
            sequence: self.sequence,
            time_ms: wrap_time_ms(now),
            pose,
            bearing: bearing.ok(),
            flags,
        };
        self.sequence = self.sequence.wrapping_add(1);
        Ok(self.teammates.auth().seal(&frame, now)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bearing::PixelCalibration;
    use crate::planning::Role;
    use approx::assert_relative_eq;
    use nalgebra::Vector2;

    /// A scan with a 5-pixel coverage-weighted blob where the linear lens puts `alpha`.
    fn scan_at(alpha: f64) -> Scan {
        let centre = PixelCalibration::default().pixel_at(alpha);
        let (lo, hi) = (centre - 2.5, centre + 2.5);
        let mut pixels = [60u8; 64];
        for (i, pixel) in pixels.iter_mut().enumerate() {
            let overlap = (hi.min(i as f64 + 1.0) - lo.max(i as f64)).clamp(0.0, 1.0);
            *pixel = (60.0 + 140.0 * overlap).round() as u8;
        }
        Scan(pixels)
    }

    fn flat_scan() -> Scan {
        Scan([60; 64])
    }

    fn tracker(id: u8, role: Role, start: Pose, mate: (u8, Role)) -> RobotTracker {
        tracker_with(TrackerConfig::default(), id, role, start, mate)
    }

    fn tracker_with(
        config: TrackerConfig,
        id: u8,
        role: Role,
        start: Pose,
        mate: (u8, Role),
    ) -> RobotTracker {
        config
            .check(RobotIdentity {
                id,
                role,
                start,
                teammates: vec![mate],
            })
            .map(RobotTracker::new)
            .expect("valid configuration")
    }

    fn pair() -> (RobotTracker, RobotTracker) {
        let left = tracker(1, Role::Left, Pose::new(-0.045, 0.0, 0.0), (2, Role::Right));
        let right = tracker(2, Role::Right, Pose::new(0.045, 0.0, 0.0), (1, Role::Left));
        (left, right)
    }

    fn step(
        tracker: &mut RobotTracker,
        time_s: f64,
        scan: &Scan,
        radio: &[RadioPacket],
    ) -> StepOutput {
        tracker
            .step(StepInput {
                time: Time::from_secs_f64(time_s).expect("a test time"),
                encoders: EncoderCounts::default(),
                scan,
                radio,
            })
            .expect("step")
    }

    fn packet(from: u8, output: &StepOutput) -> RadioPacket {
        RadioPacket {
            from,
            payload: output.radio,
        }
    }

    /// Robots 9 cm apart facing +y.
    fn facing_pair() -> (RobotTracker, RobotTracker) {
        let heading = std::f64::consts::FRAC_PI_2;
        let left = tracker(
            1,
            Role::Left,
            Pose::new(-0.045, 0.0, heading),
            (2, Role::Right),
        );
        let right = tracker(
            2,
            Role::Right,
            Pose::new(0.045, 0.0, heading),
            (1, Role::Left),
        );
        (left, right)
    }

    /// What [`facing_pair`]'s cameras see of a target at `target`.
    fn scans_towards(target: Point2<f64>) -> (Scan, Scan) {
        let heading = std::f64::consts::FRAC_PI_2;
        let seen = |x: f64| scan_at(Pose::new(x, 0.0, heading).relative_bearing_to(&target));
        (seen(-0.045), seen(0.045))
    }

    #[test]
    fn teammate_bearings_pair_by_time_into_the_geometric_fix() {
        // Robots 9 cm apart facing +y, the target 20 cm ahead of their midpoint.
        let (mut left, mut right) = facing_pair();
        let target = Point2::new(0.0, 0.2);
        let (left_scan, right_scan) = scans_towards(target);
        let l0 = step(&mut left, 0.0, &left_scan, &[]);
        let r0 = step(&mut right, 0.0, &right_scan, &[]);
        assert!(l0.fixes.is_empty(), "no teammate bearing yet");
        // Next cycle: each hears the other's frame from t = 0 and pairs it with its own
        // bearing of t = 0.
        let l1 = step(&mut left, 0.05, &left_scan, &[packet(2, &r0)]);
        let r1 = step(&mut right, 0.05, &right_scan, &[packet(1, &l0)]);
        for output in [&l1, &r1] {
            assert_eq!(output.fixes.len(), 1);
            let fix = &output.fixes[0];
            assert_eq!(fix.time, Time::ZERO);
            // Pixel rendering and frame quantisation leave well under a millimetre.
            assert!(
                (fix.position - target).norm() < 1e-3,
                "fix {:?}",
                fix.position
            );
        }
        assert_eq!(l1.fixes[0].robots.as_slice(), [1, 2]);
        assert_eq!(r1.fixes[0].robots.as_slice(), [2, 1]);
    }

    /// The left robot of [`facing_pair`] after both saw a still target 20 cm ahead for
    /// 3 s, sharing frames (its filter is sure of it): the robot, the target, the
    /// robot's scan of it and the time reached.
    fn sure_of_a_still_target() -> (RobotTracker, Point2<f64>, Scan, f64) {
        let (mut left, mut right) = facing_pair();
        let target = Point2::new(0.0, 0.2);
        let (left_scan, right_scan) = scans_towards(target);
        let (mut to_left, mut to_right) = (Vec::new(), Vec::new());
        let mut t = 0.0;
        while t < 3.0 {
            let l = step(&mut left, t, &left_scan, &to_left);
            let r = step(&mut right, t, &right_scan, &to_right);
            to_left = vec![packet(2, &r)];
            to_right = vec![packet(1, &l)];
            t += 0.05;
        }
        (left, target, left_scan, t)
    }

    #[test]
    fn an_estimate_that_refuses_this_robot_s_own_bearings_three_times_is_dropped() {
        let (mut left, target, _, t) = sure_of_a_still_target();
        assert!(
            left.estimator
                .estimate_at(Time::from_secs_f64(t).expect("time"))
                .is_some()
        );
        // Then this robot alone sees it 5 degrees off (the estimate was wrong, or the
        // target jumped): far outside the gate of a sure filter.
        let pose = Pose::new(-0.045, 0.0, std::f64::consts::FRAC_PI_2);
        let alpha = pose.relative_bearing_to(&target) + 5f64.to_radians();
        let moved = scan_at(alpha);
        let mut refused = Vec::new();
        for k in 0..8 {
            let output = step(&mut left, t + 0.05 * f64::from(k), &moved, &[]);
            refused.push(
                output
                    .events
                    .iter()
                    .any(|e| matches!(e, TrackerEvent::BearingRefused { robot: 1, .. })),
            );
        }
        // The first three are refused, and then the estimate is dropped, not the
        // bearings (the filter alone would refuse six before it starts again).
        assert_eq!(
            refused,
            [true, true, true, false, false, false, false, false]
        );
    }

    #[test]
    fn own_bearings_refused_between_taken_ones_do_not_drop_the_estimate() {
        let (mut left, target, left_scan, t) = sure_of_a_still_target();
        // Outliers between good bearings: each is refused, and none is the third in
        // a row.
        let pose = Pose::new(-0.045, 0.0, std::f64::consts::FRAC_PI_2);
        let outlier = scan_at(pose.relative_bearing_to(&target) + 5f64.to_radians());
        let mut refused = Vec::new();
        for k in 0..10 {
            let scan = if k % 2 == 0 { &outlier } else { &left_scan };
            let output = step(&mut left, t + 0.05 * f64::from(k), scan, &[]);
            refused.push(
                output
                    .events
                    .iter()
                    .any(|e| matches!(e, TrackerEvent::BearingRefused { robot: 1, .. })),
            );
        }
        let expected: Vec<bool> = (0..10).map(|k| k % 2 == 0).collect();
        assert_eq!(refused, expected);
    }

    #[test]
    fn a_frame_as_old_as_the_configured_age_still_finds_its_partner() {
        // With tracker.max_frame_age_s = 2.5, a frame 2.5 s late (a stalled link) is
        // accepted, and this robot still remembers its own bearing of that time.
        let heading = std::f64::consts::FRAC_PI_2;
        let make = |id, role, x, mate| {
            TrackerConfig {
                max_frame_age_s: 2.5,
                ..TrackerConfig::default()
            }
            .check(RobotIdentity {
                id,
                role,
                start: Pose::new(x, 0.0, heading),
                teammates: vec![mate],
            })
            .map(RobotTracker::new)
            .expect("valid configuration")
        };
        let mut left = make(1, Role::Left, -0.045, (2, Role::Right));
        let mut right = make(2, Role::Right, 0.045, (1, Role::Left));
        let target = Point2::new(0.0, 0.2);
        let (left_scan, right_scan) = scans_towards(target);
        let r0 = step(&mut right, 0.0, &right_scan, &[]);
        for i in 0..25 {
            step(&mut left, 0.1 * f64::from(i), &left_scan, &[]);
        }
        let late = step(&mut left, 2.5, &left_scan, &[packet(2, &r0)]);
        assert_eq!(late.fixes.len(), 1, "{:?}", late.events);
        assert_eq!(late.fixes[0].time, Time::ZERO);
        assert!((late.fixes[0].position - target).norm() < 1e-3);
    }

    /// The left robot's estimate after its bearings at 0 s and 1.2 s and, at 1.2 s,
    /// the right robot's frame of `teammate_s` (no own bearing within the pairing
    /// tolerance, and none on both sides within the interpolation gap).
    fn estimate_from_bearings_apart(
        start_pairing_gap_s: f64,
        teammate_s: f64,
        target: Point2<f64>,
    ) -> StepOutput {
        let heading = std::f64::consts::FRAC_PI_2;
        let config = TrackerConfig {
            start_pairing_gap_s,
            // Only the start from bearings apart, not from one alone.
            start_alone_after_s: 0.0,
            ..TrackerConfig::default()
        };
        let at = |x| Pose::new(x, 0.0, heading);
        let mut left = tracker_with(config.clone(), 1, Role::Left, at(-0.045), (2, Role::Right));
        let mut right = tracker_with(config, 2, Role::Right, at(0.045), (1, Role::Left));
        let (left_scan, right_scan) = scans_towards(target);
        step(&mut left, 0.0, &left_scan, &[]);
        let frame = step(&mut right, teammate_s, &right_scan, &[]);
        step(&mut left, 1.2, &left_scan, &[packet(2, &frame)])
    }

    #[test]
    fn with_no_pair_taken_together_bearings_apart_start_the_estimate_but_make_no_fix() {
        let target = Point2::new(0.01, 0.2);
        let out = estimate_from_bearings_apart(1.0, 0.6, target);
        assert!(out.fixes.is_empty(), "not a snapshot: {:?}", out.fixes);
        let estimate = out.estimate.expect("started from the two bearings");
        assert!(
            (estimate.position - target).norm() < 2e-3,
            "{:?}",
            estimate.position
        );
        // Wider than a fix's start by the target's possible move over the 0.6 s,
        // across a crossing of about 25 degrees: 0.05 m/s * 0.6 s / sin 25 deg.
        let sigma_x = estimate
            .position_covariance
            .expect("the filter's")
            .diagonal()
            .map(f64::sqrt);
        assert!(sigma_x.x > 0.06 && sigma_x.y > 0.06, "{sigma_x:?}");
        let (mut fixed, _) = facing_pair();
        let (left_scan, right_scan) = scans_towards(target);
        let (_, mut right) = facing_pair();
        step(&mut fixed, 0.0, &left_scan, &[]);
        let frame = step(&mut right, 0.0, &right_scan, &[]);
        let from_fix = step(&mut fixed, 0.05, &left_scan, &[packet(2, &frame)]);
        let fix_sigma = from_fix
            .estimate
            .and_then(|e| e.position_covariance)
            .expect("started from a fix")
            .diagonal()
            .map(f64::sqrt);
        assert!(fix_sigma.x < 0.01, "{fix_sigma:?}");
    }

    #[test]
    fn a_robot_that_alone_sees_the_target_starts_from_its_bearing_after_the_wait() {
        // No teammate's frame ever comes: after `start_alone_after_s` of sightings the
        // newest bearing starts the estimate, on that bearing at the formation's range.
        let heading = std::f64::consts::FRAC_PI_2;
        let target = Point2::new(0.0, 0.2);
        let (left_scan, _) = scans_towards(target);
        let (mut left, _) = facing_pair();
        let wait = left.config().start_alone_after_s;
        assert!(wait > 0.5, "{wait}");
        for k in 0..(wait * 10.0).round() as u32 {
            let out = step(&mut left, 0.1 * f64::from(k), &left_scan, &[]);
            assert!(
                out.estimate.is_none(),
                "started before the wait, at step {k}"
            );
        }
        // Exactly the wait after the first sighting: it starts.
        let out = step(&mut left, wait, &left_scan, &[]);
        let estimate = out.estimate.expect("started from its bearing alone");
        let pose = Pose::new(-0.045, 0.0, heading);
        let lens = pose.position + left.config().camera.mount_offset_m * pose.forward();
        let offset = estimate.position - lens;
        let seen = direction(&(target - lens));
        assert!(wrap_angle(direction(&offset) - seen).abs() < 0.02);
        assert!((offset.norm() - left.formation_range_m()).abs() < 1e-9);
        // 0 never starts from one bearing.
        let config = TrackerConfig {
            start_alone_after_s: 0.0,
            ..TrackerConfig::default()
        };
        let at = Pose::new(-0.045, 0.0, heading);
        let mut never = tracker_with(config, 1, Role::Left, at, (2, Role::Right));
        for k in 0..30 {
            let out = step(&mut never, 0.1 * f64::from(k), &left_scan, &[]);
            assert!(out.estimate.is_none());
        }
    }

    #[test]
    fn a_start_alone_takes_the_newer_bearing_and_spreads_the_range_over_the_camera_s() {
        // The left robot saw the target at 0 s only; the right robot's frame of 0.9 s
        // comes at 1 s. No pair (the start from bearings apart is off): the newer
        // bearing, the teammate's, starts the estimate on its ray.
        let heading = std::f64::consts::FRAC_PI_2;
        let target = Point2::new(0.0, 0.2);
        let (left_scan, right_scan) = scans_towards(target);
        let config = TrackerConfig {
            start_pairing_gap_s: 0.0,
            ..TrackerConfig::default()
        };
        let at = |x| Pose::new(x, 0.0, heading);
        let mut left = tracker_with(config.clone(), 1, Role::Left, at(-0.045), (2, Role::Right));
        let mut right = tracker_with(config, 2, Role::Right, at(0.045), (1, Role::Left));
        step(&mut left, 0.0, &left_scan, &[]);
        for k in 1..=9 {
            step(&mut left, 0.1 * f64::from(k), &flat_scan(), &[]);
        }
        let frame = step(&mut right, 0.9, &right_scan, &[]);
        let out = step(&mut left, 1.0, &flat_scan(), &[packet(2, &frame)]);
        let estimate = out.estimate.expect("started alone");
        let lens = at(0.045).position + left.config().camera.mount_offset_m * at(0.045).forward();
        let offset = estimate.position - lens;
        let along = offset / offset.norm();
        assert!(
            wrap_angle(direction(&offset) - direction(&(target - lens))).abs() < 0.02,
            "not on the teammate's ray: {:?}",
            estimate.position
        );
        // Along the ray, the camera's range as a uniform spread (grown by 0.1 s of the
        // prior speed since the teammate's bearing).
        let camera = &left.config().camera;
        let spread = (camera.max_range_m - camera.min_range_m) / 12f64.sqrt();
        let covariance = estimate.position_covariance.expect("the filter's");
        let along_variance = (along.transpose() * covariance * along)[(0, 0)];
        assert!(
            (along_variance / spread.powi(2) - 1.0).abs() < 0.02,
            "{along_variance} against {}",
            spread.powi(2)
        );
    }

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
    fn bearings_further_apart_than_the_gap_or_a_zero_gap_start_nothing() {
        let target = Point2::new(0.01, 0.2);
        // The right robot's bearing of 0.6 s is 0.6 s from either own one.
        assert!(
            estimate_from_bearings_apart(0.0, 0.6, target)
                .estimate
                .is_none()
        );
        assert!(
            estimate_from_bearings_apart(0.55, 0.6, target)
                .estimate
                .is_none()
        );
        assert!(
            estimate_from_bearings_apart(0.65, 0.6, target)
                .estimate
                .is_some()
        );
        // Rays crossing 1 m ahead, where no 25 cm camera saw the target: no start.
        let far = estimate_from_bearings_apart(1.0, 0.6, Point2::new(0.0, 1.0));
        assert!(far.estimate.is_none(), "{:?}", far.estimate);
    }

    #[test]
    fn a_fix_beyond_the_camera_s_range_is_refused_and_counted() {
        // The right robot's frame carries a bearing whose ray crosses the left robot's
        // 1 m ahead (nearly parallel rays): no 25 cm camera saw a target there.
        let (mut left, mut right) = facing_pair();
        let far = Point2::new(0.0, 1.0);
        let (left_scan, right_scan) = scans_towards(far);
        step(&mut left, 0.0, &left_scan, &[]);
        let r0 = step(&mut right, 0.0, &right_scan, &[]);
        // Not seeing the target at the moment the frame arrives, the left robot has
        // nothing to check the first frame against (a robot that sees it refuses the
        // crossing at once, `a_first_frame_that_disagrees_with_what_this_robot_sees...`).
        let l1 = step(&mut left, 0.05, &flat_scan(), &[packet(2, &r0)]);
        assert!(l1.fixes.is_empty(), "{:?}", l1.fixes);
        let refused = l1.events.iter().any(|e| {
            matches!(
                e,
                TrackerEvent::NoFix {
                    reason: NoFix::BeyondRange { range_m, .. },
                    ..
                } if *range_m > 0.9
            )
        });
        assert!(refused, "{:?}", l1.events);
        assert_eq!(left.estimation_counters().fixes_out_of_range, 1);
        assert_eq!(l1.estimate, None, "the filter must not start from it");
        // The same geometry at 20 cm is a fix.
        let (left_scan, right_scan) = scans_towards(Point2::new(0.0, 0.2));
        step(&mut left, 0.1, &left_scan, &[]);
        let r2 = step(&mut right, 0.1, &right_scan, &[]);
        let l3 = step(&mut left, 0.15, &left_scan, &[packet(2, &r2)]);
        assert_eq!(l3.fixes.len(), 1);
        assert_eq!(left.estimation_counters().fixes_out_of_range, 1);
    }

    /// Why each rejected frame of a step was rejected, in order.
    fn rejections(out: &StepOutput) -> Vec<FrameRejection> {
        out.events
            .iter()
            .filter_map(|e| match e {
                TrackerEvent::FrameRejected(r) => Some(r.clone()),
                _ => None,
            })
            .collect()
    }

    /// The events `TeammatesSilent` of a tracker stepped every 0.1 s for `seconds`,
    /// hearing `inbox` at every step, with the time of each.
    fn silences(
        tracker: &mut RobotTracker,
        (from_s, seconds): (f64, f64),
        inbox: &dyn Fn(f64) -> Vec<RadioPacket>,
    ) -> Vec<(f64, TrackerEvent)> {
        let scan = scan_at(0.1);
        let mut found = Vec::new();
        for k in 0..=(seconds * 10.0).round() as i64 {
            let t = from_s + k as f64 * 0.1;
            let out = step(tracker, t, &scan, &inbox(t));
            found.extend(
                out.events
                    .into_iter()
                    .filter(|e| matches!(e, TrackerEvent::TeammatesSilent { .. }))
                    .map(|e| (t, e)),
            );
        }
        found
    }

    #[test]
    fn a_teammate_never_heard_is_reported_once_naming_it() {
        let (mut left, _) = pair();
        let found = silences(&mut left, (0.0, 10.0), &|_| Vec::new());
        assert_eq!(found.len(), 1, "{found:?}");
        let (
            t,
            TrackerEvent::TeammatesSilent {
                missing,
                strangers,
                after,
                ..
            },
        ) = &found[0]
        else {
            unreachable!()
        };
        assert!((t - 3.0).abs() < 1e-9, "at {t} s");
        assert_eq!(missing.as_slice(), [2]);
        assert!(strangers.as_slice().is_empty());
        assert_eq!(*after, SILENT_TEAMMATES_AFTER);
        assert!(
            found[0].1.to_string().contains("radio turret"),
            "{}",
            found[0].1
        );
    }

    #[test]
    fn a_heard_teammate_is_not_reported_and_strangers_are_named() {
        let (mut left, mut right) = pair();
        let scan = scan_at(0.1);
        let r0 = step(&mut right, 0.0, &scan, &[]);
        let heard = silences(&mut left, (0.0, 5.0), &|t| {
            if t == 0.0 {
                vec![packet(2, &r0)]
            } else {
                Vec::new()
            }
        });
        assert!(heard.is_empty(), "{heard:?}");
        // Ids swapped or mistyped: robot 3 talks, robot 2 never does.
        let (mut left, _) = pair();
        let mut stranger = tracker(3, Role::Right, Pose::new(0.0, 0.0, 0.0), (1, Role::Left));
        let s0 = step(&mut stranger, 0.0, &scan, &[]);
        let found = silences(&mut left, (0.0, 5.0), &|t| {
            if t < 0.25 {
                vec![packet(3, &s0)]
            } else {
                Vec::new()
            }
        });
        let [(_, event @ TrackerEvent::TeammatesSilent { strangers, .. })] = found.as_slice()
        else {
            panic!("{found:?}")
        };
        assert_eq!(strangers.as_slice(), [3]);
        assert!(event.to_string().contains("not teammates"), "{event}");
    }

    #[test]
    fn a_frame_with_this_robot_s_own_id_says_so() {
        // Both processes were given --robot-id 1.
        let (mut left, _) = pair();
        let (mut twin, _) = pair();
        let scan = scan_at(0.1);
        let t0 = step(&mut twin, 0.0, &scan, &[]);
        let out = step(&mut left, 0.05, &scan, &[packet(1, &t0)]);
        let rejected = rejections(&out);
        assert_eq!(rejected, [FrameRejection::OwnId { sender: 1 }]);
        let found = silences(&mut left, (0.1, 4.0), &|_| Vec::new());
        assert!(
            found[0].1.to_string().contains("same --robot-id"),
            "{}",
            found[0].1
        );
        assert!(
            rejected[0].to_string().contains("--robot-id"),
            "{}",
            rejected[0]
        );
    }

    #[test]
    fn strangers_replays_and_garbage_are_rejected_and_counted() {
        let (mut left, mut right) = pair();
        let scan = scan_at(0.1);
        let r0 = step(&mut right, 0.0, &scan, &[]);
        let mut stranger = tracker(3, Role::Right, Pose::new(0.0, 0.0, 0.0), (1, Role::Left));
        let s0 = step(&mut stranger, 0.0, &scan, &[]);
        let mut garbled = packet(2, &r0);
        garbled.payload[5] ^= 0x10;
        let inbox = [
            packet(2, &r0),
            packet(2, &r0), // the same frame again: a replay
            packet(3, &s0),
            garbled,
            RadioPacket {
                from: 4,
                payload: r0.radio,
            }, // robot 2's frame through another radio
        ];
        let out = step(&mut left, 0.05, &scan, &inbox);
        let reasons = rejections(&out);
        assert_eq!(reasons.len(), 4, "{reasons:?}");
        assert!(matches!(
            reasons[0],
            FrameRejection::Replay { sender: 2, .. }
        ));
        assert!(matches!(
            reasons[1],
            FrameRejection::UnknownSender { sender: 3 }
        ));
        assert!(matches!(
            reasons[2],
            FrameRejection::Undecodable { from: 2, .. }
        ));
        assert!(matches!(
            reasons[3],
            FrameRejection::SenderMismatch { sender: 2, from: 4 }
        ));
        assert_eq!(
            left.radio_counters(),
            RadioCounters {
                accepted: 1,
                rejected: 4,
                rejected_replays: 1,
                rejected_undecodable: 1,
                rejected_unauthenticated: 0,
                teammates_readmitted: 0,
            }
        );
    }

    #[test]
    fn losing_the_target_is_logged_predicted_and_recovered() {
        let heading = std::f64::consts::FRAC_PI_2;
        let left_pose = Pose::new(-0.045, 0.0, heading);
        let right_pose = Pose::new(0.045, 0.0, heading);
        let mut left = tracker(1, Role::Left, left_pose, (2, Role::Right));
        let mut right = tracker(2, Role::Right, right_pose, (1, Role::Left));
        let target = Point2::new(0.0, 0.2);
        let left_scan = scan_at(left_pose.relative_bearing_to(&target));
        let right_scan = scan_at(right_pose.relative_bearing_to(&target));
        // Both see the target for a second: fixes, an estimate, a plan.
        let mut to_left = Vec::new();
        let mut to_right = Vec::new();
        let mut time = 0.0;
        for _ in 0..20 {
            let l = step(&mut left, time, &left_scan, &to_left);
            let r = step(&mut right, time, &right_scan, &to_right);
            to_left = vec![packet(2, &r)];
            to_right = vec![packet(1, &l)];
            time += 0.05;
        }
        // The left camera goes blind; the right still sees the target.
        let l = step(&mut left, time, &flat_scan(), &to_left);
        assert!(
            l.events
                .iter()
                .any(|e| matches!(e, TrackerEvent::TargetLost { .. }))
        );
        assert!(l.bearing.is_err());
        let estimate = l.estimate.expect("the estimate survives the loss");
        assert!((estimate.position - target).norm() < 2e-3);
        // Still driving on its plan, not stopped and not spinning.
        assert!(l.control.is_some());
        let r = step(&mut right, time, &right_scan, &to_right);
        time += 0.05;
        let l2 = step(&mut left, time, &flat_scan(), &[packet(2, &r)]);
        assert!(
            !l2.events
                .iter()
                .any(|e| matches!(e, TrackerEvent::TargetLost { .. })),
            "a loss is reported once"
        );
        time += 0.05;
        let l3 = step(&mut left, time, &left_scan, &[]);
        let after = l3
            .events
            .iter()
            .find_map(|e| match e {
                TrackerEvent::TargetReacquired { after } => Some(*after),
                _ => None,
            })
            .expect("reacquisition is reported");
        assert_eq!(after, Span::from_millis(100));
    }

    #[test]
    fn lost_robot_steers_towards_the_predicted_target() {
        let (mut left, _) = pair();
        // Teach the left robot an estimate straight ahead and to the left of it by
        // observing a fix directly, then blind it.
        left.estimator
            .observe_fix(Time::ZERO, Point2::new(0.3, 0.15));
        let pose = Pose::new(-0.045, 0.0, 0.0);
        let error = left
            .bearing_error(
                Time::ZERO,
                &pose,
                &Err(NoTarget::Saturated),
                left.estimator.estimate_at(Time::ZERO).as_ref(),
            )
            .expect("a bearing error from the prediction");
        let expected = pose.relative_bearing_to(&Point2::new(0.3, 0.15)) - left.desired_bearing();
        assert_relative_eq!(error, expected.min(0.3), epsilon = 1e-12);
        assert!(
            error > 0.0,
            "the target is left of where it should be: turn left"
        );
    }

    #[test]
    fn a_robot_that_alone_saw_the_target_leave_searches_where_it_left() {
        // No teammate frame, so no fix and no estimate: only this robot's own sight.
        // The right robot sweeps clockwise and the left anticlockwise by default; each
        // turns instead towards the edge its target left by.
        let search_after_losing = |mut robot: RobotTracker, alpha: f64| {
            let scan = scan_at(alpha);
            for i in 0..4 {
                step(&mut robot, 0.1 * f64::from(i), &scan, &[]);
            }
            let out = step(&mut robot, 0.4, &flat_scan(), &[]);
            assert!(
                out.events.iter().any(|e| matches!(
                    e,
                    TrackerEvent::Searching {
                        basis: SearchBasis::OwnSighting
                    }
                )),
                "{:?}",
                out.events
            );
            out.control.expect("a search turn").turn_rate_rad_s
        };
        let (left, right) = pair();
        assert!(search_after_losing(right, 0.28) > 0.0, "lost on the left");
        assert!(search_after_losing(left, -0.28) < 0.0, "lost on the right");
    }

    #[test]
    fn before_a_plan_the_robot_centres_the_target_with_a_turn_sized_for_a_stall() {
        // The left robot sees the target 0.1 rad right of its camera's middle: the
        // formation would have it further right still (turn left), but with no plan the
        // robot turns right, onto the middle. The turn is sized as if held for
        // CAUTIOUS_HOLD, and for longer after a longer gap (a stalled link).
        let turn_after = |gap_s: f64| {
            let (mut left, _) = pair();
            let scan = scan_at(-0.1);
            let period = left.timing().control_period.as_secs_f64();
            step(&mut left, 0.0, &scan, &[]);
            step(&mut left, gap_s, &scan, &[]);
            let out = step(&mut left, gap_s + period, &scan, &[]);
            assert!(out.plan.is_none() && left.holding);
            let bearing = out.bearing.expect("seen");
            (out.control.expect("a turn").turn_rate_rad_s, bearing, left)
        };
        let period = pair().0.timing().control_period.as_secs_f64();
        let (regular, bearing, left) = turn_after(period);
        assert!(
            left.desired_bearing() < bearing,
            "the formation wants it further right"
        );
        assert!(regular < 0.0, "towards the middle: turn right");
        let config = &left.config().controller;
        let (_, cautious_gain) =
            VirtualVehicle::gains_for_period(config, CAUTIOUS_HOLD.as_secs_f64());
        assert_relative_eq!(regular, cautious_gain * bearing, epsilon = 1e-9);
        let (_, regular_gain) = VirtualVehicle::gains_for_period(config, period);
        assert!(cautious_gain < 0.5 * regular_gain);
        let (stalled, bearing, stalled_robot) = turn_after(2.0);
        let hold_s = stalled_robot.hold.seconds();
        assert!(hold_s > 1.9, "the 2 s gap is remembered: {hold_s}");
        let (_, held_gain) = VirtualVehicle::gains_for_period(config, hold_s);
        assert!(held_gain < 0.75 * cautious_gain);
        assert_relative_eq!(stalled, held_gain * bearing, epsilon = 1e-9);
    }

    #[test]
    fn placed_before_its_velocity_is_known_the_robot_keeps_the_formation_s_distance() {
        // Both robots see the target straight ahead of their midpoint: the first fix
        // places it, but its velocity is the filter's broad prior, so there is no plan
        // yet. Each robot closes on it, assuming it walks off at the creep, never
        // faster than a stalled link could hold safely.
        let speed_towards_after = |distance: f64, planned_before: bool| {
            let (mut left, mut right) = facing_pair();
            // As after a loss later in the run: the start is over.
            left.ever_planned = planned_before;
            let (left_scan, right_scan) = scans_towards(Point2::new(0.0, distance));
            let l0 = step(&mut left, 0.0, &left_scan, &[]);
            let r0 = step(&mut right, 0.0, &right_scan, &[]);
            step(&mut right, 0.125, &right_scan, &[packet(1, &l0)]);
            let out = step(&mut left, 0.125, &left_scan, &[packet(2, &r0)]);
            assert_eq!(out.fixes.len(), 1);
            let estimate = out.estimate.expect("placed by the fix");
            let speed_sigma = largest_sigma(&estimate.velocity_covariance.expect("a filter"));
            assert!(speed_sigma > left.config().search.plan_below_speed_sigma_mps);
            assert!(
                out.plan.is_none() && left.holding,
                "no plan on an unknown velocity"
            );
            let formation = &left.config().formation;
            let wanted = formation
                .target_distance_m
                .hypot(0.5 * formation.separation_m);
            let range = (estimate.position - out.pose.position).norm();
            let control = out.control.expect("a command");
            let gain = VirtualVehicle::along_gain_for_period(
                &left.config().controller,
                CAUTIOUS_HOLD.as_secs_f64(),
            );
            let creep = CREEP_SHARE * left.config().search.approach_speed_mps;
            let safe = (range - APPROACH_TO_SHARE * wanted) / SAFE_HOLD.as_secs_f64();
            (control.speed_mps, gain * (range - wanted) + creep, safe)
        };
        let speed_towards = |distance: f64| speed_towards_after(distance, false);
        // Nearer than the formation's distance, yet closing: the gap closed at the
        // gain for a cautious hold, plus the creep a target set out ahead is assumed
        // to walk off at.
        let (speed, wanted, safe) = speed_towards(0.15);
        assert!(wanted > 0.01 && wanted < safe, "{wanted} {safe}");
        assert_relative_eq!(speed, wanted, epsilon = 1e-9);
        // Farther: no faster than what a 3 s stall would hold short of the target.
        let (speed, wanted, safe) = speed_towards(0.24);
        assert!(safe > 0.01 && safe < wanted, "{wanted} {safe}");
        assert_relative_eq!(speed, safe, epsilon = 1e-9);
        // (Nearer than 15 cm the target leaves one of the two views: no fix.)
        // After a plan (a loss later in the run) no creep is assumed: nearer than the
        // formation's distance, the robot stands.
        let (speed, _, _) = speed_towards_after(0.15, true);
        assert_eq!(speed, 0.0);
    }

    #[test]
    fn the_formation_is_planned_once_the_velocity_is_known_not_before() {
        // A target standing 20 cm ahead of the pair: fixes place it from the second
        // cycle, but its velocity starts from the filter's broad prior. The events
        // hold while the velocity's standard deviation is above the limit and plan
        // from the first event after it falls below.
        let (mut left, mut right) = facing_pair();
        let (left_scan, right_scan) = scans_towards(Point2::new(0.0, 0.2));
        let limit = left.config().search.plan_below_speed_sigma_mps;
        let (mut l, mut r) = (
            step(&mut left, 0.0, &left_scan, &[]),
            step(&mut right, 0.0, &right_scan, &[]),
        );
        let mut held_when_placed = 0;
        let mut first_plan = None;
        for k in 1..80 {
            let time = 0.125 * f64::from(k);
            let to_left = [packet(2, &r)];
            r = step(&mut right, time, &right_scan, &[packet(1, &l)]);
            l = step(&mut left, time, &left_scan, &to_left);
            let speed_sigma = l
                .estimate
                .and_then(|e| e.velocity_covariance)
                .map(|c| largest_sigma(&c));
            for event in &l.events {
                match (event, speed_sigma) {
                    (TrackerEvent::Held { .. }, Some(sigma)) => {
                        assert!(sigma > limit, "held at {time} s on a known velocity");
                        held_when_placed += 1;
                    }
                    (TrackerEvent::Planned { .. }, Some(sigma)) => {
                        assert!(sigma <= limit, "planned at {time} s on sigma {sigma}");
                        first_plan.get_or_insert(time);
                    }
                    _ => {}
                }
            }
        }
        assert!(held_when_placed >= 1, "the events held while only placed");
        let first_plan = first_plan.expect("planned once the velocity was known");
        assert!(first_plan <= 5.0, "{first_plan}");
    }

    #[test]
    fn before_a_plan_each_command_stands_on_its_own() {
        // Seen a little right of the middle before any fix: a creep forward and a turn
        // too small for one wheel unit. Dithered over cycles, the turn would come out
        // as an occasional one-unit difference (9 deg/s if a stall holds it); rounded
        // to stand on its own it is no turn at all, every cycle.
        let (mut left, _) = pair();
        let scan = scan_at(-0.03);
        let period = left.timing().control_period.as_secs_f64();
        let creep = CREEP_SHARE * left.config().search.approach_speed_mps;
        let mut commands = Vec::new();
        // The encoders count what each command drove: a unit of speed is a pulse
        // every 10 ms.
        let pulses_per_unit = period / 0.01;
        let mut counts = EncoderCounts::default();
        let start = Point2::new(-0.045, 0.0);
        let cycles = (4.0 / period).round() as u32;
        for k in 0..cycles {
            let time = period * f64::from(k);
            let out = left
                .step(StepInput {
                    time: Time::from_secs_f64(time).expect("a test time"),
                    encoders: counts,
                    scan: &scan,
                    radio: &[],
                })
                .expect("step");
            let control = out.control.expect("a command");
            assert!(control.turn_rate_rad_s < 0.0 && control.turn_rate_rad_s > -0.05);
            // The odometry's pose of this step, which the creep is decided on.
            let driven = (out.pose.position - start).norm();
            if driven < CREEP_DISTANCE_M {
                assert_eq!(control.speed_mps, creep, "creeping in at {time} s");
                commands.push(out.wheels);
            } else {
                // Only so far: with no fix the range is unknown.
                assert_eq!(control.speed_mps, 0.0, "still creeping at {time} s");
                assert_eq!(out.wheels, WheelCommand::STOP);
            }
            counts.left += (f64::from(out.wheels.left) * pulses_per_unit).round() as i32;
            counts.right += (f64::from(out.wheels.right) * pulses_per_unit).round() as i32;
        }
        // 8 cm at 5 units (40 mm/s) is 2 s of creep, give or take a cycle.
        let creeping = commands.len() as f64 * period;
        assert!((creeping - 2.0).abs() <= period + 1e-9, "{creeping} s");
        assert!(
            commands.iter().all(|w| w.left == w.right && w.left > 0),
            "{commands:?}"
        );
        // While the wheels do not turn (a world that waits for the team), the creep
        // is not used up.
        let (mut waiting, _) = pair();
        for k in 0..cycles {
            let out = step(&mut waiting, period * f64::from(k), &scan, &[]);
            assert_eq!(out.control.expect("a command").speed_mps, creep);
        }
    }

    /// Where a target seen at `alpha` and `range_m` from the lens is seen after `hold_s`
    /// of driving at `speed_mps` and turning at `turn_rad_s` while it moves at
    /// `velocity`, integrated in small steps.
    fn bearing_after(
        tracker: &RobotTracker,
        alpha: f64,
        range_m: f64,
        (speed_mps, turn_rad_s): (f64, f64),
        velocity: Vector2<f64>,
        hold_s: f64,
    ) -> f64 {
        let offset = tracker.config.camera.mount_offset_m;
        let mut pose = Pose::new(0.0, 0.0, 0.0);
        let mut target = pose.position + offset * pose.forward() + range_m * unit(alpha);
        let steps = 2000;
        let dt = hold_s / f64::from(steps);
        for _ in 0..steps {
            let heading = pose.heading + 0.5 * turn_rad_s * dt;
            let moved = pose.position + speed_mps * dt * unit(heading);
            pose = Pose::new(moved.x, moved.y, pose.heading + turn_rad_s * dt);
            target += velocity * dt;
        }
        let lens = pose.position + offset * pose.forward();
        wrap_angle(direction(&(target - lens)) - pose.heading)
    }

    #[test]
    fn a_held_turn_within_the_bound_keeps_a_seen_target_in_view() {
        // A camera ahead of the wheels' axis, so that where the lens is counts.
        let mut config = TrackerConfig::default();
        config.camera.mount_offset_m = 0.03;
        let start = Pose::new(0.0, 0.0, 0.0);
        let mut robot = tracker_with(config, 1, Role::Left, start, (2, Role::Right));
        // A link that stalled for 0.8 s: each command may stand that long.
        robot.hold.observe(Span::from_millis(800));
        assert_relative_eq!(robot.hold.seconds(), 0.8, epsilon = 1e-12);
        let hold_s = KEEP_IN_VIEW_HOLDS * robot.hold.seconds();
        let half_view = 0.5 * robot.config.camera.field_of_view_rad;
        let edge = half_view - KEEP_IN_VIEW_SLACK_RAD;
        // Anywhere, heading anywhere: the bound is the robot's own.
        let pose = Pose::new(0.3, -0.2, 1.0);
        let lens = pose.position + robot.config.camera.mount_offset_m * pose.forward();
        for alpha in [-0.25, -0.1, 0.0, 0.15, 0.28] {
            for speed_mps in [0.0, 0.03] {
                for across in [-0.02, 0.0, 0.02] {
                    let range_m = 0.2;
                    let across_sight = |direction: f64| {
                        let sight = unit(direction);
                        Vector2::new(-sight.y, sight.x) * across
                    };
                    let estimate = TargetEstimate {
                        time: Time::ZERO,
                        position: lens + range_m * unit(pose.heading + alpha),
                        velocity: across_sight(pose.heading + alpha),
                        position_covariance: None,
                        velocity_covariance: None,
                    };
                    let (lowest, highest) =
                        robot.turns_keeping(&pose, alpha, speed_mps, Some(&estimate));
                    assert!(lowest < highest);
                    // In the robot's own frame, where `bearing_after` integrates.
                    let after = |turn: f64| {
                        bearing_after(
                            &robot,
                            alpha,
                            range_m,
                            (speed_mps, turn),
                            across_sight(alpha),
                            hold_s,
                        )
                    };
                    let case = format!("alpha {alpha}, speed {speed_mps}, across {across}");
                    // Held at either end of the range (or between), the target stays in
                    // view, close to the slack from the edge at that end (to first
                    // order: the drive and the target's motion change the geometry).
                    for turn in [lowest, 0.5 * (lowest + highest), highest] {
                        assert!(after(turn).abs() < half_view, "{case}: turn {turn}");
                    }
                    let (at_highest, at_lowest) = (after(highest), after(lowest));
                    assert!((at_highest + edge).abs() < 0.01, "{case}: {at_highest}");
                    assert!((at_lowest - edge).abs() < 0.01, "{case}: {at_lowest}");
                    // A tenth of a radian a second past either end carries it out.
                    assert!(after(highest + 0.1).abs() > half_view, "{case}");
                    assert!(after(lowest - 0.1).abs() > half_view, "{case}");
                }
            }
        }
        // Without an estimate, the target is taken to stand at the formation's range.
        let (lowest, highest) = robot.turns_keeping(&pose, 0.1, 0.0, None);
        let gain = 1.0 + 0.03 * 0.1f64.cos() / 0.2f64.hypot(0.045);
        assert_relative_eq!(lowest, (0.1 - edge) / hold_s / gain, epsilon = 1e-12);
        assert_relative_eq!(highest, (0.1 + edge) / hold_s / gain, epsilon = 1e-12);
    }

    #[test]
    fn a_searching_robot_drives_towards_an_estimate_it_faces_beyond_its_range_only() {
        // Blind, with an estimate the events hold on (its velocity is still the
        // prior's): the robot turns to it, and drives to it only while the camera
        // faces it and it lies beyond 40 % of the camera's range.
        let speed_with_estimate_at = |target: Point2<f64>| {
            let (mut left, _) = pair();
            left.estimator.observe_fix(Time::ZERO, target);
            let out = step(&mut left, 0.0, &flat_scan(), &[]);
            assert!(left.holding, "no plan on the prior's velocity");
            out.control.expect("a search command").speed_mps
        };
        let approach = pair().0.config().search.approach_speed_mps;
        assert_eq!(speed_with_estimate_at(Point2::new(0.4, 0.0)), approach);
        assert_eq!(speed_with_estimate_at(Point2::new(0.03, 0.0)), 0.0, "near");
        assert_eq!(
            speed_with_estimate_at(Point2::new(0.08, 0.0)),
            approach,
            "just beyond"
        );
        assert_eq!(
            speed_with_estimate_at(Point2::new(-0.5, 0.0)),
            0.0,
            "behind"
        );
        assert_eq!(
            speed_with_estimate_at(Point2::new(0.0, 0.5)),
            0.0,
            "to the side"
        );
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
