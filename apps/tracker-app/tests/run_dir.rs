//! A run directory has one writer, and a write that fails (a full disk) is said: the
//! file named, the run ended with exit 1, the summary saying so, and exports written
//! whole or not at all.

use std::os::unix::fs::symlink;
use std::path::Path;
use std::process::{Command, Output};

fn tracker_app(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tracker-app"))
        .args(args)
        .output()
        .expect("tracker-app runs")
}

fn sim_into(dir: &Path) -> Command {
    sim_of(dir, "5")
}

fn sim_of(dir: &Path, duration_s: &str) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_tracker-app"));
    command
        .args([
            "--backend",
            "sim",
            "--duration",
            duration_s,
            "--log-level",
            "warn",
        ])
        .arg("--output")
        .arg(dir);
    command
}

fn summary_json(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("JSON")
}

#[test]
fn three_concurrent_runs_into_one_directory_leave_one_whole_run_and_two_refusals() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("run");
    // Started at once: each spawned before any is waited for; long enough runs (the
    // default 1200 s scenario, about a second here) that all three overlap.
    let running: Vec<_> = (0..3)
        .map(|_| {
            sim_of(&dir.path().join("together"), "1200")
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .expect("spawn")
        })
        .collect();
    let outputs: Vec<Output> = running
        .into_iter()
        .map(|c| c.wait_with_output().expect("wait"))
        .collect();
    let codes: Vec<Option<i32>> = outputs.iter().map(|o| o.status.code()).collect();
    eprintln!("exit codes of the three concurrent runs: {codes:?}");
    assert_eq!(
        codes.iter().filter(|&&c| c == Some(0)).count(),
        1,
        "{codes:?}"
    );
    assert_eq!(
        codes.iter().filter(|&&c| c == Some(2)).count(),
        2,
        "{codes:?}"
    );
    for refused in outputs.iter().filter(|o| o.status.code() == Some(2)) {
        let stderr = String::from_utf8_lossy(&refused.stderr);
        eprintln!("refused: {}", stderr.trim());
        // Refused by the lock, while the other run writes: not after it.
        assert!(
            stderr.contains("is being written by another run (process"),
            "{stderr}"
        );
    }
    // The one whole run: its record complete, its summary that of its record.
    let together = dir.path().join("together");
    let scored = tracker_app(&["score", &together.to_string_lossy(), "--json"]);
    assert!(scored.status.success(), "{scored:?}");
    let from_record: serde_json::Value =
        serde_json::from_slice(&scored.stdout).expect("score's JSON");
    assert_eq!(from_record["record"]["status"], "complete");
    let written = summary_json(&together);
    assert_eq!(written["outcome"], "completed");
    for key in ["ticks", "fixes", "snapshot_rmse_m", "estimate_rmse_m"] {
        assert_eq!(written[key], from_record[key], "{key}");
    }
    // Run one after another into the first directory: the second and third refused
    // as a directory that holds a run.
    let codes: Vec<Option<i32>> = (0..3)
        .map(|_| sim_into(&out).status().ok().and_then(|s| s.code()))
        .collect();
    assert_eq!(codes, [Some(0), Some(2), Some(2)]);
}

#[test]
fn a_run_into_a_locked_directory_is_refused_naming_the_holder() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("run");
    let held = run_record::dir::lock(&out).expect("locked by the test");
    let output = sim_into(&out).output().expect("runs");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains(&format!("another run (process {})", std::process::id())),
        "{stderr}"
    );
    assert!(!out.join("record.bin").exists(), "nothing written");
    drop(held);
    assert!(sim_into(&out).status().expect("runs").success());
}

#[test]
fn overwrite_leaves_nothing_of_the_old_run() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("run");
    let first = sim_into(&out)
        .arg("--csv")
        .arg("--plot")
        .output()
        .expect("runs");
    assert!(first.status.success(), "{first:?}");
    assert!(out.join("figures").exists() && out.join("run.csv").exists());
    let second = sim_into(&out).arg("--overwrite").output().expect("runs");
    assert!(second.status.success(), "{second:?}");
    assert!(!out.join("figures").exists(), "old figures left");
    assert!(!out.join("run.csv").exists(), "old CSV left");
    assert!(out.join("record.bin").is_file() && out.join("summary.json").is_file());
}

#[test]
fn a_full_disk_names_the_record_ends_the_run_with_exit_1_and_the_summary_says_why() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("run");
    std::fs::create_dir_all(&out).expect("dir");
    // Every write to the record fails as on a full disk.
    symlink("/dev/full", out.join("record.bin")).expect("symlink");
    let output = sim_into(&out).output().expect("runs");
    let stderr = String::from_utf8_lossy(&output.stderr);
    let stdout = String::from_utf8_lossy(&output.stdout);
    eprintln!(
        "disk full: exit {:?}, {}",
        output.status.code(),
        stderr.trim()
    );
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("record.bin: No space left on device"),
        "{stderr}"
    );
    let first_line = stdout.lines().next().unwrap_or_default();
    assert!(first_line.contains("FAILED: "), "{first_line}");
    assert!(first_line.contains("record.bin"), "{first_line}");
    let summary = summary_json(&out);
    let failed = summary["outcome"]["failed"].as_str().unwrap_or_default();
    assert!(failed.contains("record.bin"), "{summary}");
    assert_eq!(summary["record"]["complete"], false);
}

#[test]
fn an_export_that_cannot_be_written_leaves_no_part_of_it() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("run");
    assert!(sim_into(&out).status().expect("runs").success());
    // The export's temporary file is the full disk.
    symlink("/dev/full", out.join(".run.csv.partial")).expect("symlink");
    let output = tracker_app(&["export", &out.to_string_lossy()]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("run.csv"), "{stderr}");
    assert!(!out.join("run.csv").exists(), "a part of run.csv");
    assert!(!out.join("run_long.csv").exists(), "a part of run_long.csv");
    assert!(!out.join(".run.csv.partial").exists());
    // Written whole once the disk has room.
    let output = tracker_app(&["export", &out.to_string_lossy()]);
    assert!(output.status.success(), "{output:?}");
    assert!(out.join("run.csv").is_file());
}

#[test]
fn score_export_and_plot_say_a_damaged_record() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("run");
    // 30 s: several blocks, so that one changed in the middle is not the header's.
    let ran = sim_of(&out, "30").status();
    assert!(ran.expect("runs").success());
    let record = out.join("record.bin");
    let mut bytes = std::fs::read(&record).expect("record");
    let middle = bytes.len() / 2;
    bytes[middle] ^= 0x10;
    std::fs::write(&record, &bytes).expect("write");
    let run = out.to_string_lossy();
    let scored = tracker_app(&["score", &run]);
    let first_line = String::from_utf8_lossy(&scored.stdout)
        .lines()
        .next()
        .unwrap_or_default()
        .to_string();
    assert!(first_line.contains("corrupt block"), "{first_line}");
    assert!(String::from_utf8_lossy(&scored.stderr).contains("corrupt block"));
    for args in [vec!["export", &run], vec!["plot", &run]] {
        let output = tracker_app(&args);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(stderr.contains("corrupt block"), "{args:?}: {stderr}");
    }
}
