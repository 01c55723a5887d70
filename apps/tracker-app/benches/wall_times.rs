//! Whole-process wall times of the commands whose speed README.md and BENCHMARKS.md
//! quote, on the shipped defaults (the default estimator, the default record): each
//! command runs [`RUNS`] times and the best and the median are printed, as a
//! Markdown table. The line fit's 1200 s run is timed alongside as the floor: the
//! same run without the bearing filter.
//!
//! `cargo bench -p tracker-app --bench wall_times` runs them all (about two minutes
//! on 2 cores; nothing else should run meanwhile); a word after it keeps the rows
//! whose name holds it (`cargo bench -p tracker-app --bench wall_times -- montecarlo`).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Runs of each command; the best is the figure to quote.
const RUNS: usize = 3;

/// The harsh serial fault mix of the README's rehearsal.
const HARSH: [&str; 12] = [
    "--garble",
    "0.05",
    "--drop",
    "0.05",
    "--stall",
    "0.02",
    "--partial",
    "0.05",
    "--interleave",
    "0.05",
    "--not-found",
    "0.02",
];

struct Row {
    name: String,
    args: Vec<String>,
}

fn row(name: &str, args: &[&str]) -> Row {
    Row {
        name: name.to_owned(),
        args: args.iter().map(|a| (*a).to_owned()).collect(),
    }
}

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The default scenario with the line fit in place of the bearing filter.
fn line_fit_scenario(dir: &Path) -> PathBuf {
    let shipped = std::fs::read_to_string(workspace().join("scenarios/paper-simulation.toml"))
        .expect("the shipped default scenario");
    let filter = "kind = \"bearing_filter\"";
    assert!(
        shipped.contains(filter),
        "the default scenario names its estimator"
    );
    let line_fit = shipped.replace(filter, "kind = \"line_fit\"\nwindow_s = 1.0");
    let path = dir.join("line-fit.toml");
    std::fs::write(&path, line_fit).expect("a scratch scenario");
    path
}

fn rows(scratch: &Path) -> Vec<Row> {
    let out = |name: &str| scratch.join(name).display().to_string();
    let line_fit = line_fit_scenario(scratch).display().to_string();
    let mut rows = vec![
        row(
            "default scenario, 1200 s",
            &["--duration", "1200", "--output", &out("run"), "--overwrite"],
        ),
        row(
            "default scenario, 1200 s, line fit (the floor)",
            &[
                "--config",
                &line_fit,
                "--duration",
                "1200",
                "--output",
                &out("lf"),
                "--overwrite",
            ],
        ),
        row(
            "default scenario, 120 s",
            &["--output", &out("run"), "--overwrite"],
        ),
    ];
    for team in ["team-2", "team-3", "team-4", "team-6"] {
        rows.push(row(
            &format!("{team}, 120 s"),
            &["--scenario", team, "--output", &out("team"), "--overwrite"],
        ));
    }
    rows.extend([
        row(
            "montecarlo --runs 100",
            &["montecarlo", "--runs", "100", "--output", &out("mc")],
        ),
        row(
            "montecarlo --scenario team-6 --runs 10",
            &[
                "montecarlo",
                "--scenario",
                "team-6",
                "--runs",
                "10",
                "--output",
                &out("mc6"),
            ],
        ),
        row(
            "montecarlo --suite robustness --runs 100",
            &[
                "montecarlo",
                "--suite",
                "robustness",
                "--runs",
                "100",
                "--output",
                &out("suite"),
            ],
        ),
    ]);
    let mut rehearse = vec![
        "rehearse",
        "--config",
        "config/emulator-pair.toml",
        "--runs",
        "200",
        "--duration",
        "60",
    ];
    rehearse.extend(HARSH);
    rows.push(row("rehearse, harsh mix, 200 seeds of 60 s", &rehearse));
    rows
}

fn time_once(args: &[String]) -> Duration {
    let start = Instant::now();
    let status = Command::new(env!("CARGO_BIN_EXE_tracker-app"))
        .args(args)
        .args(["--log-level", "warn"])
        .current_dir(workspace())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .expect("tracker-app runs");
    let elapsed = start.elapsed();
    assert!(status.success(), "tracker-app {}: {status}", args.join(" "));
    elapsed
}

fn main() {
    // `cargo bench` passes `--bench`; any other word picks rows.
    let wanted: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let scratch = std::env::temp_dir().join(format!("wall-times-{}", std::process::id()));
    std::fs::create_dir_all(&scratch).expect("a scratch directory");
    println!("| command | best of {RUNS} (s) | median (s) |");
    println!("|---|---:|---:|");
    for row in rows(&scratch) {
        if !wanted.is_empty() && !wanted.iter().any(|w| row.name.contains(w.as_str())) {
            continue;
        }
        let mut times: Vec<Duration> = (0..RUNS).map(|_| time_once(&row.args)).collect();
        times.sort();
        println!(
            "| {} | {:.3} | {:.3} |",
            row.name,
            times[0].as_secs_f64(),
            times[RUNS / 2].as_secs_f64()
        );
    }
    // Best effort: a scratch directory left behind holds only run outputs.
    let _ = std::fs::remove_dir_all(&scratch);
}
