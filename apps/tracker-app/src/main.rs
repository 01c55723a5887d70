//! `tracker-app`: runs the multi-robot tracker.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context as _;
use clap::{Parser, ValueEnum};
use hal_sim::scenario::{DEFAULT_SCENARIO, Scenario};
use tracker_app::metrics::Summary;
use tracker_app::sim_run::{RunOptions, expectation, run_simulation};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Backend {
    /// The deterministic simulated Khepera II world.
    Sim,
    /// Real robots over serial (not built yet).
    Khepera,
}

/// Two Khepera II robots localise and follow a moving target from bearings alone.
///
/// With `--backend sim` it runs a scenario in the simulator (by default the paper's
/// simulation: a target on a circle, bearing noise U(-0.02, 0.02) rad), writes the run
/// as CSV with the effective configuration and a JSON summary, and prints the summary.
/// Exit status: 0 success, 1 failure at run time, 2 bad usage or bad input.
#[derive(Debug, Parser)]
#[command(version, about, long_about)]
struct Cli {
    /// Which robots to drive.
    #[arg(long, value_enum, default_value_t = Backend::Sim)]
    backend: Backend,
    /// A TOML scenario file (see scenarios/ in the repository).
    #[arg(long, value_name = "FILE", conflicts_with = "scenario")]
    config: Option<PathBuf>,
    /// A scenario shipped with the program, by name.
    #[arg(long, value_name = "NAME", default_value = DEFAULT_SCENARIO)]
    scenario: String,
    /// Seed of the simulation's random generators (default: the scenario's).
    #[arg(long)]
    seed: Option<u64>,
    /// Simulated seconds to run (default: the scenario's).
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
    /// Directory for run.csv, config.toml and summary.json
    /// (default: runs/<scenario>-seed<seed>).
    #[arg(long, value_name = "DIR")]
    output: Option<PathBuf>,
    /// Log level on stderr: error, warn, info, debug or trace (RUST_LOG overrides).
    #[arg(long, default_value = "info")]
    log_level: String,
}

/// Failures sorted by whose fault they are, for the exit status.
enum Failure {
    BadInput(anyhow::Error),
    Runtime(anyhow::Error),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Err(message) = init_logging(&cli.log_level) {
        eprintln!("error: {message}");
        return ExitCode::from(2);
    }
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::BadInput(error)) => {
            eprintln!("error: {error:#}");
            ExitCode::from(2)
        }
        Err(Failure::Runtime(error)) => {
            eprintln!("error: {error:#}");
            ExitCode::from(1)
        }
    }
}

fn init_logging(level: &str) -> Result<(), String> {
    use tracing_subscriber::EnvFilter;
    let filter = match std::env::var("RUST_LOG") {
        Ok(value) if !value.is_empty() => EnvFilter::try_new(value),
        _ => EnvFilter::try_new(level),
    }
    .map_err(|e| format!("bad log level '{level}': {e}"))?;
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init()
        .map_err(|e| e.to_string())
}

fn run(cli: &Cli) -> Result<(), Failure> {
    if cli.backend == Backend::Khepera {
        return Err(Failure::BadInput(anyhow::anyhow!(
            "the khepera backend is not built yet; use --backend sim"
        )));
    }
    let mut scenario = match &cli.config {
        Some(path) => Scenario::load(path),
        None => Scenario::built_in(&cli.scenario),
    }
    .map_err(|e| Failure::BadInput(e.into()))?;
    if let Some(seed) = cli.seed {
        scenario.seed = seed;
    }
    if let Some(duration) = cli.duration {
        if !(duration.is_finite() && duration > 0.0) {
            return Err(Failure::BadInput(anyhow::anyhow!(
                "--duration {duration}: must be a positive number of seconds"
            )));
        }
        scenario.duration_s = duration;
    }
    let output = cli
        .output
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/{}-seed{}", scenario.name, scenario.seed)));
    std::fs::create_dir_all(&output)
        .with_context(|| format!("cannot create output directory {}", output.display()))
        .map_err(Failure::BadInput)?;

    tracing::info!(
        scenario = %scenario.name,
        seed = scenario.seed,
        duration_s = scenario.duration_s,
        "running in simulation"
    );
    let started = Instant::now();
    let record = run_simulation(
        &scenario,
        RunOptions {
            seed: scenario.seed,
            duration_s: scenario.duration_s,
        },
    )
    .map_err(|e| Failure::Runtime(e.into()))?;
    let elapsed = started.elapsed().as_secs_f64();
    let summary = Summary::compute(&record, &expectation(&scenario));
    write_outputs(&output, &scenario, &record, &summary).map_err(Failure::Runtime)?;
    print_summary(&scenario, &summary, elapsed, &output);
    Ok(())
}

fn write_outputs(
    dir: &Path,
    scenario: &Scenario,
    record: &tracker_app::record::RunRecord,
    summary: &Summary,
) -> anyhow::Result<()> {
    let csv_path = dir.join("run.csv");
    let file = std::fs::File::create(&csv_path)
        .with_context(|| format!("cannot write {}", csv_path.display()))?;
    let mut writer = std::io::BufWriter::new(file);
    record.write_csv(&mut writer)?;
    writer.flush()?;
    let config = toml::to_string_pretty(scenario).context("cannot serialise the configuration")?;
    std::fs::write(dir.join("config.toml"), config)?;
    let json = serde_json::to_string_pretty(summary)?;
    std::fs::write(dir.join("summary.json"), json + "\n")?;
    Ok(())
}

fn print_summary(scenario: &Scenario, s: &Summary, elapsed_s: f64, dir: &Path) {
    let mm = |v: Option<f64>| v.map_or("n/a".to_string(), |v| format!("{:.2} mm", v * 1e3));
    let pct = |v: Option<f64>| v.map_or("n/a".to_string(), |v| format!("{:.2} %", v * 100.0));
    println!(
        "scenario {} seed {}: {:.1} simulated s in {:.2} s wall",
        scenario.name, scenario.seed, s.duration_s, elapsed_s
    );
    match (s.events_to_converge, s.converged_at_s) {
        (Some(events), Some(at)) => {
            println!("  converged:            after {events} events ({at:.2} s)")
        }
        _ => println!("  converged:            no"),
    }
    println!(
        "  target in all views:  {} of steps ({} after convergence); tracks: {}",
        pct(Some(s.all_in_view_share)),
        pct(s.all_in_view_after_convergence),
        if s.tracks { "yes" } else { "no" }
    );
    println!(
        "  snapshot RMSE:        {} over {} fixes; Cramer-Rao bound {}; ratio {}",
        mm(s.snapshot_rmse_m),
        s.fixes,
        mm(s.snapshot_bound_m),
        s.snapshot_rmse_over_bound
            .map_or("n/a".into(), |r| format!("{r:.3}"))
    );
    println!("  estimate RMSE:        {}", mm(s.estimate_rmse_m));
    if let Some(f) = &s.formation_after_convergence {
        println!(
            "  formation errors:     separation {:.2} mm rms ({:.2} max), distance {:.2} mm rms ({:.2} max), bearing {:.2} deg rms ({:.2} max)",
            f.separation_rms_m * 1e3,
            f.separation_max_m * 1e3,
            f.distance_rms_m * 1e3,
            f.distance_max_m * 1e3,
            f.bearing_rms_rad.to_degrees(),
            f.bearing_max_rad.to_degrees()
        );
    }
    for r in &s.robots {
        println!(
            "  robot {}: in view {:.2} %, {} losses, {} recoveries, {} frames rejected",
            r.id,
            r.in_view_share * 100.0,
            r.losses,
            r.recoveries,
            r.rejected_frames
        );
    }
    println!("  outputs in {}", dir.display());
}
