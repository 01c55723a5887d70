//! Benchmarks of the simulated world: one camera render, one physics step, and whole
//! closed-loop runs of 1, 2, 4 and 8 tracking pairs in one world.
//!
//! Run with `cargo bench -p hal-sim --bench sim`.
//!
//! The whole-run benchmark builds one world with N copies of the built-in
//! `paper-simulation` pair, each shifted with its own copy of the target to a point of
//! a 3 x 3 grid of 2 m pitch centred on the scenario's own place (pair 0 is not
//! shifted). A grid rather than a row because the radio frame carries positions only
//! within +-3.2767 m; each pair stays within about 0.7 m of its circle's centre, so the
//! farthest robot is within 2.7 m. Each robot's camera renders only its own pair's
//! target (`World::with_targets`); 2 m apart, with robots at most 0.65 m from their
//! own circle's centre and cameras reaching 25 cm, no camera could see another pair's
//! target anyway. Every pair reuses radio ids 1 and 2, on its
//! own radio channel (`World::with_radio_channels`), so frames reach only the partner:
//! each robot's `RobotIdentity` names its partner as its only teammate. Every robot's
//! cycle (`tracker_core::driver::run_cycle`) runs in turn at each tick of the
//! `Lockstep`, on one thread, as `tracker-app --backend sim` does (without recording).

use hal_sim::TeamWorld as _;
use hal_sim::camera::Render as _;
use std::hint::black_box;
use std::time::Duration;

use criterion::{
    BatchSize, BenchmarkId, Criterion, SamplingMode, Throughput, criterion_group, criterion_main,
};
use hal_sim::target::TargetMotion;
use hal_sim::{Lockstep, RobotSpec, World};
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use team_file::Team;
use tracker_core::driver::run_cycle;
use tracker_core::geometry::{Point2, Pose};
use tracker_core::nalgebra::Vector2;
use tracker_core::time::Span;
use tracker_core::tracker::RobotTracker;

const SCENARIO: &str = "paper-simulation";
/// Simulated length of one whole run.
const RUN_S: f64 = 120.0;
/// Distance between neighbouring pairs on the grid.
const PAIR_SPACING_M: f64 = 2.0;
/// Grid cells in pair order: the centre first, then its neighbours.
const GRID: [(f64, f64); 9] = [
    (0.0, 0.0),
    (1.0, 0.0),
    (-1.0, 0.0),
    (0.0, 1.0),
    (0.0, -1.0),
    (1.0, 1.0),
    (-1.0, 1.0),
    (1.0, -1.0),
    (-1.0, -1.0),
];
const PAIRS: [usize; 4] = [1, 2, 4, 8];

fn scenario() -> Team {
    Team::built_in(SCENARIO).expect("built-in scenario")
}

fn shift_point(p: &mut [f64; 2], d: Vector2<f64>) {
    p[0] += d.x;
    p[1] += d.y;
}

fn shifted_target(motion: &TargetMotion, d: Vector2<f64>) -> TargetMotion {
    let mut motion = motion.clone();
    match &mut motion {
        TargetMotion::Circle { centre, .. } | TargetMotion::FigureEight { centre, .. } => {
            shift_point(centre, d)
        }
        TargetMotion::Line { start, .. } | TargetMotion::RandomCurve { start, .. } => {
            shift_point(start, d)
        }
        TargetMotion::Waypoints { points, .. } => points.iter_mut().for_each(|p| shift_point(p, d)),
    }
    motion
}

fn shifted(pose: Pose, d: Vector2<f64>) -> Pose {
    Pose {
        position: pose.position + d,
        heading: pose.heading,
    }
}

/// The world and trackers for `pairs` copies of the scenario's team.
fn build(scenario: &Team, pairs: usize, seed: u64) -> (World, Vec<RobotTracker>) {
    assert!(
        pairs <= GRID.len(),
        "at most {} pairs fit the grid",
        GRID.len()
    );
    let specs = scenario.robot_specs();
    let mut targets = Vec::new();
    let mut robots = Vec::new();
    let mut robot_targets = Vec::new();
    let mut channels = Vec::new();
    let mut trackers = Vec::new();
    for (pair, &(gx, gy)) in GRID.iter().enumerate().take(pairs) {
        let dx = PAIR_SPACING_M * Vector2::new(gx, gy);
        targets.push(shifted_target(
            scenario.target.as_ref().expect("a target"),
            dx,
        ));
        for (index, spec) in specs.iter().enumerate() {
            robots.push(RobotSpec {
                radio_id: spec.radio_id,
                start: shifted(spec.start, dx),
            });
            robot_targets.push(pair);
            channels.push(pair as u16);
            let mut identity = scenario.identity(index).clone();
            identity.start = shifted(identity.start, dx);
            let config = scenario.tracker_config(index).clone();
            trackers.push(RobotTracker::new(config.check(identity).expect("valid")));
        }
    }
    let world = World::with_targets(
        scenario.world.clone(),
        &targets,
        &robots,
        &robot_targets,
        seed,
    )
    .expect("valid world")
    .with_radio_channels(&channels)
    .expect("one channel per robot");
    (world, trackers)
}

/// Runs the closed loop for `duration_s` and returns the final world.
fn run(mut world: World, mut trackers: Vec<RobotTracker>, period_s: f64, duration_s: f64) -> World {
    let span = |s: f64| Span::from_secs_f64(s).expect("a span");
    let lockstep = Lockstep::new(span(period_s), span(duration_s)).expect("lockstep");
    lockstep.run(&mut world, |_, time, world| {
        for (index, tracker) in trackers.iter_mut().enumerate() {
            let mut robot = world.robot(index).expect("robot");
            run_cycle(&mut robot, tracker, time).expect("cycle");
        }
        std::ops::ControlFlow::Continue(())
    });
    world
}

/// Before timing anything: one pair through `with_targets` is the `World::new` run bit
/// for bit, and with 8 pairs every pair still ends the run on its own target.
fn check_whole_run(scenario: &Team) {
    let period = scenario.tracker.control_period_s;
    let specs = scenario.robot_specs();
    let reference_world = World::new(
        scenario.world.clone(),
        scenario.target.as_ref().expect("a target"),
        &specs,
        scenario.seed,
    )
    .expect("valid world");
    let reference_trackers = (0..specs.len()).map(|i| scenario.tracker(i)).collect();
    let reference = run(reference_world, reference_trackers, period, RUN_S);
    let (world, trackers) = build(scenario, 1, scenario.seed);
    let one_pair = run(world, trackers, period, RUN_S);
    for i in 0..specs.len() {
        assert_eq!(reference.true_pose(i), one_pair.true_pose(i), "robot {i}");
    }

    let pairs = *PAIRS.last().expect("pairs");
    let (world, trackers) = build(scenario, pairs, scenario.seed);
    let world = run(world, trackers, period, RUN_S);
    let distance = scenario.tracker.formation.target_distance_m;
    for pair in 0..pairs {
        let (a, b) = (world.true_pose(2 * pair), world.true_pose(2 * pair + 1));
        let midpoint = Point2::from((a.position.coords + b.position.coords) / 2.0);
        let range = (world.robot_target_position(2 * pair) - midpoint).norm();
        assert!(
            (range - distance).abs() < 0.05,
            "pair {pair} ended {range:.3} m from its target"
        );
    }
    eprintln!(
        "check: 1 pair matches World::new bit for bit; all {pairs} pairs end within 5 cm of the formation distance"
    );
}

fn bench_camera(c: &mut Criterion) {
    let camera = scenario().world.camera.clone();
    let pose = Pose::new(0.362, -0.207, 1.5184);
    let target = Point2::new(0.4, 0.0);
    assert!(camera.in_view(&pose, &target));
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    c.bench_function("camera_render", |bench| {
        bench.iter(|| camera.render(black_box(&pose), black_box(&target), &mut rng))
    });
}

fn bench_world_step(c: &mut Criterion) {
    let scenario = scenario();
    let mut world = scenario.build_world(scenario.seed).expect("valid world");
    for i in 0..world.robot_count() {
        world.set_command(i, tracker_core::robot::WheelCommand { left: 4, right: 5 });
    }
    c.bench_function("world_step_2_robots", |bench| bench.iter(|| world.step()));
}

fn bench_whole_run(c: &mut Criterion) {
    let scenario = scenario();
    check_whole_run(&scenario);
    let period = scenario.tracker.control_period_s;
    let physics_steps = (RUN_S / scenario.world.physics_step_s).round() as u64;
    let mut group = c.benchmark_group("whole_run_120s");
    group
        .sample_size(10)
        .sampling_mode(SamplingMode::Flat)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5))
        // Elements: physics steps of the world (10 ms each), so criterion's
        // elements/s is simulated world steps per wall second.
        .throughput(Throughput::Elements(physics_steps));
    for pairs in PAIRS {
        group.bench_with_input(BenchmarkId::new("pairs", pairs), &pairs, |bench, &pairs| {
            bench.iter_batched(
                || build(&scenario, pairs, scenario.seed),
                |(world, trackers)| run(world, trackers, period, RUN_S),
                BatchSize::PerIteration,
            )
        });
    }
    group.finish();
}

fn config() -> Criterion {
    Criterion::default()
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1))
}

criterion_group! {
    name = benches;
    config = config();
    targets = bench_camera, bench_world_step, bench_whole_run
}
criterion_main!(benches);
