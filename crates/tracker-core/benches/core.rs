//! Micro-benchmarks of the per-cycle work of one robot's tracker.
//!
//! Run with `cargo bench -p tracker-core --bench core`.

use std::hint::black_box;
use std::time::Duration;
use tracker_core::time::{Span, Time};

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use tracker_core::bearing::{BearingExtractor, PixelCalibration};
use tracker_core::control::{ControlInput, ControllerConfig, VirtualVehicle};
use tracker_core::estimation::{BearingRay, TargetEstimate, triangulate_pair};
use tracker_core::geometry::{Point2, Pose};
use tracker_core::nalgebra::Vector2;
use tracker_core::planning::{
    FormationConfig, PlannerConfig, ReferenceArc, Role, TeammatePosition, plan_event,
};
use tracker_core::robot::{EncoderCounts, RadioPacket, Scan};
use tracker_core::tracker::{RobotIdentity, RobotTracker, StepInput, StepOutput, TrackerConfig};

/// A scan with a 5-pixel coverage-weighted blob (background 60, target 200) where the
/// linear lens puts `alpha`, plus a deterministic +-1 grey-level ripple so the median
/// and peak searches see a realistic, not a flat, background.
fn scan_at(alpha: f64) -> Scan {
    let centre = PixelCalibration::default().pixel_at(alpha);
    let (lo, hi) = (centre - 2.5, centre + 2.5);
    let mut pixels = [60u8; 64];
    for (i, pixel) in pixels.iter_mut().enumerate() {
        let overlap = (hi.min(i as f64 + 1.0) - lo.max(i as f64)).clamp(0.0, 1.0);
        let ripple = [0.0, 1.0, -1.0][i % 3];
        *pixel = (60.0 + 140.0 * overlap + ripple).round() as u8;
    }
    Scan(pixels)
}

fn config() -> Criterion {
    Criterion::default()
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1))
}

fn bench_triangulate(c: &mut Criterion) {
    // Robots 9 cm apart facing +y, the target 20 cm ahead of their midpoint.
    let target = Point2::new(0.0, 0.2);
    let ray = |x: f64| {
        let origin = Point2::new(x, 0.0);
        let d = target - origin;
        BearingRay {
            origin,
            bearing_rad: d.y.atan2(d.x),
            sigma_rad: 0.011547,
        }
    };
    let (a, b) = (ray(-0.045), ray(0.045));
    c.bench_function("triangulate_pair", |bench| {
        bench.iter(|| triangulate_pair(black_box(&a), black_box(&b), black_box(0.05)))
    });
}

fn bench_extract(c: &mut Criterion) {
    let extractor = BearingExtractor::default();
    let scan = scan_at(0.22);
    assert!(extractor.extract(&scan).is_ok());
    c.bench_function("bearing_extract_64px_5px_blob", |bench| {
        bench.iter(|| extractor.extract(black_box(&scan)))
    });
}

fn bench_plan_event(c: &mut Criterion) {
    let planner = PlannerConfig::default();
    let formation = FormationConfig::default();
    let target = TargetEstimate {
        time: Time::from_millis(10_000),
        position: Point2::new(0.01, 0.21),
        velocity: Vector2::new(-0.005, 0.03),
        position_covariance: None,
        velocity_covariance: None,
    };
    let robots = [
        TeammatePosition {
            position: Point2::new(-0.046, 0.002),
            slot: Role::Left.slot(&formation),
        },
        TeammatePosition {
            position: Point2::new(0.044, -0.003),
            slot: Role::Right.slot(&formation),
        },
    ];
    c.bench_function("plan_event", |bench| {
        bench.iter(|| {
            plan_event(
                black_box(&planner),
                black_box(&formation),
                black_box(&target),
                black_box(&robots),
                black_box(Time::from_millis(10_000)),
                black_box(Span::from_millis(500)),
            )
        })
    });
}

fn bench_controller(c: &mut Criterion) {
    let controller = ControllerConfig::default();
    let arc = ReferenceArc {
        start: Pose::new(-0.045, 0.0, std::f64::consts::FRAC_PI_2),
        speed_mps: 0.03,
        turn_rate_rad_s: 0.07,
        start_time: Time::from_millis(10_000),
        duration: Span::from_millis(500),
    };
    let input = ControlInput {
        pose: Pose::new(-0.043, 0.004, 1.55),
        dt_s: 0.05,
        period_s: 0.05,
        bearing_error_rad: Some(0.01),
        target_heading: None,
    };
    let mut vehicle = VirtualVehicle::default();
    c.bench_function("virtual_vehicle_step", |bench| {
        bench.iter(|| {
            // Restart so every iteration follows the same part of the arc.
            vehicle.restart();
            vehicle.step(black_box(&controller), black_box(&arc), black_box(&input))
        })
    });
}

fn tracker(id: u8, role: Role, start: Pose, mate: (u8, Role)) -> RobotTracker {
    TrackerConfig::default()
        .check(RobotIdentity {
            id,
            role,
            start,
            teammates: vec![mate],
        })
        .map(RobotTracker::new)
        .expect("valid configuration")
}

fn step(tracker: &mut RobotTracker, time: Time, scan: &Scan, radio: &[RadioPacket]) -> StepOutput {
    tracker
        .step(StepInput {
            time,
            encoders: EncoderCounts::default(),
            scan,
            radio,
        })
        .expect("step")
}

/// A pair that has exchanged frames for `cycles` control periods, the left tracker
/// about to run cycle `cycles` with the right one's latest frame.
fn warmed_pair(cycles: u32, left_scan: &Scan, right_scan: &Scan) -> (RobotTracker, RadioPacket) {
    let heading = std::f64::consts::FRAC_PI_2;
    let mut left = tracker(
        1,
        Role::Left,
        Pose::new(-0.045, 0.0, heading),
        (2, Role::Right),
    );
    let mut right = tracker(
        2,
        Role::Right,
        Pose::new(0.045, 0.0, heading),
        (1, Role::Left),
    );
    let mut to_left: Vec<RadioPacket> = Vec::new();
    let mut to_right: Vec<RadioPacket> = Vec::new();
    for k in 0..cycles {
        let t = Time::from_millis(i64::from(k) * 50);
        let l = step(&mut left, t, left_scan, &to_left);
        let r = step(&mut right, t, right_scan, &to_right);
        to_left = vec![RadioPacket {
            from: 2,
            payload: r.radio,
        }];
        to_right = vec![RadioPacket {
            from: 1,
            payload: l.radio,
        }];
    }
    (left, to_left.pop().expect("at least one cycle"))
}

fn bench_tracker_step(c: &mut Criterion) {
    let heading = std::f64::consts::FRAC_PI_2;
    let target = Point2::new(0.0, 0.2);
    let left_scan = scan_at(Pose::new(-0.045, 0.0, heading).relative_bearing_to(&target));
    let right_scan = scan_at(Pose::new(0.045, 0.0, heading).relative_bearing_to(&target));
    let mut group = c.benchmark_group("robot_tracker_step");
    // Cycle 9 (t = 0.45 s): odometry, bearing, one frame checked, one fix, estimator,
    // controller; no event. Cycle 10 (t = 0.5 s) is an event: it also plans.
    for (name, cycle) in [("fix_no_event", 9u32), ("fix_and_event", 10u32)] {
        let time = Time::from_millis(i64::from(cycle) * 50);
        let (mut left, packet) = warmed_pair(cycle, &left_scan, &right_scan);
        let out = step(&mut left, time, &left_scan, std::slice::from_ref(&packet));
        assert_eq!(out.fixes.len(), 1, "{name}: one fix");
        assert_eq!(out.plan.is_some(), cycle == 10, "{name}: plan");
        group.bench_function(name, |bench| {
            bench.iter_batched(
                || warmed_pair(cycle, &left_scan, &right_scan),
                |(mut left, packet)| {
                    let out = left
                        .step(StepInput {
                            time: black_box(time),
                            encoders: EncoderCounts::default(),
                            scan: black_box(&left_scan),
                            radio: black_box(std::slice::from_ref(&packet)),
                        })
                        .expect("step");
                    (left, out)
                },
                BatchSize::SmallInput,
            )
        });
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = config();
    targets = bench_triangulate, bench_extract, bench_plan_event, bench_controller,
        bench_tracker_step
}
criterion_main!(benches);
