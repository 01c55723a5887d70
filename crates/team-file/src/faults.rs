//! The simulated world's faults as a scenario file gives them (`[world.faults]`):
//! radio duplicates, reordering, corruption and silences, camera occlusions, outlier
//! bearings, flat and saturated scans, serial-link stalls, and a radio attacker. All
//! off by default. Drawing them during a run is the simulator's
//! (`hal_sim::faults`).
//! (Loss and latency live in [`crate::world::RadioConfig`], wheel slip in
//! [`crate::world::SlipConfig`], the counter wrap in `WorldConfig::encoder_start`.)

use serde::{Deserialize, Serialize};

pub use crate::attack::AttackTiming;
pub use crate::fault_error::FaultConfigError;
use tracker_core::time::Span;

use crate::limits::MAX_DURATION_S;

/// The faults' times as spans, checked with them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FaultTiming {
    /// `link.stall_s`.
    pub link_stall: Span,
    /// `radio.reorder_jitter_s`: the most a frame is delayed.
    pub reorder_jitter: Span,
    pub attack: Option<AttackTiming>,
}

/// Every injectable fault of the simulated world (`[world.faults]`).
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimFaults {
    pub radio: RadioFaults,
    pub camera: CameraFaults,
    pub link: LinkFaults,
}

/// Serial-link faults (`[world.faults.link]`): what a stalled or retried transaction
/// does to a tethered robot's loop, without modelling the bytes. After a cycle that
/// stalls, the loop runs no cycle for `stall_s`: it reads nothing and sends nothing,
/// and the wheels hold the command it last gave (the firmware has no time-out).
/// Frames sent to it wait in its turret's buffer. This is the emulator's `--stall`
/// seen from the loop: a 2 % chance per reply, at about 6 replies per cycle, is a
/// chance of about 0.12 per cycle.
///
/// A stall falls between cycles, or (a share `stall_inside_share` of them) inside
/// one: after the readings were taken and stamped, before the frame is sent and the
/// wheels are commanded (on the wire, the camera's reply stalled). The frame then
/// leaves, and the wheels take their new command, `stall_s` late; until then they
/// hold the old one.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkFaults {
    /// Probability that a cycle is followed by a stall.
    pub stall_probability: f64,
    /// How long a stall keeps the loop from its next cycle.
    pub stall_s: f64,
    /// Of the stalls, the share that falls inside a cycle, between its readings and
    /// its outputs, rather than after it.
    pub stall_inside_share: f64,
}

impl Default for LinkFaults {
    fn default() -> Self {
        Self {
            stall_probability: 0.0,
            stall_s: 1.0,
            stall_inside_share: 0.0,
        }
    }
}

/// Radio faults (`[world.faults.radio]`), on top of the configured loss and latency.
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct RadioFaults {
    /// Probability that a delivered frame is delivered twice.
    pub duplicate_probability: f64,
    /// Each delivery gets an extra delay uniform in [0, jitter], so frames can arrive
    /// out of order.
    pub reorder_jitter_s: f64,
    /// Probability that a delivery has 1 to 3 distinct random bits of its 16 bytes
    /// flipped.
    pub corrupt_probability: f64,
    /// Intervals in which a robot's frames are not sent at all.
    pub silences: Vec<Silence>,
    /// A third radio that claims a teammate's id ([`crate::attack`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub attack: Option<crate::attack::Attack>,
}

/// Robot `robot_id` (its radio id) sends nothing in `[from_s, to_s)`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Silence {
    pub robot_id: u8,
    pub from_s: f64,
    pub to_s: f64,
}

/// Camera faults (`[world.faults.camera]`).
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraFaults {
    /// Intervals in which the target is not drawn (background only).
    pub occlusions: Vec<Occlusion>,
    /// Probability that a scan draws the target at a bearing offset uniform in
    /// `+-outlier_max_rad` instead of the normal bearing noise.
    pub outlier_probability: f64,
    pub outlier_max_rad: f64,
    /// Probability that a scan is flat: every pixel at the background level.
    pub flat_probability: f64,
    /// Probability that a scan is saturated: every pixel at 255.
    pub saturated_probability: f64,
}

/// The target is hidden from robot `robot_id` (every robot when `None`) in
/// `[from_s, to_s)`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Occlusion {
    #[serde(default)]
    pub robot_id: Option<u8>,
    pub from_s: f64,
    pub to_s: f64,
}

fn invalid(field: impl Into<String>, value: f64, reason: &'static str) -> FaultConfigError {
    FaultConfigError::number(field, value, reason)
}

fn probability(field: &str, value: f64) -> Result<(), FaultConfigError> {
    if (0.0..=1.0).contains(&value) {
        Ok(())
    } else {
        Err(invalid(field, value, "must be in [0, 1]"))
    }
}

/// A non-negative time in seconds as a span, at most the longest run
/// ([`MAX_DURATION_S`]): a stall or a delay longer than any run is one that never
/// ends, and a ceiling said as one is clearer than a span that overflows.
fn span(field: &str, value: f64) -> Result<Span, FaultConfigError> {
    non_negative(field, value)?;
    if value > MAX_DURATION_S {
        return Err(invalid(
            field,
            value,
            "must be at most 1e6 s (the longest run, duration_s)",
        ));
    }
    Span::from_secs_f64(value)
        .map_err(|_| invalid(field, value, "is not a time the clock can hold"))
}

fn non_negative(field: &str, value: f64) -> Result<(), FaultConfigError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(invalid(field, value, "must be finite and non-negative"))
    }
}

fn interval(
    field: &str,
    robot_id: Option<u8>,
    from_s: f64,
    to_s: f64,
    radio_ids: &[u8],
) -> Result<(), FaultConfigError> {
    if let Some(id) = robot_id
        && !radio_ids.contains(&id)
    {
        return Err(invalid(
            format!("{field}.robot_id"),
            f64::from(id),
            "no robot has this radio id",
        ));
    }
    if !from_s.is_finite() {
        return Err(invalid(format!("{field}.from_s"), from_s, "must be finite"));
    }
    if !(to_s.is_finite() && to_s > from_s) {
        return Err(invalid(
            format!("{field}.to_s"),
            to_s,
            "must be finite and after from_s",
        ));
    }
    Ok(())
}

impl SimFaults {
    /// Checks every parameter against the robots' radio ids; the error names the first
    /// offending field. Gives the faults' times as spans.
    pub fn validate(&self, radio_ids: &[u8]) -> Result<FaultTiming, FaultConfigError> {
        let radio = &self.radio;
        probability("radio.duplicate_probability", radio.duplicate_probability)?;
        let reorder_jitter = span("radio.reorder_jitter_s", radio.reorder_jitter_s)?;
        probability("radio.corrupt_probability", radio.corrupt_probability)?;
        for (i, s) in radio.silences.iter().enumerate() {
            interval(
                &format!("radio.silences[{i}]"),
                Some(s.robot_id),
                s.from_s,
                s.to_s,
                radio_ids,
            )?;
        }
        let attack = radio
            .attack
            .as_ref()
            .map(|attack| attack.validate(radio_ids))
            .transpose()?;
        let camera = &self.camera;
        for (i, o) in camera.occlusions.iter().enumerate() {
            interval(
                &format!("camera.occlusions[{i}]"),
                o.robot_id,
                o.from_s,
                o.to_s,
                radio_ids,
            )?;
        }
        probability("camera.outlier_probability", camera.outlier_probability)?;
        non_negative("camera.outlier_max_rad", camera.outlier_max_rad)?;
        if camera.outlier_max_rad >= std::f64::consts::FRAC_PI_2 {
            return Err(invalid(
                "camera.outlier_max_rad",
                camera.outlier_max_rad,
                "must be below pi/2",
            ));
        }
        probability("camera.flat_probability", camera.flat_probability)?;
        probability("camera.saturated_probability", camera.saturated_probability)?;
        probability("link.stall_probability", self.link.stall_probability)?;
        let link_stall = span("link.stall_s", self.link.stall_s)?;
        probability("link.stall_inside_share", self.link.stall_inside_share)?;
        Ok(FaultTiming {
            link_stall,
            reorder_jitter,
            attack,
        })
    }
}

impl RadioFaults {
    /// Whether robot `robot_id` is silenced at `now_s`.
    pub fn silenced(&self, robot_id: u8, now_s: f64) -> bool {
        self.silences
            .iter()
            .any(|s| s.robot_id == robot_id && (s.from_s..s.to_s).contains(&now_s))
    }
}

impl CameraFaults {
    /// Whether the target is hidden from robot `robot_id` at `now_s`.
    pub fn occluded(&self, robot_id: u8, now_s: f64) -> bool {
        self.occlusions.iter().any(|o| {
            o.robot_id.is_none_or(|id| id == robot_id) && (o.from_s..o.to_s).contains(&now_s)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn everything_is_off_by_default_and_valid() {
        let faults = SimFaults::default();
        assert!(faults.validate(&[1, 2]).is_ok());
        assert!(!faults.radio.silenced(1, 1.0));
        assert!(!faults.camera.occluded(1, 1.0));
    }

    #[test]
    fn the_faults_times_are_spans_and_one_that_cannot_be_is_an_error_by_name() {
        let mut faults = SimFaults::default();
        faults.link.stall_s = 0.25;
        faults.radio.reorder_jitter_s = 0.04;
        let timing = faults.validate(&[1, 2]).expect("valid");
        assert_eq!(timing.link_stall, Span::from_millis(250));
        assert_eq!(timing.reorder_jitter, Span::from_millis(40));
        assert_eq!(timing.attack, None);
        // Finite and non-negative, but longer than any run: refused with the ceiling,
        // not taken as zero (1e13 s once made no stall at all).
        for stall_s in [1e300, 1e13, 1.000_001e6] {
            faults.link.stall_s = stall_s;
            let error = faults.validate(&[1, 2]).unwrap_err().to_string();
            assert!(
                error.starts_with("faults.link.stall_s = ")
                    && error.ends_with("must be at most 1e6 s (the longest run, duration_s)"),
                "{error}"
            );
        }
        faults.link.stall_s = 1e6;
        assert_eq!(
            faults.validate(&[1, 2]).expect("the ceiling").link_stall,
            Span::from_secs(1_000_000)
        );
        faults.link.stall_s = 0.25;
        faults.radio.reorder_jitter_s = 1e300;
        assert!(
            faults
                .validate(&[1, 2])
                .unwrap_err()
                .to_string()
                .starts_with("faults.radio.reorder_jitter_s = 1e300: must be at most 1e6 s")
        );
        faults.radio.reorder_jitter_s = 0.0;
        faults.radio.attack = Some(crate::attack::Attack {
            start_s: 2.0,
            ..crate::attack::Attack::new(crate::attack::AttackKind::Ahead, 2)
        });
        let attack = faults
            .validate(&[1, 2])
            .expect("valid")
            .attack
            .expect("an attack");
        assert_eq!(attack.start, Span::from_millis(2000));
    }

    #[test]
    fn errors_name_the_field() {
        let mut faults = SimFaults::default();
        faults.radio.duplicate_probability = 1.5;
        assert_eq!(
            faults.validate(&[1, 2]).unwrap_err().to_string(),
            "faults.radio.duplicate_probability = 1.5: must be in [0, 1]"
        );
        let mut faults = SimFaults::default();
        faults.camera.occlusions.push(Occlusion {
            robot_id: Some(1),
            from_s: 2.0,
            to_s: 1.0,
        });
        assert_eq!(
            faults.validate(&[1, 2]).unwrap_err().to_string(),
            "faults.camera.occlusions[0].to_s = 1: must be finite and after from_s"
        );
        let mut faults = SimFaults::default();
        faults.radio.silences.push(Silence {
            robot_id: 9,
            from_s: 1.0,
            to_s: 2.0,
        });
        assert_eq!(
            faults.validate(&[1, 2]).unwrap_err().to_string(),
            "faults.radio.silences[0].robot_id = 9: no robot has this radio id"
        );
        let mut faults = SimFaults::default();
        faults.radio.reorder_jitter_s = f64::NAN;
        assert!(faults.validate(&[1]).is_err());
        let mut faults = SimFaults::default();
        faults.camera.outlier_max_rad = 2.0;
        assert!(faults.validate(&[1]).is_err());
        let mut faults = SimFaults::default();
        faults.link.stall_s = -1.0;
        assert_eq!(
            faults.validate(&[1]).unwrap_err().to_string(),
            "faults.link.stall_s = -1: must be finite and non-negative"
        );
    }

    #[test]
    fn intervals_are_half_open_and_per_robot() {
        let faults = SimFaults {
            radio: RadioFaults {
                silences: vec![Silence {
                    robot_id: 2,
                    from_s: 1.0,
                    to_s: 2.0,
                }],
                ..RadioFaults::default()
            },
            camera: CameraFaults {
                occlusions: vec![Occlusion {
                    robot_id: None,
                    from_s: 3.0,
                    to_s: 4.0,
                }],
                ..CameraFaults::default()
            },
            link: LinkFaults::default(),
        };
        assert!(faults.radio.silenced(2, 1.0));
        assert!(!faults.radio.silenced(2, 2.0));
        assert!(!faults.radio.silenced(1, 1.5));
        assert!(faults.camera.occluded(1, 3.5) && faults.camera.occluded(2, 3.0));
        assert!(!faults.camera.occluded(1, 4.0));
    }

    #[test]
    fn toml_round_trip_and_unknown_keys_are_rejected() {
        let text = r#"
            [radio]
            duplicate_probability = 0.2
            silences = [{ robot_id = 2, from_s = 10.0, to_s = 13.0 }]
            [camera]
            occlusions = [{ from_s = 1.0, to_s = 2.0 }, { robot_id = 1, from_s = 5.0, to_s = 7.0 }]
            flat_probability = 0.05
        "#;
        let faults: SimFaults = toml::from_str(text).expect("valid faults");
        assert_eq!(faults.camera.occlusions[0].robot_id, None);
        assert_eq!(faults.camera.occlusions[1].robot_id, Some(1));
        assert_eq!(faults.radio.silences[0].to_s, 13.0);
        let again: SimFaults =
            toml::from_str(&toml::to_string(&faults).expect("serialises")).expect("parses");
        assert_eq!(again, faults);
        assert!(toml::from_str::<SimFaults>("[radio]\nduplicates = 0.2\n").is_err());
    }
}
