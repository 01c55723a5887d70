//! What a step reports worth a line in the log: [`TrackerEvent`] and how it reads.

use super::team_ids::TeamIds;
use super::teammates::FrameRejection;
use crate::bearing::NoTarget;
use crate::estimation::{BearingOutcome, NoFix};
use crate::planning::SearchBasis;
use crate::time::{Span, Time};

/// Something worth a line in the log.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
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
