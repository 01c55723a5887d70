//! What a robot drives while the events hold (no estimate good enough to plan on):
//! seeing the target, it keeps it in view and closes in; not seeing it, it searches
//! (see [`crate::planning::search`]) around the best guess it has.

use super::RobotTracker;
use super::config::RobotIdentity;
use super::events::TrackerEvent;
use super::plan::largest_sigma;
use crate::bearing::NoTarget;
use crate::control::VirtualVehicle;
use crate::estimation::{BearingRay, TargetEstimate};
use crate::geometry::{Point2, Pose, direction, unit, wrap_angle};
use crate::planning::search::{along_ray, around_estimate, around_sighting};
use crate::planning::{SearchBasis, SearchConfig, SearchGoal, Sweep};
use crate::time::{Span, Time};

/// How far a robot that sees the target before any plan closes in on it (by its
/// odometry, so a world that waits for the team to start, or wheels that do not turn,
/// do not use it up), and at what share of the search's approach speed (4 cm/s by
/// default: 2 s of it).
pub(super) const CREEP_DISTANCE_M: f64 = 0.08;
pub(super) const CREEP_SHARE: f64 = 0.5;
/// A searching robot drives towards a prediction it faces farther than this share of
/// its camera's range (10 cm of 25): facing it and not seeing it, the target is
/// most likely farther than predicted (a single robot's bearings leave the range to
/// the prior), and the view's near part is where it is not.
const APPROACH_BEYOND: f64 = 0.4;
/// Before a plan, a drive to keep the formation's distance to an estimate stops
/// short of this share of that distance if held for [`SAFE_HOLD`].
const APPROACH_TO_SHARE: f64 = 0.5;
/// A faulty serial line was seen to leave 3.2 s between cycles, and a command held
/// 3 s at the approach speed would cross the whole camera range.
const SAFE_HOLD: Span = Span::from_millis(3000);
/// Before a plan, commands are sized as if held at least this long.
const CAUTIOUS_HOLD: Span = Span::from_millis(1000);
/// A search turns at most this share of the camera's view in one command's hold.
const SWEEP_PER_HOLD: f64 = 0.5;

/// This robot's place among the team's radio ids in ascending order.
fn place_in_team(identity: &RobotIdentity) -> usize {
    identity
        .teammates
        .iter()
        .filter(|(id, _)| *id < identity.id)
        .count()
}

/// What the search keeps between cycles.
#[derive(Debug)]
pub(super) struct Search {
    /// What the current search looks around, while this robot searches.
    basis: Option<SearchBasis>,
    sweep: Sweep,
    /// The heading of the first step: where the initial search starts from.
    start_heading: Option<f64>,
    /// Where this robot was when it first saw the target while the events hold.
    seen_while_holding_from: Option<Point2<f64>>,
}

impl Search {
    pub(super) fn new(identity: &RobotIdentity) -> Self {
        Self {
            basis: None,
            sweep: Sweep::new(place_in_team(identity)),
            start_heading: None,
            seen_while_holding_from: None,
        }
    }

    /// Keeps the first step's heading.
    pub(super) fn note_start_heading(&mut self, heading: f64) {
        self.start_heading.get_or_insert(heading);
    }
}

impl RobotTracker {
    /// Speed and turn rate while this robot searches (see [`crate::planning::search`]),
    /// or while it sees the target before there is a plan; None when the plan steers.
    pub(super) fn search_turn(
        &mut self,
        now: Time,
        pose: &Pose,
        bearing: &Result<f64, NoTarget>,
        estimate: Option<&TargetEstimate>,
        events: &mut Vec<TrackerEvent>,
    ) -> Option<(f64, f64)> {
        if !self.config.search.enabled {
            return None;
        }
        let config = self.search_config_for_hold();
        if let Ok(alpha) = bearing {
            self.search.basis = None;
            return self.close_in_before_plan(now, pose, *alpha, &config);
        }
        self.search_unseen(now, pose, estimate, &config, events)
    }

    /// The search's configuration with its turn slowed for the current hold: a turn
    /// that may stand for a whole stall must not sweep the view past directions it
    /// never looked in, nor swing far past its aim.
    fn search_config_for_hold(&self) -> SearchConfig {
        let mut config = self.config.search;
        config.turn_rate_rad_s = config.turn_rate_rad_s.min(
            SWEEP_PER_HOLD * self.config.camera.field_of_view_rad / self.cycles.hold.seconds(),
        );
        config
    }

    /// Seen, with no plan yet: keep the target in view while the team's estimate
    /// forms. Before any fix, close in slowly for a moment: the robots start behind
    /// the target, which may be about to leave the camera's range. Only for a moment:
    /// without a fix the range is unknown, and a target that stands still must not be
    /// driven into.
    fn close_in_before_plan(
        &mut self,
        now: Time,
        pose: &Pose,
        alpha: f64,
        config: &SearchConfig,
    ) -> Option<(f64, f64)> {
        if !self.plan.holding {
            self.search.seen_while_holding_from = None;
            return None;
        }
        let hold_s = self.cycles.hold.seconds();
        // Sized for a stall the loop may not have met yet: this is the start (or a
        // restart), and one held turn must not carry the target out of view.
        let cautious_s = hold_s.max(CAUTIOUS_HOLD.as_secs_f64());
        let turn = self.centring_turn(alpha, config.turn_rate_rad_s, cautious_s);
        let speed = match self.placed_estimate(now) {
            Some(estimate) => {
                self.speed_keeping_distance(pose, &estimate, config, hold_s, cautious_s)
            }
            // Even when a teammate sees it too: its bearings may come too late to pair.
            None => self.creep_speed(pose, config),
        };
        Some((speed, turn))
    }

    /// Aim at the middle of the view, not at the formation's bearing: with no plan
    /// there is no formation to keep, and the middle leaves half the view either side
    /// for a turn that a stalled link holds longer than meant.
    fn centring_turn(&self, alpha: f64, rate: f64, cautious_s: f64) -> f64 {
        let (_, bearing_gain) =
            VirtualVehicle::gains_for_period(&self.config.controller, cautious_s);
        (bearing_gain * alpha).clamp(-rate, rate)
    }

    /// Placed but with no velocity yet: keep the formation's distance to it, never
    /// backing away (a target coming closer passes by). Closing to the middle of the
    /// camera's range instead leaves more room for a stall, but the formation then has
    /// to fall back once planned, which costs more.
    fn speed_keeping_distance(
        &self,
        pose: &Pose,
        estimate: &TargetEstimate,
        config: &SearchConfig,
        hold_s: f64,
        cautious_s: f64,
    ) -> f64 {
        let offset = estimate.position - pose.position;
        let range = offset.norm();
        let wanted = self.formation_range_m();
        // The velocity is too uncertain to plan on, and the filter's estimate of it
        // lags a target that walks off: the creep is assumed instead, since the robots
        // were set out behind the target. Kept on the distance alone, the robot would
        // trail a 3 cm/s target by its speed over the gain (6 cm), out of the camera's
        // range. Against a target that stands, it settles nearer than the formation's
        // distance (by the creep over the gain) until the velocity is known. Only at
        // the start: a target lost later may be going anywhere.
        let feed_forward = if self.plan.ever_planned {
            0.0
        } else {
            CREEP_SHARE * config.approach_speed_mps
        };
        let gain = VirtualVehicle::along_gain_for_period(&self.config.controller, cautious_s);
        (gain * (range - wanted) + feed_forward)
            .min(self.safe_approach_mps(range, hold_s))
            .clamp(0.0, config.approach_speed_mps)
    }

    /// The creep towards a target seen with no estimate, over [`CREEP_DISTANCE_M`]
    /// from where this robot first saw it.
    fn creep_speed(&mut self, pose: &Pose, config: &SearchConfig) -> f64 {
        let from = *self
            .search
            .seen_while_holding_from
            .get_or_insert(pose.position);
        if (pose.position - from).norm() < CREEP_DISTANCE_M {
            CREEP_SHARE * config.approach_speed_mps
        } else {
            0.0
        }
    }

    /// The fastest drive towards an estimate `range_m` away that, held for the longer
    /// of `hold_s` and [`SAFE_HOLD`], stops [`APPROACH_TO_SHARE`] of the formation's
    /// distance short of it.
    fn safe_approach_mps(&self, range_m: f64, hold_s: f64) -> f64 {
        let closest = APPROACH_TO_SHARE * self.formation_range_m();
        (range_m - closest).max(0.0) / hold_s.max(SAFE_HOLD.as_secs_f64())
    }

    /// Not seen: search while the events hold. A plan on a usable estimate steers on
    /// its prediction (pulled onto a teammate's bearing line) instead: the filter keeps
    /// it good while anyone sees the target, and once nobody does its covariance grows
    /// until the events hold.
    fn search_unseen(
        &mut self,
        now: Time,
        pose: &Pose,
        estimate: Option<&TargetEstimate>,
        config: &SearchConfig,
        events: &mut Vec<TrackerEvent>,
    ) -> Option<(f64, f64)> {
        if !self.plan.holding {
            self.search.basis = None;
            return None;
        }
        let lens = pose.position + self.config.camera.mount_offset_m * pose.forward();
        let teammate_ray = self
            .teammates
            .recent(now, self.timing.teammate_timeout)
            .filter_map(|r| r.frame.bearing.map(|alpha| self.ray(&r.frame.pose, alpha)))
            .next();
        let searchable = self.searchable_estimate(now, estimate, config);
        let (basis, goal) = self.search_goal(now, pose, lens, searchable, teammate_ray, config);
        if self.search.basis != Some(basis) {
            self.search.basis = Some(basis);
            self.search.sweep.aim(pose, goal);
            events.push(TrackerEvent::Searching { basis });
        }
        let turn = self.search.sweep.turn_rate(config, pose, goal);
        let approach = self.approach_speed(pose, lens, searchable, teammate_ray, config);
        Some((approach, turn))
    }

    /// A prediction is searched around however old, while its uncertainty is still
    /// smaller than the area a sweep covers.
    fn searchable_estimate<'a>(
        &self,
        now: Time,
        estimate: Option<&'a TargetEstimate>,
        config: &SearchConfig,
    ) -> Option<&'a TargetEstimate> {
        estimate.filter(|e| {
            e.position_covariance.map_or_else(
                || self.usable_estimate(now).is_some(),
                |c| largest_sigma(&c) <= config.max_sigma_m,
            )
        })
    }

    /// What to search around, best first: the prediction, a teammate's bearing, the
    /// start's likely direction, this robot's last sighting, or all round.
    fn search_goal(
        &mut self,
        now: Time,
        pose: &Pose,
        lens: Point2<f64>,
        searchable: Option<&TargetEstimate>,
        teammate_ray: Option<BearingRay>,
        config: &SearchConfig,
    ) -> (SearchBasis, SearchGoal) {
        let lost_for = self
            .sightings
            .lost_since
            .map(|since| (now - since).as_secs_f64());
        match (searchable, teammate_ray) {
            (Some(estimate), _) => (
                SearchBasis::Estimate,
                around_estimate(
                    config,
                    lens,
                    estimate.position,
                    estimate
                        .position_covariance
                        .map_or(0.0, |c| largest_sigma(&c)),
                    lost_for.unwrap_or(0.0),
                ),
            ),
            (None, Some(ray)) => (
                SearchBasis::TeammateBearing,
                along_ray(
                    lens,
                    ray.origin,
                    ray.bearing_rad,
                    self.config.camera.min_range_m,
                    self.config.camera.max_range_m,
                ),
            ),
            (None, None) if !self.sightings.ever_seen => {
                self.sweep_from_start(now, pose, config.turn_rate_rad_s)
            }
            (None, None) => self.search_own_sighting(lens, lost_for, config),
        }
    }

    /// Never seen by anyone yet: the robots were set out behind the target, so it is
    /// most likely where the formation puts it, at the desired bearing from the start
    /// heading; the sweep widens from there at half the turn `rate`, to all round.
    fn sweep_from_start(&mut self, now: Time, pose: &Pose, rate: f64) -> (SearchBasis, SearchGoal) {
        let start_heading = *self.search.start_heading.get_or_insert(pose.heading);
        let since_start = self
            .cycles
            .first
            .map_or(0.0, |first| (now - first).as_secs_f64());
        (
            SearchBasis::Sweep,
            SearchGoal::Around {
                centre_rad: wrap_angle(start_heading + self.desired_bearing_rad),
                half_width_rad: (0.5 * rate * since_start).min(std::f64::consts::PI),
            },
        )
    }

    /// Around where this robot last saw the target, lost `lost_for` seconds ago; with
    /// no such sighting, a sweep in this robot's sense.
    fn search_own_sighting(
        &self,
        lens: Point2<f64>,
        lost_for: Option<f64>,
        config: &SearchConfig,
    ) -> (SearchBasis, SearchGoal) {
        match (self.sightings.last_sighting, lost_for) {
            (Some(seen), Some(lost_for)) => (
                SearchBasis::OwnSighting,
                around_sighting(
                    config,
                    lens,
                    seen.origin,
                    seen.bearing_rad,
                    self.formation_range_m(),
                    lost_for,
                ),
            ),
            _ => (
                SearchBasis::Sweep,
                SearchGoal::Sweep {
                    sense: self.search.sweep.sense(),
                },
            ),
        }
    }

    /// Where the target most likely is: the prediction, or the middle of the stretch of
    /// a teammate's ray its camera reaches. Beyond this camera's reach it is driven
    /// towards (while the robot faces it), not only looked at.
    fn approach_speed(
        &self,
        pose: &Pose,
        lens: Point2<f64>,
        searchable: Option<&TargetEstimate>,
        teammate_ray: Option<BearingRay>,
        config: &SearchConfig,
    ) -> f64 {
        let camera = &self.config.camera;
        let likely = searchable.map(|estimate| estimate.position).or_else(|| {
            teammate_ray.map(|ray| {
                ray.origin + 0.5 * (camera.min_range_m + camera.max_range_m) * unit(ray.bearing_rad)
            })
        });
        likely
            .filter(|point| {
                let offset = point - lens;
                let facing = wrap_angle(direction(&offset) - pose.heading).abs()
                    <= 0.5 * camera.field_of_view_rad;
                facing && offset.norm() > APPROACH_BEYOND * camera.max_range_m
            })
            .map_or(0.0, |_| config.approach_speed_mps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tracker::test_support::*;
    use approx::assert_relative_eq;

    #[test]
    fn a_robot_that_alone_saw_the_target_leave_searches_where_it_left() {
        // No teammate frame, so no fix and no estimate: only this robot's own sight.
        // The right robot sweeps clockwise and the left anticlockwise by default; each
        // turns instead towards the edge its target left by.
        let search_after_losing = |mut robot: RobotTracker, alpha: f64| {
            let scan = scan_at(alpha);
            for i in 0..4 {
                step(&mut robot, 0.1 * f64::from(i), &scan, &[]);
            }
            let out = step(&mut robot, 0.4, &flat_scan(), &[]);
            assert!(
                out.events.iter().any(|e| matches!(
                    e,
                    TrackerEvent::Searching {
                        basis: SearchBasis::OwnSighting
                    }
                )),
                "{:?}",
                out.events
            );
            out.control.expect("a search turn").turn_rate_rad_s
        };
        let (left, right) = pair();
        assert!(search_after_losing(right, 0.28) > 0.0, "lost on the left");
        assert!(search_after_losing(left, -0.28) < 0.0, "lost on the right");
    }

    #[test]
    fn before_a_plan_the_robot_centres_the_target_with_a_turn_sized_for_a_stall() {
        // The left robot sees the target 0.1 rad right of its camera's middle: the
        // formation would have it further right still (turn left), but with no plan the
        // robot turns right, onto the middle. The turn is sized as if held for
        // CAUTIOUS_HOLD, and for longer after a longer gap (a stalled link).
        let turn_after = |gap_s: f64| {
            let (mut left, _) = pair();
            let scan = scan_at(-0.1);
            let period = left.timing().control_period.as_secs_f64();
            step(&mut left, 0.0, &scan, &[]);
            step(&mut left, gap_s, &scan, &[]);
            let out = step(&mut left, gap_s + period, &scan, &[]);
            assert!(out.plan.is_none() && left.plan.holding);
            let bearing = out.bearing.expect("seen");
            (out.control.expect("a turn").turn_rate_rad_s, bearing, left)
        };
        let period = pair().0.timing().control_period.as_secs_f64();
        let (regular, bearing, left) = turn_after(period);
        assert!(
            left.desired_bearing() < bearing,
            "the formation wants it further right"
        );
        assert!(regular < 0.0, "towards the middle: turn right");
        let config = &left.config().controller;
        let (_, cautious_gain) =
            VirtualVehicle::gains_for_period(config, CAUTIOUS_HOLD.as_secs_f64());
        assert_relative_eq!(regular, cautious_gain * bearing, epsilon = 1e-9);
        let (_, regular_gain) = VirtualVehicle::gains_for_period(config, period);
        assert!(cautious_gain < 0.5 * regular_gain);
        let (stalled, bearing, stalled_robot) = turn_after(2.0);
        let hold_s = stalled_robot.cycles.hold.seconds();
        assert!(hold_s > 1.9, "the 2 s gap is remembered: {hold_s}");
        let (_, held_gain) = VirtualVehicle::gains_for_period(config, hold_s);
        assert!(held_gain < 0.75 * cautious_gain);
        assert_relative_eq!(stalled, held_gain * bearing, epsilon = 1e-9);
    }

    #[test]
    fn placed_before_its_velocity_is_known_the_robot_keeps_the_formation_s_distance() {
        // Both robots see the target straight ahead of their midpoint: the first fix
        // places it, but its velocity is the filter's broad prior, so there is no plan
        // yet. Each robot closes on it, assuming it walks off at the creep, never
        // faster than a stalled link could hold safely.
        let speed_towards_after = |distance: f64, planned_before: bool| {
            let (mut left, mut right) = facing_pair();
            // As after a loss later in the run: the start is over.
            left.plan.ever_planned = planned_before;
            let (left_scan, right_scan) = scans_towards(Point2::new(0.0, distance));
            let l0 = step(&mut left, 0.0, &left_scan, &[]);
            let r0 = step(&mut right, 0.0, &right_scan, &[]);
            step(&mut right, 0.125, &right_scan, &[packet(1, &l0)]);
            let out = step(&mut left, 0.125, &left_scan, &[packet(2, &r0)]);
            assert_eq!(out.fixes.len(), 1);
            let estimate = out.estimate.expect("placed by the fix");
            let speed_sigma = largest_sigma(&estimate.velocity_covariance.expect("a filter"));
            assert!(speed_sigma > left.config().search.plan_below_speed_sigma_mps);
            assert!(
                out.plan.is_none() && left.plan.holding,
                "no plan on an unknown velocity"
            );
            let formation = &left.config().formation;
            let wanted = formation
                .target_distance_m
                .hypot(0.5 * formation.separation_m);
            let range = (estimate.position - out.pose.position).norm();
            let control = out.control.expect("a command");
            let gain = VirtualVehicle::along_gain_for_period(
                &left.config().controller,
                CAUTIOUS_HOLD.as_secs_f64(),
            );
            let creep = CREEP_SHARE * left.config().search.approach_speed_mps;
            let safe = (range - APPROACH_TO_SHARE * wanted) / SAFE_HOLD.as_secs_f64();
            (control.speed_mps, gain * (range - wanted) + creep, safe)
        };
        let speed_towards = |distance: f64| speed_towards_after(distance, false);
        // Nearer than the formation's distance, yet closing: the gap closed at the
        // gain for a cautious hold, plus the creep a target set out ahead is assumed
        // to walk off at.
        let (speed, wanted, safe) = speed_towards(0.15);
        assert!(wanted > 0.01 && wanted < safe, "{wanted} {safe}");
        assert_relative_eq!(speed, wanted, epsilon = 1e-9);
        // Farther: no faster than what a 3 s stall would hold short of the target.
        let (speed, wanted, safe) = speed_towards(0.24);
        assert!(safe > 0.01 && safe < wanted, "{wanted} {safe}");
        assert_relative_eq!(speed, safe, epsilon = 1e-9);
        // (Nearer than 15 cm the target leaves one of the two views: no fix.)
        // After a plan (a loss later in the run) no creep is assumed: nearer than the
        // formation's distance, the robot stands.
        let (speed, _, _) = speed_towards_after(0.15, true);
        assert_eq!(speed, 0.0);
    }

    #[test]
    fn a_searching_robot_drives_towards_an_estimate_it_faces_beyond_its_range_only() {
        // Blind, with an estimate the events hold on (its velocity is still the
        // prior's): the robot turns to it, and drives to it only while the camera
        // faces it and it lies beyond 40 % of the camera's range.
        let speed_with_estimate_at = |target: Point2<f64>| {
            let (mut left, _) = pair();
            left.estimator.observe_fix(Time::ZERO, target);
            let out = step(&mut left, 0.0, &flat_scan(), &[]);
            assert!(left.plan.holding, "no plan on the prior's velocity");
            out.control.expect("a search command").speed_mps
        };
        let approach = pair().0.config().search.approach_speed_mps;
        assert_eq!(speed_with_estimate_at(Point2::new(0.4, 0.0)), approach);
        assert_eq!(speed_with_estimate_at(Point2::new(0.03, 0.0)), 0.0, "near");
        assert_eq!(
            speed_with_estimate_at(Point2::new(0.08, 0.0)),
            approach,
            "just beyond"
        );
        assert_eq!(
            speed_with_estimate_at(Point2::new(-0.5, 0.0)),
            0.0,
            "behind"
        );
        assert_eq!(
            speed_with_estimate_at(Point2::new(0.0, 0.5)),
            0.0,
            "to the side"
        );
    }
}
