//! Looking for a target the robot does not see: where to point the camera, from what
//! the team knows, and how to sweep around it.
//!
//! In order of what is known:
//! 1. An estimate (the filter's, predicted to now) with its covariance: sweep around
//!    the bearing to the predicted position, the sweep widening with the estimate's
//!    uncertainty and with the time since the loss.
//! 2. A teammate's bearing: the target lies on that ray within the teammate's camera
//!    range; sweep across the stretch of the ray this robot's camera can reach.
//! 3. This robot's own last sighting, when nobody has a better one: the target left
//!    the view from there, so sweep around that direction, widening with time (a
//!    target lost at the left edge is to the left, whatever the robot's sweep sense).
//! 4. Nothing: turn in place, one 36 degree slice after another. Teammates turn in
//!    alternate directions (by their place in the team), so that between them they
//!    cover the circle in half the time; the first to see the target tells the others
//!    over the radio, which moves them to case 2.
//!
//! The robot turns in place while it searches, unless it faces its estimate, more than
//! 40 % of the camera's range (10 cm of 25) away, and does not see the target there:
//! then the target is most likely farther than predicted, and it drives towards it
//! while it looks. Nothing here assumes a team of two.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use crate::geometry::{Point2, Pose, direction, unit, wrap_angle};

#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SearchConfig {
    /// Off turns searching off: a robot that does not see the target holds still or
    /// steers on the prediction, as the paper's tracker does.
    pub enabled: bool,
    /// How fast the robot turns in place while searching, rad/s.
    pub turn_rate_rad_s: f64,
    /// How fast the sweep around a prediction widens with the time since the loss,
    /// rad/s (each side).
    pub widening_rad_per_s: f64,
    /// Formation planning starts when the estimate's position standard deviation
    /// (its larger axis) is below this, m.
    pub plan_below_sigma_m: f64,
    /// ... and its velocity's standard deviation (larger axis) below this, m/s: the
    /// formation heads where the target goes, so a velocity not yet known gives it no
    /// heading. Until then a robot that sees the target keeps it in the middle of its
    /// view and keeps the formation's distance to the estimate.
    pub plan_below_speed_sigma_mps: f64,
    /// A searching robot that faces its estimate (more than 40 % of its camera's range
    /// away) and does not see the target drives towards it at this speed, m/s.
    pub approach_speed_mps: f64,
    /// An estimate is searched around (however long ago its last bearing) while its
    /// position standard deviation is below this, m; beyond, the robot searches
    /// along a teammate's bearing or sweeps.
    pub max_sigma_m: f64,
}

impl Default for SearchConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            turn_rate_rad_s: 0.8,
            widening_rad_per_s: 0.1,
            plan_below_sigma_m: 0.05,
            plan_below_speed_sigma_mps: 0.015,
            approach_speed_mps: 0.08,
            max_sigma_m: 0.3,
        }
    }
}

/// What a search looks around.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SearchGoal {
    /// A global direction and how far either side of it to sweep, radians.
    Around {
        centre_rad: f64,
        half_width_rad: f64,
    },
    /// Turn in place all the way round, in this sense (+1 anticlockwise, -1 clockwise).
    Sweep { sense: f64 },
}

/// Which of the module documentation's cases a search is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum SearchBasis {
    Estimate,
    TeammateBearing,
    OwnSighting,
    Sweep,
}

impl std::fmt::Display for SearchBasis {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            SearchBasis::Estimate => "around the estimate",
            SearchBasis::TeammateBearing => "along a teammate's bearing",
            SearchBasis::OwnSighting => "where this robot last saw it",
            SearchBasis::Sweep => "sweeping (nobody sees the target)",
        })
    }
}

/// The goal around a predicted position with position standard deviation `sigma_m`,
/// `lost_for_s` after the loss.
pub fn around_estimate(
    config: &SearchConfig,
    lens: Point2<f64>,
    predicted: Point2<f64>,
    sigma_m: f64,
    lost_for_s: f64,
) -> SearchGoal {
    let offset = predicted - lens;
    let distance = offset.norm().max(1e-3);
    // Three standard deviations seen from the lens, then wider with time.
    let spread = (3.0 * sigma_m / distance).atan() + config.widening_rad_per_s * lost_for_s;
    SearchGoal::Around {
        centre_rad: direction(&offset),
        half_width_rad: spread.min(PI),
    }
}

/// The goal along a teammate's ray from `origin` at global bearing `bearing_rad`: the
/// target is between `min_range_m` and `max_range_m` from the teammate.
pub fn along_ray(
    lens: Point2<f64>,
    origin: Point2<f64>,
    bearing_rad: f64,
    min_range_m: f64,
    max_range_m: f64,
) -> SearchGoal {
    let along = unit(bearing_rad);
    let near = direction(&(origin + min_range_m * along - lens));
    let far = direction(&(origin + max_range_m * along - lens));
    let half = wrap_angle(far - near) / 2.0;
    SearchGoal::Around {
        centre_rad: wrap_angle(near + half),
        half_width_rad: half.abs(),
    }
}

/// The goal around where this robot last saw the target: on its ray from `origin` at
/// global bearing `bearing_rad`, `range_m` out (the formation's range: the camera gives
/// none), `lost_for_s` after the loss; the sweep widens with time from that direction.
pub fn around_sighting(
    config: &SearchConfig,
    lens: Point2<f64>,
    origin: Point2<f64>,
    bearing_rad: f64,
    range_m: f64,
    lost_for_s: f64,
) -> SearchGoal {
    let seen_at = origin + range_m * unit(bearing_rad);
    SearchGoal::Around {
        centre_rad: direction(&(seen_at - lens)),
        half_width_rad: (config.widening_rad_per_s * lost_for_s.max(0.0)).min(PI),
    }
}

/// Remembers which way the sweep turns between cycles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sweep {
    sense: f64,
}

impl Sweep {
    /// Robots alternate their first sense by their place in the team.
    pub fn new(place_in_team: usize) -> Self {
        Self {
            sense: if place_in_team.is_multiple_of(2) {
                1.0
            } else {
                -1.0
            },
        }
    }

    pub fn sense(&self) -> f64 {
        self.sense
    }

    /// A search that begins around a direction turns towards it first: the robot
    /// was most likely just looking past it (a target lost at the left edge of the
    /// view is to the left), and turning away first costs a whole sweep.
    pub fn aim(&mut self, pose: &Pose, goal: SearchGoal) {
        if let SearchGoal::Around { centre_rad, .. } = goal {
            let off = wrap_angle(pose.heading - centre_rad);
            if off != 0.0 {
                self.sense = -off.signum();
            }
        }
    }

    /// The turn rate that sweeps `goal` from `pose`, whose camera sees `half_view_rad`
    /// either side of its heading. Around a direction, the robot turns towards it,
    /// then back and forth until the camera's edge has passed either side of the
    /// goal's half width.
    pub fn turn_rate(&mut self, config: &SearchConfig, pose: &Pose, goal: SearchGoal) -> f64 {
        let rate = config.turn_rate_rad_s;
        match goal {
            SearchGoal::Sweep { sense } => sense * rate,
            SearchGoal::Around {
                centre_rad,
                half_width_rad,
            } => {
                let off = wrap_angle(pose.heading - centre_rad);
                // The heading swings to where the goal's edge reaches the middle of the
                // view: wider sweeps see beyond it with the rest of the view.
                let swing = half_width_rad.min(PI);
                if off > swing {
                    self.sense = -1.0;
                } else if off < -swing {
                    self.sense = 1.0;
                }
                // Pointing at a narrow goal: turn onto it and stay.
                if swing < 1e-3 {
                    return (-off * 4.0).clamp(-rate, rate);
                }
                self.sense * rate
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sweep_reverses_at_either_edge_of_its_goal() {
        let config = SearchConfig::default();
        let goal = SearchGoal::Around {
            centre_rad: 1.0,
            half_width_rad: 0.4,
        };
        let mut sweep = Sweep::new(0);
        // Past the left edge: turn right, and keep turning right inside the band.
        let left = Pose::new(0.0, 0.0, 1.5);
        assert_eq!(
            sweep.turn_rate(&config, &left, goal),
            -config.turn_rate_rad_s
        );
        assert!(sweep.turn_rate(&config, &Pose::new(0.0, 0.0, 1.0), goal) < 0.0);
        // Past the right edge: back to the left.
        let right = Pose::new(0.0, 0.0, 0.5);
        assert!(sweep.turn_rate(&config, &right, goal) > 0.0);
        assert!(sweep.turn_rate(&config, &Pose::new(0.0, 0.0, 1.0), goal) > 0.0);
    }

    #[test]
    fn a_search_starts_by_turning_towards_its_goal() {
        let config = SearchConfig::default();
        let goal = |centre_rad| SearchGoal::Around {
            centre_rad,
            half_width_rad: 0.6,
        };
        // Robot 0 sweeps anticlockwise and robot 1 clockwise by default; inside the
        // band either would turn its own way. Aimed, both turn towards the centre.
        let pose = Pose::new(0.0, 0.0, 1.0);
        for place in [0, 1] {
            let mut sweep = Sweep::new(place);
            sweep.aim(&pose, goal(1.3));
            assert!(sweep.turn_rate(&config, &pose, goal(1.3)) > 0.0, "{place}");
            sweep.aim(&pose, goal(0.7));
            assert!(sweep.turn_rate(&config, &pose, goal(0.7)) < 0.0, "{place}");
        }
        // A whole-circle sweep has no direction to aim at: its sense is kept.
        let mut sweep = Sweep::new(1);
        sweep.aim(&pose, SearchGoal::Sweep { sense: 1.0 });
        assert_eq!(sweep.sense(), -1.0);
    }

    #[test]
    fn a_sweep_turns_at_the_search_rate_and_a_narrow_goal_is_turned_onto() {
        let config = SearchConfig::default();
        let rate = config.turn_rate_rad_s;
        let pose = Pose::new(0.0, 0.0, 1.0);
        let mut sweep = Sweep::new(0);
        assert_eq!(
            sweep.turn_rate(&config, &pose, SearchGoal::Sweep { sense: -1.0 }),
            -rate
        );
        assert_eq!(
            sweep.turn_rate(&config, &pose, SearchGoal::Sweep { sense: 1.0 }),
            rate
        );
        // A goal too narrow to sweep: turn onto it, in proportion near it.
        let narrow = |centre_rad| SearchGoal::Around {
            centre_rad,
            half_width_rad: 0.0,
        };
        assert!((sweep.turn_rate(&config, &pose, narrow(1.1)) - 0.4).abs() < 1e-12);
        assert!((sweep.turn_rate(&config, &pose, narrow(0.95)) + 0.2).abs() < 1e-12);
        assert_eq!(sweep.turn_rate(&config, &pose, narrow(2.0)), rate);
        assert_eq!(sweep.turn_rate(&config, &pose, narrow(1.0)), 0.0);
    }

    #[test]
    fn each_basis_says_what_it_searches_on() {
        assert_eq!(SearchBasis::Estimate.to_string(), "around the estimate");
        assert_eq!(
            SearchBasis::TeammateBearing.to_string(),
            "along a teammate's bearing"
        );
        assert_eq!(
            SearchBasis::OwnSighting.to_string(),
            "where this robot last saw it"
        );
        assert_eq!(
            SearchBasis::Sweep.to_string(),
            "sweeping (nobody sees the target)"
        );
    }

    #[test]
    fn teammates_sweep_in_opposite_senses() {
        assert_eq!(Sweep::new(0).sense(), 1.0);
        assert_eq!(Sweep::new(1).sense(), -1.0);
        assert_eq!(Sweep::new(2).sense(), 1.0);
    }

    #[test]
    fn the_sweep_around_an_estimate_widens_with_uncertainty_and_time() {
        let config = SearchConfig::default();
        let lens = Point2::new(0.0, 0.0);
        let target = Point2::new(0.0, 0.2);
        let width = |sigma, t| match around_estimate(&config, lens, target, sigma, t) {
            SearchGoal::Around {
                centre_rad,
                half_width_rad,
            } => {
                assert!((centre_rad - PI / 2.0).abs() < 1e-12);
                half_width_rad
            }
            other => panic!("{other:?}"),
        };
        // Three standard deviations seen from 20 cm, then 0.1 rad/s wider.
        assert!((width(0.01, 0.0) - (0.03f64 / 0.2).atan()).abs() < 1e-12);
        assert!((width(0.01, 2.0) - ((0.03f64 / 0.2).atan() + 0.2)).abs() < 1e-12);
        assert!(width(0.01, 0.0) < width(0.05, 0.0));
        assert!(width(0.01, 0.0) < width(0.01, 3.0));
        assert!((width(0.0, 2.0) - 0.2).abs() < 1e-12);
    }

    #[test]
    fn an_own_sighting_is_searched_from_where_it_was_seen_widening_with_time() {
        let config = SearchConfig::default();
        // Seen from (0.1, 0) straight ahead (+y); the robot has since moved to the
        // origin: the direction is to the seen point 0.2 m out, not the old bearing.
        let goal = |lost_for_s| {
            around_sighting(
                &config,
                Point2::new(0.0, 0.0),
                Point2::new(0.1, 0.0),
                PI / 2.0,
                0.2,
                lost_for_s,
            )
        };
        let SearchGoal::Around {
            centre_rad,
            half_width_rad,
        } = goal(0.0)
        else {
            panic!("{:?}", goal(0.0));
        };
        assert!((centre_rad - 0.2f64.atan2(0.1)).abs() < 1e-12);
        assert_eq!(half_width_rad, 0.0);
        let SearchGoal::Around { half_width_rad, .. } = goal(3.0) else {
            panic!("{:?}", goal(3.0));
        };
        assert!((half_width_rad - 3.0 * config.widening_rad_per_s).abs() < 1e-12);
        let SearchGoal::Around { half_width_rad, .. } = goal(1e3) else {
            panic!("{:?}", goal(1e3));
        };
        assert_eq!(half_width_rad, PI);
    }

    #[test]
    fn a_teammate_ray_is_searched_over_the_stretch_its_camera_reaches() {
        // The teammate at (0.1, 0) sees the target straight ahead (+y), 5 to 25 cm out.
        let goal = along_ray(
            Point2::new(0.0, 0.0),
            Point2::new(0.1, 0.0),
            PI / 2.0,
            0.05,
            0.25,
        );
        let SearchGoal::Around {
            centre_rad,
            half_width_rad,
        } = goal
        else {
            panic!("{goal:?}");
        };
        let near = direction(&nalgebra::Vector2::new(0.1, 0.05));
        let far = direction(&nalgebra::Vector2::new(0.1, 0.25));
        assert!((centre_rad - (near + far) / 2.0).abs() < 1e-12);
        assert!((half_width_rad - (far - near) / 2.0).abs() < 1e-12);
    }
}
