//! Target estimation: bearing fixes, their accuracy limit, and target motion.
//!
//! - [`triangulation`]: the two-robot fix of the algorithm note, section 1, and the
//!   corrected equation (3).
//! - [`least_squares`]: the weighted least-squares intersection of N bearing lines.
//! - [`bound`]: the linearised Cramer-Rao bound of a single snapshot.
//! - [`motion`]: target speed and heading from successive fixes, behind the
//!   [`TargetEstimator`] trait.
//! - [`filter`]: the recursive bearing-only filter (an EKF) behind the same trait.

pub mod bound;
pub mod filter;
pub mod least_squares;
pub mod motion;
pub mod quadratic;
pub mod triangulation;

pub use bound::{crb_rms, fisher_information, pair_crb_rms, uniform_sigma};
pub use filter::{BearingFilter, BearingOutcome, FilterConfig, FilterCounters};
pub use least_squares::triangulate_least_squares;
pub use motion::{
    EstimatorConfig, LineFitEstimator, MAX_ESTIMATOR_WINDOW_S, RangePrior, TargetEstimate,
    TargetEstimator, TwoFixEstimator,
};
pub use quadratic::QuadraticFitEstimator;
pub use triangulation::{BearingRay, NoFix, PairFix, range_from_teammate, triangulate_pair};
