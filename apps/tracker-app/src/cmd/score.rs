//! `tracker-app score`: the summary of a run's own record, or of hardware runs merged
//! and scored against the emulator's truth, printed as text or JSON.

use std::path::PathBuf;
use std::time::Instant;

use eval::score::{self, ScoreError};
use run_record::file::RECORD_FILE;

use super::Failure;

pub const EXAMPLE: &str =
    "Example, a rehearsal on the emulator (PTY1 and PTY2 are the ports it prints):

    khepera-emu --config config/emulator-pair.toml --baud 38400 --duration 40 --truth truth.bin
    tracker-app --backend khepera --config config/emulator-pair.toml --robot-id 1 --port PTY1 \\
      --baud 38400 --duration 30 --output robot1-run
    tracker-app --backend khepera --config config/emulator-pair.toml --robot-id 2 --port PTY2 \\
      --baud 38400 --duration 30 --output robot2-run
    tracker-app score robot1-run robot2-run --truth truth.bin --output scored

Exit status: 0 scored, 2 bad input: runs of different teams, two runs of one robot, a
robot of the team without a run (the summary is printed first), a robot the truth does not
hold, a truth that is not the emulator's record, no overlap in time.";

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Directories runs wrote (each holds record.bin); with --truth, one per robot.
    #[arg(required = true, value_name = "RUN_DIR")]
    pub run_dirs: Vec<PathBuf>,
    /// The ground truth of the runs: the record `khepera-emu --truth FILE` wrote.
    #[arg(long, value_name = "FILE")]
    pub truth: Option<PathBuf>,
    /// Also write the summary as DIR/summary.json (not into a run's own directory); with
    /// --truth, the scored run: DIR/record.bin with the truth in it, config.toml and
    /// summary.json, which `plot` and `export` take.
    #[arg(long, value_name = "DIR")]
    pub output: Option<PathBuf>,
    /// Print the summary as JSON (summary.json's form) instead of text.
    #[arg(long)]
    pub json: bool,
    /// Log level on stderr.
    #[arg(long, default_value = "warn")]
    pub log_level: String,
}

pub fn run(args: &Args) -> Result<(), Failure> {
    let failure = |e: ScoreError| {
        if e.is_bad_input() {
            Failure::BadInput(e.into())
        } else {
            Failure::Runtime(e.into())
        }
    };
    let started = Instant::now();
    let mut missing = Vec::new();
    let (title, summary, notes) = match (&args.truth, args.run_dirs.as_slice()) {
        (None, [dir]) => {
            let (header, summary, status) = score::score_record(dir).map_err(failure)?;
            if !status.is_complete() {
                eprintln!("warning: {}: {status}", dir.join(RECORD_FILE).display());
            }
            (header.scenario, summary, Vec::new())
        }
        (None, _) => return Err(failure(ScoreError::SeveralWithoutTruth)),
        (Some(truth), dirs) => {
            let scored = match &args.output {
                Some(out) => score::score_runs_into(dirs, truth, out),
                None => score::score_runs(dirs, truth),
            }
            .map_err(failure)?;
            missing = scored.stats.missing.clone();
            for (path, status) in &scored.stats.records {
                if !status.is_complete() {
                    eprintln!("warning: {}: {status}", path.display());
                }
            }
            (scored.title(truth), scored.summary, scored.stats.notes())
        }
    };
    let written = match (&args.output, &args.truth) {
        (Some(dir), None) => Some(score::write_summary(dir, &summary).map_err(failure)?),
        (Some(dir), Some(_)) => Some(dir.join(run_record::dir::SUMMARY_FILE)),
        (None, _) => None,
    };
    if args.json {
        let json = serde_json::to_string_pretty(&summary)
            .map_err(|e| Failure::Runtime(anyhow::Error::new(e)))?;
        println!("{json}");
        for note in &notes {
            eprintln!("{}", note.trim_start());
        }
        return without_missing(&missing);
    }
    let elapsed_s = started.elapsed().as_secs_f64();
    print!(
        "{}",
        eval::report::summary_text(&title, &summary, elapsed_s)
    );
    for note in &notes {
        println!("{note}");
    }
    match (&args.truth, written) {
        (Some(_), Some(path)) => println!(
            "  scored run in {} (record with the truth, config, summary: plot and export take it)",
            path.parent().unwrap_or(&path).display()
        ),
        (_, Some(path)) => println!("  summary in {}", path.display()),
        (_, None) => {}
    }
    without_missing(&missing)
}

/// A team scored without one of its robots' runs is not a score of the team: said in
/// the summary's first line, and exit status 2 (after the summary, which still says
/// what the given runs did).
fn without_missing(missing: &[u8]) -> Result<(), Failure> {
    if missing.is_empty() {
        return Ok(());
    }
    eprintln!(
        "error: no run given for robot(s) {missing:?} of the team: give one run directory per robot"
    );
    Err(Failure::Reported(2))
}
