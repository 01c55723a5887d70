//! Micro-benchmarks of the per-cycle work of one robot's tracker.
//!
//! Run with `cargo bench -p tracker-core --bench core`.

use std::hint::black_box;
use std::time::Duration;
use tracker_core::time::{Span, Time};

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use tracker_core::bearing::{BearingExtractor, PixelCalibration};
use tracker_core::control::{ControlInput, ControllerConfig, VirtualVehicle};
use tracker_core::estimation::motion::TargetEstimator;
use tracker_core::estimation::{
    BearingFilter, BearingOutcome, BearingRay, FilterConfig, TargetEstimate, triangulate_pair,
};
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
    // Cycle 19 (t = 0.95 s): odometry, bearing, one frame checked, one fix, estimator,
    // controller; no event. Cycle 20 (t = 1 s) is the first event the planner acts on
    // (the estimate has settled): it also plans.
    for (name, cycle) in [("fix_no_event", 19u32), ("fix_and_event", 20u32)] {
        let time = Time::from_millis(i64::from(cycle) * 50);
        let (mut left, packet) = warmed_pair(cycle, &left_scan, &right_scan);
        let out = step(&mut left, time, &left_scan, std::slice::from_ref(&packet));
        assert_eq!(out.fixes.len(), 1, "{name}: one fix");
        assert_eq!(out.plan.is_some(), cycle == 20, "{name}: plan");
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

/// The ray from `origin` to a target at (0.03 t, 0.2) moving +x at 3 cm/s, with a
/// bearing `noise` rad off.
fn ray_at(t: f64, origin: Point2<f64>, noise: f64) -> BearingRay {
    let d = Point2::new(0.03 * t, 0.2) - origin;
    BearingRay {
        origin,
        bearing_rad: d.y.atan2(d.x) + noise,
        sigma_rad: 0.011547,
    }
}

/// Two robots 9 cm apart, 20 cm behind the target, moving with it.
fn pair_at(t: f64) -> [Point2<f64>; 2] {
    [
        Point2::new(0.03 * t - 0.045, 0.0),
        Point2::new(0.03 * t + 0.045, 0.0),
    ]
}

/// The bearings of cycle `k` as a tracker feeds them to its filter: this robot's own
/// of cycle k, then its teammate's of cycle k - 1, one radio latency late.
fn cycle_bearings(k: u32) -> [(Time, BearingRay); 2] {
    let t = f64::from(k) * 0.05;
    let noise = 0.004 * f64::from(k % 5) - 0.008;
    let before = t - 0.05;
    [
        (
            Time::from_millis(i64::from(k) * 50),
            ray_at(t, pair_at(t)[0], noise),
        ),
        (
            Time::from_millis(i64::from(k - 1) * 50),
            ray_at(before, pair_at(before)[1], -noise),
        ),
    ]
}

/// The default bearing filter, started from a fix and fed `ticks` cycles: its window
/// then holds its default 2.5 s of bearings.
fn warmed_filter(ticks: u32) -> BearingFilter {
    let mut filter = BearingFilter::new(FilterConfig::default()).expect("a filter");
    let rays = pair_at(0.0).map(|o| ray_at(0.0, o, 0.0));
    filter.observe_fix_rays(Time::ZERO, Point2::new(0.0, 0.2), &rays);
    for k in 1..=ticks {
        for (time, ray) in cycle_bearings(k) {
            assert_eq!(filter.observe_bearing(time, ray), BearingOutcome::Taken);
        }
    }
    filter
}

/// One `observe_bearing` of the default filter in steady state, the target tracked:
/// the filter runs on through the cycles and only the call of each cycle that
/// `which` names is timed (its own bearing, in order, or the teammate's, a tick
/// late), so the window is as the tracker keeps it and warm in the cache.
fn bench_filter(c: &mut Criterion) {
    const WARM_TICKS: u32 = 200;
    let mut group = c.benchmark_group("bearing_filter_observe_bearing");
    for (name, which) in [("in_order", 0), ("a_tick_late", 1)] {
        group.bench_function(name, |bench| {
            bench.iter_custom(|iters| {
                let mut filter = warmed_filter(WARM_TICKS);
                let mut timed = Duration::ZERO;
                for k in 0..iters {
                    let k = WARM_TICKS + 1 + u32::try_from(k % 20_000).expect("small");
                    if k == WARM_TICKS + 1 {
                        filter = warmed_filter(WARM_TICKS);
                    }
                    for (i, (time, ray)) in cycle_bearings(k).into_iter().enumerate() {
                        let start = std::time::Instant::now();
                        let outcome = filter.observe_bearing(black_box(time), black_box(ray));
                        if i == which {
                            timed += start.elapsed();
                        }
                        assert_eq!(outcome, BearingOutcome::Taken);
                    }
                }
                timed
            })
        });
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = config();
    targets = bench_triangulate, bench_extract, bench_plan_event, bench_controller,
        bench_tracker_step, bench_filter
}
criterion_main!(benches);
