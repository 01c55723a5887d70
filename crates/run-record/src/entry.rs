//! The run record: typed, time-stamped entries, streamed to a sink as the run goes.
//!
//! Every robot cycle becomes entries (the cycle's readings and commands, the frames it
//! accepted or rejected, its fixes, its plan, its events), and in simulation every tick
//! starts with the ground truth. The summary, the plots, the CSV export and the MCAP
//! export all read these entries, from a sink or back from the file, so nothing parses
//! log text. The file format (`record.bin`) is in [`crate::file`].

use serde::{Deserialize, Serialize};
use tracker_core::bearing::NoTarget;
use tracker_core::estimation::NoFix;
use tracker_core::geometry::Pose;
use tracker_core::robot::ErrorKind;
use tracker_core::time::{Span, Time};
use tracker_core::tracker::{FrameRejection, StepOutput, TrackerEvent};

use crate::{Expectation, RecordError, Sink, legacy};

/// Bumped whenever an entry changes shape; a reader refuses other versions.
pub const FORMAT_VERSION: u32 = 6;

/// Which backend made the record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Source {
    Simulation {
        seed: u64,
    },
    Hardware {
        robot_id: u8,
        port: String,
    },
    /// The emulator's ground truth (format 6 on): its [`Truth`] entries are on the
    /// robots' clock, and world time 0 was `world_start` on it.
    EmulatorTruth {
        world_start: Time,
    },
}

/// The first entry of every record: what the run was and what it should achieve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub format: u32,
    pub scenario: String,
    pub source: Source,
    /// The robots of the team, in scenario order.
    pub robot_ids: Vec<u8>,
    pub control_period: Span,
    pub expectation: Expectation,
    /// The robots' camera, for drawing its view.
    pub camera: CameraView,
}

/// What a camera sees: its full view, its range, and how far ahead of the turning
/// axis its lens sits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraView {
    pub field_of_view_rad: f64,
    pub max_range_m: f64,
    pub mount_offset_m: f64,
}

/// x, y in metres.
pub type Xy = [f64; 2];
/// x, y in metres and heading in radians.
pub type Xyh = [f64; 3];

pub fn xyh(pose: &Pose) -> Xyh {
    [pose.position.x, pose.position.y, pose.heading]
}

/// What the camera gave this cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Bearing {
    /// Relative bearing alpha and the noise the tracker assumes for it.
    Seen { alpha_rad: f64, sigma_rad: f64 },
    /// Why the scan gave no bearing (None in records of formats 1 to 5, which said it
    /// as text).
    NotSeen { reason: Option<NoTarget> },
}

/// A target estimate; the covariance (xx, xy, yy in m^2) where the estimator has one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    pub time: Time,
    pub position: Xy,
    pub velocity: Xy,
    pub covariance: Option<[f64; 3]>,
}

/// One robot's control cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cycle {
    pub robot: u8,
    pub time: Time,
    pub encoders: [i32; 2],
    pub odometry: Xyh,
    pub bearing: Bearing,
    pub estimate: Option<Estimate>,
    /// Where the plan says the robot should be now.
    pub reference: Option<Xy>,
    pub wheels: [i16; 2],
}

/// A triangulated fix, made in the cycle at `time` from bearings taken at `fix_time`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fix {
    pub robot: u8,
    pub time: Time,
    pub fix_time: Time,
    pub position: Xy,
    /// Radio ids whose bearings went into it, the recording robot's first.
    pub robots: Vec<u8>,
}

/// The formation's plan for one event interval, as one robot made it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    pub robot: u8,
    pub time: Time,
    pub period: Span,
    pub midpoint_start: Xyh,
    pub midpoint_speed_mps: f64,
    pub midpoint_turn_rate_rad_s: f64,
    pub target: Xy,
    pub target_velocity: Xy,
    pub predicted_target: Xy,
}

/// Something that happened, as data: what a robot's tracker reported, as it reported
/// it, or what its serial link went through.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Happening {
    Tracker(TrackerEvent),
    /// A cycle failed on the serial link with a robot error of this kind (None: not
    /// a robot's error): the wheels were commanded to stop and the link is being
    /// brought back.
    LinkDown {
        kind: Option<ErrorKind>,
    },
    /// The link answers again after `after`; `missed_cycles` control slots went by.
    LinkBack {
        after: Span,
        missed_cycles: u64,
    },
    /// What the serial link went through over the whole run (the run's last entry).
    LinkReport(LinkCounts),
    /// An event of a record of formats 1 to 5, as it was recorded (its reasons text).
    Earlier(legacy::Happening),
}

/// What kind of thing happened, whatever the record's format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    Planned,
    Held,
    TargetLost,
    TargetReacquired,
    Searching,
    BearingRefused,
    /// Bearings that did not triangulate.
    NoFix,
    /// A fix beyond the camera's range from a robot that made it.
    FixRefused,
    FrameAccepted,
    FrameRejected(Rejection),
    TeammatesSilent,
    FramesUnauthenticated,
    TeammateClockAhead,
    LinkDown,
    LinkBack,
    LinkReport,
}

impl Happening {
    pub fn kind(&self) -> EventKind {
        match self {
            Happening::Tracker(event) => match event {
                TrackerEvent::Planned { .. } => EventKind::Planned,
                TrackerEvent::Held { .. } => EventKind::Held,
                TrackerEvent::TargetLost { .. } => EventKind::TargetLost,
                TrackerEvent::TargetReacquired { .. } => EventKind::TargetReacquired,
                TrackerEvent::Searching { .. } => EventKind::Searching,
                TrackerEvent::BearingRefused { .. } => EventKind::BearingRefused,
                TrackerEvent::NoFix {
                    reason: NoFix::BeyondRange { .. },
                    ..
                } => EventKind::FixRefused,
                TrackerEvent::NoFix { .. } => EventKind::NoFix,
                TrackerEvent::FrameAccepted { .. } => EventKind::FrameAccepted,
                TrackerEvent::FrameRejected(rejection) => {
                    EventKind::FrameRejected(rejection.into())
                }
                TrackerEvent::TeammatesSilent { .. } => EventKind::TeammatesSilent,
                TrackerEvent::FramesUnauthenticated => EventKind::FramesUnauthenticated,
                TrackerEvent::TeammateClockAhead { .. } => EventKind::TeammateClockAhead,
            },
            Happening::LinkDown { .. } => EventKind::LinkDown,
            Happening::LinkBack { .. } => EventKind::LinkBack,
            Happening::LinkReport(_) => EventKind::LinkReport,
            Happening::Earlier(earlier) => earlier.kind(),
        }
    }

    /// An accepted frame's sender, sequence number and time stamp.
    pub fn accepted_frame(&self) -> Option<(u8, u8, Time)> {
        match self {
            Happening::Tracker(TrackerEvent::FrameAccepted {
                sender,
                sequence,
                stamp,
            })
            | Happening::Earlier(legacy::Happening::FrameAccepted {
                sender,
                sequence,
                stamp,
            }) => Some((*sender, *sequence, *stamp)),
            _ => None,
        }
    }

    pub fn link_report(&self) -> Option<&LinkCounts> {
        match self {
            Happening::LinkReport(counts)
            | Happening::Earlier(legacy::Happening::LinkReport(counts)) => Some(counts),
            _ => None,
        }
    }

    /// Moves the times the event names (a fix's bearings, a frame's stamp) by `map`:
    /// robot clocks put on one.
    pub fn map_times(&mut self, map: impl Fn(Time) -> Time) {
        match self {
            Happening::Tracker(TrackerEvent::NoFix { time, .. })
            | Happening::Tracker(TrackerEvent::FrameAccepted { stamp: time, .. })
            | Happening::Earlier(legacy::Happening::NoFix { fix_time: time, .. })
            | Happening::Earlier(legacy::Happening::FrameAccepted { stamp: time, .. }) => {
                *time = map(*time);
            }
            _ => {}
        }
    }

    /// The event in words (the CSV's and the viewer's), or None for those that say
    /// nothing the cycle's own columns do not (an accepted frame, the link's report).
    pub fn text(&self) -> Option<String> {
        Some(match self {
            Happening::Tracker(event) => match event {
                TrackerEvent::NoFix {
                    time,
                    reason: reason @ NoFix::BeyondRange { .. },
                } => format!("fix at {time} refused: {reason}"),
                TrackerEvent::FramesUnauthenticated => {
                    "radio frames unauthenticated: the team has no key".to_string()
                }
                TrackerEvent::FrameAccepted { .. } => return None,
                other => other.to_string(),
            },
            Happening::LinkDown { kind } => match kind {
                Some(kind) => format!("link down, wheels stopped: {kind:?}"),
                None => "link down, wheels stopped".to_string(),
            },
            Happening::LinkBack {
                after,
                missed_cycles,
            } => format!("link back after {after} ({missed_cycles} cycles missed)"),
            Happening::LinkReport(_) => return None,
            Happening::Earlier(earlier) => return earlier.text(),
        })
    }
}

/// A hardware run's serial link, counted: what failed, and how it was recovered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct LinkCounts {
    pub transactions: u64,
    pub retries: u64,
    /// Replies that never came.
    pub dropped: u64,
    /// Replies that came after their time-out (the robot stalled).
    pub stalled: u64,
    /// Replies cut short.
    pub partial: u64,
    pub garbled: u64,
    pub not_found: u64,
    /// Lines that answered an earlier command, skipped.
    pub stale_lines: u64,
    /// Transactions that failed after all their attempts: each stopped the wheels.
    pub failed_transactions: u64,
    pub resyncs: u64,
    pub robot_resets: u64,
    /// Times the control loop lost the link and got it back.
    pub outages: u64,
    pub missed_cycles: u64,
    pub longest_outage: Span,
}

/// In words, for logs and summaries: the counts that are not zero, and the longest
/// outage if there was one.
impl std::fmt::Display for LinkCounts {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} transactions", self.transactions)?;
        for (count, what) in [
            (self.retries, "retries"),
            (self.dropped, "replies dropped"),
            (self.stalled, "replies late"),
            (self.partial, "replies cut short"),
            (self.garbled, "replies garbled"),
            (self.not_found, "commands not found"),
            (self.stale_lines, "stale lines skipped"),
            (self.failed_transactions, "transactions failed"),
            (self.resyncs, "resyncs"),
            (self.robot_resets, "robot resets"),
            (self.outages, "outages"),
            (self.missed_cycles, "cycles missed"),
        ] {
            if count > 0 {
                write!(f, ", {count} {what}")?;
            }
        }
        if self.longest_outage > Span::ZERO {
            write!(
                f,
                ", the longest outage {:.2} s",
                self.longest_outage.as_secs_f64()
            )?;
        }
        Ok(())
    }
}

/// Which check a rejected frame failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Rejection {
    Undecodable,
    UnknownSender,
    SenderMismatch,
    Stale,
    Replay,
    FromTheFuture,
    Implausible,
    /// The frame carries the receiving robot's own id.
    OwnId,
    /// Stamped longer ago than `tracker.max_frame_age_s`.
    TooOld,
    /// The team key's MAC did not verify, or the frame had none (or needed one)
    /// (format 4 on, as the next).
    Unauthenticated,
    /// A first frame that disagreed with what the receiving robot saw.
    Unconfirmed,
}

impl From<&FrameRejection> for Rejection {
    fn from(rejection: &FrameRejection) -> Self {
        match rejection {
            rejection if rejection.is_unauthenticated() => Rejection::Unauthenticated,
            FrameRejection::Undecodable { .. } => Rejection::Undecodable,
            FrameRejection::UnknownSender { .. } => Rejection::UnknownSender,
            FrameRejection::SenderMismatch { .. } => Rejection::SenderMismatch,
            FrameRejection::Stale { .. } => Rejection::Stale,
            FrameRejection::TooOld { .. } => Rejection::TooOld,
            FrameRejection::Replay { .. } => Rejection::Replay,
            FrameRejection::FromTheFuture { .. } => Rejection::FromTheFuture,
            FrameRejection::Implausible { .. } => Rejection::Implausible,
            FrameRejection::OwnId { .. } => Rejection::OwnId,
            FrameRejection::Unconfirmed { .. } => Rejection::Unconfirmed,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    pub robot: u8,
    pub time: Time,
    pub what: Happening,
}

/// The ground truth at one instant: at every tick of a simulated run, and every truth
/// period of the emulator's truth record (there on the robots' clock).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Truth {
    pub time: Time,
    pub target: Xy,
    /// Per robot, in scenario order.
    pub robots: Vec<Xyh>,
}

/// One entry of the record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Entry {
    Header(Header),
    Truth(Truth),
    Cycle(Cycle),
    Fix(Fix),
    Plan(Plan),
    Event(Event),
    /// A frame the simulated attacker sent (simulation only, format 4 on).
    Forged(Forged),
}

/// A frame the simulated radio attacker sent to robot `to`, claiming to be `sender`,
/// as a receiver reads it (sequence number, stamp): accepted, it shows as a
/// `FrameAccepted` of the same three.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Forged {
    pub time: Time,
    pub to: u8,
    pub sender: u8,
    pub sequence: u8,
    pub stamp: Time,
}

impl Entry {
    /// The time the entry belongs to (None for the header).
    pub fn time(&self) -> Option<Time> {
        match self {
            Entry::Header(_) => None,
            Entry::Truth(t) => Some(t.time),
            Entry::Cycle(c) => Some(c.time),
            Entry::Fix(f) => Some(f.time),
            Entry::Plan(p) => Some(p.time),
            Entry::Event(e) => Some(e.time),
            Entry::Forged(f) => Some(f.time),
        }
    }
}

/// Records one robot's cycle: the cycle, then its fixes, its plan and its events.
pub fn record_cycle(
    sink: &mut impl Sink,
    robot: u8,
    time: Time,
    sigma_rad: f64,
    output: &StepOutput,
) -> Result<(), RecordError> {
    let bearing = match output.bearing {
        Ok(alpha_rad) => Bearing::Seen {
            alpha_rad,
            sigma_rad,
        },
        Err(reason) => Bearing::NotSeen {
            reason: Some(reason),
        },
    };
    sink.record(&Entry::Cycle(Cycle {
        robot,
        time,
        encoders: [output.encoders.left, output.encoders.right],
        odometry: xyh(&output.pose),
        bearing,
        estimate: output.estimate.map(|e| Estimate {
            time: e.time,
            position: [e.position.x, e.position.y],
            velocity: [e.velocity.x, e.velocity.y],
            covariance: e
                .position_covariance
                .map(|c| [c[(0, 0)], c[(0, 1)], c[(1, 1)]]),
        }),
        reference: output.control.map(|c| [c.reference.x, c.reference.y]),
        wheels: [output.wheels.left, output.wheels.right],
    }))?;
    for fix in &output.fixes {
        sink.record(&Entry::Fix(Fix {
            robot,
            time,
            fix_time: fix.time,
            position: [fix.position.x, fix.position.y],
            robots: fix.robots.as_slice().to_vec(),
        }))?;
    }
    if let Some(plan) = &output.plan {
        sink.record(&Entry::Plan(Plan {
            robot,
            time,
            period: plan.period,
            midpoint_start: xyh(&plan.midpoint_start),
            midpoint_speed_mps: plan.midpoint_speed_mps,
            midpoint_turn_rate_rad_s: plan.midpoint_turn_rate_rad_s,
            target: [plan.target.position.x, plan.target.position.y],
            target_velocity: [plan.target.velocity.x, plan.target.velocity.y],
            predicted_target: [plan.predicted_target.x, plan.predicted_target.y],
        }))?;
    }
    for event in &output.events {
        sink.record(&Entry::Event(Event {
            robot,
            time,
            what: Happening::Tracker(event.clone()),
        }))?;
    }
    Ok(())
}

#[cfg(test)]
mod link_counts_tests {
    use super::*;

    #[test]
    fn link_counts_read_as_words_leaving_out_the_zeros() {
        let counts = LinkCounts {
            transactions: 888,
            retries: 3,
            dropped: 2,
            outages: 1,
            missed_cycles: 4,
            longest_outage: Span::from_millis(350),
            ..LinkCounts::default()
        };
        assert_eq!(
            counts.to_string(),
            "888 transactions, 3 retries, 2 replies dropped, 1 outages, 4 cycles missed, the longest outage 0.35 s"
        );
        assert_eq!(LinkCounts::default().to_string(), "0 transactions");
    }
}
