//! The entries of formats 1 to 5, as they were written, to read earlier records:
//! their events mirrored the tracker's with the reasons as text, and a scan with no
//! bearing said why as text. Each converts to today's entry; the events keep their
//! text ([`crate::Happening::Earlier`]), the missing bearings lose theirs.

use serde::{Deserialize, Serialize};
use tracker_core::time::{Span, Time};

use crate::{Estimate, Fix, Forged, Header, LinkCounts, Plan, Rejection, Truth, Xy, Xyh};

/// An event as formats 1 to 5 recorded it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Happening {
    Planned {
        index: i64,
    },
    Held {
        index: i64,
    },
    TargetLost {
        reason: String,
    },
    TargetReacquired {
        after: Span,
    },
    NoFix {
        fix_time: Time,
        reason: String,
    },
    FrameAccepted {
        sender: u8,
        sequence: u8,
        stamp: Time,
    },
    FrameRejected {
        why: Rejection,
        reason: String,
    },
    /// No frame came from `missing` in the run's first `after`; `strangers` sent
    /// frames but are not teammates.
    TeammatesSilent {
        missing: Vec<u8>,
        strangers: Vec<u8>,
        after: Span,
        reason: String,
    },
    /// A cycle failed on the serial link: the wheels were commanded to stop and the
    /// link is being brought back.
    LinkDown {
        reason: String,
    },
    /// The link answers again after `after`; `missed_cycles` control slots went by.
    LinkBack {
        after: Span,
        missed_cycles: u64,
    },
    /// What the serial link went through over the whole run (the run's last entry).
    LinkReport(LinkCounts),
    /// The robot searches for the target it does not see (`reason` says on what).
    Searching {
        reason: String,
    },
    /// A fix lay beyond the camera's range from a robot that made it and was refused.
    FixRefused {
        fix_time: Time,
        reason: String,
    },
    /// The filter refused robot `from`'s bearing taken at `bearing_time`.
    BearingRefused {
        from: u8,
        bearing_time: Time,
        reason: String,
    },
    /// The team has no radio key: the frames are unauthenticated (format 4 on).
    FramesUnauthenticated,
    /// Teammate `sender`'s clock runs at least `ahead` of this robot's (format 4 on).
    TeammateClockAhead {
        sender: u8,
        ahead: Span,
        reason: String,
    },
}

/// What the camera gave a cycle, as formats 1 to 5 recorded it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Bearing {
    /// Relative bearing alpha and the noise the tracker assumes for it.
    Seen {
        alpha_rad: f64,
        sigma_rad: f64,
    },
    NotSeen {
        reason: String,
    },
}

/// One robot's control cycle, as formats 1 to 5 recorded it.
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

/// An event entry of formats 1 to 5.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    pub robot: u8,
    pub time: Time,
    pub what: Happening,
}

/// An entry of formats 1 to 5 (the same variants in the same order as today's, so the
/// same bytes decode).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Entry {
    Header(Header),
    Truth(Truth),
    Cycle(Cycle),
    Fix(Fix),
    Plan(Plan),
    Event(Event),
    Forged(Forged),
}

impl From<Entry> for crate::Entry {
    fn from(entry: Entry) -> Self {
        match entry {
            Entry::Header(header) => crate::Entry::Header(header),
            Entry::Truth(truth) => crate::Entry::Truth(truth),
            Entry::Cycle(cycle) => crate::Entry::Cycle(crate::Cycle {
                robot: cycle.robot,
                time: cycle.time,
                encoders: cycle.encoders,
                odometry: cycle.odometry,
                bearing: match cycle.bearing {
                    Bearing::Seen {
                        alpha_rad,
                        sigma_rad,
                    } => crate::Bearing::Seen {
                        alpha_rad,
                        sigma_rad,
                    },
                    Bearing::NotSeen { .. } => crate::Bearing::NotSeen { reason: None },
                },
                estimate: cycle.estimate,
                reference: cycle.reference,
                wheels: cycle.wheels,
            }),
            Entry::Fix(fix) => crate::Entry::Fix(fix),
            Entry::Plan(plan) => crate::Entry::Plan(plan),
            Entry::Event(event) => crate::Entry::Event(crate::Event {
                robot: event.robot,
                time: event.time,
                what: crate::Happening::Earlier(event.what),
            }),
            Entry::Forged(forged) => crate::Entry::Forged(forged),
        }
    }
}

impl Happening {
    pub fn kind(&self) -> crate::EventKind {
        use crate::EventKind as Kind;
        match self {
            Happening::Planned { .. } => Kind::Planned,
            Happening::Held { .. } => Kind::Held,
            Happening::TargetLost { .. } => Kind::TargetLost,
            Happening::TargetReacquired { .. } => Kind::TargetReacquired,
            Happening::NoFix { .. } => Kind::NoFix,
            Happening::FrameAccepted { .. } => Kind::FrameAccepted,
            Happening::FrameRejected { why, .. } => Kind::FrameRejected(*why),
            Happening::TeammatesSilent { .. } => Kind::TeammatesSilent,
            Happening::LinkDown { .. } => Kind::LinkDown,
            Happening::LinkBack { .. } => Kind::LinkBack,
            Happening::LinkReport(_) => Kind::LinkReport,
            Happening::Searching { .. } => Kind::Searching,
            Happening::FixRefused { .. } => Kind::FixRefused,
            Happening::BearingRefused { .. } => Kind::BearingRefused,
            Happening::FramesUnauthenticated => Kind::FramesUnauthenticated,
            Happening::TeammateClockAhead { .. } => Kind::TeammateClockAhead,
        }
    }

    /// The event in words, as it was recorded.
    pub fn text(&self) -> Option<String> {
        let what = self;
        Some(match what {
            Happening::Planned { index } => format!("event {index} planned"),
            Happening::Held { index } => format!("event {index} held: no usable estimate"),
            Happening::TargetLost { reason } => format!("target lost: {reason}"),
            Happening::TargetReacquired { after } => format!("target reacquired after {after}"),
            Happening::NoFix { fix_time, reason } => format!("no fix at {fix_time}: {reason}"),
            Happening::FixRefused { fix_time, reason } => {
                format!("fix at {fix_time} refused: {reason}")
            }
            Happening::FrameRejected { reason, .. } => format!("frame rejected: {reason}"),
            Happening::TeammatesSilent { reason, .. }
            | Happening::TeammateClockAhead { reason, .. }
            | Happening::BearingRefused { reason, .. }
            | Happening::Searching { reason } => reason.clone(),
            Happening::LinkDown { reason } => format!("link down, wheels stopped: {reason}"),
            Happening::LinkBack {
                after,
                missed_cycles,
            } => format!("link back after {after} ({missed_cycles} cycles missed)"),
            Happening::LinkReport(_) => return None,
            Happening::FramesUnauthenticated => {
                "radio frames unauthenticated: the team has no key".to_string()
            }
            // One per cycle: the cycle's own columns say enough.
            Happening::FrameAccepted { .. } => return None,
        })
    }
}
