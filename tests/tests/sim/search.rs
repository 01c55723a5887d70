//! Finding the target, keeping it and getting it back (the recursive filter and the
//! search), closed loop against the simulator with seeds. Each behaviour is also run
//! with the search switched off, to show that the search is what does it.

use eval::metrics::Summary;
use eval::montecarlo::{Aggregate, RunResult};
use hal_sim::faults::Occlusion;
use integration_tests::{default_scenario, run, run_seeds};
use team_file::{PoseConfig, StartConfig, Team, TeamFile};

/// The default scenario with the robots in the formation, turned 20 degrees to the
/// left: the desired bearings (about 12.7 degrees either side) move to 7 and 33
/// degrees, so the right robot starts with the target outside its 18 degree half view.
fn turned_away() -> TeamFile {
    let mut scenario = default_scenario();
    scenario.start = StartConfig::Formation {
        offset: PoseConfig {
            x_m: 0.0,
            y_m: 0.0,
            heading_rad: 20f64.to_radians(),
        },
    };
    scenario
}

#[test]
fn a_team_that_starts_with_the_target_out_of_view_finds_it_and_tracks() {
    let scenario = turned_away();
    let team = Team::new(scenario.clone(), "test").expect("valid");
    assert!(
        !team.blind_at_start().is_empty(),
        "the test needs a robot that starts blind"
    );
    for (seed, summary) in run_seeds(&scenario, &[1, 2, 3], 60.0) {
        let acquired = summary
            .first_all_in_view_s
            .unwrap_or_else(|| panic!("seed {seed}: never had the target in both views"));
        assert!(acquired <= 10.0, "seed {seed}: acquired at {acquired:.2} s");
        assert!(summary.tracks, "seed {seed}: {summary:?}");
    }
    // Without the search the blind robot stays blind.
    let mut still = scenario;
    still.tracker.search.enabled = false;
    let (_, summary) = run(&still, 1, 20.0);
    assert_eq!(summary.first_all_in_view_s, None, "{summary:?}");
}

/// How long after `end_s` the target was in both views again, if it was.
fn back_in_both_views_after(summary: &Summary, end_s: f64) -> Option<f64> {
    summary
        .all_in_view_from_s
        .iter()
        .find(|&&t| t >= end_s)
        .map(|t| t - end_s)
}

#[test]
fn after_every_camera_was_blind_for_four_seconds_the_team_gets_the_target_back() {
    let mut scenario = default_scenario();
    scenario.world.faults.camera.occlusions.push(Occlusion {
        robot_id: None,
        from_s: 20.0,
        to_s: 24.0,
    });
    let reacquired = |summary: &Summary| back_in_both_views_after(summary, 24.0);
    for (seed, summary) in run_seeds(&scenario, &[1, 2, 3], 45.0) {
        let after = reacquired(&summary)
            .unwrap_or_else(|| panic!("seed {seed}: not back in both views after the occlusion"));
        assert!(after <= 10.0, "seed {seed}: back only {after:.2} s after");
        // And kept from then on: at most the occlusion and the search out of view.
        assert!(
            summary.all_in_view_share >= 0.8,
            "seed {seed}: {:.1} % in view",
            summary.all_in_view_share * 100.0
        );
    }
    // Blind for longer (8 s), the prediction alone no longer brings the target back
    // within 10 s; the search still does.
    let mut longer = default_scenario();
    longer.world.faults.camera.occlusions.push(Occlusion {
        robot_id: None,
        from_s: 20.0,
        to_s: 28.0,
    });
    let back_after = |summary: &Summary| back_in_both_views_after(summary, 28.0);
    let (_, searched) = run(&longer, 1, 45.0);
    assert!(
        back_after(&searched).is_some_and(|after| after <= 10.0),
        "with the search: {searched:?}"
    );
    longer.tracker.search.enabled = false;
    let (_, still) = run(&longer, 1, 45.0);
    assert!(
        back_after(&still).is_none_or(|after| after > 10.0),
        "without the search the long occlusion should lose the target: {still:?}"
    );
}

#[test]
fn the_filter_s_covariance_is_consistent_on_the_paper_scenario() {
    // Bar-Shalom's test: the position NEES of the first robot's estimate averaged over
    // the runs at each step should lie in its two-sided 95 % band at ~95 % of the
    // steps (the noise is uniform, so the band is approximate).
    let seeds: Vec<u64> = (1..=20).collect();
    let results: Vec<RunResult> = run_seeds(&default_scenario(), &seeds, 60.0)
        .into_iter()
        .map(|(seed, summary)| RunResult {
            seed,
            acquired_after_s: summary.first_all_in_view_s,
            occlusion_end_s: None,
            reacquired_after_s: None,
            summary: Some(summary),
            error: None,
        })
        .collect();
    let aggregate = Aggregate::compute(&results);
    let anees = aggregate.anees_mean.expect("the filter gives a covariance");
    let inside = aggregate.anees_in_band_share.expect("steps with a NEES");
    assert!((1.5..=2.5).contains(&anees), "ANEES {anees:.2}");
    assert!(
        inside >= 0.85,
        "ANEES in its band at {:.1} % of steps",
        inside * 100.0
    );
    // And the filter's estimate is better than the line fit's on the same runs.
    let mut line_fit = default_scenario();
    line_fit.tracker.estimator =
        tracker_core::estimation::EstimatorConfig::LineFit { window_s: 1.0 };
    let rmse = |runs: Vec<(u64, Summary)>| {
        runs.iter()
            .filter_map(|(_, s)| s.estimate_rmse_m)
            .sum::<f64>()
            / runs.len() as f64
    };
    let filter_rmse = aggregate.estimate_rmse_mean_m.expect("estimates");
    let line_rmse = rmse(run_seeds(&line_fit, &seeds[..6], 60.0));
    assert!(
        filter_rmse < line_rmse,
        "filter {:.2} mm, line fit {:.2} mm",
        filter_rmse * 1e3,
        line_rmse * 1e3
    );
}
