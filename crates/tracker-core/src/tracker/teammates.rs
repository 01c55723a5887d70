//! What the robot knows of its teammates: their newest radio frames, checked.
//!
//! A frame is used only if it decodes (check sum, version, flags, bearing range), comes
//! from a known teammate through that teammate's radio, is newer than the last one, was
//! not seen before within the replay window, is not stamped in the future, and puts the
//! teammate where it could have driven since its last frame. Every rejection is counted
//! and returned, so nothing is dropped without a word.

use std::collections::{BTreeMap, VecDeque};

use crate::planning::Role;
use crate::radio::{DecodeError, RadioFrame, unwrap_time_ms};
use crate::robot::RadioPacket;
use crate::time::{Span, Time};

/// A teammate's newest message, with its time stamp unwrapped onto our clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TeammateReport {
    pub id: u8,
    pub role: Role,
    pub time: Time,
    /// When this robot received it, on its own clock.
    pub received: Time,
    pub frame: RadioFrame,
    /// Not yet paired into a fix.
    pub fresh: bool,
}

/// Why a received frame was not used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameRejection {
    #[error("undecodable frame from radio {from}: {error}")]
    Undecodable { from: u8, error: DecodeError },
    #[error("frame from robot {sender}, which is not a teammate")]
    UnknownSender { sender: u8 },
    #[error(
        "frame from robot {sender}, this robot's own id: another robot is configured with id {sender} too (check --robot-id and the radio turrets' id switches)"
    )]
    OwnId { sender: u8 },
    #[error("frame from robot {sender} claims to come from radio {from}")]
    SenderMismatch { sender: u8, from: u8 },
    #[error("frame from robot {sender} is {age} old, older than tracker.max_frame_age_s")]
    TooOld { sender: u8, age: Span },
    #[error("frame from robot {sender} at {time} is not newer than the last one")]
    Stale { sender: u8, time: Time },
    #[error("frame from robot {sender} repeats sequence number {sequence} seen {ago} ago")]
    Replay { sender: u8, sequence: u8, ago: Span },
    #[error("frame from robot {sender} is stamped {ahead} ahead of this robot's clock")]
    FromTheFuture { sender: u8, ahead: Span },
    #[error("frame from robot {sender} moves it {jump_m:.3} m in {dt}, faster than {max_mps} m/s")]
    Implausible {
        sender: u8,
        jump_m: f64,
        dt: Span,
        max_mps: f64,
    },
}

/// Counters of what the radio brought.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RadioCounters {
    pub accepted: u64,
    pub rejected: u64,
    /// Rejected frames that decoded (so a teammate or a replay sent them).
    pub rejected_replays: u64,
    pub rejected_undecodable: u64,
    pub teammates_readmitted: u64,
}

/// The checks' parameters, from the tracker configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadioPolicy {
    /// How far ahead of our clock a frame's stamp may be.
    pub max_skew: Span,
    /// How far behind our clock it may be.
    pub max_age: Span,
    /// A sequence number seen from the same sender within this long is a replay. The
    /// 8-bit sequence wraps every 256 frames, so this must stay below 256 periods.
    pub replay_window: Span,
    /// After this long without a frame a teammate is treated as restarted: its old time
    /// stamps and sequence numbers no longer lock its new frames out.
    pub restart_silence: Span,
    /// Fastest a teammate can drive (a Khepera II: about 1 m/s).
    pub max_teammate_speed_mps: f64,
}

#[derive(Debug, Clone, Default)]
struct SenderState {
    latest: Option<TeammateReport>,
    /// Accepted frames not yet paired into a fix: with latency jitter several can
    /// arrive in one cycle, and out of order.
    unpaired: Vec<TeammateReport>,
    /// (sequence, received at) of recent frames.
    recent: VecDeque<(u8, Time)>,
}

#[derive(Debug, Clone)]
pub struct Teammates {
    roles: BTreeMap<u8, Role>,
    policy: RadioPolicy,
    senders: BTreeMap<u8, SenderState>,
    pub counters: RadioCounters,
}

/// Slack on the plausible-jump check for pose quantisation and odometry noise.
const JUMP_SLACK_M: f64 = 0.01;

impl Teammates {
    pub fn new(teammates: &[(u8, Role)], policy: RadioPolicy) -> Self {
        Self {
            roles: teammates.iter().copied().collect(),
            policy,
            senders: BTreeMap::new(),
            counters: RadioCounters::default(),
        }
    }

    /// Takes one packet; `now` unwraps its 16-bit time stamp. Returns the report an
    /// accepted frame made.
    pub fn receive(
        &mut self,
        packet: &RadioPacket,
        now: Time,
    ) -> Result<TeammateReport, FrameRejection> {
        let result = self.admit(packet, now);
        match &result {
            Ok(_) => self.counters.accepted += 1,
            Err(rejection) => {
                self.counters.rejected += 1;
                match rejection {
                    FrameRejection::Undecodable { .. } => self.counters.rejected_undecodable += 1,
                    FrameRejection::Replay { .. } | FrameRejection::Stale { .. } => {
                        self.counters.rejected_replays += 1
                    }
                    _ => {}
                }
            }
        }
        result
    }

    fn admit(&mut self, packet: &RadioPacket, now: Time) -> Result<TeammateReport, FrameRejection> {
        let frame =
            RadioFrame::decode(&packet.payload).map_err(|error| FrameRejection::Undecodable {
                from: packet.from,
                error,
            })?;
        let sender = frame.sender;
        let role = *self
            .roles
            .get(&sender)
            .ok_or(FrameRejection::UnknownSender { sender })?;
        if sender != packet.from {
            return Err(FrameRejection::SenderMismatch {
                sender,
                from: packet.from,
            });
        }
        let time = unwrap_time_ms(frame.time_ms, now);
        // One corrupted stamp from the future would otherwise make every genuine frame
        // look stale until our clock caught up.
        if time - now > self.policy.max_skew {
            return Err(FrameRejection::FromTheFuture {
                sender,
                ahead: time - now,
            });
        }
        if self.too_old(time, now) {
            return Err(FrameRejection::TooOld {
                sender,
                age: now - time,
            });
        }
        let policy = self.policy;
        let state = self.senders.entry(sender).or_default();
        let silent_for = state.latest.map(|l| now - l.received);
        if silent_for.is_some_and(|s| s > policy.restart_silence) {
            // A teammate that went quiet and came back may have restarted.
            *state = SenderState::default();
            self.counters.teammates_readmitted += 1;
        }
        // Kept in the order received, so the old ones are at the front.
        while state
            .recent
            .front()
            .is_some_and(|&(_, at)| now - at > policy.replay_window)
        {
            state.recent.pop_front();
        }
        if let Some(&(sequence, at)) = state.recent.iter().find(|(s, _)| *s == frame.sequence) {
            return Err(FrameRejection::Replay {
                sender,
                sequence,
                ago: now - at,
            });
        }
        let report = TeammateReport {
            id: sender,
            role,
            time,
            received: now,
            frame,
            fresh: true,
        };
        let mut newest = true;
        if let Some(previous) = state.latest {
            let dt = time - previous.time;
            // Older than the newest: a frame overtaken on the way. Within the replay
            // window its sequence number proves it new, so it still pairs into a fix;
            // beyond it nothing proves it is not a replay.
            if dt <= Span::ZERO {
                if previous.time - time > policy.replay_window {
                    return Err(FrameRejection::Stale { sender, time });
                }
                newest = false;
            }
            let jump_m = (frame.pose.position - previous.frame.pose.position).norm();
            let reach_m = policy.max_teammate_speed_mps * dt.abs().as_secs_f64();
            if jump_m > reach_m + JUMP_SLACK_M {
                return Err(FrameRejection::Implausible {
                    sender,
                    jump_m,
                    dt: dt.abs(),
                    max_mps: policy.max_teammate_speed_mps,
                });
            }
        }
        state.recent.push_back((frame.sequence, now));
        state.unpaired.push(report);
        if newest {
            state.latest = Some(report);
        }
        Ok(report)
    }

    /// Newest reports, including ones already used.
    pub fn reports(&self) -> impl Iterator<Item = &TeammateReport> {
        self.senders.values().filter_map(|s| s.latest.as_ref())
    }

    /// Whether `packet` would be refused at `now` as older than the policy's
    /// `max_age` (a frame that does not decode is not: its rejection says why).
    pub fn is_stale(&self, packet: &RadioPacket, now: Time) -> bool {
        RadioFrame::decode(&packet.payload)
            .is_ok_and(|frame| self.too_old(unwrap_time_ms(frame.time_ms, now), now))
    }

    fn too_old(&self, time: Time, now: Time) -> bool {
        now - time > self.policy.max_age
    }

    /// Newest reports stamped within `timeout` of `now`.
    pub fn recent(&self, now: Time, timeout: Span) -> impl Iterator<Item = &TeammateReport> {
        self.reports()
            .filter(move |report| now - report.time <= timeout)
    }

    /// Reports not yet paired into a fix, oldest first per sender; marks them used.
    pub fn take_fresh(&mut self) -> Vec<TeammateReport> {
        let mut fresh = Vec::new();
        self.take_fresh_into(&mut fresh);
        fresh
    }

    /// [`Teammates::take_fresh`], appending to `fresh` (which keeps its capacity).
    pub fn take_fresh_into(&mut self, fresh: &mut Vec<TeammateReport>) {
        for state in self.senders.values_mut() {
            if let Some(latest) = state.latest.as_mut() {
                latest.fresh = false;
            }
            fresh.append(&mut state.unpaired);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose;
    use crate::radio::{FrameFlags, wrap_time_ms};

    const POLICY: RadioPolicy = RadioPolicy {
        max_skew: Span::from_millis(1000),
        max_age: Span::from_millis(1000),
        replay_window: Span::from_millis(2000),
        restart_silence: Span::from_millis(3000),
        max_teammate_speed_mps: 1.0,
    };

    fn at(seconds: f64) -> Time {
        Time::from_secs_f64(seconds).expect("a test time")
    }

    fn packet(sequence: u8, time_s: f64, x: f64) -> RadioPacket {
        let frame = RadioFrame {
            sender: 2,
            sequence,
            time_ms: wrap_time_ms(at(time_s)),
            pose: Pose::new(x, 0.0, 0.0),
            bearing: Some(0.1),
            flags: FrameFlags::default(),
        };
        RadioPacket {
            from: 2,
            payload: frame.encode().expect("valid frame"),
        }
    }

    fn mates() -> Teammates {
        Teammates::new(&[(2, Role::Right)], POLICY)
    }

    #[test]
    fn a_replayed_sequence_number_is_rejected_even_with_a_new_time_stamp() {
        let mut t = mates();
        t.receive(&packet(7, 10.0, 0.0), at(10.02)).expect("first");
        let replay = t.receive(&packet(7, 10.05, 0.0), at(10.07));
        assert!(matches!(
            replay,
            Err(FrameRejection::Replay { sequence: 7, .. })
        ));
        t.receive(&packet(8, 10.1, 0.0), at(10.12)).expect("next");
        assert_eq!(t.counters.rejected_replays, 1);
    }

    #[test]
    fn frames_overtaken_on_the_way_still_pair() {
        let mut t = mates();
        t.receive(&packet(2, 10.05, 0.0), at(10.1))
            .expect("newer first");
        t.receive(&packet(1, 10.0, 0.0), at(10.1))
            .expect("the overtaken one");
        let fresh = t.take_fresh();
        assert_eq!(fresh.len(), 2, "both wait to be paired");
        let newest = t.reports().next().expect("a report");
        assert!(newest.time == at(10.05), "the newest stays the latest");
        assert!(t.take_fresh().is_empty());
    }

    #[test]
    fn sequence_numbers_may_repeat_after_the_window() {
        // 256 frames later the 8-bit sequence comes round again: legitimate.
        let mut t = mates();
        t.receive(&packet(7, 10.0, 0.0), at(10.0)).expect("first");
        t.receive(&packet(7, 12.8, 0.0), at(12.8))
            .expect("after the wrap");
    }

    #[test]
    fn a_teleporting_teammate_is_implausible() {
        let mut t = mates();
        t.receive(&packet(1, 10.0, 0.0), at(10.0)).expect("first");
        let jump = t.receive(&packet(2, 10.05, 0.5), at(10.05));
        assert!(
            matches!(jump, Err(FrameRejection::Implausible { .. })),
            "{jump:?}"
        );
        t.receive(&packet(3, 10.1, 0.02), at(10.1))
            .expect("a plausible step");
    }

    #[test]
    fn a_frame_older_than_the_stated_age_is_dropped() {
        let mut t = mates();
        let old = t.receive(&packet(1, 8.9, 0.0), at(10.0));
        assert!(
            matches!(old, Err(FrameRejection::TooOld { sender: 2, age }) if age == Span::from_millis(1100)),
            "{old:?}"
        );
        t.receive(&packet(2, 9.0, 0.0), at(10.0))
            .expect("exactly the stated age is still in time");
        assert_eq!(t.counters.rejected, 1);
    }

    #[test]
    fn a_restarted_teammate_is_admitted_after_the_silence() {
        // Its clock restarted too, seconds behind ours: no age limit here.
        let mut t = Teammates::new(
            &[(2, Role::Right)],
            RadioPolicy {
                max_age: Span::from_millis(60_000),
                ..POLICY
            },
        );
        t.receive(&packet(200, 10.0, 0.0), at(10.0)).expect("first");
        // Restarted: sequence from 0, and (on its own restarted clock) a stamp older
        // than the replay window lets through.
        let early = t.receive(&packet(0, 7.0, 0.0), at(11.0));
        assert!(
            matches!(early, Err(FrameRejection::Stale { .. })),
            "{early:?}"
        );
        t.receive(&packet(1, 7.5, 0.0), at(14.0))
            .expect("after the stated silence it is heard again");
        assert_eq!(t.counters.teammates_readmitted, 1);
    }

    #[test]
    fn wrapped_time_stamps_are_unwrapped_near_our_clock() {
        let mut t = mates();
        // Our clock at 65.54 s, the stamp wrapped to 4 ms: it is 65.54 s, not 0.004 s.
        t.receive(&packet(1, 65.54, 0.0), at(65.545))
            .expect("unwrapped");
        let report = t.reports().next().expect("report");
        assert_eq!(report.time, at(65.54));
    }
}
