//! What the robot knows of its teammates: their newest radio frames, checked.
//!
//! A frame is used only if it opens (with a team key: its MAC verifies at the time our
//! clock says; without one: check sum, version, flags, bearing range), comes from a
//! known teammate through that teammate's radio, is not older than the stated age nor
//! stamped too far ahead, was not seen before (the same sequence number and time
//! stamp) within the replay window, and puts the teammate where it could have driven
//! since its reference frame. Every rejection is counted and returned, so nothing is
//! dropped without a word.
//!
//! The guards are written so that a forged frame cannot lock the genuine teammate
//! out: a frame stamped ahead of our clock (by more than the pairing tolerance) is used
//! but never becomes the reference later frames are checked against; a replay needs
//! the sequence number and the stamp both; and the first frame after a silence, which
//! has no reference, must agree with what this robot itself sees ([`Witness`]).

use std::collections::{BTreeMap, VecDeque};

use nalgebra::Point2;

use crate::estimation::triangulation::BearingRay;
use crate::geometry::unit;
use crate::planning::Role;
use crate::radio::{DecodeError, FrameAuth, RadioFrame, unwrap_time_ms};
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
#[derive(Debug, Clone, PartialEq, thiserror::Error, serde::Serialize, serde::Deserialize)]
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
    #[error(
        "frame from robot {sender} repeats sequence number {sequence} and time stamp {time} seen {ago} ago"
    )]
    Replay {
        sender: u8,
        sequence: u8,
        time: Time,
        ago: Span,
    },
    #[error("frame from robot {sender} is stamped {ahead} ahead of this robot's clock")]
    FromTheFuture { sender: u8, ahead: Span },
    #[error("frame from robot {sender} moves it {jump_m:.3} m in {dt}, faster than {max_mps} m/s")]
    Implausible {
        sender: u8,
        jump_m: f64,
        dt: Span,
        max_mps: f64,
    },
    #[error(
        "first frame from robot {sender} (after a silence) disagrees with what this robot sees: {reason}"
    )]
    Unconfirmed { sender: u8, reason: Disagreement },
}

/// How a teammate's first frame disagrees with what the receiving robot sees.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error, serde::Serialize, serde::Deserialize)]
pub enum Disagreement {
    #[error(
        "its bearing crosses this robot's at {range_m:.3} m from it and {own_range_m:.3} m from this robot, not in front of both within the camera's {max_range_m:.3} m"
    )]
    Crossing {
        range_m: f64,
        own_range_m: f64,
        max_range_m: f64,
    },
    #[error(
        "its bearing passes {off_m:.3} m from the estimated target ({along_m:.3} m along it), more than the {allowed_m:.3} m the estimate's uncertainty allows"
    )]
    OffEstimate {
        off_m: f64,
        along_m: f64,
        allowed_m: f64,
    },
}

impl FrameRejection {
    /// The frame failed the team key's check (or lacks one, or needs one).
    pub fn is_unauthenticated(&self) -> bool {
        matches!(
            self,
            FrameRejection::Undecodable {
                error: DecodeError::BadMac | DecodeError::Unsealed | DecodeError::NeedsKey,
                ..
            }
        )
    }
}

/// Counters of what the radio brought.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RadioCounters {
    pub accepted: u64,
    pub rejected: u64,
    /// Rejected frames that decoded (so a teammate or a replay sent them).
    pub rejected_replays: u64,
    pub rejected_undecodable: u64,
    /// Rejected because the team key's MAC did not verify, or the frame had none.
    pub rejected_unauthenticated: u64,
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
    /// A frame stamped further ahead of our clock than this (the pairing tolerance)
    /// is used, but does not become the reference for the sender's later frames.
    pub trusted_ahead: Span,
}

/// What this robot itself sees, against which a teammate's first frame (with no
/// earlier one to check it against) is checked: its own bearing this cycle and its
/// estimate of the target.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Witness {
    /// This robot's ray to the target this cycle, if it sees it.
    pub own_ray: Option<BearingRay>,
    /// The target estimate and its position's 1-sigma (m), if recent and confident.
    pub estimate: Option<(Point2<f64>, f64)>,
    /// The camera's range: a teammate sees the target no farther than this.
    pub max_range_m: f64,
    /// From a robot's centre to its camera, along its heading.
    pub mount_offset_m: f64,
    /// The bearings' 1-sigma (rad).
    pub bearing_sigma_rad: f64,
}

/// Room on the witness checks for what the robots' poses do not say exactly.
const WITNESS_SLACK_M: f64 = 0.05;
/// Rays closer to parallel than this cross too far away to say anything.
const WITNESS_MIN_CROSSING_RAD: f64 = 0.05;

impl Witness {
    /// Whether a teammate's frame could be true by what this robot sees; `Err` says
    /// why not. A frame with no bearing, or a robot that sees nothing, has nothing to
    /// contradict.
    pub fn confirms(&self, frame: &RadioFrame) -> Result<(), Disagreement> {
        let Some(alpha) = frame.bearing else {
            return Ok(());
        };
        let pose = frame.pose;
        let origin = pose.position + self.mount_offset_m * pose.forward();
        let direction = unit(pose.heading + alpha);
        let reach = self.max_range_m + WITNESS_SLACK_M;
        if let Some(own) = self.own_ray {
            let own_direction = unit(own.bearing_rad);
            let cross = own_direction.perp(&direction);
            if cross.abs() > WITNESS_MIN_CROSSING_RAD.sin() {
                // origin + s d = own.origin + r e: the ranges along each ray.
                let between = origin - own.origin;
                let own_range = between.perp(&direction) / cross;
                let range = between.perp(&own_direction) / cross;
                let slack = WITNESS_SLACK_M;
                if !(-slack..=reach).contains(&range) || !(-slack..=reach).contains(&own_range) {
                    return Err(Disagreement::Crossing {
                        range_m: range,
                        own_range_m: own_range,
                        max_range_m: self.max_range_m,
                    });
                }
            }
        }
        if let Some((target, sigma_m)) = self.estimate {
            let to_target = target - origin;
            let along = to_target.dot(&direction);
            let off = to_target.perp(&direction).abs();
            let allowed =
                3.0 * sigma_m + 3.0 * self.bearing_sigma_rad * along.abs() + WITNESS_SLACK_M;
            if off > allowed || along > reach + 3.0 * sigma_m || along < -allowed {
                return Err(Disagreement::OffEstimate {
                    off_m: off,
                    along_m: along,
                    allowed_m: allowed,
                });
            }
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Default)]
struct SenderState {
    latest: Option<TeammateReport>,
    /// Accepted frames not yet paired into a fix: with latency jitter several can
    /// arrive in one cycle, and out of order.
    unpaired: Vec<TeammateReport>,
    /// (sequence, time stamp, received at) of recent frames.
    recent: VecDeque<(u8, Time, Time)>,
}

#[derive(Debug, Clone)]
pub struct Teammates {
    roles: BTreeMap<u8, Role>,
    policy: RadioPolicy,
    auth: FrameAuth,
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
            auth: FrameAuth::default(),
            senders: BTreeMap::new(),
            counters: RadioCounters::default(),
        }
    }

    /// Frames are opened with `auth` from now on (a team key, or none).
    pub fn set_auth(&mut self, auth: FrameAuth) {
        self.auth = auth;
    }

    pub fn auth(&self) -> &FrameAuth {
        &self.auth
    }

    /// Takes one packet; `now` unwraps its 16-bit time stamp, and `witness` checks a
    /// first frame. Returns the report an accepted frame made.
    pub fn receive(
        &mut self,
        packet: &RadioPacket,
        now: Time,
        witness: &Witness,
    ) -> Result<TeammateReport, FrameRejection> {
        let result = self.admit(packet, now, witness);
        match &result {
            Ok(_) => self.counters.accepted += 1,
            Err(rejection) => {
                self.counters.rejected += 1;
                if rejection.is_unauthenticated() {
                    self.counters.rejected_unauthenticated += 1;
                }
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

    fn admit(
        &mut self,
        packet: &RadioPacket,
        now: Time,
        witness: &Witness,
    ) -> Result<TeammateReport, FrameRejection> {
        let frame =
            self.auth
                .open(&packet.payload, now)
                .map_err(|error| FrameRejection::Undecodable {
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
            .is_some_and(|&(_, _, at)| now - at > policy.replay_window)
        {
            state.recent.pop_front();
        }
        // The sequence number and the stamp together: a forger that takes the
        // sender's next numbers does not get the genuine frames refused.
        if let Some(&(sequence, _, at)) = state
            .recent
            .iter()
            .find(|&&(s, t, _)| s == frame.sequence && t == time)
        {
            return Err(FrameRejection::Replay {
                sender,
                sequence,
                time,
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
        // Stamped ahead of our clock: used, but not trusted as the reference (else one
        // frame stamped a second ahead would make every genuine one look stale).
        let mut newest = time - now <= policy.trusted_ahead;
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
            // The time that can have passed: the stamps' difference, but no more than
            // our own clock has run since the reference's stamp (a frame stamped ahead
            // must not buy itself a longer reach).
            let elapsed = if dt > Span::ZERO {
                dt.min((now - previous.time).max(Span::ZERO) + policy.trusted_ahead)
            } else {
                dt.abs()
            };
            let reach_m = policy.max_teammate_speed_mps * elapsed.as_secs_f64();
            if jump_m > reach_m + JUMP_SLACK_M {
                return Err(FrameRejection::Implausible {
                    sender,
                    jump_m,
                    dt: elapsed,
                    max_mps: policy.max_teammate_speed_mps,
                });
            }
        } else {
            // Nothing of this sender's to check against: what this robot sees.
            witness
                .confirms(&frame)
                .map_err(|reason| FrameRejection::Unconfirmed { sender, reason })?;
        }
        state.recent.push_back((frame.sequence, time, now));
        state.unpaired.push(report);
        if newest {
            state.latest = Some(report);
        }
        Ok(report)
    }

    /// How far ahead of this robot's clock `sender`'s recent frames were stamped at
    /// most (received minus stamp, negated): a lower bound on how far its clock runs
    /// ahead, whatever the latency. Bearings pair by stamp, so a lead beyond the
    /// pairing tolerance pairs bearings that were not taken together.
    pub fn clock_lead(&self, sender: u8) -> Option<Span> {
        let state = self.senders.get(&sender)?;
        state
            .recent
            .iter()
            .map(|&(_, time, received)| time - received)
            .max()
    }

    /// Newest reports, including ones already used.
    pub fn reports(&self) -> impl Iterator<Item = &TeammateReport> {
        self.senders.values().filter_map(|s| s.latest.as_ref())
    }

    /// Whether `packet` would be refused at `now` as older than the policy's
    /// `max_age` (a frame that does not decode is not: its rejection says why).
    pub fn is_stale(&self, packet: &RadioPacket, now: Time) -> bool {
        self.auth
            .open(&packet.payload, now)
            .is_ok_and(|frame| self.too_old(unwrap_time_ms(frame.time_ms, now), now))
    }

    /// Whether `packet` would be refused at `now` by the checks that need no state:
    /// it does not open (no decode, or fails the team key's check), or is older than
    /// the policy's `max_age`.
    pub fn is_refused_early(&self, packet: &RadioPacket, now: Time) -> bool {
        self.auth.open(&packet.payload, now).map_or(true, |frame| {
            self.too_old(unwrap_time_ms(frame.time_ms, now), now)
        })
    }

    fn too_old(&self, time: Time, now: Time) -> bool {
        now - time > self.policy.max_age
    }

    /// Newest reports stamped within `timeout` of `now`.
    pub fn recent(&self, now: Time, timeout: Span) -> impl Iterator<Item = &TeammateReport> {
        self.reports()
            .filter(move |report| now - report.time <= timeout)
    }

    /// Reports not yet paired into a fix, as of `now`; marks them used. A report
    /// stamped ahead of `now` by more than the pairing tolerance waits until `now`
    /// reaches it: fused now, a bearing from the future would carry the filter ahead
    /// of every genuine bearing after it.
    pub fn take_fresh(&mut self, now: Time) -> Vec<TeammateReport> {
        let mut fresh = Vec::new();
        self.take_fresh_into(&mut fresh, now);
        fresh
    }

    /// [`Teammates::take_fresh`], appending to `fresh` (which keeps its capacity), in
    /// no particular order.
    pub fn take_fresh_into(&mut self, fresh: &mut Vec<TeammateReport>, now: Time) {
        let trusted_ahead = self.policy.trusted_ahead;
        for state in self.senders.values_mut() {
            if let Some(latest) = state.latest.as_mut() {
                latest.fresh = false;
            }
            let mut k = 0;
            while k < state.unpaired.len() {
                if state.unpaired[k].time - now > trusted_ahead {
                    k += 1;
                } else {
                    fresh.push(state.unpaired.swap_remove(k));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose;
    use crate::radio::{FrameFlags, wrap_time_ms};
    use nalgebra::Vector2;

    const POLICY: RadioPolicy = RadioPolicy {
        max_skew: Span::from_millis(1000),
        max_age: Span::from_millis(1000),
        replay_window: Span::from_millis(2000),
        restart_silence: Span::from_millis(3000),
        max_teammate_speed_mps: 1.0,
        trusted_ahead: Span::from_millis(20),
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

    fn none() -> Witness {
        Witness::default()
    }

    #[test]
    fn a_sealed_backlog_is_seen_as_stale_too() {
        let auth = FrameAuth::Keyed {
            key: crate::radio::TeamKey::from_bytes([9; 16]),
            team: "pair".into(),
        };
        let mut t = mates();
        t.set_auth(auth.clone());
        let frame = RadioFrame::decode(&packet(1, 8.0, 0.0).payload).expect("a frame");
        let sealed = RadioPacket {
            from: 2,
            payload: auth.seal(&frame, at(8.0)).expect("seals"),
        };
        assert!(
            t.is_stale(&sealed, at(9.5)),
            "1.5 s old, the policy allows 1 s"
        );
        assert!(!t.is_stale(&sealed, at(8.5)));
        t.receive(&sealed, at(8.5), &none())
            .expect("a sealed frame opens");
        // Unsealed frames are refused once the team has a key, and counted.
        let plain = t.receive(&packet(2, 8.6, 0.0), at(8.6), &none());
        assert!(
            matches!(plain, Err(ref r) if r.is_unauthenticated()),
            "{plain:?}"
        );
        assert_eq!(t.counters.rejected_unauthenticated, 1);
    }

    #[test]
    fn a_replay_repeats_the_sequence_number_and_the_stamp() {
        let mut t = mates();
        t.receive(&packet(7, 10.0, 0.0), at(10.02), &none())
            .expect("first");
        let replay = t.receive(&packet(7, 10.0, 0.0), at(10.07), &none());
        assert!(
            matches!(replay, Err(FrameRejection::Replay { sequence: 7, time, .. }) if time == at(10.0)),
            "{replay:?}"
        );
        t.receive(&packet(8, 10.1, 0.0), at(10.12), &none())
            .expect("next");
        assert_eq!(t.counters.rejected_replays, 1);
    }

    #[test]
    fn a_forger_taking_the_next_sequence_numbers_does_not_lock_the_teammate_out() {
        let mut t = mates();
        t.receive(&packet(7, 10.0, 0.0), at(10.02), &none())
            .expect("genuine");
        // The forger sends number 8 first, stamped a little off the genuine 8's time.
        t.receive(&packet(8, 10.083, 0.01), at(10.09), &none())
            .expect("an unkeyed forgery that is plausible gets in");
        t.receive(&packet(8, 10.1, 0.0), at(10.12), &none())
            .expect("the genuine 8 is not a replay of it");
        assert_eq!(t.counters.rejected_replays, 0);
    }

    #[test]
    fn a_frame_stamped_ahead_does_not_become_the_reference() {
        let mut t = mates();
        t.receive(&packet(1, 10.0, 0.0), at(10.02), &none())
            .expect("genuine");
        // Stamped 0.9 s ahead, 5 cm off: within the skew and within reach, so used...
        t.receive(&packet(200, 10.92, 0.05), at(10.05), &none())
            .expect("within the skew, and plausible");
        assert_eq!(t.reports().next().map(|r| r.time), Some(at(10.0)));
        // ... not before our clock reaches its stamp ...
        let fresh = t.take_fresh(at(10.05));
        assert_eq!(fresh.len(), 1, "only the genuine one: {fresh:?}");
        assert_eq!(
            t.take_fresh(at(10.92)).len(),
            1,
            "the ahead one, in its time"
        );
        // ... and the genuine frames after it are still checked against the genuine
        // one, and are neither stale nor implausible.
        for k in 1..=5 {
            let time = 10.0 + 0.1 * f64::from(k);
            t.receive(&packet(1 + k as u8, time, 0.0), at(time + 0.02), &none())
                .unwrap_or_else(|e| panic!("genuine frame {k}: {e}"));
        }
        assert_eq!(t.reports().next().map(|r| r.time), Some(at(10.5)));
        // Within the pairing tolerance ahead (clocks a few ms apart) is trusted.
        t.receive(&packet(9, 10.61, 0.0), at(10.6), &none())
            .expect("10 ms ahead");
        assert_eq!(t.reports().next().map(|r| r.time), Some(at(10.61)));
    }

    #[test]
    fn a_frame_stamped_ahead_gets_no_more_reach_than_our_clock_has_run() {
        let mut t = mates();
        t.receive(&packet(1, 10.0, 0.0), at(10.02), &none())
            .expect("genuine");
        // 0.5 s ahead and 0.4 m away: by its stamp 0.5 s passed (0.5 m of reach), by
        // our clock 0.07 s (and the 20 ms of trusted clock offset).
        let far = t.receive(&packet(2, 10.5, 0.4), at(10.07), &none());
        assert!(
            matches!(far, Err(FrameRejection::Implausible { dt, .. }) if dt == Span::from_millis(90)),
            "{far:?}"
        );
        // As far, but as late as its stamp says: plausible.
        t.receive(&packet(3, 10.5, 0.4), at(10.52), &none())
            .expect("0.5 s later, 0.4 m is within reach");
    }

    #[test]
    fn a_first_frame_must_agree_with_what_this_robot_sees() {
        // The teammate at (0, 0) facing +x with bearing 0.1 (`packet`): its ray
        // leaves the origin heading 0.1 rad.
        let sees = |own_origin: Point2<f64>, own_bearing: f64| Witness {
            own_ray: Some(BearingRay {
                origin: own_origin,
                bearing_rad: own_bearing,
                sigma_rad: 0.005,
            }),
            max_range_m: 0.5,
            bearing_sigma_rad: 0.005,
            ..Witness::default()
        };
        // Where the teammate's ray is 0.3 m along it.
        let on_ray = Point2::new(0.0, 0.0) + 0.3 * unit(0.1);
        let from = Point2::new(0.3, -0.2);
        let towards = (on_ray - from).y.atan2((on_ray - from).x);
        let mut t = mates();
        t.receive(&packet(1, 10.0, 0.0), at(10.0), &sees(from, towards))
            .expect("the rays cross 0.3 m in front of both");
        // After a silence the first frame is checked again: rays that cross behind
        // this robot are refused.
        let refused = t.receive(
            &packet(2, 14.0, 0.0),
            at(14.0),
            &sees(from, towards + std::f64::consts::PI),
        );
        assert!(
            matches!(refused, Err(FrameRejection::Unconfirmed { sender: 2, .. })),
            "{refused:?}"
        );
        // Against an estimate: 0.2 m off the ray is refused, on it accepted.
        let estimate = |at: Point2<f64>| Witness {
            estimate: Some((at, 0.01)),
            max_range_m: 0.5,
            bearing_sigma_rad: 0.005,
            ..Witness::default()
        };
        let off = on_ray + Vector2::new(0.0, 0.2);
        assert!(matches!(
            t.receive(&packet(3, 14.1, 0.0), at(14.1), &estimate(off)),
            Err(FrameRejection::Unconfirmed { .. })
        ));
        t.receive(&packet(4, 14.2, 0.0), at(14.2), &estimate(on_ray))
            .expect("on its ray");
        // With a reference, the witness is not asked.
        t.receive(&packet(5, 14.3, 0.0), at(14.3), &estimate(off))
            .expect("checked against the reference frame instead");
    }

    /// The teammate at the origin facing +y, bearing 0: its ray is the y axis.
    fn teammate_on_the_y_axis() -> RadioFrame {
        RadioFrame {
            sender: 2,
            sequence: 0,
            time_ms: 0,
            pose: Pose::new(0.0, 0.0, std::f64::consts::FRAC_PI_2),
            bearing: Some(0.0),
            flags: FrameFlags::default(),
        }
    }

    #[test]
    fn the_witness_measures_both_ranges_and_the_distance_to_the_estimate() {
        let teammate = teammate_on_the_y_axis();
        let seen_from = |from: Point2<f64>, towards: Point2<f64>| Witness {
            own_ray: Some(BearingRay {
                origin: from,
                bearing_rad: (towards - from).y.atan2((towards - from).x),
                sigma_rad: 0.005,
            }),
            max_range_m: 0.5,
            bearing_sigma_rad: 0.005,
            ..Witness::default()
        };
        let crossing = |c: f64| Point2::new(0.0, c);
        // Reach 0.5 + 0.05 m along both rays, and 0.05 m behind either.
        let near = Point2::new(0.1, 0.0);
        assert!(seen_from(near, crossing(0.5)).confirms(&teammate).is_ok());
        assert!(seen_from(near, crossing(0.57)).confirms(&teammate).is_err());
        // 0.5 m along the teammate's ray but 0.58 m along this robot's.
        let wide = Point2::new(0.3, 0.0);
        assert!(seen_from(wide, crossing(0.5)).confirms(&teammate).is_err());
        assert!(seen_from(wide, crossing(0.4)).confirms(&teammate).is_ok());
        // A crossing 2 cm in front of this robot (its lens all but on the ray) is fine.
        let close = Point2::new(0.02, 0.3);
        assert!(seen_from(close, crossing(0.3)).confirms(&teammate).is_ok());
        // Just behind the teammate is slack; further is not; behind this robot is not.
        assert!(seen_from(near, crossing(-0.03)).confirms(&teammate).is_ok());
        assert!(
            seen_from(near, crossing(-0.08))
                .confirms(&teammate)
                .is_err()
        );
        let mut away = seen_from(near, crossing(0.3));
        if let Some(ray) = away.own_ray.as_mut() {
            ray.bearing_rad += std::f64::consts::PI;
        }
        assert!(away.confirms(&teammate).is_err());
        // The lens sits 0.1 m ahead: the ray starts at (0, 0.1).
        let mounted = Witness {
            mount_offset_m: 0.1,
            ..seen_from(Point2::new(0.1, 0.5), crossing(0.62))
        };
        assert!(mounted.confirms(&teammate).is_ok(), "0.52 m from the lens");
        // Against an estimate of sigma 1 cm 0.3 m up the ray: allowed 3 sigma + 3
        // bearing sigmas x 0.3 m + 5 cm = 0.0845 m off the ray.
        let estimate = |at: Point2<f64>| Witness {
            estimate: Some((at, 0.01)),
            max_range_m: 0.5,
            bearing_sigma_rad: 0.005,
            ..Witness::default()
        };
        assert!(estimate(Point2::new(0.08, 0.3)).confirms(&teammate).is_ok());
        assert!(
            estimate(Point2::new(0.09, 0.3))
                .confirms(&teammate)
                .is_err()
        );
        // Beyond the reach (0.55 m and 3 sigma) along the ray.
        assert!(estimate(Point2::new(0.0, 0.57)).confirms(&teammate).is_ok());
        assert!(estimate(Point2::new(0.0, 0.6)).confirms(&teammate).is_err());
    }

    #[test]
    fn the_witness_refuses_crossings_beyond_the_camera_and_ignores_parallel_rays() {
        let teammate = teammate_on_the_y_axis();
        let witness = |origin: Point2<f64>, bearing: f64| Witness {
            own_ray: Some(BearingRay {
                origin,
                bearing_rad: bearing,
                sigma_rad: 0.005,
            }),
            max_range_m: 0.5,
            bearing_sigma_rad: 0.005,
            ..Witness::default()
        };
        let from = Point2::new(0.1, 0.0);
        // Rays from (0.1, 0) towards (0, y): crossing at y.
        let toward = |y: f64| (y).atan2(-0.1);
        assert!(witness(from, toward(0.5)).confirms(&teammate).is_ok());
        let far = witness(from, toward(0.6)).confirms(&teammate);
        assert!(far.is_err(), "0.6 m is beyond 0.5 + 0.05: {far:?}");
        // Parallel rays say nothing either way.
        assert!(
            witness(from, std::f64::consts::FRAC_PI_2)
                .confirms(&teammate)
                .is_ok()
        );
        // No bearing: nothing to contradict.
        let blind = RadioFrame {
            bearing: None,
            ..teammate
        };
        assert!(witness(from, toward(5.0)).confirms(&blind).is_ok());
    }

    #[test]
    fn frames_overtaken_on_the_way_still_pair() {
        let mut t = mates();
        t.receive(&packet(2, 10.05, 0.0), at(10.1), &Witness::default())
            .expect("newer first");
        t.receive(&packet(1, 10.0, 0.0), at(10.1), &Witness::default())
            .expect("the overtaken one");
        let fresh = t.take_fresh(at(10.1));
        assert_eq!(fresh.len(), 2, "both wait to be paired");
        let newest = t.reports().next().expect("a report");
        assert!(newest.time == at(10.05), "the newest stays the latest");
        assert!(t.take_fresh(at(10.1)).is_empty());
    }

    #[test]
    fn sequence_numbers_may_repeat_after_the_window() {
        // 256 frames later the 8-bit sequence comes round again: legitimate.
        let mut t = mates();
        t.receive(&packet(7, 10.0, 0.0), at(10.0), &Witness::default())
            .expect("first");
        t.receive(&packet(7, 12.8, 0.0), at(12.8), &Witness::default())
            .expect("after the wrap");
    }

    #[test]
    fn a_teleporting_teammate_is_implausible() {
        let mut t = mates();
        t.receive(&packet(1, 10.0, 0.0), at(10.0), &Witness::default())
            .expect("first");
        let jump = t.receive(&packet(2, 10.05, 0.5), at(10.05), &Witness::default());
        assert!(
            matches!(jump, Err(FrameRejection::Implausible { .. })),
            "{jump:?}"
        );
        t.receive(&packet(3, 10.1, 0.02), at(10.1), &Witness::default())
            .expect("a plausible step");
    }

    #[test]
    fn a_frame_older_than_the_stated_age_is_dropped() {
        let mut t = mates();
        let old = t.receive(&packet(1, 8.9, 0.0), at(10.0), &Witness::default());
        assert!(
            matches!(old, Err(FrameRejection::TooOld { sender: 2, age }) if age == Span::from_millis(1100)),
            "{old:?}"
        );
        t.receive(&packet(2, 9.0, 0.0), at(10.0), &Witness::default())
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
        t.receive(&packet(200, 10.0, 0.0), at(10.0), &Witness::default())
            .expect("first");
        // Restarted: sequence from 0, and (on its own restarted clock) a stamp older
        // than the replay window lets through.
        let early = t.receive(&packet(0, 7.0, 0.0), at(11.0), &Witness::default());
        assert!(
            matches!(early, Err(FrameRejection::Stale { .. })),
            "{early:?}"
        );
        t.receive(&packet(1, 7.5, 0.0), at(14.0), &Witness::default())
            .expect("after the stated silence it is heard again");
        assert_eq!(t.counters.teammates_readmitted, 1);
    }

    #[test]
    fn wrapped_time_stamps_are_unwrapped_near_our_clock() {
        let mut t = mates();
        // Our clock at 65.54 s, the stamp wrapped to 4 ms: it is 65.54 s, not 0.004 s.
        t.receive(&packet(1, 65.54, 0.0), at(65.545), &Witness::default())
            .expect("unwrapped");
        let report = t.reports().next().expect("report");
        assert_eq!(report.time, at(65.54));
    }
}
