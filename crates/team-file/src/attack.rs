//! A radio attacker as a scenario file describes it (`[world.faults.radio.attack]`):
//! a third radio on the team's channel that claims a teammate's id. What it sends
//! during a run is the simulator's (`hal_sim::attack`).

use serde::{Deserialize, Serialize};
use tracker_core::radio::{FrameAuth, TeamKey};

use tracker_core::time::Span;

use crate::fault_error::FaultConfigError;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum AttackKind {
    Forge,
    Ahead,
    Replay,
    ForeignTeam,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Attack {
    pub kind: AttackKind,
    /// The radio id it claims (a teammate's).
    pub impersonate: u8,
    /// Forgeries a second (`forge`, `ahead`).
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// When it starts, world seconds.
    #[serde(default)]
    pub start_s: f64,
    /// `replay`: how long after the genuine frame it is sent again.
    #[serde(default = "default_delay")]
    pub delay_s: f64,
    /// `ahead`: how far ahead of the world's clock its stamps are.
    #[serde(default = "default_ahead")]
    pub ahead_s: f64,
    /// Where the phantom target is, from the true one (m, world frame).
    #[serde(default = "default_phantom")]
    pub phantom_offset_m: [f64; 2],
    /// `forge`, `ahead`: where the forgeries put the robot they claim, from where it
    /// truly is (m, world frame).
    #[serde(default)]
    pub pose_offset_m: [f64; 2],
    /// The attacker's own key (32 hexadecimal digits), and the team name it seals
    /// with; both or neither.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub key: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub team: Option<String>,
}

fn default_rate() -> f64 {
    10.0
}

fn default_delay() -> f64 {
    0.5
}

fn default_ahead() -> f64 {
    0.9
}

fn default_phantom() -> [f64; 2] {
    [0.3, 0.3]
}

/// An attack's times as spans, checked with it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AttackTiming {
    /// Between two forged frames: 1 / `rate_hz`.
    pub period: Span,
    pub start: Span,
    pub delay: Span,
    pub ahead: Span,
}

fn bad(field: &str, value: f64, reason: &'static str) -> FaultConfigError {
    FaultConfigError::number(format!("radio.attack.{field}"), value, reason)
}

/// A value that is not one number (a key, a pair of offsets), shown as written.
fn bad_text(field: &str, value: String, reason: &'static str) -> FaultConfigError {
    FaultConfigError::text(format!("radio.attack.{field}"), value, reason)
}

impl Attack {
    /// An attack of `kind` claiming `impersonate`, every other field its default.
    pub fn new(kind: AttackKind, impersonate: u8) -> Self {
        Self {
            kind,
            impersonate,
            rate_hz: default_rate(),
            start_s: 0.0,
            delay_s: default_delay(),
            ahead_s: default_ahead(),
            phantom_offset_m: default_phantom(),
            pose_offset_m: [0.0, 0.0],
            key: None,
            team: None,
        }
    }

    /// Checks the attack against the robots' radio ids; gives its times as spans.
    pub fn validate(&self, radio_ids: &[u8]) -> Result<AttackTiming, FaultConfigError> {
        if !radio_ids.contains(&self.impersonate) {
            return Err(bad(
                "impersonate",
                f64::from(self.impersonate),
                "must be one of the robots' radio ids",
            ));
        }
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 100.0) {
            return Err(bad("rate_hz", self.rate_hz, "must be in (0, 100]"));
        }
        for (field, value) in [
            ("start_s", self.start_s),
            ("delay_s", self.delay_s),
            ("ahead_s", self.ahead_s),
        ] {
            if !(value.is_finite() && (0.0..=1e5).contains(&value)) {
                return Err(bad(field, value, "must be between 0 and 1e5 s"));
            }
        }
        for (field, offset) in [
            ("phantom_offset_m", self.phantom_offset_m),
            ("pose_offset_m", self.pose_offset_m),
        ] {
            if !offset.iter().all(|v| v.is_finite() && v.abs() <= 10.0) {
                return Err(bad_text(
                    field,
                    format!("[{}, {}]", offset[0], offset[1]),
                    "must be finite, within 10 m",
                ));
            }
        }
        // The attacker's key is the simulated attacker's own, not the team's secret:
        // shown as written (escaped) so the user sees what was refused.
        match (&self.key, &self.team) {
            (Some(key), Some(_)) if TeamKey::from_hex(key).is_err() => Err(bad_text(
                "key",
                format!("{key:?}"),
                "not a valid key: must be 32 hexadecimal digits, not all zero",
            )),
            (Some(key), None) => Err(bad_text(
                "key",
                format!("{key:?}"),
                "give team with key (or neither)",
            )),
            (None, Some(team)) => Err(bad_text(
                "team",
                format!("{team:?}"),
                "give key with team (or neither)",
            )),
            _ => Ok(()),
        }?;
        // In range by the checks above; said by name should one not fit a span.
        let span = |field: &str, seconds: f64| {
            Span::from_secs_f64(seconds)
                .map_err(|_| bad(field, seconds, "is not a time the clock can hold"))
        };
        Ok(AttackTiming {
            period: span("rate_hz", 1.0 / self.rate_hz)?,
            start: span("start_s", self.start_s)?,
            delay: span("delay_s", self.delay_s)?,
            ahead: span("ahead_s", self.ahead_s)?,
        })
    }

    /// How the attacker seals its frames: with the key it was given, or not at all.
    pub fn auth(&self) -> FrameAuth {
        match (&self.key, &self.team) {
            (Some(key), Some(team)) => match TeamKey::from_hex(key) {
                Ok(key) => FrameAuth::Keyed {
                    key,
                    team: team.clone(),
                },
                Err(_) => FrameAuth::Unauthenticated,
            },
            _ => FrameAuth::Unauthenticated,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bad_key_or_offset_is_shown_as_written_not_as_nan() {
        let mut attack = Attack {
            key: Some("abcd".into()),
            team: Some("rivals".into()),
            ..Attack::new(AttackKind::ForeignTeam, 1)
        };
        assert_eq!(
            attack.validate(&[1, 2]).unwrap_err().to_string(),
            "faults.radio.attack.key = \"abcd\": not a valid key: must be 32 hexadecimal digits, not all zero"
        );
        attack.team = None;
        assert_eq!(
            attack.validate(&[1, 2]).unwrap_err().to_string(),
            "faults.radio.attack.key = \"abcd\": give team with key (or neither)"
        );
        attack.key = None;
        attack.pose_offset_m = [f64::NAN, 0.5];
        assert_eq!(
            attack.validate(&[1, 2]).unwrap_err().to_string(),
            "faults.radio.attack.pose_offset_m = [NaN, 0.5]: must be finite, within 10 m"
        );
        attack.pose_offset_m = [0.0, 0.0];
        attack.key = Some("0123456789abcdef0123456789abcdef".into());
        attack.team = Some("rivals".into());
        assert!(attack.validate(&[1, 2]).is_ok());
    }
}
