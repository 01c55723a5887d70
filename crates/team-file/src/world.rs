//! The simulated world as a scenario file describes it (`[world]`): the physics step,
//! the robots' true wheels and the floor's slip, the camera, the radio, where the
//! encoder counters start, and the faults; each value checked. The world that runs
//! it is the simulator's (`hal_sim::World`).

use serde::{Deserialize, Serialize};
use thiserror::Error;
use tracker_core::odometry::WheelGeometry;
use tracker_core::time::Span;

use crate::camera::{CameraConfigError, CameraModel};
use crate::faults::{FaultConfigError, FaultTiming, SimFaults};

/// The world's times as spans, checked with it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WorldTiming {
    pub physics_step: Span,
    /// `radio.latency_s`.
    pub radio_latency: Span,
    pub faults: FaultTiming,
}

/// The physics steps accepted, in seconds: finer costs time for nothing, coarser
/// integrates the wheels too roughly.
pub const PHYSICS_STEP_RANGE_S: (f64, f64) = (1e-4, 0.05);

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldConfig {
    /// Fixed physics step; 10 ms is the Khepera's own motor-control period.
    pub physics_step_s: f64,
    /// The robots' true wheel geometry (the tracker's belief may differ).
    pub wheels: WheelGeometry,
    pub slip: SlipConfig,
    pub camera: CameraModel,
    pub radio: RadioConfig,
    /// Where the encoder counters start; near i32::MAX exercises the wrap.
    pub encoder_start: i32,
    /// Injected radio and camera faults; all off by default.
    pub faults: SimFaults,
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self {
            physics_step_s: 0.01,
            wheels: WheelGeometry::default(),
            slip: SlipConfig::default(),
            camera: CameraModel::default(),
            radio: RadioConfig::default(),
            encoder_start: 0,
            faults: SimFaults::default(),
        }
    }
}

impl WorldConfig {
    /// Checks every value before anything is built, the faults against the robots'
    /// radio ids; gives the world's times as spans.
    pub fn validate(&self, radio_ids: &[u8]) -> Result<WorldTiming, WorldConfigError> {
        let step_s = self.physics_step_s;
        let (min_step, max_step) = PHYSICS_STEP_RANGE_S;
        let step = match Span::from_secs_f64(step_s) {
            Ok(step) if step_s >= min_step && step_s <= max_step => step,
            _ => {
                return Err(WorldConfigError::Invalid {
                    field: "physics_step_s",
                    value: step_s,
                    reason: "must be between 0.0001 s and 0.05 s",
                });
            }
        };
        let wheels = &self.wheels;
        for (field, value) in [
            ("wheels.pulses_per_mm", wheels.pulses_per_mm),
            ("wheels.wheel_base_m", wheels.wheel_base_m),
            ("wheels.speed_unit_period_s", wheels.speed_unit_period_s),
            ("wheels.max_speed_units", f64::from(wheels.max_speed_units)),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(WorldConfigError::Invalid {
                    field,
                    value,
                    reason: "must be positive",
                });
            }
        }
        let slip_std = self.slip.std_fraction;
        if !(slip_std.is_finite() && (0.0..0.5).contains(&slip_std)) {
            return Err(WorldConfigError::Invalid {
                field: "slip.std_fraction",
                value: slip_std,
                reason: "must be in [0, 0.5)",
            });
        }
        let loss = self.radio.loss_probability;
        if !(0.0..=1.0).contains(&loss) {
            return Err(WorldConfigError::Invalid {
                field: "radio.loss_probability",
                value: loss,
                reason: "must be in [0, 1]",
            });
        }
        let latency = self.radio.latency_s;
        let radio_latency = match Span::from_secs_f64(latency) {
            Ok(span) if (0.0..=10.0).contains(&latency) => span,
            _ => {
                return Err(WorldConfigError::Invalid {
                    field: "radio.latency_s",
                    value: latency,
                    reason: "must be between 0 and 10 s",
                });
            }
        };
        self.camera.validate()?;
        let faults = self.faults.validate(radio_ids)?;
        Ok(WorldTiming {
            physics_step: step,
            radio_latency,
            faults,
        })
    }
}

/// A value of `[world]` out of its range.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum WorldConfigError {
    #[error("world.{field} = {value}: {reason}")]
    Invalid {
        field: &'static str,
        value: f64,
        reason: &'static str,
    },
    #[error("world.camera: {0}")]
    Camera(#[from] CameraConfigError),
    #[error("world.{0}")]
    Faults(#[from] FaultConfigError),
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct RadioConfig {
    pub latency_s: f64,
    /// Probability that one frame does not reach one receiver.
    pub loss_probability: f64,
}

impl Default for RadioConfig {
    fn default() -> Self {
        Self {
            latency_s: 0.02,
            loss_probability: 0.0,
        }
    }
}

/// How the floor lets the wheels slip.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlipConfig {
    /// Standard deviation of each wheel's travel lost to slip, as a fraction of its
    /// commanded travel, drawn per physics step (the encoder still counts it all).
    pub std_fraction: f64,
}

impl Default for SlipConfig {
    fn default() -> Self {
        Self { std_fraction: 0.0 }
    }
}
