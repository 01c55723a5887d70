//! A radio attacker (`[world.faults.radio.attack]`): a third radio on the team's
//! channel that claims a teammate's id. It sees the world's truth (the strongest
//! attacker: it knows where the robots and the target are) and every frame on the
//! channel, but not the team's key.
//!
//! - `forge`: frames that put the impersonated robot where it truly is, seeing a
//!   phantom target `phantom_offset_m` from the true one, numbered as the robot's
//!   next frame and stamped now.
//! - `ahead`: the same, stamped `ahead_s` in the future.
//! - `replay`: the impersonated robot's own frames, sent again `delay_s` later (one
//!   wrap of the 16-bit stamp is 65.536 s).
//! - `foreign-team`: a robot of another team on the same channel with the same id,
//!   `phantom_offset_m` away, following its own target as far from the true one.
//!
//! With `key` and `team` the forgeries are sealed with that key (a wrong key, or
//! another team's); without, they are unsealed (format 1). Every frame it sends is
//! logged ([`Injection`]) so that an evaluation can count the ones a robot accepted.

use tracker_core::geometry::{Point2, Pose, wrap_angle};
use tracker_core::radio::{
    FrameAuth, FrameFlags, RADIO_PAYLOAD_LEN, RadioFrame, unwrap_time_ms, wrap_time_ms,
};
use tracker_core::time::{Span, Time};

/// The attack's description is the scenario file's (`team_file::attack`).
pub use team_file::attack::{Attack, AttackKind, AttackTiming};

/// See [`Attacker::frames_due`].
const FORGERY_STAMP_OFFSET: Span = Span::from_millis(3);

/// A frame the attacker sent to robot `to_index`: the id it claimed, and the sequence
/// number and time a receiver reads from it (its stamp unwrapped at the time sent).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Injection {
    pub to_index: usize,
    pub sender: u8,
    pub sequence: u8,
    pub stamp: Time,
    pub sent_at: Time,
}

/// The attacker's state in a running world.
#[derive(Debug, Clone)]
pub(crate) struct Attacker {
    attack: Attack,
    auth: FrameAuth,
    next_forgery: Time,
    /// The impersonated robot's frames captured, to replay at the time given.
    captured: Vec<(Time, [u8; RADIO_PAYLOAD_LEN])>,
    last_sequence: u8,
    period: Span,
    start: Time,
    delay: Span,
    ahead: Span,
}

impl Attacker {
    /// The attacker of `attack`, `timing` its times as its check converted them.
    pub(crate) fn new(attack: Attack, timing: AttackTiming) -> Self {
        Self {
            auth: attack.auth(),
            period: timing.period,
            start: Time::ZERO + timing.start,
            delay: timing.delay,
            ahead: timing.ahead,
            next_forgery: Time::ZERO + timing.start,
            captured: Vec::new(),
            last_sequence: 0,
            attack,
        }
    }

    pub(crate) fn impersonates(&self) -> u8 {
        self.attack.impersonate
    }

    /// The impersonated robot sent `payload` at `now`: remembered.
    pub(crate) fn overhear(&mut self, payload: [u8; RADIO_PAYLOAD_LEN], now: Time) {
        self.last_sequence = payload[1];
        if self.attack.kind == AttackKind::Replay && now >= self.start {
            self.captured.push((now + self.delay, payload));
        }
    }

    /// The frames to send at `now`, given the impersonated robot's true pose and the
    /// true target.
    pub(crate) fn frames_due(
        &mut self,
        now: Time,
        victim: Pose,
        target: Point2<f64>,
        mount_offset_m: f64,
    ) -> Vec<[u8; RADIO_PAYLOAD_LEN]> {
        if now < self.start {
            return Vec::new();
        }
        if self.attack.kind == AttackKind::Replay {
            let (due, waiting): (Vec<_>, Vec<_>) =
                self.captured.drain(..).partition(|(at, _)| *at <= now);
            self.captured = waiting;
            return due.into_iter().map(|(_, payload)| payload).collect();
        }
        if now < self.next_forgery {
            return Vec::new();
        }
        self.next_forgery = now + self.period;
        let ahead = match self.attack.kind {
            AttackKind::Ahead => self.ahead,
            _ => Span::ZERO,
        };
        let [dx, dy] = self.attack.phantom_offset_m;
        let phantom = target + tracker_core::nalgebra::Vector2::new(dx, dy);
        let [px, py] = match self.attack.kind {
            AttackKind::ForeignTeam => self.attack.phantom_offset_m,
            _ => self.attack.pose_offset_m,
        };
        let pose = Pose {
            position: victim.position + tracker_core::nalgebra::Vector2::new(px, py),
            heading: victim.heading,
        };
        let lens = pose.position + mount_offset_m * pose.forward();
        let to_phantom = phantom - lens;
        let alpha = wrap_angle(to_phantom.y.atan2(to_phantom.x) - pose.heading);
        // Off the teammate's cycle by a few milliseconds, so that an evaluation can
        // tell a forgery from the genuine frame of the same number.
        let stamp = now + ahead + FORGERY_STAMP_OFFSET;
        self.last_sequence = self.last_sequence.wrapping_add(1);
        let frame = RadioFrame {
            sender: self.attack.impersonate,
            sequence: self.last_sequence,
            time_ms: wrap_time_ms(stamp),
            pose,
            bearing: (alpha.abs() < 1.5).then_some(alpha),
            flags: FrameFlags::default(),
        };
        self.auth
            .seal(&frame, stamp)
            .map(|payload| vec![payload])
            .unwrap_or_default()
    }
}

/// What a receiver reads from an injected `payload` at `now`: sequence and stamp.
pub(crate) fn read_back(payload: &[u8; RADIO_PAYLOAD_LEN], now: Time) -> (u8, Time) {
    let (sequence, stamp) = tracker_core::radio::peek_sequence_and_stamp(payload);
    (sequence, unwrap_time_ms(stamp, now))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn attacker(kind: AttackKind) -> Attacker {
        let attack = attack(kind);
        let timing = attack.validate(&[1, 2]).expect("a valid attack");
        Attacker::new(attack, timing)
    }

    fn attack(kind: AttackKind) -> Attack {
        Attack {
            start_s: 1.0,
            ..Attack::new(kind, 2)
        }
    }

    #[test]
    fn forgeries_start_on_time_at_the_rate_and_point_at_the_phantom() {
        let mut attacker = attacker(AttackKind::Forge);
        let victim = Pose::new(0.0, 0.0, 0.0);
        let target = Point2::new(0.2, -0.3);
        assert!(
            attacker
                .frames_due(Time::from_millis(990), victim, target, 0.0)
                .is_empty()
        );
        let frames = attacker.frames_due(Time::from_millis(1000), victim, target, 0.0);
        assert_eq!(frames.len(), 1);
        let frame = RadioFrame::decode(&frames[0]).expect("an unsealed frame");
        assert_eq!(frame.sender, 2);
        // The phantom at (0.5, 0.0): straight ahead.
        assert!(frame.bearing.expect("seen").abs() < 1e-3);
        assert!(
            attacker
                .frames_due(Time::from_millis(1050), victim, target, 0.0)
                .is_empty()
        );
        assert_eq!(
            attacker
                .frames_due(Time::from_millis(1100), victim, target, 0.0)
                .len(),
            1
        );
    }

    #[test]
    fn an_ahead_forgery_is_stamped_ahead_and_a_replay_is_the_frame_again() {
        let mut ahead = attacker(AttackKind::Ahead);
        let at = Time::from_millis(2000);
        let frames = ahead.frames_due(at, Pose::new(0.0, 0.0, 0.0), Point2::new(0.2, 0.0), 0.0);
        let (_, stamp) = read_back(&frames[0], at);
        assert_eq!(stamp, Time::from_millis(2903));

        let mut replay = attacker(AttackKind::Replay);
        let genuine = [7u8; RADIO_PAYLOAD_LEN];
        replay.overhear(genuine, Time::from_millis(2000));
        let none = Pose::new(0.0, 0.0, 0.0);
        assert!(
            replay
                .frames_due(Time::from_millis(2400), none, Point2::origin(), 0.0)
                .is_empty()
        );
        assert_eq!(
            replay.frames_due(Time::from_millis(2500), none, Point2::origin(), 0.0),
            vec![genuine]
        );
    }

    #[test]
    fn a_key_needs_a_team_and_the_victim_must_be_a_robot() {
        let mut keyed = attack(AttackKind::Forge);
        keyed.key = Some("00112233445566778899aabbccddeeff".into());
        assert!(keyed.validate(&[1, 2]).is_err(), "no team");
        keyed.team = Some("pair".into());
        assert!(keyed.validate(&[1, 2]).is_ok());
        assert!(keyed.validate(&[1, 3]).is_err(), "2 is not a robot");
        assert!(keyed.auth().is_keyed());
    }
}
