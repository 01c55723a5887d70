//! The formation re-planned at each event t_k = k * period: on an estimate placed and
//! moving well enough to plan on, the team's arcs; without one, a hold.

use super::RobotTracker;
use super::events::TrackerEvent;
use crate::estimation::TargetEstimate;
use crate::geometry::Pose;
use crate::planning::{EventPlan, ReferenceArc, TeammatePosition, plan_event};
use crate::time::{Span, Time};

/// The larger standard deviation of a 2x2 covariance: the square root of its larger
/// eigenvalue.
pub(super) fn largest_sigma(covariance: &nalgebra::Matrix2<f64>) -> f64 {
    let (a, b, c) = (covariance[(0, 0)], covariance[(0, 1)], covariance[(1, 1)]);
    let half_gap = ((a - c) / 2.0).hypot(b);
    ((a + c) / 2.0 + half_gap).max(0.0).sqrt()
}

/// What the events keep between cycles.
#[derive(Debug)]
pub(super) struct Planning {
    /// What this robot follows: the newest plan's arc, or a hold.
    pub(super) arc: Option<ReferenceArc>,
    /// The index of the next event.
    next_event: i64,
    /// The last event found no estimate good enough to plan on.
    pub(super) holding: bool,
    /// An event has planned the formation (at any time): the start is over.
    pub(super) ever_planned: bool,
    /// How far the current plan's path heads off the formation's heading (zero side by
    /// side): the bearing to steer on is the desired one less this.
    pub(super) heading_offset_rad: f64,
    /// Scratch space kept between steps: one plan's robot positions.
    positions: Vec<TeammatePosition>,
}

impl Default for Planning {
    fn default() -> Self {
        Self {
            arc: None,
            next_event: 0,
            holding: true,
            ever_planned: false,
            heading_offset_rad: 0.0,
            positions: Vec::new(),
        }
    }
}

impl Planning {
    /// The index of the event due at `now`, if one is. Events a stalled loop missed
    /// are skipped rather than replayed.
    fn take_due_event(&mut self, now: Time, period: Span) -> Option<i64> {
        if now < Time::ZERO + period.times(self.next_event) {
            return None;
        }
        let index = self.next_event;
        // The timing check keeps the period positive, so periods() is Some.
        self.next_event = now.periods(period).map_or(index, |k| k.saturating_add(1));
        Some(index)
    }
}

impl RobotTracker {
    /// At each event time t_k = k * period, re-plans the formation.
    pub(super) fn plan_if_due(
        &mut self,
        now: Time,
        pose: Pose,
        events: &mut Vec<TrackerEvent>,
    ) -> Option<EventPlan> {
        let period = self.timing.event_period;
        let index = self.plan.take_due_event(now, period)?;
        self.drive.vehicle.restart();
        let Some(estimate) = self.plannable_estimate(now) else {
            self.plan.arc = Some(ReferenceArc::hold(pose, now, period));
            self.plan.holding = true;
            events.push(TrackerEvent::Held { index });
            return None;
        };
        self.plan.holding = false;
        self.plan.ever_planned = true;
        let mut robots = std::mem::take(&mut self.plan.positions);
        self.team_positions(now, pose, &mut robots);
        let plan = plan_event(
            &self.config.planner,
            &self.config.formation,
            &estimate,
            &robots,
            now,
            period,
        );
        self.plan.positions = robots;
        self.plan.arc = Some(plan.arc_for(self.slot));
        self.plan.heading_offset_rad = plan.heading_offset_for(self.slot);
        events.push(TrackerEvent::Planned { index });
        Some(plan)
    }

    /// Into `robots`: this robot's position and slot, then each recently heard
    /// teammate's.
    fn team_positions(&self, now: Time, pose: Pose, robots: &mut Vec<TeammatePosition>) {
        robots.clear();
        robots.push(TeammatePosition {
            position: pose.position,
            slot: self.slot,
        });
        for report in self.teammates.recent(now, self.timing.teammate_timeout) {
            // The report is up to a control period old. In formation the two robots
            // move alike, so carry the teammate forward by this robot's own motion
            // since then rather than plan from where it was.
            let moved = self
                .fusion
                .own
                .sample_at(report.time)
                .map_or(Default::default(), |then| {
                    pose.position - then.pose.position
                });
            robots.push(TeammatePosition {
                position: report.frame.pose.position + moved,
                slot: report.role.slot(&self.config.formation),
            });
        }
    }

    /// The placed estimate if its velocity is also known well enough to plan on.
    fn plannable_estimate(&self, now: Time) -> Option<TargetEstimate> {
        let search = &self.config.search;
        self.placed_estimate(now).filter(|estimate| {
            estimate
                .velocity_covariance
                .is_none_or(|c| largest_sigma(&c) <= search.plan_below_speed_sigma_mps)
        })
    }

    /// The estimate at `now` if its newest fix or bearing is recent enough to act on.
    pub(super) fn usable_estimate(&self, now: Time) -> Option<TargetEstimate> {
        self.estimator
            .last_fix_time()
            .filter(|&t| now - t <= self.timing.estimate_timeout)
            .and_then(|_| self.estimator.estimate_at(now))
    }

    /// The usable estimate if its position is known well enough to plan on.
    pub(super) fn placed_estimate(&self, now: Time) -> Option<TargetEstimate> {
        self.usable_estimate(now).filter(|estimate| {
            estimate
                .position_covariance
                .is_none_or(|c| largest_sigma(&c) <= self.config.search.plan_below_sigma_m)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Point2;
    use crate::tracker::test_support::*;

    #[test]
    fn the_formation_is_planned_once_the_velocity_is_known_not_before() {
        // A target standing 20 cm ahead of the pair: fixes place it from the second
        // cycle, but its velocity starts from the filter's broad prior. The events
        // hold while the velocity's standard deviation is above the limit and plan
        // from the first event after it falls below.
        let (mut left, mut right) = facing_pair();
        let (left_scan, right_scan) = scans_towards(Point2::new(0.0, 0.2));
        let limit = left.config().search.plan_below_speed_sigma_mps;
        let (mut l, mut r) = (
            step(&mut left, 0.0, &left_scan, &[]),
            step(&mut right, 0.0, &right_scan, &[]),
        );
        let mut held_when_placed = 0;
        let mut first_plan = None;
        for k in 1..80 {
            let time = 0.125 * f64::from(k);
            let to_left = [packet(2, &r)];
            r = step(&mut right, time, &right_scan, &[packet(1, &l)]);
            l = step(&mut left, time, &left_scan, &to_left);
            let speed_sigma = l
                .estimate
                .and_then(|e| e.velocity_covariance)
                .map(|c| largest_sigma(&c));
            for event in &l.events {
                match (event, speed_sigma) {
                    (TrackerEvent::Held { .. }, Some(sigma)) => {
                        assert!(sigma > limit, "held at {time} s on a known velocity");
                        held_when_placed += 1;
                    }
                    (TrackerEvent::Planned { .. }, Some(sigma)) => {
                        assert!(sigma <= limit, "planned at {time} s on sigma {sigma}");
                        first_plan.get_or_insert(time);
                    }
                    _ => {}
                }
            }
        }
        assert!(held_when_placed >= 1, "the events held while only placed");
        let first_plan = first_plan.expect("planned once the velocity was known");
        assert!(first_plan <= 5.0, "{first_plan}");
    }
}
