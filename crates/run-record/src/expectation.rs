//! What a run should achieve: the formation and the bound's noise, in the header.

use serde::{Deserialize, Serialize};
use tracker_core::planning::{FormationConfig, Slot};
use tracker_core::time::Span;

/// What the formation should be, for the evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Expectation {
    pub formation: FormationConfig,
    /// Per robot: desired relative bearing alpha_i.
    pub desired_bearings: Vec<f64>,
    /// Per robot: lateral offset in the formation (+p/2 left, -p/2 right).
    pub lateral_offsets: Vec<f64>,
    /// Per robot: how far ahead of the formation's midpoint its slot is (zero side by
    /// side; records written before slots had distances have none).
    #[serde(default)]
    pub forward_offsets: Vec<f64>,
    pub event_period: Span,
    /// The camera's true bearing noise sigma, for the bound.
    pub bearing_sigma_rad: f64,
    /// How far ahead of the turning axis the true lens sits: the bound is for
    /// bearings taken from there.
    pub lens_offset_m: f64,
}

impl Expectation {
    /// Robot `index`'s slot (in the team file's order).
    pub fn slot(&self, index: usize) -> Option<Slot> {
        let offset_m = *self.lateral_offsets.get(index)?;
        let forward_m = self.forward_offsets.get(index).copied().unwrap_or(0.0);
        Some(Slot {
            offset_m,
            forward_m,
        })
    }

    /// The formation of robots in these slots (in the team file's order), with the
    /// bearing noise and the lens offset the bound is computed with: the world's true
    /// ones in simulation, the tracker's belief on hardware, where there is no truth.
    pub fn new(
        formation: FormationConfig,
        slots: &[Slot],
        event_period: Span,
        bearing_sigma_rad: f64,
        lens_offset_m: f64,
    ) -> Self {
        Self {
            formation,
            desired_bearings: slots
                .iter()
                .map(|&slot| formation.desired_bearing(slot))
                .collect(),
            lateral_offsets: slots.iter().map(|s| s.offset_m).collect(),
            forward_offsets: slots.iter().map(|s| s.forward_m).collect(),
            event_period,
            bearing_sigma_rad,
            lens_offset_m,
        }
    }

    /// The paper's pair in the default formation (for tests and examples).
    pub fn paper_pair() -> Self {
        let formation = FormationConfig::default();
        let offsets = vec![formation.separation_m / 2.0, -formation.separation_m / 2.0];
        Expectation {
            formation,
            desired_bearings: offsets
                .iter()
                .map(|&o| formation.desired_bearing(o))
                .collect(),
            lateral_offsets: offsets,
            forward_offsets: vec![0.0, 0.0],
            event_period: Span::from_millis(500),
            bearing_sigma_rad: 0.02 / 3f64.sqrt(),
            lens_offset_m: 0.0,
        }
    }
}
