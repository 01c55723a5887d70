//! The tracker against the simulated Khepera II, with the words of the algorithm note,
//! section 8: "in view", "converged", "snapshot RMSE" and "tracks".

use integration_tests::{default_scenario, run, run_seeds, run_team};

const TEN_SEEDS: [u64; 10] = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10];

#[test]
fn target_stays_in_both_views_in_99_percent_of_steps_for_ten_seeds() {
    let scenario = default_scenario();
    for (seed, summary) in run_seeds(&scenario, &TEN_SEEDS, 120.0) {
        assert!(
            summary.all_in_view_share >= 0.99,
            "seed {seed}: target in both views in only {:.2} % of steps",
            summary.all_in_view_share * 100.0
        );
        // Converged within 5 events from the default initial error.
        let events = summary
            .events_to_converge
            .unwrap_or_else(|| panic!("seed {seed}: the formation never converged"));
        assert!(
            events <= 5,
            "seed {seed}: converged only after {events} events"
        );
        // Snapshot RMSE within 1.25 times the bound computed along the same run.
        let ratio = summary.snapshot_rmse_over_bound.expect("fixes and a bound");
        assert!(
            ratio <= 1.25,
            "seed {seed}: snapshot RMSE {:.2} mm is {ratio:.2} times the bound",
            summary.snapshot_rmse_m.unwrap_or(f64::NAN) * 1e3
        );
        assert!(summary.tracks, "seed {seed}: does not track");
        // Nearly every control step paired the two bearings into a fix.
        assert!(
            summary.fixes > summary.ticks * 2 * 9 / 10,
            "seed {seed}: too few fixes"
        );
    }
}

#[test]
fn same_seed_gives_an_identical_run_and_another_seed_does_not() {
    let scenario = default_scenario();
    let (first, _) = run(&scenario, 7, 20.0);
    let (again, _) = run(&scenario, 7, 20.0);
    // The record keeps every f64 bit for bit: equal bytes are equal runs.
    assert!(
        first.bytes() == again.bytes(),
        "two runs with seed 7 differ"
    );
    let (other, _) = run(&scenario, 8, 20.0);
    assert!(
        first.bytes() != other.bytes(),
        "seeds 7 and 8 gave the same run"
    );
    assert_eq!(first.truths().count(), 20 * 20 + 1, "401 ticks");
}

#[test]
fn wheel_slip_makes_odometry_drift_and_the_formation_still_tracks() {
    // Slip the encoders do not see: the odometry frame drifts from the world's, which
    // the bound does not know about, but the formation is relative and holds.
    let mut scenario = default_scenario();
    scenario.world.slip.std_fraction = 0.005;
    let (record, summary) = run(&scenario, 2, 60.0);
    assert!(summary.tracks, "{summary:?}");
    let truth = record.truths().last().expect("truth").robots[0];
    let odometry = record.last_cycle(1).expect("robot 1 ran").odometry;
    let drift = (truth[0] - odometry[0]).hypot(truth[1] - odometry[1]);
    assert!(
        drift > 1e-3,
        "slip should make odometry drift, got {drift} m"
    );
    let ratio = summary.snapshot_rmse_over_bound.expect("ratio");
    assert!(
        ratio > 1.0,
        "drift should show in the snapshot error, ratio {ratio}"
    );
}

#[test]
fn twenty_percent_radio_loss_still_tracks() {
    let mut scenario = default_scenario();
    scenario.world.radio.loss_probability = 0.2;
    let (_, summary) = run(&scenario, 3, 120.0);
    assert!(summary.tracks, "does not track with 20 % loss: {summary:?}");
    assert!(
        summary.all_in_view_after_convergence.unwrap_or(0.0) >= 0.95,
        "{summary:?}"
    );
    // The loss is real: about 20 % of the frames, so of the possible fixes, are missing.
    let possible = summary.ticks * 2;
    assert!(
        summary.fixes < possible * 85 / 100,
        "{} fixes of {possible}",
        summary.fixes
    );
    assert!(
        summary.fixes > possible * 70 / 100,
        "{} fixes of {possible}",
        summary.fixes
    );
}

#[test]
fn without_the_radio_nobody_triangulates_and_each_robot_follows_its_own_bearing() {
    // Each tracker knows only its own readings and its teammates' messages: with every
    // frame lost there is no fix. Each robot starts an estimate from its own bearing
    // alone (`tracker.start_alone_after_s`), its range the formation's distance, and
    // keeps the target in view on it, never driving into it. Robots that stood
    // instead (the code before) lost it after about 4 s: 42 % and 43 % in view over 10 s on seed 1.
    let mut scenario = default_scenario();
    scenario.world.radio.loss_probability = 1.0;
    let mut shares = Vec::new();
    for seed in [1, 2, 3] {
        let (record, summary) = run(&scenario, seed, 20.0);
        assert_eq!(summary.fixes, 0);
        for id in [1u8, 2] {
            let robot = record.last_cycle(id).expect("robot ran");
            assert!(
                robot.estimate.is_some(),
                "seed {seed}: robot {id} has no estimate"
            );
        }
        let nearest = record
            .truths()
            .flat_map(|t| {
                t.robots
                    .iter()
                    .map(|r| (r[0] - t.target[0]).hypot(r[1] - t.target[1]))
                    .collect::<Vec<_>>()
            })
            .fold(f64::INFINITY, f64::min);
        assert!(
            nearest > scenario.tracker.camera.min_range_m,
            "seed {seed}: a robot came {nearest:.3} m from the target"
        );
        shares.extend(summary.robots.iter().map(|r| r.in_view_share));
    }
    let mean = shares.iter().sum::<f64>() / shares.len() as f64;
    assert!(mean > 0.35, "in view {mean:.3} of the time: {shares:?}");
}

#[test]
fn tracks_at_the_control_periods_a_serial_link_allows() {
    // A 9600 baud link allows a cycle every 250 to 500 ms: the tracker must hold the
    // target there too, with a longer estimator window for the fewer fixes.
    for period in [0.1, 0.25, 0.5] {
        let mut scenario = default_scenario();
        scenario.tracker.control_period_s = period;
        scenario.tracker.estimator =
            tracker_core::estimation::EstimatorConfig::LineFit { window_s: 2.0 };
        let (_, summary) = run(&scenario, 5, 120.0);
        assert!(
            summary.all_in_view_share >= 0.95,
            "period {period} s: target in both views in {:.1} % of steps",
            summary.all_in_view_share * 100.0
        );
        assert!(summary.tracks, "period {period} s: {summary:?}");
    }
}

#[test]
fn every_shipped_scenario_tracks() {
    for (name, _) in team_file::BUILT_IN {
        let scenario = team_file::Team::built_in(name).expect("built-in scenario");
        let (_, summary) = run_team(&scenario, 1, 60.0);
        assert!(summary.tracks, "{name}: {summary:?}");
        // 15: a robot that sees the target before the first plan closes in at the
        // creep (it was set out behind a target that may walk off), which the
        // formation partly undoes once planned; `paper-experiment` needs 14 events.
        assert!(
            summary.events_to_converge.is_some_and(|e| e <= 15),
            "{name}: converged after {:?} events",
            summary.events_to_converge
        );
    }
}

#[test]
fn a_lens_ahead_of_the_axis_is_corrected_by_the_mount_offset() {
    // The simulated K213 sits 2 cm ahead of the turning axis. A tracker that casts its
    // rays from the axis triangulates off the mark; one told the offset does not.
    let mut scenario = default_scenario();
    scenario.world.camera.mount_offset_m = 0.02;
    let (_, ignored) = run(&scenario, 3, 60.0);
    scenario.tracker.camera.mount_offset_m = 0.02;
    let (_, corrected) = run(&scenario, 3, 60.0);
    let rmse = |s: &eval::metrics::Summary| s.snapshot_rmse_m.expect("fixes");
    assert!(corrected.tracks, "{corrected:?}");
    assert!(
        rmse(&corrected) < 0.8 * rmse(&ignored),
        "RMSE {:.2} mm with the offset, {:.2} mm without",
        rmse(&corrected) * 1e3,
        rmse(&ignored) * 1e3
    );
    // The bound is for bearings from the lens too: a ratio well below 1 would mean
    // it was computed from the axis, farther from the target than the lens.
    let ratio = corrected.snapshot_rmse_over_bound.expect("a bound");
    assert!((0.9..=1.25).contains(&ratio), "{ratio:.3} times the bound");
}
