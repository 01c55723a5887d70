//! Formation design beyond line abreast: each robot at its own distance behind the
//! target (an arc of slots), found by a search over a grid of places around it.
//!
//! Every robot heads where the target goes, so each one's bearing alpha_i lies in the
//! camera's half view, with the margin of [`super::design`] at its own range r_i. A
//! place is (alpha, r) seen from the target; two places must keep the bodies apart
//! (`min_spacing_m`) and neither robot may stand on the other's line of sight to the
//! target ([`LINE_OF_SIGHT_CLEARANCE_M`]: the camera would see its body instead).
//!
//! The search places the robots one at a time, each where it lowers the bound most,
//! then moves each in turn to its best place given the others until none improves
//! (coordinate descent) on a grid of [`ANGLE_STEP_RAD`] by [`RANGE_STEP_M`], from the
//! best line abreast, from the best pair with the rest added greedily, and from
//! [`RESTARTS`] random teams (a fixed seed: the same design every time). It is not
//! proven optimal: a local search with restarts.

use super::design::{Design, DesignError, DesignProblem, Shape};
use super::formation::LINE_OF_SIGHT_CLEARANCE_M;
use crate::estimation::crb_rms;
use crate::geometry::{Point2, Vector2};

/// The grid: a quarter degree of bearing and a millimetre of range are below what a
/// robot holds.
const ANGLE_STEP_RAD: f64 = 0.25 * std::f64::consts::PI / 180.0;
const RANGE_STEP_M: f64 = 0.002;
/// Rounds of coordinate descent at most (each moves every robot once).
const MAX_ROUNDS: usize = 30;
/// Kept beyond the bodies' and lines of sight's limits, m: a design written to a
/// scenario file in micrometres still holds them.
const SLACK_M: f64 = 1e-5;
/// Random starts of the search, and draws to fill each at most.
const RESTARTS: usize = 200;
const DRAWS_PER_START: usize = 20_000;
/// A move must lower the bound by this share to count: the grid's last digits are
/// not worth a round.
const IMPROVEMENT: f64 = 1e-9;

/// A robot's place seen from the target, and where that puts it in the formation's
/// frame (x to the left of the heading, y ahead; the target at the origin).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Place {
    /// The robot's relative bearing to the target.
    alpha_rad: f64,
    range_m: f64,
    at: Point2<f64>,
}

impl Place {
    fn new(alpha_rad: f64, range_m: f64) -> Self {
        // A robot at lateral offset l and distance b behind sees the target at
        // alpha = atan2(-l, b).
        let offset = -range_m * alpha_rad.sin();
        let behind = range_m * alpha_rad.cos();
        Self {
            alpha_rad,
            range_m,
            at: Point2::new(offset, -behind),
        }
    }

    fn offset_m(&self) -> f64 {
        self.at.x
    }

    fn distance_m(&self) -> f64 {
        -self.at.y
    }
}

impl DesignProblem {
    /// The margin a robot at `place` keeps for the target's turns when the
    /// formation's midpoint is `reference_m` behind the target.
    fn turn_margin_rad(&self, place: &Place, reference_m: Option<f64>) -> f64 {
        match (self.turn_radius_m, reference_m) {
            (Some(radius), Some(reference)) => {
                ((place.distance_m() - reference).abs() / radius).atan()
            }
            _ => 0.0,
        }
    }

    /// Whether a robot at `place` keeps its view margins on its own (the grid of
    /// [`Self::places`] keeps the ranges).
    fn holds_place(&self, place: &Place, reference_m: Option<f64>) -> bool {
        place.alpha_rad.abs()
            + self.required_margin_rad(place.range_m)
            + self.turn_margin_rad(place, reference_m)
            <= 0.5 * self.field_of_view_rad
    }

    /// Whether two places keep the bodies apart and each other's lines of sight clear.
    fn compatible(&self, a: &Place, b: &Place) -> bool {
        (a.at - b.at).norm() >= self.min_spacing_m + SLACK_M
            && line_of_sight_clear(a, b)
            && line_of_sight_clear(b, a)
    }

    /// Every place on the grid that holds on its own, nearest first.
    fn places(&self, reference_m: Option<f64>) -> Vec<Place> {
        let half = 0.5 * self.field_of_view_rad;
        let angles = (half / ANGLE_STEP_RAD).floor() as i64;
        let near = self.min_range_m + self.formation_error_m;
        let far = self.max_range_m - self.formation_error_m;
        if far < near {
            return Vec::new();
        }
        let ranges = ((far - near) / RANGE_STEP_M).floor() as i64;
        let mut places = Vec::new();
        for j in 0..=ranges {
            let range = near + j as f64 * RANGE_STEP_M;
            for i in -angles..=angles {
                let place = Place::new(i as f64 * ANGLE_STEP_RAD, range);
                if range > 0.0 && self.holds_place(&place, reference_m) {
                    places.push(place);
                }
            }
        }
        places
    }

    fn bound_of(&self, team: &[Place]) -> Option<f64> {
        let observers: Vec<(Point2<f64>, f64)> = team
            .iter()
            .map(|p| (p.at, self.bearing_sigma_rad))
            .collect();
        crb_rms(&observers, &Point2::origin())
    }

    /// The best place for one more robot beside `others`, and the bound with it.
    fn best_addition(&self, places: &[Place], others: &[Place]) -> Option<(Place, f64)> {
        let mut team: Vec<Place> = others.to_vec();
        // No place holds (the margins leave no range): no addition, not a panic.
        team.push(*places.first()?);
        let mut best: Option<(Place, f64)> = None;
        for place in places {
            if !others.iter().all(|o| self.compatible(o, place)) {
                continue;
            }
            *team.last_mut()? = *place;
            // One robot alone has no bound: the nearest place comes first.
            let bound = if others.is_empty() {
                place.range_m
            } else {
                match self.bound_of(&team) {
                    Some(bound) => bound,
                    None => continue,
                }
            };
            if best.is_none_or(|(_, b)| bound < b) {
                best = Some((*place, bound));
            }
        }
        best
    }

    /// The formation with each robot at its own distance that has the smallest bound
    /// the search finds (see the module note), or why none fits.
    pub fn best_arc(&self) -> Result<Design, DesignError> {
        self.check()?;
        let (team, bound) = self.search_arc(None)?;
        if self.turn_radius_m.is_none() {
            return Ok(self.arc_design(team, bound, None));
        }
        // The turns' margin depends on where the midpoint is: take the straight
        // design's, then search again keeping that margin about it.
        let reference = midway(&team);
        let (team, bound) = self.search_arc(Some(reference))?;
        Ok(self.arc_design(team, bound, Some(reference)))
    }

    /// The search of the module note, each robot keeping the turns' margin about a
    /// midpoint `reference_m` behind the target (when given).
    fn search_arc(&self, reference_m: Option<f64>) -> Result<(Vec<Place>, f64), DesignError> {
        let places = self.places(reference_m);
        let no_fit = || DesignError::NoFit {
            robots: self.robots,
            view_deg: self.field_of_view_rad.to_degrees(),
        };
        // Starts: the best line abreast of the whole team (it fits whenever line
        // abreast does), and the best pair side by side with the rest added where
        // each lowers the bound most, and that from nothing. The best descent wins.
        let as_places = |design: &Design| -> Vec<Place> {
            design
                .offsets_m
                .iter()
                .zip(&design.distances_m)
                .map(|(&offset, &distance)| {
                    Place::new((-offset).atan2(distance), distance.hypot(offset))
                })
                .collect()
        };
        let mut starts: Vec<Vec<Place>> = Vec::new();
        if let Ok(abreast) = self.best() {
            starts.push(as_places(&abreast));
        }
        if let Ok(pair) = (DesignProblem { robots: 2, ..*self }).best() {
            starts.push(as_places(&pair));
        }
        starts.push(Vec::new());
        starts.extend(self.random_starts(&places));
        let mut best: Option<(Vec<Place>, f64)> = None;
        for mut team in starts {
            team.truncate(self.robots);
            while team.len() < self.robots {
                match self.best_addition(&places, &team) {
                    Some((place, _)) => team.push(place),
                    None => break,
                }
            }
            if team.len() < self.robots {
                continue;
            }
            let Some(start_bound) = self.bound_of(&team) else {
                continue;
            };
            let bound = self.descend(&places, &mut team, start_bound);
            if best.as_ref().is_none_or(|(_, b)| bound < *b) {
                best = Some((team, bound));
            }
        }
        best.ok_or_else(no_fit)
    }

    /// [`RESTARTS`] teams of places drawn at random (compatible with those drawn
    /// before), from a fixed seed: the descent from the other starts stops in a local
    /// best (four robots: 11.3 mm, against 9.5 from the best of these).
    fn random_starts(&self, places: &[Place]) -> Vec<Vec<Place>> {
        let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut draw = |n: usize| {
            // xorshift64: deterministic and good enough to spread starts.
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state % n as u64) as usize
        };
        let mut starts = Vec::new();
        if places.is_empty() {
            return starts;
        }
        for _ in 0..RESTARTS {
            let mut team: Vec<Place> = Vec::with_capacity(self.robots);
            for _ in 0..DRAWS_PER_START {
                if team.len() == self.robots {
                    break;
                }
                let place = places[draw(places.len())];
                if team.iter().all(|other| self.compatible(other, &place)) {
                    team.push(place);
                }
            }
            if team.len() == self.robots {
                starts.push(team);
            }
        }
        starts
    }

    /// Moves each robot in turn to its best place given the others until none
    /// improves; returns the bound reached.
    fn descend(&self, places: &[Place], team: &mut [Place], mut bound: f64) -> f64 {
        for _ in 0..MAX_ROUNDS {
            let mut moved = false;
            for index in 0..team.len() {
                let others: Vec<Place> = team
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j != index)
                    .map(|(_, p)| *p)
                    .collect();
                if let Some((place, better)) = self.best_addition(places, &others)
                    && better < bound * (1.0 - IMPROVEMENT)
                {
                    team[index] = place;
                    bound = better;
                    moved = true;
                }
            }
            if !moved {
                break;
            }
        }
        bound
    }

    fn arc_design(&self, mut team: Vec<Place>, bound_m: f64, reference_m: Option<f64>) -> Design {
        // Leftmost first, as line abreast lists them.
        team.sort_by(|a, b| b.offset_m().total_cmp(&a.offset_m()));
        let half = 0.5 * self.field_of_view_rad;
        let tightest = team
            .iter()
            .min_by(|a, b| {
                let slack = |p: &Place| {
                    half - p.alpha_rad.abs()
                        - self.required_margin_rad(p.range_m)
                        - self.turn_margin_rad(p, reference_m)
                };
                slack(a).total_cmp(&slack(b))
            })
            .copied();
        let mut spacing_m = f64::INFINITY;
        for (i, a) in team.iter().enumerate() {
            for b in &team[i + 1..] {
                spacing_m = spacing_m.min((a.at - b.at).norm());
            }
        }
        Design {
            shape: Shape::Arc,
            spacing_m,
            distance_m: reference_m.unwrap_or_else(|| midway(&team)),
            offsets_m: team.iter().map(Place::offset_m).collect(),
            distances_m: team.iter().map(Place::distance_m).collect(),
            bound_m,
            required_margin_rad: tightest.map_or(0.0, |p| {
                self.required_margin_rad(p.range_m) + self.turn_margin_rad(&p, reference_m)
            }),
            margin_rad: tightest.map_or(half, |p| half - p.alpha_rad.abs()),
            needed_range_m: team.iter().map(|p| p.range_m).fold(0.0, f64::max)
                + self.formation_error_m,
        }
    }
}

/// Halfway between the nearest and the farthest slot behind the target: the
/// formation's midpoint there leaves the least any slot stands ahead of or behind it.
fn midway(team: &[Place]) -> f64 {
    let nearest = team
        .iter()
        .map(Place::distance_m)
        .fold(f64::INFINITY, f64::min);
    let farthest = team.iter().map(Place::distance_m).fold(0.0, f64::max);
    0.5 * (nearest + farthest)
}

/// Whether `blocker` stands clear of `robot`'s line of sight to the target (at the
/// origin): only a robot between the two can hide it.
fn line_of_sight_clear(robot: &Place, blocker: &Place) -> bool {
    let line: Vector2<f64> = -robot.at.coords;
    let length_sq = line.norm_squared();
    if length_sq == 0.0 {
        return true;
    }
    let from_robot = blocker.at - robot.at;
    let along = from_robot.dot(&line) / length_sq;
    if along <= 0.0 || along >= 1.0 {
        return true;
    }
    (from_robot - along * line).norm() >= LINE_OF_SIGHT_CLEARANCE_M + SLACK_M
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::{FormationConfig, Role};

    fn camera(robots: usize, max_range_m: f64) -> DesignProblem {
        crate::planning::design::test_problem(robots, max_range_m)
    }

    /// The design's slots as roles, checked as a team file would be.
    fn check_as_team(problem: &DesignProblem, design: &Design) -> Result<(), String> {
        let formation = FormationConfig {
            separation_m: 0.09,
            target_distance_m: design.distance_m,
        };
        let robots: Vec<(u8, crate::planning::Slot)> = design
            .offsets_m
            .iter()
            .zip(&design.distances_m)
            .enumerate()
            .map(|(i, (&offset_m, &distance_m))| {
                let role = Role::Slot {
                    offset_m,
                    distance_m,
                };
                (i as u8 + 1, role.slot(&formation))
            })
            .collect();
        formation
            .check_feasible(
                &robots,
                0.5 * problem.field_of_view_rad,
                design.required_margin_rad - 1e-6,
                (problem.min_range_m, problem.max_range_m),
            )
            .map_err(|e| e.to_string())
    }

    #[test]
    fn four_robots_on_an_arc_beat_four_side_by_side_and_every_slot_holds() {
        let problem = camera(4, 0.55);
        let abreast = problem.best().expect("four side by side fit 0.55 m");
        let arc = problem.best_arc().expect("four on an arc fit");
        assert_eq!(arc.shape, Shape::Arc);
        assert_eq!(arc.offsets_m.len(), 4);
        assert!(
            arc.bound_m < 0.75 * abreast.bound_m,
            "arc {:.2} mm, abreast {:.2} mm",
            arc.bound_m * 1e3,
            abreast.bound_m * 1e3
        );
        // The bound is the one of the slots it lists.
        let places: Vec<Place> = arc
            .offsets_m
            .iter()
            .zip(&arc.distances_m)
            .map(|(&l, &b)| Place::new((-l).atan2(b), l.hypot(b)))
            .collect();
        let bound = problem.bound_of(&places).expect("regular");
        assert!((bound - arc.bound_m).abs() < 1e-12);
        for (i, a) in places.iter().enumerate() {
            assert!(problem.holds_place(a, None), "{a:?}");
            assert!(a.range_m - problem.formation_error_m >= problem.min_range_m - 1e-12);
            for b in &places[i + 1..] {
                assert!(problem.compatible(a, b), "{a:?} {b:?}");
            }
        }
        assert!(arc.margin_rad >= arc.required_margin_rad - 1e-12);
        assert!(arc.needed_range_m <= problem.max_range_m + 1e-12);
        check_as_team(&problem, &arc).expect("the team file's own check agrees");
    }

    #[test]
    fn on_turns_every_slot_keeps_the_margin_of_its_heading_offset() {
        let straight = camera(4, 0.55);
        let turning = DesignProblem {
            turn_radius_m: Some(0.8),
            ..straight
        };
        let half = 0.5 * straight.field_of_view_rad;
        let slack = |design: &Design| {
            design
                .offsets_m
                .iter()
                .zip(&design.distances_m)
                .map(|(&l, &b)| {
                    let place = Place::new((-l).atan2(b), l.hypot(b));
                    let turn = ((b - design.distance_m).abs() / 0.8).atan();
                    half - place.alpha_rad.abs()
                        - straight.required_margin_rad(place.range_m)
                        - turn
                })
                .fold(f64::INFINITY, f64::min)
        };
        // A slot 0.1 m behind the midpoint on 0.8 m turns: atan(0.1 / 0.8).
        let behind = Place::new(0.0, 0.4);
        assert!(
            (turning.turn_margin_rad(&behind, Some(0.3)) - (0.1f64 / 0.8).atan()).abs() < 1e-12
        );
        assert_eq!(turning.turn_margin_rad(&behind, None), 0.0);
        assert_eq!(straight.turn_margin_rad(&behind, Some(0.3)), 0.0);
        let kept = turning.best_arc().expect("fits with the turns");
        assert!(slack(&kept) >= -1e-12, "{kept:?}");
        // Designed for straight paths, some slot would run out of view on the turns,
        // and the smaller bound is what that margin costs.
        let free = straight.best_arc().expect("fits");
        assert!(slack(&free) < -0.01, "{free:?}");
        assert!(free.bound_m < kept.bound_m);
        assert!(matches!(
            DesignProblem {
                turn_radius_m: Some(0.0),
                ..straight
            }
            .best_arc(),
            Err(DesignError::NotPositive {
                field: "turn_radius_m",
                ..
            })
        ));
    }

    #[test]
    fn the_search_reaches_the_bounds_it_was_measured_at() {
        // The search is deterministic (a fixed seed): these are its results when it
        // was written, kept so that a weaker search shows (40 random starts reached
        // 10.4 mm for four robots on straight paths).
        let straight = camera(4, 0.55).best_arc().expect("fits");
        assert!(straight.bound_m <= 9.68e-3, "{straight:?}");
        let turning = DesignProblem {
            turn_radius_m: Some(0.8),
            ..camera(4, 0.55)
        }
        .best_arc()
        .expect("fits");
        assert!(turning.bound_m <= 11.19e-3, "{turning:?}");
        // A pair gains from one robot nearer than the other on straight paths.
        let pair = camera(2, 0.25).best_arc().expect("fits");
        assert!(pair.bound_m <= 6.83e-3, "{pair:?}");
        let nearest = pair
            .distances_m
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        let farthest = pair.distances_m.iter().copied().fold(0.0, f64::max);
        assert!(farthest - nearest > 0.03, "{pair:?}");
    }

    #[test]
    fn the_camera_s_ranges_hold_the_slots_with_the_formation_error_to_spare() {
        // The nearest the robots may come binds: every slot stays a formation error
        // beyond it, the nearest within the grid's step of that.
        let near = DesignProblem {
            min_range_m: 0.2,
            ..camera(2, 0.4)
        };
        let design = near.best_arc().expect("fits");
        let ranges: Vec<f64> = design
            .offsets_m
            .iter()
            .zip(&design.distances_m)
            .map(|(l, b)| l.hypot(*b))
            .collect();
        let nearest = ranges.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(nearest >= 0.21 - 1e-12, "{ranges:?}");
        assert!(nearest < 0.21 + RANGE_STEP_M, "{ranges:?}");
        // And the farthest: four robots in 0.45 m keep their farthest slot 1 cm in.
        let short = camera(4, 0.45).best_arc().expect("fits");
        assert!(short.needed_range_m <= 0.45 + 1e-12, "{short:?}");
        assert!(
            short.needed_range_m > 0.45 - 0.05,
            "the range binds: {short:?}"
        );
        assert!(short.bound_m > camera(4, 0.55).best_arc().expect("fits").bound_m);
    }

    #[test]
    fn a_pair_on_an_arc_is_no_worse_than_the_pair_side_by_side() {
        let problem = camera(2, 0.25);
        let abreast = problem.best().expect("the K213 holds a pair");
        let arc = problem.best_arc().expect("and on an arc");
        assert!(arc.bound_m <= abreast.bound_m + 1e-12);
        check_as_team(&problem, &arc).expect("feasible");
    }

    #[test]
    fn a_robot_on_another_s_line_of_sight_is_refused() {
        let front = Place::new(0.1, 0.2);
        let behind = Place::new(0.1, 0.35);
        assert!(!line_of_sight_clear(&behind, &front));
        assert!(
            line_of_sight_clear(&front, &behind),
            "only the nearer hides"
        );
        let aside = Place::new(0.1 + 0.3, 0.35);
        assert!(line_of_sight_clear(&aside, &front));
        assert!(!camera(2, 0.55).compatible(&front, &behind));
        // Bodies: more than the least spacing apart, by the slack a file's rounding
        // takes.
        let problem = camera(2, 0.55);
        let left = Place::new(0.0, 0.3);
        let apart = |gap: f64| Place {
            at: left.at + Vector2::new(gap, 0.0),
            ..left
        };
        assert!(!problem.compatible(&left, &apart(problem.min_spacing_m)));
        assert!(problem.compatible(&left, &apart(problem.min_spacing_m + 2.0 * SLACK_M)));
    }

    #[test]
    fn a_camera_too_short_for_the_team_is_refused() {
        assert!(matches!(
            camera(3, 0.12).best_arc(),
            Err(DesignError::NoFit { robots: 3, .. })
        ));
    }
}
