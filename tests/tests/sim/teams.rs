//! Teams, closed loop against the simulator with seeds: the shipped three-, four- and
//! six-robot scenarios (arcs, each robot at its own distance) track, with the snapshot
//! error near the bound for their number of robots; four on an arc track with a smaller
//! error than four side by side; and the pair `tracker-app design` finds tracks with a
//! smaller error than the paper's formation.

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

/// Whether every robot of `team` has its own distance (an arc), not all the same.
fn is_an_arc(team: &TeamFile) -> bool {
    let formation = team.tracker.formation;
    let distances: Vec<f64> = team
        .robots
        .iter()
        .map(|r| formation.distance_behind(r.role.slot(&formation)))
        .collect();
    distances.iter().any(|d| (d - distances[0]).abs() > 0.01)
}

#[test]
fn three_robots_on_an_arc_track_near_their_bound() {
    assert!(is_an_arc(&built_in("team-3")));
    tracks_near_the_bound("team-3", 3, &[1, 2, 3], 1.1);
}

#[test]
fn four_robots_on_an_arc_track_near_their_bound() {
    assert!(is_an_arc(&built_in("team-4")));
    tracks_near_the_bound("team-4", 4, &[1, 2, 3], 1.1);
}

#[test]
fn six_robots_on_an_arc_track_near_their_bound() {
    assert!(is_an_arc(&built_in("team-6")));
    tracks_near_the_bound("team-6", 6, &[1], 1.1);
}

/// Root mean square of the runs' snapshot RMSEs over `seeds`, each run asserted to
/// track with every robot seeing the target.
fn tracked_rmse(team: &TeamFile, seeds: &[u64]) -> f64 {
    let runs = run_seeds(team, seeds, 60.0);
    for (seed, summary) in &runs {
        assert!(summary.tracks, "{} seed {seed}: {summary:?}", team.name);
        assert!(
            summary.all_in_view_share >= 0.99,
            "{} seed {seed}: all in view {:.3}",
            team.name,
            summary.all_in_view_share
        );
    }
    let squares: f64 = runs
        .iter()
        .map(|(_, s)| s.snapshot_rmse_m.expect("scored fixes").powi(2))
        .sum();
    (squares / runs.len() as f64).sqrt()
}

#[test]
fn four_robots_on_an_arc_track_with_a_smaller_error_than_four_side_by_side() {
    use eval::design::{DesignOptions, Shapes, designed_scenario};
    let base = Team::built_in("team-4").expect("built in");
    let options = DesignOptions {
        max_range_m: Some(0.55),
        shapes: Shapes::Abreast,
        ..DesignOptions::khepera(4)
    };
    let (abreast, text) = designed_scenario(&base, &options, "abreast-4").expect("designed");
    let abreast_team = Team::from_toml(&text, "abreast-4").expect("loads");
    assert!(!is_an_arc(abreast_team.file()));
    let seeds = [1, 2];
    let arc_rmse = tracked_rmse(base.file(), &seeds);
    let abreast_rmse = tracked_rmse(abreast_team.file(), &seeds);
    // Bounds 11.2 mm on the arc against 13.8 side by side; the fixes follow them.
    assert!(abreast.bound_m > 0.0135, "{abreast:?}");
    assert!(
        arc_rmse < 0.9 * abreast_rmse,
        "arc {arc_rmse:.5} m against side by side {abreast_rmse:.5} m"
    );
}

#[test]
fn the_designed_pair_tracks_with_a_smaller_error_than_the_paper_formation() {
    use eval::design::{DesignOptions, designed_scenario};
    let base = Team::built_in("paper-simulation").expect("built in");
    let (design, text) =
        designed_scenario(&base, &DesignOptions::khepera(2), "designed-pair").expect("designed");
    let designed = Team::from_toml(&text, "designed-pair").expect("the written scenario loads");
    let seeds = [1, 2, 3];
    let designed_rmse = tracked_rmse(designed.file(), &seeds);
    let paper_rmse = tracked_rmse(base.file(), &seeds);
    // The bound falls from 7.82 mm to about 7.3 mm; the fixes follow it.
    assert!(design.bound_m < 7.5e-3, "{design:?}");
    assert!(
        designed_rmse < 0.97 * paper_rmse,
        "designed {designed_rmse:.5} m against the paper's {paper_rmse:.5} m"
    );
}
