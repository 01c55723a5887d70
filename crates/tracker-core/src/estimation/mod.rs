//! Target estimation: bearing fixes, their accuracy limit, and target motion.
//!
//! - [`triangulation`]: the two-robot fix of the algorithm note, section 1, and the
//!   corrected equation (3).
//! - [`least_squares`]: the weighted least-squares intersection of N bearing lines.
//! - [`bound`]: the linearised Cramer-Rao bound of a single snapshot.
//! - [`estimator`]: the [`TargetEstimator`] trait every estimator below implements, and
//!   the estimates, priors and outcomes it speaks in.
//! - [`motion`]: target speed and heading from successive fixes (two fixes, a line fit).
//! - [`quadratic`]: a quadratic fit of the recent fixes.
//! - [`filter`]: the recursive bearing-only filter (an EKF).
//! - [`config`]: which of them a configuration asks for, and building it.
//!
//! The implementations import [`estimator`] and none of each other; only [`config`]
//! names them all.

pub mod bound;
pub mod config;
pub mod estimator;
pub mod filter;
pub mod least_squares;
pub mod motion;
pub mod quadratic;
pub mod triangulation;

pub use bound::{crb_rms, fisher_information, pair_crb_rms, uniform_sigma};
pub use config::{EstimatorConfig, MAX_ESTIMATOR_WINDOW_S};
pub use estimator::{BearingOutcome, FilterCounters, RangePrior, TargetEstimate, TargetEstimator};
pub use filter::{BearingFilter, FilterConfig};
pub use least_squares::triangulate_least_squares;
pub use motion::{LineFitEstimator, TwoFixEstimator};
pub use quadratic::QuadraticFitEstimator;
pub use triangulation::{BearingRay, NoFix, PairFix, range_from_teammate, triangulate_pair};
