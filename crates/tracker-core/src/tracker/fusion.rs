//! This robot's and its teammates' bearings into the estimator: each bearing fused as it
//! comes, teammates' bearings paired by time with this robot's (remembered for that)
//! into fixes, and an estimate that no fix started started from bearings taken apart
//! or from one bearing alone.

use std::collections::VecDeque;

use super::RobotTracker;
use super::config::Timing;
use super::events::TrackerEvent;
use super::team_ids::TeamIds;
use super::teammates::{TeammateReport, Witness};
use crate::estimation::{
    BearingOutcome, BearingRay, NoFix, RangePrior, triangulate_least_squares, triangulate_pair,
};
use crate::geometry::{Point2, Pose, wrap_angle};
use crate::time::{Span, Time};

/// How long the robot remembers its own bearings, to pair them with late messages, at
/// least: a teammate's frame as old as `tracker.max_frame_age_s` must still find its
/// partner.
const OWN_HISTORY: Span = Span::from_millis(2000);
/// A teammate's first frame is checked against the estimate only if a fix updated it
/// this recently ...
const WITNESS_ESTIMATE_AGE: Span = Span::from_millis(1000);
/// ... and it is this sure of the target's position (1 sigma): a vaguer one could
/// refuse a teammate that is right.
const WITNESS_MAX_SIGMA_M: f64 = 0.1;
/// This robot's own bearings refused in a row after which the estimate is dropped.
const OWN_REFUSALS_TO_RESTART: u32 = 3;
/// Refinement passes of the N-robot least-squares fix.
const LEAST_SQUARES_ITERATIONS: usize = 2;

/// A triangulated fix and the bearings it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct FixRecord {
    pub time: Time,
    pub position: Point2<f64>,
    /// Radio ids whose bearings went into it, own first.
    pub robots: TeamIds,
}

/// One of this robot's cycles: when, where, and its bearing if it saw the target.
#[derive(Debug, Clone, Copy)]
pub(super) struct OwnSample {
    pub(super) time: Time,
    pub(super) pose: Pose,
    pub(super) bearing: Option<f64>,
}

/// This robot's recent samples in time order, to pair with teammates' late bearings.
pub(super) struct OwnHistory {
    samples: VecDeque<OwnSample>,
    /// How far back samples are kept.
    keep: Span,
    pairing_tolerance: Span,
    interpolation_gap: Span,
}

impl OwnHistory {
    fn new(timing: &Timing) -> Self {
        Self {
            samples: VecDeque::new(),
            keep: OWN_HISTORY.max(timing.max_frame_age + timing.pairing_tolerance),
            pairing_tolerance: timing.pairing_tolerance,
            interpolation_gap: timing.interpolation_gap,
        }
    }

    pub(super) fn remember(&mut self, sample: OwnSample) {
        self.samples.push_back(sample);
        while let Some(oldest) = self.samples.front() {
            if sample.time - oldest.time > self.keep {
                self.samples.pop_front();
            } else {
                break;
            }
        }
    }

    /// Whether a remembered sample saw the target: a robot that has never seen the
    /// target has not lost it.
    pub(super) fn has_bearing(&self) -> bool {
        self.samples.iter().any(|s| s.bearing.is_some())
    }

    /// Own sample nearest to `time`, if within the pairing tolerance; else the two
    /// around it interpolated to `time`, if close enough together and both saw the
    /// target.
    pub(super) fn sample_at(&self, time: Time) -> Option<OwnSample> {
        self.samples
            .iter()
            .min_by_key(|s| (s.time - time).abs())
            .filter(|s| (s.time - time).abs() <= self.pairing_tolerance)
            .copied()
            .or_else(|| self.interpolated_sample_at(time))
    }

    fn interpolated_sample_at(&self, time: Time) -> Option<OwnSample> {
        // The history is in time order.
        let after_index = self.samples.iter().position(|s| s.time > time)?;
        let before = self.samples.get(after_index.checked_sub(1)?)?;
        let after = self.samples.get(after_index)?;
        let gap = after.time - before.time;
        if gap > self.interpolation_gap {
            return None;
        }
        let (Some(from), Some(to)) = (before.bearing, after.bearing) else {
            return None;
        };
        let w = (time - before.time).as_secs_f64() / gap.as_secs_f64();
        let position = before.pose.position + w * (after.pose.position - before.pose.position);
        let heading =
            before.pose.heading + w * wrap_angle(after.pose.heading - before.pose.heading);
        Some(OwnSample {
            time,
            pose: Pose::new(position.x, position.y, wrap_angle(heading)),
            bearing: Some(from + w * wrap_angle(to - from)),
        })
    }

    fn iter(&self) -> impl Iterator<Item = &OwnSample> {
        self.samples.iter()
    }
}

/// What the fusion keeps between cycles.
pub(super) struct Fusion {
    pub(super) own: OwnHistory,
    /// Fixes beyond the camera's range from a robot whose bearing made them.
    fixes_out_of_range: u64,
    /// This robot's own bearings the estimator refused in a row.
    own_refusals_in_a_row: u32,
    /// Since when a bearing (own or a teammate's) has been at hand with no estimate.
    sighted_unstarted_since: Option<Time>,
    /// Scratch space kept between steps: fresh teammate reports and one fix's rays.
    fresh: Vec<TeammateReport>,
    rays: Vec<BearingRay>,
}

impl Fusion {
    pub(super) fn new(timing: &Timing) -> Self {
        Self {
            own: OwnHistory::new(timing),
            fixes_out_of_range: 0,
            own_refusals_in_a_row: 0,
            sighted_unstarted_since: None,
            fresh: Vec::new(),
            rays: Vec::new(),
        }
    }

    pub(super) fn fixes_out_of_range(&self) -> u64 {
        self.fixes_out_of_range
    }
}

impl RobotTracker {
    /// The bearing as a ray from the lens, which sits ahead of the turning axis.
    pub(super) fn ray(&self, pose: &Pose, alpha: f64) -> BearingRay {
        BearingRay {
            origin: pose.position + self.config.camera.mount_offset_m * pose.forward(),
            bearing_rad: wrap_angle(pose.heading + alpha),
            sigma_rad: self.config.bearing_sigma_rad,
        }
    }

    /// What this robot sees now, for checking a teammate's first frame: its own ray
    /// (if it sees the target) and its estimate, if one was updated within the
    /// pairing of a few cycles and is confident.
    pub(super) fn witness(&self, now: Time, own_ray: Option<BearingRay>) -> Witness {
        let estimate = self
            .estimator
            .estimate_at(now)
            .filter(|_| {
                self.estimator
                    .last_fix_time()
                    .is_some_and(|fix| now - fix <= WITNESS_ESTIMATE_AGE)
            })
            .and_then(|e| {
                let covariance = e.position_covariance?;
                let sigma_m = covariance.trace().max(0.0).sqrt();
                (sigma_m <= WITNESS_MAX_SIGMA_M).then_some((e.position, sigma_m))
            });
        Witness {
            own_ray,
            estimate,
            max_range_m: self.config.camera.max_range_m,
            mount_offset_m: self.config.camera.mount_offset_m,
            bearing_sigma_rad: self.config.bearing_sigma_rad,
        }
    }

    /// Gives the estimator one bearing; one the filter refuses is said. This robot's
    /// own refused [`OWN_REFUSALS_TO_RESTART`] times in a row drop the estimate.
    pub(super) fn observe_bearing(
        &mut self,
        time: Time,
        ray: BearingRay,
        robot: u8,
        events: &mut Vec<TrackerEvent>,
    ) {
        let outcome = self.estimator.observe_bearing(time, ray);
        if robot == self.identity.id {
            if outcome == BearingOutcome::Gated {
                self.fusion.own_refusals_in_a_row += 1;
                if self.fusion.own_refusals_in_a_row >= OWN_REFUSALS_TO_RESTART {
                    self.estimator.reset();
                    self.fusion.own_refusals_in_a_row = 0;
                }
            } else if outcome == BearingOutcome::Taken {
                self.fusion.own_refusals_in_a_row = 0;
            }
        }
        if matches!(outcome, BearingOutcome::Gated | BearingOutcome::TooLate) {
            events.push(TrackerEvent::BearingRefused {
                robot,
                time,
                outcome,
            });
        }
    }

    /// Pairs each teammate bearing that just arrived with this robot's bearing taken at
    /// the same time (and with any other teammate's of that time) into a fix.
    pub(super) fn triangulate_fresh(
        &mut self,
        now: Time,
        fixes: &mut Vec<FixRecord>,
        events: &mut Vec<TrackerEvent>,
    ) {
        let mut fresh = std::mem::take(&mut self.fusion.fresh);
        let mut rays = std::mem::take(&mut self.fusion.rays);
        self.teammates.take_fresh_into(&mut fresh, now);
        fresh.sort_by_key(|report| report.time);
        // Every bearing goes to the filter before any fix: a fix starts it only when
        // it has not started, and its rays must then not be fused a second time.
        for report in &fresh {
            if let Some(alpha) = report.frame.bearing {
                let ray = self.ray(&report.frame.pose, alpha);
                self.observe_bearing(report.time, ray, report.id, events);
            }
        }
        for report in &fresh {
            self.fix_at_time_of(report, &fresh, &mut rays, fixes, events);
        }
        if fixes.is_empty() {
            self.start_from_bearings_apart(&fresh, &mut rays);
        }
        fresh.clear();
        self.fusion.fresh = fresh;
        self.fusion.rays = rays;
    }

    /// The fix of `report`'s time, unless one of that time was made already: its
    /// bearing crossed with this robot's of that time and any other teammate's.
    fn fix_at_time_of(
        &mut self,
        report: &TeammateReport,
        fresh: &[TeammateReport],
        rays: &mut Vec<BearingRay>,
        fixes: &mut Vec<FixRecord>,
        events: &mut Vec<TrackerEvent>,
    ) {
        let tolerance = self.timing.pairing_tolerance;
        if fixes
            .iter()
            .any(|f| (f.time - report.time).abs() <= tolerance)
        {
            return;
        }
        let Some(own) = self.fusion.own.sample_at(report.time) else {
            return;
        };
        let Some(own_alpha) = own.bearing else {
            return;
        };
        let robots = self.rays_at_time_of(report, fresh, &own, own_alpha, rays);
        if rays.len() < 2 {
            return;
        }
        match self.triangulate(rays) {
            Ok(position) => {
                self.estimator.observe_fix_rays(own.time, position, rays);
                fixes.push(FixRecord {
                    time: own.time,
                    position,
                    robots,
                });
            }
            Err(reason) => events.push(TrackerEvent::NoFix {
                time: own.time,
                reason,
            }),
        }
    }

    /// Into `rays`: this robot's ray of `own`, then that of `report` and of any other
    /// teammate's bearing of the same time (from this batch or its newest frame), one
    /// each. Returns whose rays they are.
    fn rays_at_time_of(
        &self,
        report: &TeammateReport,
        fresh: &[TeammateReport],
        own: &OwnSample,
        own_alpha: f64,
        rays: &mut Vec<BearingRay>,
    ) -> TeamIds {
        let tolerance = self.timing.pairing_tolerance;
        rays.clear();
        rays.push(self.ray(&own.pose, own_alpha));
        let mut robots = TeamIds::default();
        robots.insert(self.identity.id);
        let same_time = std::iter::once(report)
            .chain(fresh.iter())
            .chain(self.teammates.reports())
            .filter(|other| (other.time - report.time).abs() <= tolerance);
        for other in same_time {
            if robots.contains(other.id) {
                continue;
            }
            if let Some(alpha) = other.frame.bearing
                && robots.insert(other.id)
            {
                rays.push(self.ray(&other.frame.pose, alpha));
            }
        }
        robots
    }

    /// Where `rays` cross (two of them exactly, more by least squares), or why there
    /// is no fix.
    fn triangulate(&mut self, rays: &[BearingRay]) -> Result<Point2<f64>, NoFix> {
        let result = if rays.len() == 2 {
            triangulate_pair(&rays[0], &rays[1], self.config.min_crossing_sin)
                .map(|fix| fix.position)
        } else {
            triangulate_least_squares(rays, self.config.min_crossing_sin, LEAST_SQUARES_ITERATIONS)
        };
        result.and_then(|position| self.within_range(rays, position))
    }

    /// Starts an estimate that has not started from the teammate bearing and own
    /// bearing nearest each other in time, within `start_pairing_gap`
    /// ([`super::TrackerConfig::start_pairing_gap_s`]).
    fn start_from_bearings_apart(&mut self, fresh: &[TeammateReport], rays: &mut Vec<BearingRay>) {
        let gap = self.timing.start_pairing_gap;
        let Some(newest) = fresh.last() else {
            return;
        };
        if gap == Span::ZERO || self.estimator.has_estimate_at(newest.time) {
            return;
        }
        let nearest = fresh
            .iter()
            .filter_map(|report| Some((report, report.frame.bearing?)))
            .filter_map(|(report, alpha)| {
                let own = self
                    .fusion
                    .own
                    .iter()
                    .filter(|s| s.bearing.is_some())
                    .min_by_key(|s| (s.time - report.time).abs())?;
                let apart = (own.time - report.time).abs();
                (apart <= gap).then_some((report, alpha, *own, apart))
            })
            .min_by_key(|(_, _, _, apart)| *apart);
        let Some((report, alpha, own, apart)) = nearest else {
            return;
        };
        let Some(own_alpha) = own.bearing else {
            return;
        };
        rays.clear();
        rays.push(self.ray(&own.pose, own_alpha));
        rays.push(self.ray(&report.frame.pose, alpha));
        let position = triangulate_pair(&rays[0], &rays[1], self.config.min_crossing_sin)
            .ok()
            .map(|fix| fix.position)
            .filter(|&position| self.beyond_range(rays, position).is_none());
        if let Some(position) = position {
            // At the newer of the two: the bearings after it are fused onto it.
            let time = own.time.max(report.time);
            self.estimator
                .start_from_rays_apart(time, position, rays, apart);
        }
    }

    /// Starts an estimate that nothing else started from the newest bearing alone, own
    /// or a teammate's ([`super::TrackerConfig::start_alone_after_s`]): its range the
    /// formation's distance, spread over the camera's range.
    pub(super) fn start_alone(&mut self, now: Time) {
        let wait = self.timing.start_alone_after;
        if wait == Span::ZERO || self.estimator.has_estimate_at(now) {
            self.fusion.sighted_unstarted_since = None;
            return;
        }
        let own = self
            .fusion
            .own
            .iter()
            .filter_map(|s| Some((s.time, self.ray(&s.pose, s.bearing?))))
            .max_by_key(|(time, _)| *time);
        let teammate = self
            .teammates
            .reports()
            .filter_map(|r| Some((r.time, self.ray(&r.frame.pose, r.frame.bearing?))))
            .max_by_key(|(time, _)| *time);
        // The newer of the two; this robot's own on a tie.
        let newest = match (own, teammate) {
            (Some(own), Some(mate)) => Some(if mate.0 > own.0 { mate } else { own }),
            (own, mate) => own.or(mate),
        };
        let Some((time, ray)) = newest else {
            return;
        };
        let since = *self.fusion.sighted_unstarted_since.get_or_insert(now);
        if now - since < wait {
            return;
        }
        let camera = &self.config.camera;
        let range = RangePrior {
            mean_m: self
                .formation_range_m()
                .clamp(camera.min_range_m, camera.max_range_m),
            // A range uniform over the camera's.
            sigma_m: (camera.max_range_m - camera.min_range_m) / 12f64.sqrt(),
        };
        self.estimator.start_from_one_ray(time, &ray, range);
    }

    /// The fix, or why it is refused: it lies beyond the camera's range (with the
    /// gate's slack) from a robot whose bearing made it, which no camera could see.
    fn within_range(
        &mut self,
        rays: &[BearingRay],
        position: Point2<f64>,
    ) -> Result<Point2<f64>, NoFix> {
        if let Some(refusal) = self.beyond_range(rays, position) {
            self.fusion.fixes_out_of_range += 1;
            return Err(refusal);
        }
        Ok(position)
    }

    /// Why a crossing of these rays lies where no camera of theirs could see, if it does.
    fn beyond_range(&self, rays: &[BearingRay], position: Point2<f64>) -> Option<NoFix> {
        let limit = self.config.camera.max_range_m * self.config.range_gate_factor;
        let farthest = rays
            .iter()
            .map(|ray| (position - ray.origin).norm())
            .fold(0.0, f64::max);
        (farthest > limit).then_some(NoFix::BeyondRange {
            range_m: farthest,
            limit_m: limit,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::super::{RobotIdentity, StepOutput, TrackerConfig};
    use super::*;
    use crate::geometry::direction;
    use crate::planning::Role;
    use crate::robot::Scan;
    use crate::tracker::test_support::*;

    #[test]
    fn teammate_bearings_pair_by_time_into_the_geometric_fix() {
        // Robots 9 cm apart facing +y, the target 20 cm ahead of their midpoint.
        let (mut left, mut right) = facing_pair();
        let target = Point2::new(0.0, 0.2);
        let (left_scan, right_scan) = scans_towards(target);
        let l0 = step(&mut left, 0.0, &left_scan, &[]);
        let r0 = step(&mut right, 0.0, &right_scan, &[]);
        assert!(l0.fixes.is_empty(), "no teammate bearing yet");
        // Next cycle: each hears the other's frame from t = 0 and pairs it with its own
        // bearing of t = 0.
        let l1 = step(&mut left, 0.05, &left_scan, &[packet(2, &r0)]);
        let r1 = step(&mut right, 0.05, &right_scan, &[packet(1, &l0)]);
        for output in [&l1, &r1] {
            assert_eq!(output.fixes.len(), 1);
            let fix = &output.fixes[0];
            assert_eq!(fix.time, Time::ZERO);
            // Pixel rendering and frame quantisation leave well under a millimetre.
            assert!(
                (fix.position - target).norm() < 1e-3,
                "fix {:?}",
                fix.position
            );
        }
        assert_eq!(l1.fixes[0].robots.as_slice(), [1, 2]);
        assert_eq!(r1.fixes[0].robots.as_slice(), [2, 1]);
    }

    /// The left robot of [`facing_pair`] after both saw a still target 20 cm ahead for
    /// 3 s, sharing frames (its filter is sure of it): the robot, the target, the
    /// robot's scan of it and the time reached.
    fn sure_of_a_still_target() -> (RobotTracker, Point2<f64>, Scan, f64) {
        let (mut left, mut right) = facing_pair();
        let target = Point2::new(0.0, 0.2);
        let (left_scan, right_scan) = scans_towards(target);
        let (mut to_left, mut to_right) = (Vec::new(), Vec::new());
        let mut t = 0.0;
        while t < 3.0 {
            let l = step(&mut left, t, &left_scan, &to_left);
            let r = step(&mut right, t, &right_scan, &to_right);
            to_left = vec![packet(2, &r)];
            to_right = vec![packet(1, &l)];
            t += 0.05;
        }
        (left, target, left_scan, t)
    }

    #[test]
    fn an_estimate_that_refuses_this_robot_s_own_bearings_three_times_is_dropped() {
        let (mut left, target, _, t) = sure_of_a_still_target();
        assert!(
            left.estimator
                .estimate_at(Time::from_secs_f64(t).expect("time"))
                .is_some()
        );
        // Then this robot alone sees it 5 degrees off (the estimate was wrong, or the
        // target jumped): far outside the gate of a sure filter.
        let pose = Pose::new(-0.045, 0.0, std::f64::consts::FRAC_PI_2);
        let alpha = pose.relative_bearing_to(&target) + 5f64.to_radians();
        let moved = scan_at(alpha);
        let mut refused = Vec::new();
        for k in 0..8 {
            let output = step(&mut left, t + 0.05 * f64::from(k), &moved, &[]);
            refused.push(
                output
                    .events
                    .iter()
                    .any(|e| matches!(e, TrackerEvent::BearingRefused { robot: 1, .. })),
            );
        }
        // The first three are refused, and then the estimate is dropped, not the
        // bearings (the filter alone would refuse six before it starts again).
        assert_eq!(
            refused,
            [true, true, true, false, false, false, false, false]
        );
    }

    #[test]
    fn own_bearings_refused_between_taken_ones_do_not_drop_the_estimate() {
        let (mut left, target, left_scan, t) = sure_of_a_still_target();
        // Outliers between good bearings: each is refused, and none is the third in
        // a row.
        let pose = Pose::new(-0.045, 0.0, std::f64::consts::FRAC_PI_2);
        let outlier = scan_at(pose.relative_bearing_to(&target) + 5f64.to_radians());
        let mut refused = Vec::new();
        for k in 0..10 {
            let scan = if k % 2 == 0 { &outlier } else { &left_scan };
            let output = step(&mut left, t + 0.05 * f64::from(k), scan, &[]);
            refused.push(
                output
                    .events
                    .iter()
                    .any(|e| matches!(e, TrackerEvent::BearingRefused { robot: 1, .. })),
            );
        }
        let expected: Vec<bool> = (0..10).map(|k| k % 2 == 0).collect();
        assert_eq!(refused, expected);
    }

    #[test]
    fn a_frame_as_old_as_the_configured_age_still_finds_its_partner() {
        // With tracker.max_frame_age_s = 2.5, a frame 2.5 s late (a stalled link) is
        // accepted, and this robot still remembers its own bearing of that time.
        let heading = std::f64::consts::FRAC_PI_2;
        let make = |id, role, x, mate| {
            TrackerConfig {
                max_frame_age_s: 2.5,
                ..TrackerConfig::default()
            }
            .check(RobotIdentity {
                id,
                role,
                start: Pose::new(x, 0.0, heading),
                teammates: vec![mate],
            })
            .map(RobotTracker::new)
            .expect("valid configuration")
        };
        let mut left = make(1, Role::Left, -0.045, (2, Role::Right));
        let mut right = make(2, Role::Right, 0.045, (1, Role::Left));
        let target = Point2::new(0.0, 0.2);
        let (left_scan, right_scan) = scans_towards(target);
        let r0 = step(&mut right, 0.0, &right_scan, &[]);
        for i in 0..25 {
            step(&mut left, 0.1 * f64::from(i), &left_scan, &[]);
        }
        let late = step(&mut left, 2.5, &left_scan, &[packet(2, &r0)]);
        assert_eq!(late.fixes.len(), 1, "{:?}", late.events);
        assert_eq!(late.fixes[0].time, Time::ZERO);
        assert!((late.fixes[0].position - target).norm() < 1e-3);
    }

    /// The left robot's estimate after its bearings at 0 s and 1.2 s and, at 1.2 s,
    /// the right robot's frame of `teammate_s` (no own bearing within the pairing
    /// tolerance, and none on both sides within the interpolation gap).
    fn estimate_from_bearings_apart(
        start_pairing_gap_s: f64,
        teammate_s: f64,
        target: Point2<f64>,
    ) -> StepOutput {
        let heading = std::f64::consts::FRAC_PI_2;
        let config = TrackerConfig {
            start_pairing_gap_s,
            // Only the start from bearings apart, not from one alone.
            start_alone_after_s: 0.0,
            ..TrackerConfig::default()
        };
        let at = |x| Pose::new(x, 0.0, heading);
        let mut left = tracker_with(config.clone(), 1, Role::Left, at(-0.045), (2, Role::Right));
        let mut right = tracker_with(config, 2, Role::Right, at(0.045), (1, Role::Left));
        let (left_scan, right_scan) = scans_towards(target);
        step(&mut left, 0.0, &left_scan, &[]);
        let frame = step(&mut right, teammate_s, &right_scan, &[]);
        step(&mut left, 1.2, &left_scan, &[packet(2, &frame)])
    }

    #[test]
    fn with_no_pair_taken_together_bearings_apart_start_the_estimate_but_make_no_fix() {
        let target = Point2::new(0.01, 0.2);
        let out = estimate_from_bearings_apart(1.0, 0.6, target);
        assert!(out.fixes.is_empty(), "not a snapshot: {:?}", out.fixes);
        let estimate = out.estimate.expect("started from the two bearings");
        assert!(
            (estimate.position - target).norm() < 2e-3,
            "{:?}",
            estimate.position
        );
        // Wider than a fix's start by the target's possible move over the 0.6 s,
        // across a crossing of about 25 degrees: 0.05 m/s * 0.6 s / sin 25 deg.
        let sigma_x = estimate
            .position_covariance
            .expect("the filter's")
            .diagonal()
            .map(f64::sqrt);
        assert!(sigma_x.x > 0.06 && sigma_x.y > 0.06, "{sigma_x:?}");
        let (mut fixed, _) = facing_pair();
        let (left_scan, right_scan) = scans_towards(target);
        let (_, mut right) = facing_pair();
        step(&mut fixed, 0.0, &left_scan, &[]);
        let frame = step(&mut right, 0.0, &right_scan, &[]);
        let from_fix = step(&mut fixed, 0.05, &left_scan, &[packet(2, &frame)]);
        let fix_sigma = from_fix
            .estimate
            .and_then(|e| e.position_covariance)
            .expect("started from a fix")
            .diagonal()
            .map(f64::sqrt);
        assert!(fix_sigma.x < 0.01, "{fix_sigma:?}");
    }

    #[test]
    fn a_robot_that_alone_sees_the_target_starts_from_its_bearing_after_the_wait() {
        // No teammate's frame ever comes: after `start_alone_after_s` of sightings the
        // newest bearing starts the estimate, on that bearing at the formation's range.
        let heading = std::f64::consts::FRAC_PI_2;
        let target = Point2::new(0.0, 0.2);
        let (left_scan, _) = scans_towards(target);
        let (mut left, _) = facing_pair();
        let wait = left.config().start_alone_after_s;
        assert!(wait > 0.5, "{wait}");
        for k in 0..(wait * 10.0).round() as u32 {
            let out = step(&mut left, 0.1 * f64::from(k), &left_scan, &[]);
            assert!(
                out.estimate.is_none(),
                "started before the wait, at step {k}"
            );
        }
        // Exactly the wait after the first sighting: it starts.
        let out = step(&mut left, wait, &left_scan, &[]);
        let estimate = out.estimate.expect("started from its bearing alone");
        let pose = Pose::new(-0.045, 0.0, heading);
        let lens = pose.position + left.config().camera.mount_offset_m * pose.forward();
        let offset = estimate.position - lens;
        let seen = direction(&(target - lens));
        assert!(wrap_angle(direction(&offset) - seen).abs() < 0.02);
        assert!((offset.norm() - left.formation_range_m()).abs() < 1e-9);
        // 0 never starts from one bearing.
        let config = TrackerConfig {
            start_alone_after_s: 0.0,
            ..TrackerConfig::default()
        };
        let at = Pose::new(-0.045, 0.0, heading);
        let mut never = tracker_with(config, 1, Role::Left, at, (2, Role::Right));
        for k in 0..30 {
            let out = step(&mut never, 0.1 * f64::from(k), &left_scan, &[]);
            assert!(out.estimate.is_none());
        }
    }

    #[test]
    fn a_start_alone_takes_the_newer_bearing_and_spreads_the_range_over_the_camera_s() {
        // The left robot saw the target at 0 s only; the right robot's frame of 0.9 s
        // comes at 1 s. No pair (the start from bearings apart is off): the newer
        // bearing, the teammate's, starts the estimate on its ray.
        let heading = std::f64::consts::FRAC_PI_2;
        let target = Point2::new(0.0, 0.2);
        let (left_scan, right_scan) = scans_towards(target);
        let config = TrackerConfig {
            start_pairing_gap_s: 0.0,
            ..TrackerConfig::default()
        };
        let at = |x| Pose::new(x, 0.0, heading);
        let mut left = tracker_with(config.clone(), 1, Role::Left, at(-0.045), (2, Role::Right));
        let mut right = tracker_with(config, 2, Role::Right, at(0.045), (1, Role::Left));
        step(&mut left, 0.0, &left_scan, &[]);
        for k in 1..=9 {
            step(&mut left, 0.1 * f64::from(k), &flat_scan(), &[]);
        }
        let frame = step(&mut right, 0.9, &right_scan, &[]);
        let out = step(&mut left, 1.0, &flat_scan(), &[packet(2, &frame)]);
        let estimate = out.estimate.expect("started alone");
        let lens = at(0.045).position + left.config().camera.mount_offset_m * at(0.045).forward();
        let offset = estimate.position - lens;
        let along = offset / offset.norm();
        assert!(
            wrap_angle(direction(&offset) - direction(&(target - lens))).abs() < 0.02,
            "not on the teammate's ray: {:?}",
            estimate.position
        );
        // Along the ray, the camera's range as a uniform spread (grown by 0.1 s of the
        // prior speed since the teammate's bearing).
        let camera = &left.config().camera;
        let spread = (camera.max_range_m - camera.min_range_m) / 12f64.sqrt();
        let covariance = estimate.position_covariance.expect("the filter's");
        let along_variance = (along.transpose() * covariance * along)[(0, 0)];
        assert!(
            (along_variance / spread.powi(2) - 1.0).abs() < 0.02,
            "{along_variance} against {}",
            spread.powi(2)
        );
    }

    #[test]
    fn bearings_further_apart_than_the_gap_or_a_zero_gap_start_nothing() {
        let target = Point2::new(0.01, 0.2);
        // The right robot's bearing of 0.6 s is 0.6 s from either own one.
        assert!(
            estimate_from_bearings_apart(0.0, 0.6, target)
                .estimate
                .is_none()
        );
        assert!(
            estimate_from_bearings_apart(0.55, 0.6, target)
                .estimate
                .is_none()
        );
        assert!(
            estimate_from_bearings_apart(0.65, 0.6, target)
                .estimate
                .is_some()
        );
        // Rays crossing 1 m ahead, where no 25 cm camera saw the target: no start.
        let far = estimate_from_bearings_apart(1.0, 0.6, Point2::new(0.0, 1.0));
        assert!(far.estimate.is_none(), "{:?}", far.estimate);
    }

    #[test]
    fn a_fix_beyond_the_camera_s_range_is_refused_and_counted() {
        // The right robot's frame carries a bearing whose ray crosses the left robot's
        // 1 m ahead (nearly parallel rays): no 25 cm camera saw a target there.
        let (mut left, mut right) = facing_pair();
        let far = Point2::new(0.0, 1.0);
        let (left_scan, right_scan) = scans_towards(far);
        step(&mut left, 0.0, &left_scan, &[]);
        let r0 = step(&mut right, 0.0, &right_scan, &[]);
        // Not seeing the target at the moment the frame arrives, the left robot has
        // nothing to check the first frame against (a robot that sees it refuses the
        // crossing at once, `a_first_frame_that_disagrees_with_what_this_robot_sees...`).
        let l1 = step(&mut left, 0.05, &flat_scan(), &[packet(2, &r0)]);
        assert!(l1.fixes.is_empty(), "{:?}", l1.fixes);
        let refused = l1.events.iter().any(|e| {
            matches!(
                e,
                TrackerEvent::NoFix {
                    reason: NoFix::BeyondRange { range_m, .. },
                    ..
                } if *range_m > 0.9
            )
        });
        assert!(refused, "{:?}", l1.events);
        assert_eq!(left.estimation_counters().fixes_out_of_range, 1);
        assert_eq!(l1.estimate, None, "the filter must not start from it");
        // The same geometry at 20 cm is a fix.
        let (left_scan, right_scan) = scans_towards(Point2::new(0.0, 0.2));
        step(&mut left, 0.1, &left_scan, &[]);
        let r2 = step(&mut right, 0.1, &right_scan, &[]);
        let l3 = step(&mut left, 0.15, &left_scan, &[packet(2, &r2)]);
        assert_eq!(l3.fixes.len(), 1);
        assert_eq!(left.estimation_counters().fixes_out_of_range, 1);
    }
}
