//! What this robot's own camera has seen of the target: whether and where it last saw
//! it, and since when it has not. Losing the target and seeing it again are events.

use super::events::TrackerEvent;
use super::fusion::OwnHistory;
use crate::bearing::NoTarget;
use crate::estimation::BearingRay;
use crate::time::Time;

#[derive(Debug, Default)]
pub(super) struct Sightings {
    /// Since when the camera has not seen the target, once it lost it.
    pub(super) lost_since: Option<Time>,
    /// This robot's camera has seen the target (at any time).
    pub(super) ever_seen: bool,
    /// The ray of this robot's newest bearing: where a search with nothing better
    /// looks first.
    pub(super) last_sighting: Option<BearingRay>,
}

impl Sightings {
    /// Says when the target is lost and when it is seen again; `own` is the history
    /// before this cycle's sample.
    pub(super) fn track(
        &mut self,
        now: Time,
        bearing: &Result<f64, NoTarget>,
        own: &OwnHistory,
        events: &mut Vec<TrackerEvent>,
    ) {
        match (bearing, self.lost_since) {
            (Err(reason), None) if own.has_bearing() => {
                self.lost_since = Some(now);
                events.push(TrackerEvent::TargetLost { reason: *reason });
            }
            (Ok(_), Some(since)) => {
                self.lost_since = None;
                events.push(TrackerEvent::TargetReacquired { after: now - since });
            }
            _ => {}
        }
    }

    /// The camera sees the target along `ray`.
    pub(super) fn saw(&mut self, ray: BearingRay) {
        self.ever_seen = true;
        self.last_sighting = Some(ray);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Point2, Pose};
    use crate::planning::Role;
    use crate::time::Span;
    use crate::tracker::test_support::*;

    #[test]
    fn losing_the_target_is_logged_predicted_and_recovered() {
        let heading = std::f64::consts::FRAC_PI_2;
        let left_pose = Pose::new(-0.045, 0.0, heading);
        let right_pose = Pose::new(0.045, 0.0, heading);
        let mut left = tracker(1, Role::Left, left_pose, (2, Role::Right));
        let mut right = tracker(2, Role::Right, right_pose, (1, Role::Left));
        let target = Point2::new(0.0, 0.2);
        let left_scan = scan_at(left_pose.relative_bearing_to(&target));
        let right_scan = scan_at(right_pose.relative_bearing_to(&target));
        // Both see the target for a second: fixes, an estimate, a plan.
        let mut to_left = Vec::new();
        let mut to_right = Vec::new();
        let mut time = 0.0;
        for _ in 0..20 {
            let l = step(&mut left, time, &left_scan, &to_left);
            let r = step(&mut right, time, &right_scan, &to_right);
            to_left = vec![packet(2, &r)];
            to_right = vec![packet(1, &l)];
            time += 0.05;
        }
        // The left camera goes blind; the right still sees the target.
        let l = step(&mut left, time, &flat_scan(), &to_left);
        assert!(
            l.events
                .iter()
                .any(|e| matches!(e, TrackerEvent::TargetLost { .. }))
        );
        assert!(l.bearing.is_err());
        let estimate = l.estimate.expect("the estimate survives the loss");
        assert!((estimate.position - target).norm() < 2e-3);
        // Still driving on its plan, not stopped and not spinning.
        assert!(l.control.is_some());
        let r = step(&mut right, time, &right_scan, &to_right);
        time += 0.05;
        let l2 = step(&mut left, time, &flat_scan(), &[packet(2, &r)]);
        assert!(
            !l2.events
                .iter()
                .any(|e| matches!(e, TrackerEvent::TargetLost { .. })),
            "a loss is reported once"
        );
        time += 0.05;
        let l3 = step(&mut left, time, &left_scan, &[]);
        let after = l3
            .events
            .iter()
            .find_map(|e| match e {
                TrackerEvent::TargetReacquired { after } => Some(*after),
                _ => None,
            })
            .expect("reacquisition is reported");
        assert_eq!(after, Span::from_millis(100));
    }
}
