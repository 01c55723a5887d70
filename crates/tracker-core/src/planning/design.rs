//! Formation design: the line-abreast formation with the smallest Cramer-Rao bound
//! that a camera's view and range still hold with a stated robustness margin.
//!
//! Every robot heads where the target goes, so each desired bearing alpha_i lies in the
//! camera's half view. An angle limit alone would pull the robots as close as the
//! bodies allow and as near the target as the camera's minimum range allows; a robot
//! that near has no room for error. So each robot must keep
//!
//! ```text
//! |alpha_i| + heading_margin + atan(formation_error / r_i) + atan(target_radius / r_i) <= alpha_max
//! r_i - formation_error >= min_range,   r_i + formation_error <= max_range
//! ```
//!
//! where r_i is its desired range: the formation's own position error and the target's
//! size take a larger angle the nearer the robot stands. Among the formations that
//! keep this, the design is the one with the smallest bound (`crb_rms` at the
//! formation's target). Only line abreast is searched (robots side by side at one
//! distance, evenly spaced): it is the formation the planner flies.

use thiserror::Error;

use crate::estimation::crb_rms;
use crate::geometry::Point2;

/// What the design must respect.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DesignProblem {
    pub robots: usize,
    pub field_of_view_rad: f64,
    /// The camera's ranges: no robot may stand nearer than `min_range_m` or farther
    /// than `max_range_m` from the target, each with the formation error to spare.
    pub min_range_m: f64,
    pub max_range_m: f64,
    pub bearing_sigma_rad: f64,
    /// Closest two robot centres may be across the heading (body plus clearance).
    pub min_spacing_m: f64,
    /// How far a robot may stand from its slot while it tracks.
    pub formation_error_m: f64,
    /// Radius of the target's light, which the scan must hold whole.
    pub target_radius_m: f64,
    /// A fixed angle on top: the robot's own heading error.
    pub heading_margin_rad: f64,
    /// The tightest turn the target makes, m (None: it goes straight). On a turn a
    /// slot ahead of or behind the formation's midpoint by f heads atan(f / radius)
    /// off the formation's heading ([`crate::planning::heading_offset`]), and an arc
    /// keeps that much more margin. Line abreast has f = 0.
    pub turn_radius_m: Option<f64>,
}

/// Which family a design comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// Side by side at one distance, evenly spaced ([`DesignProblem::best`]).
    Abreast,
    /// Each robot at its own distance ([`DesignProblem::best_arc`]).
    Arc,
}

/// A formation and how it scores.
#[derive(Debug, Clone, PartialEq)]
pub struct Design {
    pub shape: Shape,
    /// Distance between neighbouring robots across the heading (line abreast), or
    /// between the closest two (an arc).
    pub spacing_m: f64,
    /// Distance from the formation's midpoint to the target
    /// (`formation.target_distance_m`): the robots' line, or halfway between the
    /// nearest and farthest slot of an arc.
    pub distance_m: f64,
    /// Each robot's offset to the left of the midline, leftmost first.
    pub offsets_m: Vec<f64>,
    /// Each robot's distance behind the target, in the order of `offsets_m`.
    pub distances_m: Vec<f64>,
    /// The snapshot fix's RMS bound at the formation's target.
    pub bound_m: f64,
    /// The margin the outermost robot needs (the sum in the module note, less its
    /// bearing), and what it has: at least as much.
    pub required_margin_rad: f64,
    pub margin_rad: f64,
    /// The largest desired range plus the formation error: the camera range it needs.
    pub needed_range_m: f64,
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum DesignError {
    #[error("a team needs 2 to {max} robots, not {robots}")]
    TeamSize { robots: usize, max: usize },
    #[error("{field} = {value} must be a positive finite number")]
    NotPositive { field: &'static str, value: f64 },
    #[error("{field} = {value} must be a finite number, 0 or more")]
    Negative { field: &'static str, value: f64 },
    #[error(
        "no line-abreast formation of {robots} robots fits: the camera would have to reach {least_m:.3} m (it reaches {max_m:.3} m)"
    )]
    NeedsRange {
        robots: usize,
        least_m: f64,
        max_m: f64,
    },
    #[error(
        "no formation of {robots} robots fits the {view_deg:.1} deg view with these margins at any range"
    )]
    NoFit { robots: usize, view_deg: f64 },
}

/// Largest team the design (and the team file) takes.
pub const MAX_DESIGN_ROBOTS: usize = 8;

/// Grid of the search, in metres: a millimetre is below what a robot holds.
const STEP_M: f64 = 0.001;
/// Spacings are searched up to this many times the least.
const SPACING_SPAN: f64 = 3.0;
/// Distances are searched up to this, whatever the camera's range.
const FARTHEST_M: f64 = 5.0;
/// Distances are rounded up to this.
const ROUNDING_M: f64 = 1e-4;
/// Halvings of [0, FARTHEST_M]: a nanometre.
const BISECTIONS: usize = 33;

impl DesignProblem {
    pub(super) fn check(&self) -> Result<(), DesignError> {
        if !(2..=MAX_DESIGN_ROBOTS).contains(&self.robots) {
            return Err(DesignError::TeamSize {
                robots: self.robots,
                max: MAX_DESIGN_ROBOTS,
            });
        }
        for (field, value) in [
            ("field_of_view_rad", self.field_of_view_rad),
            ("max_range_m", self.max_range_m),
            ("bearing_sigma_rad", self.bearing_sigma_rad),
            ("min_spacing_m", self.min_spacing_m),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(DesignError::NotPositive { field, value });
            }
        }
        for (field, value) in [
            ("min_range_m", self.min_range_m),
            ("formation_error_m", self.formation_error_m),
            ("target_radius_m", self.target_radius_m),
            ("heading_margin_rad", self.heading_margin_rad),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(DesignError::Negative { field, value });
            }
        }
        if let Some(value) = self.turn_radius_m
            && !(value.is_finite() && value > 0.0)
        {
            return Err(DesignError::NotPositive {
                field: "turn_radius_m",
                value,
            });
        }
        Ok(())
    }

    /// The margin a robot at range `range_m` needs beyond its bearing.
    pub fn required_margin_rad(&self, range_m: f64) -> f64 {
        self.heading_margin_rad
            + (self.formation_error_m / range_m).atan()
            + (self.target_radius_m / range_m).atan()
    }

    /// Evenly spaced offsets, leftmost first.
    pub fn offsets_m(&self, spacing_m: f64) -> Vec<f64> {
        let middle = 0.5 * (self.robots as f64 - 1.0);
        (0..self.robots)
            .rev()
            .map(|k| (k as f64 - middle) * spacing_m)
            .collect()
    }

    /// Whether every robot keeps its view and near-range margins at `distance_m`
    /// (the far range is checked apart: it is what the least range is about).
    fn holds_view(&self, offsets: &[f64], distance_m: f64) -> bool {
        let half_view = 0.5 * self.field_of_view_rad;
        offsets.iter().all(|&offset| {
            let range = distance_m.hypot(offset);
            let bearing = offset.abs().atan2(distance_m);
            bearing + self.required_margin_rad(range) <= half_view
                && range - self.formation_error_m >= self.min_range_m
        })
    }

    fn score(&self, spacing_m: f64, distance_m: f64) -> Option<Design> {
        let offsets = self.offsets_m(spacing_m);
        if !self.holds_view(&offsets, distance_m) {
            return None;
        }
        let observers: Vec<_> = offsets
            .iter()
            .map(|&offset| (Point2::new(-offset, 0.0), self.bearing_sigma_rad))
            .collect();
        let bound_m = crb_rms(&observers, &Point2::new(0.0, distance_m))?;
        let outer = offsets.iter().fold(0.0_f64, |a, o| a.max(o.abs()));
        let outer_range = distance_m.hypot(outer);
        let required = self.required_margin_rad(outer_range);
        Some(Design {
            shape: Shape::Abreast,
            spacing_m,
            distance_m,
            distances_m: vec![distance_m; offsets.len()],
            offsets_m: offsets,
            bound_m,
            required_margin_rad: required,
            margin_rad: 0.5 * self.field_of_view_rad - outer.atan2(distance_m),
            needed_range_m: outer_range + self.formation_error_m,
        })
    }

    fn spacing_count(&self) -> usize {
        ((SPACING_SPAN - 1.0) * self.min_spacing_m / STEP_M).ceil() as usize
    }

    fn spacing(&self, index: usize) -> f64 {
        self.min_spacing_m + index as f64 * STEP_M
    }

    /// The nearest distance at which `offsets` hold the view and near range: each
    /// constraint only loosens as the robots fall back, so a bisection finds it.
    fn nearest_distance_m(&self, offsets: &[f64]) -> Option<f64> {
        if !self.holds_view(offsets, FARTHEST_M) {
            return None;
        }
        let (mut near, mut far) = (0.0, FARTHEST_M);
        for _ in 0..BISECTIONS {
            let middle = 0.5 * (near + far);
            if self.holds_view(offsets, middle) {
                far = middle;
            } else {
                near = middle;
            }
        }
        // Rounded up to a tenth of a millimetre, for a scenario file to state: a
        // hair farther only loosens.
        Some((far / ROUNDING_M).ceil() * ROUNDING_M)
    }

    /// Every formation searched that holds the view and near range and needs no more
    /// camera range than `reach_m`: for each spacing on the grid, the nearest
    /// distance that holds and the grid of distances beyond it.
    fn candidates(&self, reach_m: f64) -> impl Iterator<Item = Design> + '_ {
        (0..=self.spacing_count())
            .map(move |i| self.spacing(i))
            .flat_map(move |spacing| {
                let nearest = self.nearest_distance_m(&self.offsets_m(spacing));
                let farther = nearest.map_or(0, |d| ((FARTHEST_M - d) / STEP_M) as usize);
                (0..=farther)
                    .map_while(move |j| {
                        let distance = nearest? + j as f64 * STEP_M;
                        self.score(spacing, distance)
                    })
                    .take_while(move |design| design.needed_range_m <= reach_m)
            })
    }

    /// The camera range the team needs at least: the least `needed_range_m` of any
    /// formation that holds the view. None when none does at any range.
    pub fn least_range_m(&self) -> Result<Option<f64>, DesignError> {
        self.check()?;
        // The range grows with the distance: the nearest of each spacing is enough.
        Ok((0..=self.spacing_count())
            .filter_map(|i| {
                let spacing = self.spacing(i);
                let distance = self.nearest_distance_m(&self.offsets_m(spacing))?;
                self.score(spacing, distance)
            })
            .map(|design| design.needed_range_m)
            .min_by(f64::total_cmp))
    }

    /// The formation with the smallest bound that the camera holds.
    pub fn best(&self) -> Result<Design, DesignError> {
        self.check()?;
        let best = self
            .candidates(self.max_range_m)
            .min_by(|a, b| a.bound_m.total_cmp(&b.bound_m));
        match (best, self.least_range_m()?) {
            (Some(design), _) => Ok(design),
            (None, Some(least_m)) => Err(DesignError::NeedsRange {
                robots: self.robots,
                least_m,
                max_m: self.max_range_m,
            }),
            (None, None) => Err(DesignError::NoFit {
                robots: self.robots,
                view_deg: self.field_of_view_rad.to_degrees(),
            }),
        }
    }
}

/// The default scenario's K213 (its view and noise) with the design's default
/// margins, reaching `max_range_m`: the problem the tests design for.
#[cfg(test)]
pub(crate) fn test_problem(robots: usize, max_range_m: f64) -> DesignProblem {
    DesignProblem {
        robots,
        field_of_view_rad: 36f64.to_radians(),
        min_range_m: 0.05,
        max_range_m,
        bearing_sigma_rad: crate::estimation::uniform_sigma(0.02),
        min_spacing_m: 0.08,
        formation_error_m: 0.01,
        target_radius_m: 0.005,
        heading_margin_rad: 1f64.to_radians(),
        turn_radius_m: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimation::pair_crb_rms;
    use approx::assert_relative_eq;

    fn k213(robots: usize) -> DesignProblem {
        test_problem(robots, 0.25)
    }

    #[test]
    fn the_pair_design_is_the_tightest_spacing_at_the_nearest_distance_the_margin_allows() {
        let problem = k213(2);
        let design = problem.best().expect("a pair fits the K213");
        assert_relative_eq!(design.spacing_m, 0.08, epsilon = 1e-9);
        assert_eq!(design.offsets_m, vec![0.04, -0.04]);
        // The outer robot's margin is used up to within the grid: a millimetre nearer
        // does not hold.
        assert!(design.margin_rad >= design.required_margin_rad);
        assert!(
            problem
                .score(design.spacing_m, design.distance_m - STEP_M)
                .is_none()
        );
        // The bound is the pair's closed form there.
        let sigma = problem.bearing_sigma_rad;
        let pair = pair_crb_rms(
            (Point2::new(-0.04, 0.0), sigma),
            (Point2::new(0.04, 0.0), sigma),
            &Point2::new(0.0, design.distance_m),
        )
        .expect("regular");
        assert_relative_eq!(design.bound_m, pair, epsilon = 1e-12);
        // And it beats the shipped p = 0.09 m, d = 0.20 m (7.82 mm).
        assert!(design.bound_m < 7.5e-3, "{design:?}");
    }

    #[test]
    fn a_larger_margin_costs_bound() {
        let tight = k213(2).best().expect("fits");
        let loose = DesignProblem {
            formation_error_m: 0.02,
            ..k213(2)
        }
        .best()
        .expect("fits");
        assert!(loose.distance_m > tight.distance_m);
        assert!(loose.bound_m > tight.bound_m);
    }

    #[test]
    fn a_minimum_range_holds_the_robots_back_with_the_formation_error_to_spare() {
        let problem = DesignProblem {
            min_range_m: 0.22,
            ..k213(2)
        };
        let design = problem.best().expect("fits");
        let nearest = design
            .offsets_m
            .iter()
            .map(|o| design.distance_m.hypot(*o))
            .fold(f64::INFINITY, f64::min);
        // The near range binds (the view alone allows d = 0.182 m), up to the 1 mm
        // grid of spacings: held back, the robots spread wider to keep their angle.
        assert!(nearest - 0.01 >= 0.22, "{design:?}");
        assert!(nearest - 0.01 < 0.22 + 2e-3, "{design:?}");
        assert!(design.spacing_m > 0.08, "{design:?}");
    }

    #[test]
    fn margins_grow_as_the_robots_close_in() {
        let problem = k213(2);
        assert!(problem.required_margin_rad(0.1) > problem.required_margin_rad(0.2));
        assert_relative_eq!(
            problem.required_margin_rad(1e12),
            problem.heading_margin_rad,
            epsilon = 1e-9
        );
        // Each term: 1 deg, the 1 cm formation error and the 5 mm target at 0.2 m.
        assert_relative_eq!(
            problem.required_margin_rad(0.2),
            1f64.to_radians() + 0.05f64.atan() + 0.025f64.atan(),
            epsilon = 1e-15
        );
    }

    #[test]
    fn larger_teams_need_more_range_than_the_k213_has() {
        let error = k213(4).best().expect_err("four do not fit 25 cm");
        let DesignError::NeedsRange { least_m, .. } = error else {
            panic!("{error:?}");
        };
        // Line abreast at 0.08 m: the outer pair is 0.12 m off the midline.
        assert!(least_m > 0.4 && least_m < 0.55, "{least_m}");
        let wide = DesignProblem {
            max_range_m: least_m,
            ..k213(4)
        };
        let design = wide.best().expect("fits with that range");
        assert!(design.needed_range_m <= least_m);
        assert_eq!(design.offsets_m.len(), 4);
        assert_eq!(wide.least_range_m().expect("valid"), Some(least_m));
    }

    #[test]
    fn offsets_are_even_and_centred() {
        let problem = k213(3);
        assert_eq!(problem.offsets_m(0.1), vec![0.1, 0.0, -0.1]);
        let four = k213(4).offsets_m(0.08);
        assert_relative_eq!(four[0], 0.12, epsilon = 1e-12);
        assert_relative_eq!(four[3], -0.12, epsilon = 1e-12);
        assert_relative_eq!(four[1] - four[2], 0.08, epsilon = 1e-12);
    }

    #[test]
    fn impossible_problems_are_refused_with_the_reason() {
        assert!(matches!(
            k213(1).best(),
            Err(DesignError::TeamSize { robots: 1, .. })
        ));
        assert!(matches!(
            k213(9).best(),
            Err(DesignError::TeamSize { robots: 9, .. })
        ));
        let narrow = DesignProblem {
            heading_margin_rad: 20f64.to_radians(),
            turn_radius_m: None,
            ..k213(2)
        };
        assert!(matches!(narrow.best(), Err(DesignError::NoFit { .. })));
        let negative = DesignProblem {
            formation_error_m: -0.01,
            ..k213(2)
        };
        assert!(matches!(
            negative.best(),
            Err(DesignError::Negative {
                field: "formation_error_m",
                ..
            })
        ));
        let nan = DesignProblem {
            bearing_sigma_rad: f64::NAN,
            ..k213(2)
        };
        assert!(matches!(
            nan.best(),
            Err(DesignError::NotPositive {
                field: "bearing_sigma_rad",
                ..
            })
        ));
    }
}
