//! The runs behind every published result: each a `tracker-app` command line, run
//! from a scratch directory, and what of its output is published.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use serde_json::Value;

/// The program under test, run in `scratch` (emptied first: each run's default
/// output directory is the one a first run gets), where relative output paths land.
pub struct Program {
    pub bin: PathBuf,
    pub scratch: PathBuf,
}

impl Program {
    /// Runs `tracker-app ARGS` and returns its standard output; a failed run is an
    /// error with the end of its standard error.
    pub fn run(&self, args: &[&str]) -> Result<String> {
        eprintln!("xtask: tracker-app {}", args.join(" "));
        let output = Command::new(&self.bin)
            .args(args)
            .current_dir(&self.scratch)
            .output()
            .with_context(|| format!("cannot start {}", self.bin.display()))?;
        if !output.status.success() {
            let stderr = String::from_utf8_lossy(&output.stderr);
            let tail: Vec<&str> = stderr.lines().rev().take(10).collect();
            bail!(
                "tracker-app {} failed ({}):\n{}",
                args.join(" "),
                output.status,
                tail.into_iter().rev().collect::<Vec<_>>().join("\n")
            );
        }
        String::from_utf8(output.stdout).context("tracker-app printed something not UTF-8")
    }

    fn json(&self, relative: &str) -> Result<Value> {
        let path = self.scratch.join(relative);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display()))
    }

    fn text(&self, relative: &str) -> Result<String> {
        let path = self.scratch.join(relative);
        std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))
    }
}

/// The published runs' command lines, as a user types them (the scratch directory's
/// `runs/` is where their outputs go, as in the user's).
pub const DEFAULT_RUN: &[&str] = &["--backend", "sim"];
const DEFAULT_SUMMARY: &str = "runs/paper-simulation-seed1/summary.json";
pub const MONTE_CARLO: &[&str] = &["montecarlo", "--runs", "100"];
const MONTE_CARLO_DIR: &str = "runs/montecarlo-paper-simulation";
pub const ROBUSTNESS: &[&str] = &["montecarlo", "--suite", "robustness", "--runs", "20"];
const ROBUSTNESS_DIR: &str = "runs/montecarlo-robustness";
pub const PLACEMENT: &[&str] = &["montecarlo", "--suite", "placement", "--runs", "20"];
const PLACEMENT_DIR: &str = "runs/montecarlo-placement";
pub const REHEARSAL: &[&str] = &[
    "rehearse", "--runs", "20", "--garble", "0.05", "--drop", "0.05", "--stall", "0.02",
];
pub const DESIGN: &[&str] = &["design"];

/// A command line as the docs show it.
fn shown(args: &[&str]) -> String {
    let args: Vec<&str> = args
        .iter()
        .copied()
        .filter(|a| *a != "--overwrite")
        .collect();
    format!("tracker-app {}", args.join(" "))
}

/// What the generator publishes: each generated block's content by name.
pub type Contents = BTreeMap<String, String>;

fn fenced(text: &str) -> String {
    format!("```text\n{}```\n", with_newline(text))
}

fn with_newline(text: &str) -> String {
    if text.ends_with('\n') {
        text.to_string()
    } else {
        format!("{text}\n")
    }
}

fn number(value: &Value, path: &[&str]) -> Result<f64> {
    let mut at = value;
    for key in path {
        at = at
            .get(key)
            .with_context(|| format!("no `{}` in the JSON", path.join(".")))?;
    }
    at.as_f64()
        .with_context(|| format!("`{}` is not a number", path.join(".")))
}

/// The baseline variant's aggregate of a Monte Carlo's JSON.
fn aggregate(montecarlo: &Value) -> Result<&Value> {
    montecarlo
        .get("variants")
        .and_then(|v| v.get(0))
        .and_then(|v| v.get("aggregate"))
        .context("no variants[0].aggregate in montecarlo.json")
}

/// The last line of a text (the rehearsal's tally).
fn last_line(text: &str) -> Result<&str> {
    text.lines().last().context("no output")
}

/// Runs every published command and gives the generated blocks' contents.
pub fn generate(program: &Program) -> Result<Contents> {
    let mut contents = Contents::new();

    let sample = program.run(DEFAULT_RUN)?;
    contents.insert("sample-run".into(), fenced(&sample));
    let summary = program.json(DEFAULT_SUMMARY)?;

    program.run(&[MONTE_CARLO, &["--output", MONTE_CARLO_DIR]].concat())?;
    contents.insert(
        "montecarlo".into(),
        with_newline(&program.text(&format!("{MONTE_CARLO_DIR}/montecarlo.md"))?),
    );
    let montecarlo = program.json(&format!("{MONTE_CARLO_DIR}/montecarlo.json"))?;

    program.run(&[ROBUSTNESS, &["--output", ROBUSTNESS_DIR]].concat())?;
    contents.insert(
        "robustness".into(),
        with_newline(&program.text(&format!("{ROBUSTNESS_DIR}/montecarlo.md"))?),
    );
    let robustness = program.json(&format!("{ROBUSTNESS_DIR}/montecarlo.json"))?;

    program.run(&[PLACEMENT, &["--output", PLACEMENT_DIR]].concat())?;
    contents.insert(
        "placement".into(),
        with_newline(&program.text(&format!("{PLACEMENT_DIR}/montecarlo.md"))?),
    );

    let rehearsal = program.run(&[REHEARSAL, &["--output", "runs/rehearsal"]].concat())?;
    contents.insert("rehearsal".into(), fenced(&rehearsal));

    let design = program.run(&[DESIGN, &["--output", "runs/design"]].concat())?;
    contents.insert("design".into(), fenced(&design));

    let mc = aggregate(&montecarlo)?;
    let rob = aggregate(&robustness)?;
    let mm = |v: f64| format!("{:.2} mm", v * 1e3);
    let pct = |v: f64| format!("{:.1} %", v * 100.0);
    let rows = [
        (
            "The paper's simulation, seed 1, 120 s",
            format!(
                "snapshot RMSE {} against a Cramer-Rao bound of {}; estimate RMSE {}, NEES {:.2} (2 is consistent)",
                mm(number(&summary, &["snapshot_rmse_m"])?),
                mm(number(&summary, &["snapshot_bound_m"])?),
                mm(number(&summary, &["estimate_rmse_m"])?),
                number(&summary, &["mean_nees"])?,
            ),
            shown(DEFAULT_RUN),
        ),
        (
            "The same, 100 seeds",
            format!(
                "RMSE / bound {:.3} (mean), {:.3} (max); ANEES {:.2}; tracks in {}",
                number(mc, &["snapshot_rmse_over_bound_mean"])?,
                number(mc, &["snapshot_rmse_over_bound_max"])?,
                number(mc, &["anees_mean"])?,
                pct(number(mc, &["tracks_share"])?),
            ),
            shown(MONTE_CARLO),
        ),
        (
            "Robustness suite, 20 generated cases",
            format!(
                "tracks in {}; acquired within 10 s and tracks in {}",
                pct(number(rob, &["tracks_share"])?),
                pct(number(rob, &["acquired_and_tracks_share"])?),
            ),
            shown(ROBUSTNESS),
        ),
        (
            "Hardware flow rehearsed with serial faults, 20 seeds",
            last_line(&rehearsal)?.to_string(),
            shown(REHEARSAL),
        ),
    ];
    let mut table = String::from("| run | result | command |\n|---|---|---|\n");
    for (run, result, command) in rows {
        table.push_str(&format!("| {run} | {result} | `{command}` |\n"));
    }
    contents.insert("headline".into(), table);
    Ok(contents)
}

/// Wall time of each timed command, the median of `repeats` runs, as a table with the
/// machine and the date.
pub fn timings(program: &Program, repeats: usize) -> Result<String> {
    let timed: [(&str, &[&str], &[&str]); 3] = [
        ("the default run (120 s simulated)", DEFAULT_RUN, &[]),
        (
            "Monte Carlo, 100 runs",
            MONTE_CARLO,
            &["--output", MONTE_CARLO_DIR],
        ),
        (
            "the rehearsal, 20 seeds",
            REHEARSAL,
            &["--output", "runs/rehearsal"],
        ),
    ];
    let mut table = format!(
        "Measured on {}, {} (median of {repeats} runs of the release build; \
         `cargo run -p xtask -- results --timings` measures again):\n\n\
         | command | wall time |\n|---|---:|\n",
        machine(),
        today()?
    );
    for (what, args, output) in timed {
        let mut walls = Vec::with_capacity(repeats);
        for _ in 0..repeats.max(1) {
            let started = Instant::now();
            program.run(&[args, output].concat())?;
            walls.push(started.elapsed().as_secs_f64());
        }
        walls.sort_by(f64::total_cmp);
        let median = walls[walls.len() / 2];
        table.push_str(&format!("| {what}: `{}` | {median:.2} s |\n", shown(args)));
    }
    Ok(table)
}

/// The processor and its cores, as Linux reports them.
fn machine() -> String {
    let cores = std::thread::available_parallelism().map_or(1, usize::from);
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|info| {
            info.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "an unnamed processor".into());
    format!("{model}, {cores} cores")
}

fn today() -> Result<String> {
    let out = Command::new("date").args(["-u", "+%Y-%m-%d"]).output()?;
    Ok(String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// Where `cargo build --release` puts the workspace's binaries.
pub fn release_dir(root: &Path) -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map_or_else(|| root.join("target"), PathBuf::from)
        .join("release")
}
