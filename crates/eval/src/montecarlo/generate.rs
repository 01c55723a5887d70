//! What every generated suite case starts from: the default scenario's file, a seeded
//! stream per case, the random wander, and the runs' length.

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

use hal_sim::target::TargetMotion;
use team_file::{DEFAULT_SCENARIO, Team, TeamFile};

use super::variants::{Scenario, Variant};

/// Simulated seconds per run unless `--duration` says otherwise.
pub const DURATION_S: f64 = 60.0;

/// The case's own random stream for this seed: every case draws independently.
pub(super) fn rng(seed: u64, case: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed ^ case.wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

pub(super) fn default_file() -> Result<TeamFile, String> {
    Team::built_in(DEFAULT_SCENARIO)
        .map(|team| team.file().clone())
        .map_err(|e| e.to_string())
}

pub(super) fn random_wander(rng: &mut ChaCha8Rng) -> TargetMotion {
    TargetMotion::RandomCurve {
        start: [0.4, 0.0],
        heading_rad: std::f64::consts::FRAC_PI_2,
        speed_mps: rng.random_range(0.03..=0.05),
        // About two standard deviations under 0.15 rad/s.
        turn_rate_std_rad_s: rng.random_range(0.03..=0.075),
        correlation_time_s: 5.0,
        seed: rng.random(),
    }
}

/// A suite's case: its scenario drawn from each run's seed by `generate`.
pub(super) fn generated(
    name: &str,
    setting: &str,
    generate: fn(u64) -> Result<Team, String>,
) -> Variant {
    Variant {
        name: name.into(),
        setting: setting.into(),
        same_as_baseline: false,
        scenario: Scenario::Generated(generate),
    }
}
