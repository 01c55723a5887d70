//! The fault matrix: every simulated fault alone at a few levels, and a few combined,
//! against the default scenario with fixed seeds.
//!
//! The matrix is run once per test binary (two runs at a time, as `run_seeds` does) and
//! shared by the tests below through a `OnceLock`, so the whole module costs one pass
//! of about 20 runs however many of its tests run. Each test states a quality bound
//! that could fail and checks that the fault really happened (the counter it moves).
//! `cargo test -p integration-tests faults -- --nocapture` prints the matrix.

use std::sync::OnceLock;

use eval::metrics::Summary;
use hal_sim::faults::{Occlusion, Silence};
use integration_tests::{default_scenario, run};
use run_record::{Entry, EventKind, Happening, Rejection, Truth};
use team_file::TeamFile;
use tracker_core::tracker::TrackerEvent;

/// One seed for the whole matrix, so the rows differ only by their fault.
const SEED: u64 = 11;
const LONG_S: f64 = 120.0;
const SHORT_S: f64 = 60.0;

struct Case {
    fault: &'static str,
    level: &'static str,
    duration_s: f64,
    apply: fn(&mut TeamFile),
}

/// What one run of the matrix measured, beyond its summary.
struct Row {
    fault: &'static str,
    level: &'static str,
    summary: Summary,
    /// Per robot: fixes it computed, frames rejected as replays or stale (duplicates
    /// and reordering), as undecodable (corruption), and the largest distance between
    /// its odometry and its true position.
    fixes: Vec<usize>,
    replays: Vec<usize>,
    undecodable: Vec<usize>,
    odometry_error_max_m: Vec<f64>,
    /// Per robot: the longest loss of the target that ended in a reacquisition.
    longest_loss_s: Vec<f64>,
}

fn cases() -> Vec<Case> {
    vec![
        Case {
            fault: "none",
            level: "-",
            duration_s: LONG_S,
            apply: |_| {},
        },
        Case {
            fault: "radio loss",
            level: "10 %",
            duration_s: LONG_S,
            apply: |s| s.world.radio.loss_probability = 0.1,
        },
        Case {
            fault: "radio loss",
            level: "30 %",
            duration_s: LONG_S,
            apply: |s| s.world.radio.loss_probability = 0.3,
        },
        Case {
            fault: "radio loss",
            level: "50 %",
            duration_s: LONG_S,
            apply: |s| s.world.radio.loss_probability = 0.5,
        },
        Case {
            fault: "radio latency",
            level: "0.1 s",
            duration_s: LONG_S,
            apply: |s| s.world.radio.latency_s = 0.1,
        },
        Case {
            fault: "radio latency",
            level: "0.3 s",
            duration_s: LONG_S,
            apply: |s| s.world.radio.latency_s = 0.3,
        },
        Case {
            fault: "radio latency",
            level: "0.5 s",
            duration_s: LONG_S,
            apply: |s| s.world.radio.latency_s = 0.5,
        },
        Case {
            fault: "radio duplicates",
            level: "20 %",
            duration_s: SHORT_S,
            apply: |s| s.world.faults.radio.duplicate_probability = 0.2,
        },
        Case {
            fault: "radio reorder jitter",
            level: "0.1 s",
            duration_s: SHORT_S,
            apply: |s| s.world.faults.radio.reorder_jitter_s = 0.1,
        },
        Case {
            fault: "radio corruption",
            level: "10 %",
            duration_s: SHORT_S,
            apply: |s| s.world.faults.radio.corrupt_probability = 0.1,
        },
        Case {
            fault: "teammate silent",
            level: "robot 2, 20-23 s",
            duration_s: SHORT_S,
            apply: |s| {
                s.world.faults.radio.silences.push(Silence {
                    robot_id: 2,
                    from_s: 20.0,
                    to_s: 23.0,
                })
            },
        },
        Case {
            fault: "occlusion",
            level: "robot 1, 20-22 s",
            duration_s: SHORT_S,
            apply: |s| {
                s.world.faults.camera.occlusions.push(Occlusion {
                    robot_id: Some(1),
                    from_s: 20.0,
                    to_s: 22.0,
                })
            },
        },
        Case {
            fault: "occlusion",
            level: "both, 20-23 s",
            // 120 s: 3 s without the target in 60 s would be exactly the 5 % that
            // "tracks" allows.
            duration_s: LONG_S,
            apply: |s| {
                s.world.faults.camera.occlusions.push(Occlusion {
                    robot_id: None,
                    from_s: 20.0,
                    to_s: 23.0,
                })
            },
        },
        Case {
            fault: "outlier bearings",
            level: "5 %, +-0.1 rad",
            duration_s: LONG_S,
            apply: |s| {
                s.world.faults.camera.outlier_probability = 0.05;
                s.world.faults.camera.outlier_max_rad = 0.1;
            },
        },
        Case {
            fault: "flat scans",
            level: "5 %",
            duration_s: SHORT_S,
            apply: |s| s.world.faults.camera.flat_probability = 0.05,
        },
        Case {
            fault: "saturated scans",
            level: "5 %",
            duration_s: SHORT_S,
            apply: |s| s.world.faults.camera.saturated_probability = 0.05,
        },
        Case {
            fault: "wheel slip",
            level: "0.5 %",
            duration_s: LONG_S,
            apply: |s| s.world.slip.std_fraction = 0.005,
        },
        Case {
            fault: "counter wrap",
            level: "start i32::MAX - 5000",
            duration_s: SHORT_S,
            apply: |s| s.world.encoder_start = i32::MAX - 5000,
        },
        Case {
            fault: "loss + latency + outliers",
            level: "20 %, 0.2 s, 5 % +-0.1 rad",
            duration_s: LONG_S,
            apply: |s| {
                s.world.radio.loss_probability = 0.2;
                s.world.radio.latency_s = 0.2;
                s.world.faults.camera.outlier_probability = 0.05;
                s.world.faults.camera.outlier_max_rad = 0.1;
            },
        },
        Case {
            fault: "duplicates + reorder + corruption",
            level: "20 %, 0.1 s, 10 %",
            duration_s: LONG_S,
            apply: |s| {
                s.world.faults.radio.duplicate_probability = 0.2;
                s.world.faults.radio.reorder_jitter_s = 0.1;
                s.world.faults.radio.corrupt_probability = 0.1;
            },
        },
    ]
}

fn run_case(case: &Case) -> Row {
    let mut scenario = default_scenario();
    (case.apply)(&mut scenario);
    let (record, summary) = run(&scenario, SEED, case.duration_s);
    let robots = record.header.robot_ids.len();
    let mut row = Row {
        fault: case.fault,
        level: case.level,
        summary,
        fixes: vec![0; robots],
        replays: vec![0; robots],
        undecodable: vec![0; robots],
        odometry_error_max_m: vec![0.0; robots],
        longest_loss_s: vec![0.0; robots],
    };
    let index_of = |id: u8| record.header.robot_ids.iter().position(|&r| r == id);
    let mut truth: Option<&Truth> = None;
    for entry in &record.entries {
        match entry {
            Entry::Truth(t) => truth = Some(t),
            Entry::Fix(fix) => {
                if let Some(index) = index_of(fix.robot) {
                    row.fixes[index] += 1;
                }
            }
            Entry::Event(event) => {
                let Some(index) = index_of(event.robot) else {
                    continue;
                };
                match &event.what.kind() {
                    EventKind::FrameRejected(Rejection::Replay | Rejection::Stale) => {
                        row.replays[index] += 1
                    }
                    EventKind::FrameRejected(Rejection::Undecodable) => row.undecodable[index] += 1,
                    _ => {}
                }
                if let Happening::Tracker(TrackerEvent::TargetReacquired { after }) = &event.what {
                    row.longest_loss_s[index] = row.longest_loss_s[index].max(after.as_secs_f64())
                }
            }
            Entry::Cycle(cycle) => {
                let Some(index) = index_of(cycle.robot) else {
                    continue;
                };
                if let Some(truth) = truth.filter(|t| t.time == cycle.time) {
                    let t = truth.robots[index];
                    let error = (t[0] - cycle.odometry[0]).hypot(t[1] - cycle.odometry[1]);
                    row.odometry_error_max_m[index] = row.odometry_error_max_m[index].max(error);
                }
            }
            _ => {}
        }
    }
    row
}

/// The whole matrix, run once, two runs at a time.
fn matrix() -> &'static [Row] {
    static MATRIX: OnceLock<Vec<Row>> = OnceLock::new();
    MATRIX.get_or_init(|| {
        let cases = cases();
        let mut rows = Vec::new();
        for pair in cases.chunks(2) {
            std::thread::scope(|scope| {
                let handles: Vec<_> = pair
                    .iter()
                    .map(|case| scope.spawn(move || run_case(case)))
                    .collect();
                rows.extend(handles.into_iter().map(|h| h.join().expect("run thread")));
            });
        }
        rows
    })
}

fn row(fault: &str, level: &str) -> &'static Row {
    matrix()
        .iter()
        .find(|r| r.fault == fault && r.level == level)
        .unwrap_or_else(|| panic!("no row {fault} / {level}"))
}

fn mm(value: Option<f64>) -> String {
    value.map_or("-".into(), |v| format!("{:.2}", v * 1e3))
}

fn per_robot<T: std::fmt::Display>(values: impl Iterator<Item = T>) -> String {
    values.map(|v| v.to_string()).collect::<Vec<_>>().join("/")
}

#[test]
fn faults_matrix_table() {
    let mut table = String::from(
        "| fault | level | both in view (%) | after convergence (%) | tracks | estimate RMSE (mm) | snapshot RMSE (mm) | fixes / possible (%) | losses | recoveries | rejected frames | replays+stale | undecodable | longest loss (s) | odometry error max (mm) |\n\
         |---|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in matrix() {
        let s = &r.summary;
        table.push_str(&format!(
            "| {} | {} | {:.2} | {} | {} | {} | {} | {:.1} | {} | {} | {} | {} | {} | {} | {} |\n",
            r.fault,
            r.level,
            s.all_in_view_share * 100.0,
            s.all_in_view_after_convergence
                .map_or("-".into(), |v| format!("{:.2}", v * 100.0)),
            if s.tracks { "yes" } else { "no" },
            mm(s.estimate_rmse_m),
            mm(s.snapshot_rmse_m),
            s.fixes as f64 / (2 * s.ticks) as f64 * 100.0,
            per_robot(s.robots.iter().map(|x| x.losses)),
            per_robot(s.robots.iter().map(|x| x.recoveries)),
            per_robot(s.robots.iter().map(|x| x.rejected_frames)),
            per_robot(r.replays.iter()),
            per_robot(r.undecodable.iter()),
            per_robot(r.longest_loss_s.iter().map(|v| format!("{v:.2}"))),
            per_robot(
                r.odometry_error_max_m
                    .iter()
                    .map(|v| format!("{:.2}", v * 1e3))
            ),
        ));
    }
    eprintln!(
        "fault matrix, default scenario, seed {SEED} (per-robot columns: robot 1/robot 2)\n{table}"
    );
    assert_eq!(matrix().len(), cases().len());
}

/// Share of the possible fixes (two robots, one per tick each) that were computed.
fn fix_share(r: &Row) -> f64 {
    r.summary.fixes as f64 / (2 * r.summary.ticks) as f64
}

fn estimate_rmse_mm(r: &Row) -> f64 {
    r.summary.estimate_rmse_m.expect("an estimate") * 1e3
}

/// The bounds every run that should track meets: "tracks" (both in view in 95 % of the
/// steps after convergence), both in view in `min_share` of all steps, and the
/// estimate RMSE at most `max_rmse_mm`.
fn assert_tracks(r: &Row, min_share: f64, max_rmse_mm: f64) {
    let s = &r.summary;
    let what = format!("{} {}", r.fault, r.level);
    assert!(s.tracks, "{what}: does not track: {s:?}");
    assert!(
        s.all_in_view_share >= min_share,
        "{what}: target in both views in only {:.2} % of steps",
        s.all_in_view_share * 100.0
    );
    let rmse = estimate_rmse_mm(r);
    assert!(
        rmse <= max_rmse_mm,
        "{what}: estimate RMSE {rmse:.2} mm above {max_rmse_mm} mm"
    );
}

fn no_losses(r: &Row) {
    for robot in &r.summary.robots {
        assert_eq!(robot.losses, 0, "{} {}: {robot:?}", r.fault, r.level);
    }
}

// Bounds below: measured on seed 11 (see the table in `faults_matrix_table`), then
// loosened, typically to about 1.5-2 times the measured RMSE and a few points below the
// measured shares, so that they hold with margin but a real regression fails them.
// Baseline: 100 % both in view, estimate RMSE 3.6 mm.

#[test]
fn faults_baseline_tracks() {
    let r = row("none", "-");
    assert_tracks(r, 0.99, 6.0);
    no_losses(r);
    assert!(fix_share(r) > 0.99);
}

#[test]
fn faults_radio_loss_up_to_50_percent_tracks_and_costs_fixes() {
    // Measured: 100 % in view at every level; RMSE 3.9 / 4.5 / 5.4 mm; fixes 90 / 70 / 50 %.
    for (level, p, max_rmse) in [("10 %", 0.1, 7.0), ("30 %", 0.3, 8.0), ("50 %", 0.5, 10.0)] {
        let r = row("radio loss", level);
        assert_tracks(r, 0.99, max_rmse);
        no_losses(r);
        let share = fix_share(r);
        assert!(
            (share - (1.0 - p)).abs() < 0.05,
            "loss {level}: {:.1} % of the fixes",
            share * 100.0
        );
    }
}

#[test]
fn faults_radio_latency_up_to_half_a_second_tracks() {
    // Latency up to 10 control periods: frames are paired with the robot's own bearing
    // of the same time stamp (2 s of history), so no fix is lost, but the estimate is
    // older. Measured RMSE 3.9 / 5.2 / 6.4 mm, fixes >= 99.6 %.
    let mut previous = estimate_rmse_mm(row("none", "-"));
    for (level, max_rmse) in [("0.1 s", 7.0), ("0.3 s", 9.0), ("0.5 s", 11.0)] {
        let r = row("radio latency", level);
        assert_tracks(r, 0.99, max_rmse);
        no_losses(r);
        assert!(fix_share(r) > 0.98, "latency {level}: fixes lost");
        // The counter that moves: the estimate degrades with the latency.
        let rmse = estimate_rmse_mm(r);
        assert!(rmse > previous, "latency {level}: RMSE {rmse:.2} mm");
        previous = rmse;
    }
}

#[test]
fn faults_duplicated_frames_are_rejected_as_replays() {
    // Measured: 246 / 214 replays of about 1200 frames each, RMSE 3.9 mm, fixes 99.9 %.
    let r = row("radio duplicates", "20 %");
    assert_tracks(r, 0.99, 6.0);
    assert!(fix_share(r) > 0.98);
    let ticks = r.summary.ticks;
    for (index, &replays) in r.replays.iter().enumerate() {
        assert!(
            replays > ticks / 10 && replays < ticks * 3 / 10,
            "robot {index}: {replays} replays rejected in {ticks} ticks"
        );
        assert_eq!(replays, r.summary.robots[index].rejected_frames);
    }
}

#[test]
fn faults_reordered_frames_still_pair_into_fixes() {
    // Measured: fixes 99.8 %, RMSE 4.3 mm, nothing rejected. A frame overtaken on the
    // way is proved new by its sequence number and pairs with this robot's bearing of
    // its own time (before that was fixed, 0.1 s of jitter cost 31 % of the fixes).
    let r = row("radio reorder jitter", "0.1 s");
    assert_tracks(r, 0.99, 7.0);
    assert!(fix_share(r) > 0.97, "{:.1} % fixes", fix_share(r) * 100.0);
    for (index, robot) in r.summary.robots.iter().enumerate() {
        assert_eq!(
            robot.rejected_frames, 0,
            "robot {index}: reordered frames rejected"
        );
    }
}

#[test]
fn faults_corrupted_frames_are_rejected_and_never_move_the_estimate() {
    // Measured: 147 / 102 frames undecodable (every corrupted frame fails the CRC),
    // fixes 89.6 %, RMSE 4.1 mm.
    let r = row("radio corruption", "10 %");
    assert_tracks(r, 0.99, 6.5);
    let ticks = r.summary.ticks;
    for (index, robot) in r.summary.robots.iter().enumerate() {
        assert!(robot.rejected_frames > 0, "robot {index}: nothing rejected");
        assert!(
            r.undecodable[index] > ticks / 20,
            "robot {index}: {} undecodable",
            r.undecodable[index]
        );
    }
    assert!(fix_share(r) > 0.8 && fix_share(r) < 0.95);
}

#[test]
fn faults_a_silent_teammate_is_used_again_when_it_comes_back() {
    // Robot 2 silent for 3 s: robot 1 has no fix for 3 s (60 ticks), robot 2 still
    // pairs robot 1's frames. Measured: fixes 97.4 %, RMSE 4.8 mm, no loss.
    let r = row("teammate silent", "robot 2, 20-23 s");
    assert_tracks(r, 0.99, 8.0);
    no_losses(r);
    let ticks = r.summary.ticks;
    assert!(r.fixes[0] + 50 <= ticks, "robot 1: {} fixes", r.fixes[0]);
    assert!(
        r.fixes[0] + 75 >= ticks,
        "robot 1 never came back: {}",
        r.fixes[0]
    );
    assert!(r.fixes[1] + 5 >= ticks, "robot 2: {} fixes", r.fixes[1]);
}

#[test]
fn faults_occlusion_is_reported_and_recovered() {
    // One robot occluded for 2 s (60 s run): measured 96.7 % both in view, 1 loss and 1
    // recovery after 2.0 s, RMSE 4.5 mm. Both occluded for 3 s (120 s run): 1 loss and
    // 1 recovery each after 3.0 s.
    let one = row("occlusion", "robot 1, 20-22 s");
    assert_tracks(one, 0.95, 8.0);
    let robot1 = &one.summary.robots[0];
    assert!(robot1.losses >= 1 && robot1.recoveries >= 1, "{robot1:?}");
    assert_eq!(one.summary.robots[1].losses, 0);
    // Reacquired within half a second of the occlusion's end.
    assert!(
        one.longest_loss_s[0] >= 1.9 && one.longest_loss_s[0] <= 2.5,
        "robot 1 lost the target for {} s",
        one.longest_loss_s[0]
    );
    let both = row("occlusion", "both, 20-23 s");
    assert_tracks(both, 0.96, 9.0);
    for (index, robot) in both.summary.robots.iter().enumerate() {
        assert!(robot.losses >= 1 && robot.recoveries >= 1, "{robot:?}");
        assert!(
            both.longest_loss_s[index] >= 2.9 && both.longest_loss_s[index] <= 3.5,
            "robot {index} lost the target for {} s",
            both.longest_loss_s[index]
        );
    }
}

#[test]
fn faults_outlier_bearings_raise_the_fix_error_but_track() {
    // Measured: snapshot RMSE 11.3 mm against 7.95 mm without, estimate RMSE 5.2 mm.
    let r = row("outlier bearings", "5 %, +-0.1 rad");
    assert_tracks(r, 0.99, 9.0);
    no_losses(r);
    let baseline = row("none", "-").summary.snapshot_rmse_m.expect("fixes");
    let snapshot = r.summary.snapshot_rmse_m.expect("fixes");
    assert!(snapshot > 1.2 * baseline, "{snapshot} against {baseline}");
}

#[test]
fn faults_flat_and_saturated_scans_are_single_step_losses() {
    // A bad scan is a loss of one step, reported and recovered at the next: with 5 %
    // per robot the target is "in both views" in about 0.95^2 = 90 % of the steps, so
    // "tracks" (95 %) cannot hold by its definition; the estimate is unharmed.
    // Measured: 89.5 / 90.3 % both in view, 55-69 losses per robot, each recovered
    // after one step, RMSE 3.9 / 4.1 mm.
    for fault in ["flat scans", "saturated scans"] {
        let r = row(fault, "5 %");
        let s = &r.summary;
        assert!(
            s.all_in_view_share >= 0.85,
            "{fault}: {:.2} % both in view",
            s.all_in_view_share * 100.0
        );
        assert!(
            estimate_rmse_mm(r) <= 6.5,
            "{fault}: {:?}",
            s.estimate_rmse_m
        );
        for (index, robot) in s.robots.iter().enumerate() {
            assert!(robot.losses >= 20, "{fault}: robot {index}: {robot:?}");
            assert!(robot.recoveries + 1 >= robot.losses, "{fault}: {robot:?}");
            assert!(
                r.longest_loss_s[index] <= 0.25,
                "{fault}: robot {index} lost the target for {} s",
                r.longest_loss_s[index]
            );
        }
    }
}

#[test]
fn faults_wheel_slip_drifts_odometry_and_the_formation_still_tracks() {
    // Measured: odometry off by up to several mm, estimate RMSE 9.0 mm (the estimate
    // is in the drifting odometry frame, the error against the world's).
    let r = row("wheel slip", "0.5 %");
    assert_tracks(r, 0.99, 15.0);
    for (index, &error) in r.odometry_error_max_m.iter().enumerate() {
        assert!(
            error > 1e-3,
            "robot {index}: odometry off by {error} m only"
        );
    }
    assert!(r.summary.snapshot_rmse_over_bound.expect("ratio") > 1.0);
}

#[test]
fn faults_counters_wrapping_around_32_bits_change_nothing() {
    // The counters start 5000 pulses (417 mm) below i32::MAX and wrap within the run;
    // odometry must not jump. Measured: the same as the baseline's odometry error.
    let r = row("counter wrap", "start i32::MAX - 5000");
    assert_tracks(r, 0.99, 6.0);
    no_losses(r);
    let baseline = &row("none", "-").odometry_error_max_m;
    for (index, &error) in r.odometry_error_max_m.iter().enumerate() {
        assert!(
            error < baseline[index] + 1e-3,
            "robot {index}: odometry off by {error} m after the wrap"
        );
    }
}

#[test]
fn faults_combined_radio_and_camera_faults_track() {
    // 20 % loss + 0.2 s latency + 5 % outliers: measured RMSE 7.1 mm, fixes 79.8 %.
    let a = row("loss + latency + outliers", "20 %, 0.2 s, 5 % +-0.1 rad");
    assert_tracks(a, 0.99, 12.0);
    assert!(fix_share(a) < 0.85);
    // Duplicates + reorder + corruption: measured RMSE 4.1 mm, fixes 91.2 % (what
    // corruption takes), both kinds of rejection on both robots.
    let b = row("duplicates + reorder + corruption", "20 %, 0.1 s, 10 %");
    assert_tracks(b, 0.99, 7.0);
    assert!(fix_share(b) > 0.85);
    for index in 0..2 {
        assert!(b.replays[index] > 100 && b.undecodable[index] > 100);
    }
}

#[test]
fn faults_runs_are_reproducible() {
    // Every fault draws from the seeded per-robot streams: the same seed, the same run.
    let mut scenario = default_scenario();
    scenario.world.faults.radio.duplicate_probability = 0.2;
    scenario.world.faults.radio.reorder_jitter_s = 0.1;
    scenario.world.faults.radio.corrupt_probability = 0.1;
    scenario.world.faults.camera.outlier_probability = 0.05;
    scenario.world.faults.camera.outlier_max_rad = 0.1;
    scenario.world.faults.camera.flat_probability = 0.05;
    let (first, _) = run(&scenario, 3, 10.0);
    let (again, _) = run(&scenario, 3, 10.0);
    assert!(first.bytes() == again.bytes());
}
