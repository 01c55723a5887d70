//! Teams larger than a pair, closed loop against the simulator with seeds: the shipped
//! three- and four-robot scenarios track, with the snapshot error near the bound for
//! their number of robots.

use integration_tests::run_seeds;
use team_file::{Team, TeamFile};

fn built_in(name: &str) -> TeamFile {
    Team::built_in(name)
        .unwrap_or_else(|e| panic!("{name}: {e}"))
        .file()
        .clone()
}

/// Runs `name` for 60 s on `seeds`: every run tracks, and its snapshot RMSE is within
/// `max_ratio` of the Cramer-Rao bound for its robots.
fn tracks_near_the_bound(name: &str, robots: usize, seeds: &[u64], max_ratio: f64) {
    let scenario = built_in(name);
    assert_eq!(scenario.robots.len(), robots, "{name}");
    for (seed, summary) in run_seeds(&scenario, seeds, 60.0) {
        assert!(summary.tracks, "{name} seed {seed}: {summary:?}");
        assert!(
            summary.all_in_view_share >= 0.99,
            "{name} seed {seed}: all in view {:.3}",
            summary.all_in_view_share
        );
        let ratio = summary
            .snapshot_rmse_over_bound
            .unwrap_or_else(|| panic!("{name} seed {seed}: no scored fixes"));
        assert!(
            ratio <= max_ratio,
            "{name} seed {seed}: RMSE / bound {ratio:.3}"
        );
        // Every robot's bearing was fused: fixes came in most cycles.
        assert!(
            summary.fixes > 500,
            "{name} seed {seed}: {} fixes",
            summary.fixes
        );
    }
}

#[test]
fn three_robots_side_by_side_track_near_their_bound() {
    tracks_near_the_bound("team-3", 3, &[1, 2, 3], 1.1);
}

#[test]
fn four_robots_side_by_side_track_near_their_bound() {
    tracks_near_the_bound("team-4", 4, &[1, 2, 3], 1.1);
}
