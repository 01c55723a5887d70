//! `tracker-app score RUN_DIR... --truth FILE` on a simulated run of the same world:
//! the simulator's record split into two hardware-style run directories (one per
//! robot, on the robot clock, stamped a little after their slots, no truth) and the
//! world's truth written as `khepera-emu --truth` writes it (a record), every 0.1 s. The binary
//! prints and writes the score `eval::score` gives (whose agreement with the simulated
//! run's own summary the eval crate's tests check), and one run alone its own summary.

use std::path::{Path, PathBuf};
use std::process::Command;

use eval::metrics::Summary;
use eval::score::map_times;
use khepera_firmware::truth::write_truth;
use run_record::dir::{CONFIG_FILE, RECORD_FILE};
use run_record::{Entry, RecordWriter, Sink as _, Truth};
use runner::sim_run::{RunOptions, run_simulation};
use team_file::Team;
use tracker_core::time::Time;

/// World time 0 on the robot clock: a slot of the 50 ms period, some three years after
/// the clock's epoch, as the emulator's is.
const WORLD0_US: i64 = 97_000_000_000_000;

/// How late after its slot a robot's loop stamps a cycle: up to 3 ms, varying.
fn stamp(robot: u8, time: Time) -> Time {
    let slot = time.as_micros() / 50_000;
    let late = (slot * 7919 + i64::from(robot) * 1000) % 3000;
    Time::from_micros(WORLD0_US + time.as_micros() + late)
}

fn robot_of(entry: &Entry) -> Option<u8> {
    match entry {
        Entry::Cycle(c) => Some(c.robot),
        Entry::Fix(f) => Some(f.robot),
        Entry::Plan(p) => Some(p.robot),
        Entry::Event(e) => Some(e.robot),
        Entry::Header(_) | Entry::Truth(_) | Entry::Forged(_) => None,
    }
}

/// Writes robot `id`'s part of `entries` as its hardware run would: header, config and
/// record in `dir`, the robot's entries on the robot clock.
fn hardware_run(team: &Team, id: u8, entries: &[Entry], dir: &Path) {
    let header = runner::hardware::header(team, id, "/dev/pts/9");
    let config = toml::to_string_pretty(team).expect("the team serialises");
    std::fs::write(dir.join(CONFIG_FILE), config).expect("config.toml");
    let mut record = RecordWriter::create(&dir.join(RECORD_FILE)).expect("record");
    record.record(&Entry::Header(header)).expect("header");
    for entry in entries.iter().filter(|e| robot_of(e) == Some(id)) {
        let moved = map_times(entry.clone(), |t| stamp(id, t));
        record.record(&moved).expect("entry");
    }
    record.flush().expect("record written");
}

/// The world's truth every `step_us`, as khepera-emu writes it: a record on the robot
/// clock.
fn truth_file(team: &Team, entries: &[Entry], step_us: i64, path: &Path) {
    let samples: Vec<Truth> = entries
        .iter()
        .filter_map(|e| match e {
            Entry::Truth(t) if t.time.as_micros() % step_us == 0 => Some(t),
            _ => None,
        })
        .map(|t: &Truth| Truth {
            time: Time::from_micros(WORLD0_US + t.time.as_micros()),
            ..t.clone()
        })
        .collect();
    let header = runner::sim_run::truth_header(team);
    write_truth(path, header, Time::from_micros(WORLD0_US), &samples).expect("truth written");
}

fn close(name: &str, scored: Option<f64>, simulated: Option<f64>, relative: f64) {
    let (Some(a), Some(b)) = (scored, simulated) else {
        panic!("{name}: scored {scored:?}, simulated {simulated:?}");
    };
    eprintln!("{name}: scored {a:.6e}, simulated {b:.6e}");
    assert!(
        (a - b).abs() <= relative * b.abs(),
        "{name}: scored {a}, simulated {b}"
    );
}

#[test]
fn score_prints_and_writes_the_score_of_hardware_runs_against_their_truth() {
    let team = Team::built_in("paper-simulation").expect("scenario");
    let mut entries: Vec<Entry> = Vec::new();
    let options = RunOptions {
        seed: 5,
        duration_s: 30.0,
    };
    run_simulation(&team, options, &mut entries).expect("runs");
    let Some(Entry::Header(header)) = entries.first() else {
        panic!("a record starts with its header");
    };
    let simulated = Summary::of_entries(&header.expectation, &header.robot_ids, &entries[1..]);
    let dir = tempfile::tempdir().expect("tempdir");
    let dirs: Vec<PathBuf> = header
        .robot_ids
        .iter()
        .map(|id| dir.path().join(format!("robot{id}-run")))
        .collect();
    for (id, run_dir) in header.robot_ids.iter().zip(&dirs) {
        std::fs::create_dir(run_dir).expect("run dir");
        hardware_run(&team, *id, &entries, run_dir);
    }
    let truth = dir.path().join("truth.bin");
    truth_file(&team, &entries, 100_000, &truth);
    let scored = eval::score::score_runs(&dirs, &truth).expect("scored");
    let s = &scored.summary;

    // The binary says the same, and writes it where asked.
    let out = dir.path().join("scored");
    let mut args: Vec<&std::ffi::OsStr> = dirs.iter().map(|d| d.as_os_str()).collect();
    args.extend([
        "--truth".as_ref(),
        truth.as_os_str(),
        "--output".as_ref(),
        out.as_os_str(),
    ]);
    let output = Command::new(env!("CARGO_BIN_EXE_tracker-app"))
        .arg("score")
        .args(&args)
        .output()
        .expect("tracker-app starts");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let line = format!(
        "over {} of {} fixes",
        simulated.scored_fixes, simulated.fixes
    );
    assert!(stdout.contains(&line), "{stdout}");
    assert!(stdout.contains("cycles not scored:    none"), "{stdout}");
    let json = std::fs::read_to_string(out.join("summary.json")).expect("summary.json");
    let written: Summary = serde_json::from_str(&json).expect("a summary");
    assert_eq!(
        (written.fixes, written.scored_fixes),
        (s.fixes, s.scored_fixes)
    );
    close(
        "written RMSE (m)",
        written.snapshot_rmse_m,
        s.snapshot_rmse_m,
        1e-12,
    );
    // The scored run is a run directory: its own record (the truth in it) scores to
    // the same summary, and export takes it, truth columns filled.
    assert!(stdout.contains("scored run in"), "{stdout}");
    let again = Command::new(env!("CARGO_BIN_EXE_tracker-app"))
        .args(["score".as_ref(), out.as_os_str(), "--json".as_ref()])
        .output()
        .expect("tracker-app starts");
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    let rescored: Summary = serde_json::from_slice(&again.stdout).expect("a summary");
    assert_eq!(rescored.scored_fixes, s.scored_fixes);
    close(
        "rescored RMSE (m)",
        rescored.snapshot_rmse_m,
        s.snapshot_rmse_m,
        1e-12,
    );
    let export = Command::new(env!("CARGO_BIN_EXE_tracker-app"))
        .arg("export")
        .arg(&out)
        .output()
        .expect("tracker-app starts");
    assert!(
        export.status.success(),
        "{}",
        String::from_utf8_lossy(&export.stderr)
    );
    let csv = std::fs::read_to_string(out.join("run.csv")).expect("run.csv");
    let first_row = csv.lines().nth(1).expect("a row");
    assert!(
        first_row.split(',').nth(1).is_some_and(|x| !x.is_empty()),
        "{first_row}"
    );

    // One robot's run for a pair: said in the first line, and exit status 2.
    let lone = Command::new(env!("CARGO_BIN_EXE_tracker-app"))
        .arg("score")
        .arg(&dirs[0])
        .arg("--truth")
        .arg(&truth)
        .output()
        .expect("tracker-app starts");
    let said = String::from_utf8_lossy(&lone.stdout);
    assert_eq!(lone.status.code(), Some(2), "{said}");
    let first = said.lines().next().unwrap_or_default();
    assert!(first.contains("NO RUN of robot 2"), "{first}");

    let own = Command::new(env!("CARGO_BIN_EXE_tracker-app"))
        .arg("score")
        .arg(&dirs[0])
        .output()
        .expect("tracker-app starts");
    let said = String::from_utf8_lossy(&own.stdout);
    assert!(own.status.success(), "{said}");
    let made = entries
        .iter()
        .filter(|e| matches!(e, Entry::Fix(f) if f.robot == 1))
        .count();
    assert!(
        said.contains(&format!(
            "fixes:                {made} in 601 cycles; no ground truth"
        )),
        "a hardware run's own summary counts its fixes: {said}"
    );
    assert!(!said.contains("over 0"), "{said}");
}
