//! The team radio as the tracker uses it: teammates' frames received (checked by
//! [`super::Teammates`]), what they tell about the radio (teammates never heard, robots
//! that are not teammates, frames that fail the key's check, clocks that run ahead),
//! each reported once, and this robot's own frame sealed for broadcast.

use super::events::TrackerEvent;
use super::team_ids::TeamIds;
use super::teammates::FrameRejection;
use super::{Cycle, RobotTracker, TrackerError};
use crate::bearing::NoTarget;
use crate::estimation::BearingRay;
use crate::geometry::Pose;
use crate::planning::Role;
use crate::radio::{FrameFlags, RADIO_PAYLOAD_LEN, RadioFrame, wrap_time_ms};
use crate::robot::RadioPacket;
use crate::time::{Span, Time};

/// How long a tracker waits for its first frame from each teammate before it says
/// that some never came.
pub const SILENT_TEAMMATES_AFTER: Span = Span::from_millis(3000);

/// Which radio ids the frames came from, for the reports.
#[derive(Debug, Default)]
pub(super) struct RadioWatch {
    /// Teammates whose frames were accepted.
    heard: TeamIds,
    /// Radio ids that are not teammates, whose frames came.
    strangers: TeamIds,
    /// Frames carrying this robot's own id came.
    own_id_heard: bool,
    /// Radio ids whose frames failed the team key's check.
    unauthenticated_from: TeamIds,
    /// Teammates whose clock lead has been reported.
    clock_ahead_reported: TeamIds,
    silence_reported: bool,
}

impl RadioWatch {
    /// The event for a rejected frame that came through radio `from`, noting who sent
    /// it where that matters to the reports.
    fn rejected(&mut self, rejection: FrameRejection, from: u8, own_id: u8) -> TrackerEvent {
        match rejection {
            FrameRejection::UnknownSender { sender } if sender == own_id => {
                self.own_id_heard = true;
                TrackerEvent::FrameRejected(FrameRejection::OwnId { sender })
            }
            rejection => {
                if let FrameRejection::UnknownSender { sender } = rejection {
                    self.strangers.insert(sender);
                }
                if rejection.is_unauthenticated() {
                    self.unauthenticated_from.insert(from);
                }
                TrackerEvent::FrameRejected(rejection)
            }
        }
    }

    /// Once per teammate: its clock runs `lead` ahead of ours, more than the pairing
    /// `tolerance`.
    fn check_clock_lead(
        &mut self,
        sender: u8,
        lead: Option<Span>,
        tolerance: Span,
        events: &mut Vec<TrackerEvent>,
    ) {
        if let Some(ahead) = lead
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

    /// Once, [`SILENT_TEAMMATES_AFTER`] after the run `started`: the teammates never
    /// heard from.
    fn report_silence(
        &mut self,
        now: Time,
        started: Time,
        teammates: &[(u8, Role)],
        events: &mut Vec<TrackerEvent>,
    ) {
        if self.silence_reported || now - started < SILENT_TEAMMATES_AFTER {
            return;
        }
        self.silence_reported = true;
        let mut missing = TeamIds::default();
        for &(id, _) in teammates {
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
                after: now - started,
            });
        }
    }
}

impl RobotTracker {
    /// Takes the packets received since the previous cycle; `own_ray` is this robot's
    /// bearing now, to check a teammate's first frame against.
    pub(super) fn receive_frames(
        &mut self,
        now: Time,
        own_ray: Option<BearingRay>,
        packets: &[RadioPacket],
        events: &mut Vec<TrackerEvent>,
    ) {
        let witness = self.witness(now, own_ray);
        for packet in packets {
            let event = match self.teammates.receive(packet, now, &witness) {
                Ok(report) => {
                    self.radio_watch.heard.insert(report.id);
                    self.radio_watch.check_clock_lead(
                        report.id,
                        self.teammates.clock_lead(report.id),
                        self.timing.pairing_tolerance,
                        events,
                    );
                    TrackerEvent::FrameAccepted {
                        sender: report.id,
                        sequence: report.frame.sequence,
                        stamp: report.time,
                    }
                }
                Err(rejection) => {
                    self.radio_watch
                        .rejected(rejection, packet.from, self.identity.id)
                }
            };
            events.push(event);
        }
    }

    /// At the first cycle, that frames are unauthenticated if the team has no key;
    /// once, [`SILENT_TEAMMATES_AFTER`] into the run, the teammates never heard from.
    pub(super) fn report_silent_teammates(
        &mut self,
        now: Time,
        cycle: Cycle,
        events: &mut Vec<TrackerEvent>,
    ) {
        if cycle.is_first && !self.teammates.auth().is_keyed() {
            events.push(TrackerEvent::FramesUnauthenticated);
        }
        self.radio_watch
            .report_silence(now, cycle.started, &self.identity.teammates, events);
    }

    /// This robot's frame of this cycle, sealed with the team's key if it has one.
    pub(super) fn outgoing_frame(
        &mut self,
        now: Time,
        pose: Pose,
        bearing: &Result<f64, NoTarget>,
    ) -> Result<[u8; RADIO_PAYLOAD_LEN], TrackerError> {
        let mut flags = FrameFlags::default();
        if self.sightings.lost_since.is_some() {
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
    use super::super::{RadioCounters, StepOutput};
    use super::*;
    use crate::tracker::test_support::*;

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
}
