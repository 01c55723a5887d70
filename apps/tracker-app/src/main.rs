//! `tracker-app`: runs the multi-robot tracker.

use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::Context as _;
use clap::{Args, Parser, Subcommand, ValueEnum};
use hal_khepera::StreamTransport;
use run_record::file::RECORD_FILE;
use run_record::{OutputError, RunSink};
use team_file::{DEFAULT_SCENARIO, Team};
use tracker_app::hardware::{HardwareRun, run_hardware};
use tracker_app::journal;
use tracker_app::metrics::Summary;
use tracker_app::net_radio::{self, NetRadioOptions, NetworkRadio};
use tracker_app::outputs::{self, Exports, RunOutputs};
use tracker_app::probe;
use tracker_app::rehearsal;
use tracker_app::sim_run::{RunOptions, run_simulation_until};
use tracker_app::supervisor::{self, SupervisorError};
use tracker_core::time::Span;

/// What a hardware robot shares its frames over.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum RadioKind {
    /// The robots' radio turrets (turret id 4).
    Turret,
    /// zenoh over the network (a build with `--features zenoh`); the turret is unused.
    Zenoh,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Backend {
    /// The deterministic simulated Khepera II world.
    Sim,
    /// A real Khepera II (or the emulator) on a serial port: one process per robot.
    Khepera,
}

/// Two Khepera II robots localise and follow a moving target from bearings alone.
///
/// With `--backend sim` it runs a scenario in the simulator (by default the paper's
/// simulation: a target on a circle, bearing noise U(-0.02, 0.02) rad), streams the run's
/// record (record.bin) with the effective configuration and a JSON summary into the
/// output directory, and prints the summary.
///
/// With `--backend khepera --port PATH --robot-id N --config FILE` it drives one real
/// robot: run one such process per robot; they share bearings over the radio turrets.
/// Ctrl-C stops the wheels and writes the run.
///
/// Exit status: 0 success, 1 failure at run time, 2 bad usage or bad input, 3 a
/// simulated run that completed but in which the target was never in every robot's
/// view at once (the team never acquired it: a result, not an error, and not a
/// success).
#[derive(Debug, Parser)]
#[command(version, about, long_about, args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Commands>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Debug, Subcommand)]
enum Commands {
    /// Check a robot's serial link: versions, sensors, and the K213 scan as a text plot.
    Probe(ProbeArgs),
    /// Draw the paper's figures (PNG and SVG; PDF with the pdf feature) from a run directory; --animate draws the
    /// run as a GIF.
    Plot(PlotArgs),
    /// Write a run's record as CSV (run.csv, one row per tick; run_long.csv, one row
    /// per robot and tick) or as MCAP for Foxglove (run.mcap).
    Export(ExportArgs),
    /// Print the summary of a run directory's record, or score hardware runs against
    /// the emulator's ground truth.
    ///
    /// With one RUN_DIR and no --truth: the summary of that run's own record (score a
    /// run again).
    ///
    /// With --truth FILE: hardware runs, one directory per robot of the team (each
    /// written by `tracker-app --backend khepera --robot-id N`, with its record.bin and
    /// config.toml), scored against the ground truth CSV that `khepera-emu --truth FILE`
    /// wrote during those runs. Their records and the truth's clock_s column are on one
    /// time base, the shared robot clock (seconds since 2023-11-14 22:13:20 UTC), so the
    /// emulator and the trackers must have run together on this host. The runs are
    /// merged into the record a simulated run of the team would have: each robot's cycle
    /// in the control-period slot it ran in, with the truth interpolated at the slot
    /// (linearly; headings the short way round). Cycles outside the truth's clock range
    /// are not scored, and the summary says how many. The summary is the simulator's,
    /// its times world time (the truth's time_s).
    #[command(after_long_help = SCORE_EXAMPLE)]
    Score(ScoreArgs),
    /// Seeded runs in parallel, summarised against the Cramer-Rao bound per variant.
    Montecarlo(MonteCarloArgs),
    /// Find the formation (line abreast, or an arc with each robot at its own
    /// distance) with the smallest Cramer-Rao bound for a camera, a body size and a
    /// team size, keeping a margin that grows as the robots close in; print the trade-off against the margin and the team size, draw it, and
    /// write a scenario of the chosen design that runs as it is.
    ///
    /// The camera (view, ranges, bearing noise, target radius) is the base scenario's.
    /// Every robot must keep its desired bearing inside the half view by
    /// --heading-margin-deg + atan(--formation-error-m / range) + atan(target radius
    /// / range), and its range inside the camera's with the formation error to spare.
    #[command(after_long_help = DESIGN_EXAMPLE)]
    Design(DesignArgs),
    /// Measure a robot's wheel base, or fit its camera table, against a still target.
    #[command(subcommand)]
    Calibrate(CalibrateCommand),
    /// Rehearse the hardware flow in simulated time: each robot's control loop and
    /// serial driver (as `--backend khepera` runs them) against the emulator's firmware
    /// and serial faults, on a simulated clock instead of pseudo-terminals.
    ///
    /// A seed gives the same run every time, and a minute of robots takes a fraction of
    /// a second, so a change is judged on many seeds rather than on wall-clock runs
    /// (which differ by tens of points from run to run). As the emulator's, the world
    /// stands until every robot has sent its first wheel command. Prints, per seed, the
    /// share of the world's truth samples (every 0.1 s) with the target in every
    /// robot's view, then their mean.
    #[command(after_long_help = REHEARSE_EXAMPLE)]
    Rehearse(RehearseArgs),
    /// Make a random team radio key (128 bits from the operating system) and write
    /// it to FILE, readable by its owner only, or print it. Give every robot of the
    /// team the same key: `[radio] key_file = "FILE"` in the team file, or
    /// `--radio-key-file FILE`.
    TeamKey(TeamKeyArgs),
}

#[derive(Debug, Args)]
struct TeamKeyArgs {
    /// Where to write the key (refused if it exists); default: print it.
    #[arg(long, value_name = "FILE")]
    output: Option<PathBuf>,
}

const REHEARSE_EXAMPLE: &str = "Example, the README's harsh fault mix on 100 seeds:
  tracker-app rehearse --config config/emulator-pair.toml --seed 1 --runs 100 \\
    --garble 0.05 --drop 0.05 --stall 0.02 --partial 0.05 --interleave 0.05 --not-found 0.02";

#[derive(Debug, Args)]
struct RehearseArgs {
    /// A team file (as `--backend khepera` reads it; its world is the emulator's).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// A scenario shipped with the program, by name, instead.
    #[arg(long, value_name = "NAME", default_value = DEFAULT_SCENARIO, conflicts_with = "config")]
    scenario: String,
    /// Seed of the first run (the world's and the faults'); run k uses seed + k.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// How many seeds to run.
    #[arg(long, default_value_t = 1)]
    runs: u64,
    /// Seconds of world time per run.
    #[arg(long, value_name = "S", default_value_t = 60.0)]
    duration: f64,
    /// Wire speed the replies' timing follows.
    #[arg(long, value_name = "N", default_value_t = 38_400)]
    baud: u32,
    /// Probability that a reply is garbled.
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    garble: f64,
    /// Probability that a reply is dropped.
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    drop: f64,
    /// Probability that a reply is delayed by --stall-ms.
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    stall: f64,
    /// How long a stalled reply is delayed, in milliseconds.
    #[arg(long, value_name = "N", default_value_t = khepera_firmware::faults::DEFAULT_STALL_MS)]
    stall_ms: u64,
    /// Probability that a reply is cut short.
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    partial: f64,
    /// Probability that a stale line comes before the reply.
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    interleave: f64,
    /// Probability that the robot answers "Command not found".
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    not_found: f64,
    /// Random faults start with reply number N (from 0) of each robot.
    #[arg(long, value_name = "N", default_value_t = 0)]
    faults_from: u64,
    /// Write each seed's ground truth as DIR/truth-seed<N>.csv (the emulator's
    /// `--truth` form).
    #[arg(long, value_name = "DIR")]
    truth: Option<PathBuf>,
    /// Write each seed's robot runs as DIR/seed<N>/robot<ID> (record, summary.json,
    /// run.csv, as `--backend khepera --output` writes them) and its truth as
    /// DIR/seed<N>/truth.csv, replacing what is there; `tracker-app score
    /// DIR/seed<N>/robot* --truth DIR/seed<N>/truth.csv` then scores the seed.
    #[arg(long, value_name = "DIR")]
    output: Option<PathBuf>,
    /// Give every tracker the world's truth in place of its estimate (a diagnostic,
    /// not a robot: it measures what the link, planning and control achieve with a
    /// perfect estimate, the limit for any better estimator). `position` or
    /// `velocity` replace only that part of the tracker's own filter's estimate.
    #[arg(long, value_name = "KIND", num_args = 0..=1, default_missing_value = "all")]
    oracle: Option<tracker_app::rehearsal::OracleKind>,
    /// The robots' loops log warnings for every rejected frame; quiet by default.
    #[arg(long, default_value = "error")]
    log_level: String,
}

#[derive(Debug, Subcommand)]
enum CalibrateCommand {
    /// Turn on the spot, whole turns, with the target (or any bright stripe) 10 to 20
    /// cm ahead, and print the wheel base from the encoders and the camera.
    WheelBase(WheelBaseArgs),
    /// With the target straight ahead at a measured range, sweep it across the view at
    /// two ranges and print the camera table and the lens's offset from the axis.
    Camera(CameraArgs),
}

#[derive(Debug, Args)]
struct CalibrationLink {
    /// Serial port of the robot.
    #[arg(long, value_name = "PATH")]
    port: String,
    /// Baud rate, as set by the robot's mode switch.
    #[arg(long, default_value_t = 9600, value_parser = parse_baud)]
    baud: u32,
    /// Maximum wheel speed of the moves, pulses per 10 ms (the firmware's J profile).
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(i32).range(1..=127))]
    speed: i32,
    /// Acceleration of the moves, J profile units (64 is the firmware's default).
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(i32).range(1..=255))]
    acceleration: i32,
    /// Scans averaged for each bearing.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..=100))]
    samples: u32,
    /// Log level on stderr (info shows each step).
    #[arg(long, default_value = "info")]
    log_level: String,
}

#[derive(Debug, Args)]
struct WheelBaseArgs {
    #[command(flatten)]
    link: CalibrationLink,
    /// The wheel base the first turn assumes, in millimetres.
    #[arg(long, default_value_t = 53.0)]
    nominal_mm: f64,
    /// Whole turns of the refining move.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=20))]
    turns: u32,
}

#[derive(Debug, Args)]
struct CameraArgs {
    #[command(flatten)]
    link: CalibrationLink,
    /// Distance from the robot's turning axis to the target, straight ahead, in metres.
    #[arg(long, value_name = "M")]
    range_m: f64,
    /// How far the robot backs away for the second sweep, in metres.
    #[arg(long, default_value_t = 0.08, value_name = "M")]
    back_off_m: f64,
    /// This robot's wheel base in millimetres (measure it first with wheel-base).
    #[arg(long, default_value_t = 53.0)]
    wheel_base_mm: f64,
    /// Rotations per sweep.
    #[arg(long, default_value_t = 15, value_parser = clap::value_parser!(u32).range(5..=60))]
    steps: u32,
}

#[derive(Debug, Args)]
struct PlotArgs {
    /// A directory a run wrote (record.bin and config.toml).
    run_dir: PathBuf,
    /// Where to write the figures (default: RUN_DIR/figures).
    #[arg(long, value_name = "DIR")]
    output: Option<PathBuf>,
    /// Also draw the run as an animated GIF (run.gif): target, robots, view wedges,
    /// bearing rays and estimates, at most 300 frames.
    #[arg(long)]
    animate: bool,
    #[arg(long, default_value = "warn")]
    log_level: String,
}

#[derive(Debug, Args)]
struct ExportArgs {
    /// A directory a run wrote (it holds record.bin).
    run_dir: PathBuf,
    /// Write run.csv and run_long.csv (the default when no format is given).
    #[arg(long)]
    csv: bool,
    /// Write run.mcap, which Foxglove opens (see foxglove/layout.json).
    #[arg(long)]
    mcap: bool,
    #[arg(long, default_value = "warn")]
    log_level: String,
}

const SCORE_EXAMPLE: &str = "Example, a rehearsal on the emulator (PTY1 and PTY2 are the ports it prints):
  khepera-emu --config config/emulator-pair.toml --baud 38400 --duration 40 --truth truth.csv
  tracker-app --backend khepera --config config/emulator-pair.toml --robot-id 1 --port PTY1 --baud 38400 --duration 30 --output robot1-run
  tracker-app --backend khepera --config config/emulator-pair.toml --robot-id 2 --port PTY2 --baud 38400 --duration 30 --output robot2-run
  tracker-app score robot1-run robot2-run --truth truth.csv --output scored

Exit status: 0 scored, 2 bad input: runs of different teams, two runs of one robot, a
robot without columns in the truth, a truth without clock_s values, no overlap in time.";

#[derive(Debug, Args)]
struct ScoreArgs {
    /// Directories runs wrote (each holds record.bin); with --truth, one per robot.
    #[arg(required = true, value_name = "RUN_DIR")]
    run_dirs: Vec<PathBuf>,
    /// The ground truth CSV of the runs (`khepera-emu --truth FILE`).
    #[arg(long, value_name = "FILE")]
    truth: Option<PathBuf>,
    /// Also write the summary as DIR/summary.json (not into a run's own directory).
    #[arg(long, value_name = "DIR")]
    output: Option<PathBuf>,
    /// Print the summary as JSON (summary.json's form) instead of text.
    #[arg(long)]
    json: bool,
    #[arg(long, default_value = "warn")]
    log_level: String,
}

#[derive(Debug, Args)]
struct MonteCarloArgs {
    /// A scenario shipped with the program, by name.
    #[arg(long, value_name = "NAME", default_value = DEFAULT_SCENARIO, conflicts_with = "config")]
    scenario: String,
    /// A TOML scenario file instead.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Runs per variant.
    #[arg(long, default_value_t = 20)]
    runs: usize,
    /// Seed of the first run; run k uses seed + k.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Simulated seconds per run (default: the scenario's).
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Also evaluate every variant the core offers (re-anchoring strategy, event-step
    /// reading, event period, estimator).
    #[arg(long, conflicts_with = "suite")]
    variants: bool,
    /// Run a suite of generated cases instead of one scenario: `robustness` (start
    /// errors up to 5 cm and 30 deg, random curves, circles both ways, occlusions of
    /// every camera). Each seed generates its own case; runs last 60 s unless
    /// --duration says otherwise.
    #[arg(long, value_name = "NAME", conflicts_with_all = ["config", "scenario"])]
    suite: Option<String>,
    /// Directory for montecarlo.md and montecarlo.json (default: runs/montecarlo-<scenario or suite>).
    #[arg(long, value_name = "DIR")]
    output: Option<PathBuf>,
    /// Log level on stderr (per-run losses are info; the progress bar shows progress).
    #[arg(long, default_value = "warn")]
    log_level: String,
}

const DESIGN_EXAMPLE: &str = "Examples:
  tracker-app design --robots 2
  tracker-app design --robots 4 --max-range-m 0.5 --name team-4 --output runs/design-4
  tracker-app --config runs/design-4/team-4.toml";

#[derive(Debug, Args)]
struct DesignArgs {
    /// Robots in the team (2 to 8).
    #[arg(long, default_value_t = 2)]
    robots: usize,
    /// The scenario whose camera, noise, target and tuning the design starts from.
    #[arg(long, value_name = "NAME", default_value = DEFAULT_SCENARIO, conflicts_with = "config")]
    scenario: String,
    /// A scenario file instead.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Camera reach to design for (default: the scenario's). A team larger than the
    /// camera holds is refused with the least range it needs.
    #[arg(long, value_name = "M")]
    max_range_m: Option<f64>,
    /// The nearest a robot may stand to the target (default: the camera's minimum).
    #[arg(long, value_name = "M")]
    min_range_m: Option<f64>,
    /// Robot body diameter (the Khepera II: 70 mm).
    #[arg(long, value_name = "M", default_value_t = tracker_app::design::KHEPERA_BODY_DIAMETER_M)]
    body_diameter_m: f64,
    /// Clearance between two bodies side by side.
    #[arg(long, value_name = "M", default_value_t = tracker_app::design::DEFAULT_CLEARANCE_M)]
    clearance_m: f64,
    /// How far a robot may be off its slot while it tracks.
    #[arg(long, value_name = "M", default_value_t = tracker_app::design::DEFAULT_FORMATION_ERROR_M)]
    formation_error_m: f64,
    /// Fixed angle kept besides, for the robot's heading error.
    #[arg(long, value_name = "DEG", default_value_t = tracker_app::design::DEFAULT_HEADING_MARGIN_DEG)]
    heading_margin_deg: f64,
    /// Formations to search: side by side (`abreast`), each robot at its own
    /// distance (`arc`), or both, keeping the smaller bound (`best`).
    #[arg(long, value_enum, default_value_t = tracker_app::design::Shapes::Best)]
    shape: tracker_app::design::Shapes,
    /// The tightest turn the target makes, m: on a turn an arc's slots ahead of or
    /// behind the midpoint head off the formation's heading, and keep that much more
    /// margin (default: the scenario's target circle; none for other paths).
    #[arg(long, value_name = "M")]
    turn_radius_m: Option<f64>,
    /// Name of the scenario written (default: design-<robots>).
    #[arg(long)]
    name: Option<String>,
    /// Directory for the scenario, design.md and design.svg (default: runs/design-<robots>).
    #[arg(long, value_name = "DIR")]
    output: Option<PathBuf>,
    #[arg(long, default_value = "warn")]
    log_level: String,
}

#[derive(Debug, Args)]
struct RunArgs {
    /// Which robots to drive.
    #[arg(long, value_enum, default_value_t = Backend::Sim)]
    backend: Backend,
    /// A TOML scenario (sim) or robot team configuration (khepera); see scenarios/
    /// and config/ in the repository.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// A scenario shipped with the program, by name (sim only).
    #[arg(long, value_name = "NAME", default_value = DEFAULT_SCENARIO)]
    scenario: String,
    /// Seed of the simulation's random generators (default: the scenario's).
    #[arg(long)]
    seed: Option<u64>,
    /// Seconds to run (sim: simulated, default the scenario's; khepera: wall clock,
    /// default until Ctrl-C).
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
    /// Directory for record.bin, config.toml and summary.json (default:
    /// runs/<scenario>-seed<seed>, or runs/<config>-robot<id>; a default directory that
    /// holds a run gets a new one beside it, -2, -3 ...).
    #[arg(long, value_name = "DIR")]
    output: Option<PathBuf>,
    /// Replace the run in an --output directory that already holds one.
    #[arg(long)]
    overwrite: bool,
    /// Also write the record as CSV (run.csv and run_long.csv; see `tracker-app export`).
    #[arg(long)]
    csv: bool,
    /// Also write run.mcap, to watch the run in Foxglove (see foxglove/layout.json).
    #[arg(long)]
    mcap: bool,
    /// Serial port of the robot (khepera).
    #[arg(long, value_name = "PATH")]
    port: Option<String>,
    /// Baud rate, as set by the robot's mode switch (khepera).
    #[arg(long, default_value_t = 9600, value_parser = parse_baud)]
    baud: u32,
    /// This robot's radio id in the configuration (khepera).
    #[arg(long, value_name = "N")]
    robot_id: Option<u8>,
    /// Also draw the paper's figures into OUTPUT/figures (see `tracker-app plot`).
    #[arg(long)]
    plot: bool,
    /// Log level on stderr: error, warn, info, debug or trace (RUST_LOG overrides).
    #[arg(long, default_value = "info")]
    log_level: String,
    /// Robot journal for resuming after a crash (khepera) [default: runs/<team>-robot<id>.journal]
    ///
    /// Its pose and encoder counters, appended every cycle. A run that did not end
    /// cleanly (a crash, a lost link, kill -9) is resumed from it by the next, within
    /// 60 s, if the robot's counters say it was not reset meanwhile.
    #[arg(long, value_name = "FILE")]
    journal: Option<PathBuf>,
    /// Start from the configured pose, not from the journal (khepera)
    #[arg(long)]
    fresh: bool,
    /// The team radio's key (a file of 32 hexadecimal digits; `tracker-app team-key`
    /// makes one), in place of the team file's [radio] key: every frame then carries a
    /// MAC only holders of the key can make, and frames without one are rejected.
    #[arg(long, value_name = "FILE")]
    radio_key_file: Option<PathBuf>,
    /// The team radio (khepera): the radio turrets, or zenoh over the network, for
    /// robots without a turret or tethered to different hosts (give --connect or
    /// --listen; see the README's "The team radio over the network").
    #[arg(long, value_enum, default_value_t = RadioKind::Turret)]
    radio: RadioKind,
    /// zenoh: an endpoint to connect to, e.g. tcp/192.0.2.10:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// zenoh: an endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// zenoh: also find peers by multicast scouting on the local network (off: only
    /// the endpoints given).
    #[arg(long)]
    multicast_scouting: bool,
    /// zenoh: lose this share (0 to 1) of the frames received, to try the team on a
    /// worse link than the one at hand (seeded by the robot id).
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    radio_loss: f64,
    /// zenoh: delay each frame received by this many milliseconds (at most 10 000).
    #[arg(long, value_name = "MS", default_value_t = 0.0)]
    radio_latency_ms: f64,
    /// Internal (khepera): run as the control loop, reaching the robot through the
    /// supervisor's relay at this socket. The supervisor passes it.
    #[arg(long, value_name = "SOCKET", hide = true)]
    relay: Option<PathBuf>,
}

#[derive(Debug, Args)]
struct ProbeArgs {
    /// Serial port of the robot.
    #[arg(long, value_name = "PATH")]
    port: String,
    /// Baud rate, as set by the robot's mode switch.
    #[arg(long, default_value_t = 9600, value_parser = parse_baud)]
    baud: u32,
    /// Log level on stderr.
    #[arg(long, default_value = "warn")]
    log_level: String,
}

/// The rates a Khepera II mode switch offers.
const BAUD_RATES: [u32; 5] = [9600, 19200, 38400, 57600, 115200];

fn parse_baud(text: &str) -> Result<u32, String> {
    let baud: u32 = text
        .parse()
        .map_err(|_| format!("'{text}' is not a number"))?;
    if BAUD_RATES.contains(&baud) {
        Ok(baud)
    } else {
        Err(format!(
            "{baud} is not a Khepera II rate (9600, 19200, 38400, 57600, 115200)"
        ))
    }
}

/// Failures sorted by whose fault they are, for the exit status.
enum Failure {
    BadInput(anyhow::Error),
    Runtime(anyhow::Error),
    /// The control loop ended with this status and has said why itself.
    Reported(u8),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let level = match &cli.command {
        Some(Commands::Probe(probe)) => &probe.log_level,
        Some(Commands::Plot(plot)) => &plot.log_level,
        Some(Commands::Export(export)) => &export.log_level,
        Some(Commands::Score(score)) => &score.log_level,
        Some(Commands::Montecarlo(mc)) => &mc.log_level,
        Some(Commands::Design(design)) => &design.log_level,
        Some(Commands::Rehearse(rehearse)) => &rehearse.log_level,
        Some(Commands::TeamKey(_)) => "warn",
        Some(Commands::Calibrate(
            CalibrateCommand::WheelBase(WheelBaseArgs { link, .. })
            | CalibrateCommand::Camera(CameraArgs { link, .. }),
        )) => &link.log_level,
        None => &cli.run.log_level,
    };
    if let Err(message) = init_logging(level) {
        eprintln!("error: {message}");
        return ExitCode::from(2);
    }
    let result = match &cli.command {
        Some(Commands::Probe(probe)) => probe::run(&probe.port, probe.baud).map_err(|e| {
            if e.is_bad_input() {
                Failure::BadInput(e.into())
            } else {
                Failure::Runtime(e.into())
            }
        }),
        Some(Commands::Plot(args)) => run_plot(args),
        Some(Commands::Export(args)) => run_export(args),
        Some(Commands::Score(args)) => run_score(args),
        Some(Commands::Montecarlo(args)) => run_montecarlo(args),
        Some(Commands::Design(args)) => run_design(args),
        Some(Commands::Rehearse(args)) => run_rehearse(args),
        Some(Commands::TeamKey(args)) => run_team_key(args),
        Some(Commands::Calibrate(command)) => run_calibrate(command),
        None => match cli.run.backend {
            Backend::Sim => run(&cli.run),
            Backend::Khepera => run_khepera(&cli.run),
        },
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::BadInput(error)) => {
            eprintln!("error: {}", report(&error));
            ExitCode::from(2)
        }
        Err(Failure::Runtime(error)) => {
            eprintln!("error: {}", report(&error));
            ExitCode::from(1)
        }
        Err(Failure::Reported(code)) => ExitCode::from(code),
    }
}

/// Longest line of an error message printed: a parser quoting a 400 KB line of a
/// broken file says no more by quoting all of it.
const MAX_ERROR_LINE_CHARS: usize = 300;

/// The error and its causes, each said once: many of the library errors already
/// include their cause in their own text.
fn report(error: &anyhow::Error) -> String {
    let mut message = String::new();
    for cause in error.chain() {
        let text = cause.to_string();
        if message.contains(text.trim()) {
            continue;
        }
        if !message.is_empty() {
            message.push_str(": ");
        }
        message.push_str(&text);
    }
    message
        .lines()
        .map(|line| {
            if line.chars().count() > MAX_ERROR_LINE_CHARS {
                let cut: String = line.chars().take(MAX_ERROR_LINE_CHARS).collect();
                format!(
                    "{cut}... ({} characters cut)",
                    line.chars().count() - MAX_ERROR_LINE_CHARS
                )
            } else {
                line.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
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

/// A team key from the operating system's random source, written or printed.
fn run_team_key(args: &TeamKeyArgs) -> Result<(), Failure> {
    use std::io::{Read as _, Write as _};
    let mut bytes = [0u8; 16];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut random| random.read_exact(&mut bytes))
        .map_err(|e| Failure::Runtime(anyhow::anyhow!("cannot read /dev/urandom: {e}")))?;
    let key = tracker_core::radio::TeamKey::from_bytes(bytes).to_hex();
    let Some(path) = &args.output else {
        println!("{key}");
        return Ok(());
    };
    use std::os::unix::fs::OpenOptionsExt as _;
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
        .map_err(|e| Failure::BadInput(anyhow::anyhow!("cannot create {}: {e}", path.display())))?;
    writeln!(file, "{key}")
        .map_err(|e| Failure::Runtime(anyhow::anyhow!("writing {}: {e}", path.display())))?;
    eprintln!(
        "wrote a team radio key to {} (owner-only); give every robot of the team the same file",
        path.display()
    );
    Ok(())
}

/// `--radio-key-file`, in place of the team file's key.
fn apply_radio_key(cli: &RunArgs, team: &mut Team) -> Result<(), Failure> {
    if let Some(path) = &cli.radio_key_file {
        let key = team_file::read_key_file(path)
            .map_err(|reason| Failure::BadInput(anyhow::anyhow!("--radio-key-file {reason}")))?;
        team.set_radio_key(key);
    }
    Ok(())
}

fn run(cli: &RunArgs) -> Result<(), Failure> {
    let mut scenario = match &cli.config {
        Some(path) => Team::load(path),
        None => Team::built_in(&cli.scenario),
    }
    .map_err(|e| Failure::BadInput(e.into()))?;
    if cli.radio != RadioKind::Turret || !cli.connect.is_empty() || !cli.listen.is_empty() {
        return Err(Failure::BadInput(anyhow::anyhow!(
            "--radio zenoh, --connect and --listen are for --backend khepera: the simulator runs the whole team in one process on its simulated radio"
        )));
    }
    apply_radio_key(cli, &mut scenario)?;
    if let Some(seed) = cli.seed {
        scenario.set_seed(seed);
    }
    if let Some(duration) = cli.duration {
        scenario
            .set_duration(duration)
            .map_err(|reason| Failure::BadInput(anyhow::anyhow!("--duration {reason}")))?;
    }
    let blind = scenario.blind_at_start();
    if !blind.is_empty() {
        tracing::warn!(
            robots = ?blind,
            "the target is outside these robots' view at the start: they search for it (tracker.search)"
        );
    }
    let output = match &cli.output {
        Some(dir) => dir.clone(),
        None => outputs::default_output(&format!("{}-seed{}", scenario.name, scenario.seed)),
    };
    outputs::prepare(&output, cli.overwrite).map_err(|e| Failure::BadInput(e.into()))?;
    let stop = stop_on_ctrl_c().map_err(Failure::Runtime)?;

    tracing::info!(
        scenario = %scenario.name,
        seed = scenario.seed,
        duration_s = scenario.duration_s,
        "running in simulation"
    );
    let header = tracker_app::sim_run::header(&scenario, scenario.seed);
    let mut sink = RunOutputs::create(
        &output,
        &header,
        &scenario,
        Exports {
            csv: cli.csv,
            mcap: cli.mcap,
        },
    )
    .map_err(|e| Failure::Runtime(e.into()))?;
    let started = Instant::now();
    let progress = progress_bar(scenario.duration_s);
    let result = run_simulation_until(
        &scenario,
        RunOptions {
            seed: scenario.seed,
            duration_s: scenario.duration_s,
        },
        &mut sink,
        &stop,
        |time| {
            if let Some(bar) = &progress {
                bar.set_position(time.as_secs_f64() as u64);
            }
        },
    );
    if let Some(bar) = progress {
        bar.finish_and_clear();
    }
    let elapsed = started.elapsed().as_secs_f64();
    // The summary covers what was recorded, also when the run failed or was stopped.
    let summary = sink.finish().map_err(|e| Failure::Runtime(e.into()))?;
    let outcome = result.map_err(|e| {
        Failure::Runtime(anyhow::Error::new(e).context(format!(
            "the run failed; what it recorded is in {}",
            output.display()
        )))
    })?;
    if outcome.interrupted {
        eprintln!(
            "stopped by Ctrl-C after {:.1} s of robot time; what ran is recorded",
            summary.duration_s
        );
    }
    let title = format!("scenario {} seed {}", scenario.name, scenario.seed);
    print_summary(&title, &summary, elapsed, &output);
    if cli.plot {
        plot_into(&output)?;
    }
    if summary.never_acquired() {
        // A result, not an error, but not a success either.
        return Err(Failure::Reported(NEVER_ACQUIRED));
    }
    Ok(())
}

/// Exit status of a simulated run that completed without the target ever being in
/// every robot's view at once.
const NEVER_ACQUIRED: u8 = 3;

/// A flag that Ctrl-C, SIGTERM and SIGHUP set.
fn stop_on_ctrl_c() -> anyhow::Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    let handler_flag = stop.clone();
    ctrlc::set_handler(move || handler_flag.store(true, Ordering::Relaxed))
        .context("cannot install the Ctrl-C handler")?;
    Ok(stop)
}

/// A progress bar over the simulated seconds, for runs long enough to wait for and
/// only on a terminal.
fn progress_bar(duration_s: f64) -> Option<indicatif::ProgressBar> {
    if duration_s < 3600.0 || !std::io::stderr().is_terminal() {
        return None;
    }
    let bar = indicatif::ProgressBar::new(duration_s as u64);
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} s simulated, {eta} left")
    {
        bar.set_style(style);
    }
    Some(bar)
}

fn run_export(args: &ExportArgs) -> Result<(), Failure> {
    let exports = Exports {
        csv: args.csv || !args.mcap,
        mcap: args.mcap,
    };
    let files = outputs::export(&args.run_dir, exports).map_err(|e| Failure::BadInput(e.into()))?;
    for file in files {
        println!("{}", file.display());
    }
    Ok(())
}

fn run_score(args: &ScoreArgs) -> Result<(), Failure> {
    use tracker_app::score::{self, ScoreError};
    let failure = |e: ScoreError| {
        if e.is_bad_input() {
            Failure::BadInput(e.into())
        } else {
            Failure::Runtime(e.into())
        }
    };
    let started = Instant::now();
    let (title, summary, notes) = match (&args.truth, args.run_dirs.as_slice()) {
        (None, [dir]) => {
            let (header, summary, truncated) = score::score_record(dir).map_err(failure)?;
            if truncated {
                eprintln!(
                    "warning: {} ends inside an entry: the run was cut short",
                    dir.join(RECORD_FILE).display()
                );
            }
            (header.scenario, summary, Vec::new())
        }
        (None, _) => return Err(failure(ScoreError::SeveralWithoutTruth)),
        (Some(truth), dirs) => {
            let scored = score::score_runs(dirs, truth).map_err(failure)?;
            for path in &scored.stats.truncated {
                eprintln!(
                    "warning: {} ends inside an entry: the run was cut short",
                    path.join(RECORD_FILE).display()
                );
            }
            (scored.title(truth), scored.summary, scored.stats.notes())
        }
    };
    let written = match &args.output {
        Some(dir) => Some(score::write_summary(dir, &summary).map_err(failure)?),
        None => None,
    };
    if args.json {
        let json = serde_json::to_string_pretty(&summary)
            .map_err(|e| Failure::Runtime(anyhow::Error::new(e)))?;
        println!("{json}");
        for note in &notes {
            eprintln!("{}", note.trim_start());
        }
        return Ok(());
    }
    print_summary_lines(&title, &summary, started.elapsed().as_secs_f64());
    for note in &notes {
        println!("{note}");
    }
    if let Some(path) = written {
        println!("  summary in {}", path.display());
    }
    Ok(())
}

fn plot_into(run_dir: &Path) -> Result<(), Failure> {
    let files =
        tracker_app::plot::plot_run(run_dir, None).map_err(|e| Failure::Runtime(e.into()))?;
    println!(
        "  figures: {} files in {}",
        files.len(),
        run_dir.join("figures").display()
    );
    Ok(())
}

fn run_plot(args: &PlotArgs) -> Result<(), Failure> {
    let files = tracker_app::plot::plot_run(&args.run_dir, args.output.as_deref())
        .map_err(|e| Failure::BadInput(e.into()))?;
    for file in files {
        println!("{}", file.display());
    }
    if args.animate {
        let gif = tracker_app::plot::animate_run(
            &args.run_dir,
            args.output.as_deref(),
            tracker_app::plot::MAX_FRAMES,
        )
        .map_err(|e| Failure::Runtime(e.into()))?;
        println!("{}", gif.display());
    }
    Ok(())
}

fn run_montecarlo(args: &MonteCarloArgs) -> Result<(), Failure> {
    let scenario = match &args.config {
        Some(path) => Team::load(path),
        None => Team::built_in(&args.scenario),
    }
    .map_err(|e| Failure::BadInput(e.into()))?;
    if args.runs == 0 {
        return Err(Failure::BadInput(anyhow::anyhow!(
            "--runs 0: need at least one run"
        )));
    }
    if let Some(duration) = args.duration {
        // Checked here too, so that a bad duration is the user's error (exit 2).
        scenario
            .clone()
            .set_duration(duration)
            .map_err(|reason| Failure::BadInput(anyhow::anyhow!("--duration {reason}")))?;
    }
    let options = tracker_app::montecarlo::MonteCarloOptions {
        runs: args.runs,
        first_seed: args.seed,
        duration_s: args.duration,
        threads: args.threads,
        variants: args.variants,
        suite: args.suite.clone(),
        output: args.output.clone().unwrap_or_else(|| {
            let subject = args.suite.as_deref().unwrap_or(&scenario.name);
            PathBuf::from(format!("runs/montecarlo-{subject}"))
        }),
    };
    if let Some(name) = &args.suite
        && !tracker_app::montecarlo::suite::SUITES.contains(&name.as_str())
    {
        return Err(Failure::BadInput(anyhow::anyhow!(
            "--suite {name}: no such suite (there is: {})",
            tracker_app::montecarlo::suite::SUITES.join(", ")
        )));
    }
    let table = tracker_app::montecarlo::run(&scenario, &options)
        .map_err(|e| Failure::Runtime(e.into()))?;
    println!("{table}");
    Ok(())
}

fn run_rehearse(args: &RehearseArgs) -> Result<(), Failure> {
    let bad = |message: String| Failure::BadInput(anyhow::anyhow!(message));
    let team = match &args.config {
        Some(path) => Team::load(path),
        None => Team::built_in(&args.scenario),
    }
    .map_err(|e| Failure::BadInput(e.into()))?;
    if !(args.duration.is_finite() && args.duration > 0.0 && args.duration <= 3600.0) {
        return Err(bad(format!(
            "--duration {}: must be more than 0 and at most 3600 s",
            args.duration
        )));
    }
    if args.runs == 0 {
        return Err(bad("--runs 0: need at least one run".into()));
    }
    if args.baud == 0 {
        return Err(bad("--baud 0: the wire needs a speed".into()));
    }
    let faults = khepera_firmware::FaultConfig {
        garble_probability: args.garble,
        drop_probability: args.drop,
        stall_probability: args.stall,
        stall_ms: args.stall_ms,
        partial_probability: args.partial,
        interleave_probability: args.interleave,
        not_found_probability: args.not_found,
        random_from_reply: args.faults_from,
        ..khepera_firmware::FaultConfig::default()
    };
    faults
        .validate()
        .map_err(|e| Failure::BadInput(anyhow::anyhow!("the faults: {e}")))?;
    let mut shares = Vec::new();
    for seed in (0..args.runs).map(|k| args.seed.wrapping_add(k)) {
        // Each robot's run in `<output>/seed<N>/robot<id>`, as a hardware run writes it.
        let open_run = |header: &run_record::Header| -> Result<Box<dyn RunSink>, OutputError> {
            let base = args.output.as_deref().unwrap_or(Path::new("."));
            let id = match &header.source {
                run_record::Source::Hardware { robot_id, .. } => *robot_id,
                run_record::Source::Simulation { .. } => 0,
            };
            let dir = base.join(format!("seed{seed}")).join(format!("robot{id}"));
            outputs::prepare(&dir, true)?;
            let exports = Exports {
                csv: true,
                mcap: false,
            };
            Ok(Box::new(RunOutputs::create(&dir, header, &team, exports)?))
        };
        let outcome = tracker_app::rehearsal::rehearse(&tracker_app::rehearsal::Rehearsal {
            team: &team,
            seed,
            baud: args.baud,
            duration_s: args.duration,
            faults: faults.clone(),
            oracle: args.oracle,
            outputs: args
                .output
                .as_ref()
                .map(|_| &open_run as &tracker_app::rehearsal::SinkFactory),
        })
        .map_err(|e| Failure::BadInput(e.into()))?;
        if let Some(dir) = &args.truth {
            let path = dir.join(format!("truth-seed{seed}.csv"));
            rehearsal::write_truth(&path, &team, &outcome.truth).map_err(|e| {
                Failure::Runtime(
                    anyhow::Error::new(e).context(format!("--truth {}", dir.display())),
                )
            })?;
        }
        if let Some(dir) = &args.output {
            let path = dir.join(format!("seed{seed}")).join("truth.csv");
            rehearsal::write_truth(&path, &team, &outcome.truth).map_err(|e| {
                Failure::Runtime(
                    anyhow::Error::new(e).context(format!("--output {}", dir.display())),
                )
            })?;
        }
        println!("{}", outcome.seed_line(seed, &team));
        shares.push(outcome.all_in_view_share());
    }
    println!("{}", rehearsal::shares_line(&shares));
    Ok(())
}

fn run_design(args: &DesignArgs) -> Result<(), Failure> {
    use tracker_app::design::{DesignAppError, DesignOptions};
    let base = match &args.config {
        Some(path) => Team::load(path),
        None => Team::built_in(&args.scenario),
    }
    .map_err(|e| Failure::BadInput(e.into()))?;
    let options = DesignOptions {
        robots: args.robots,
        max_range_m: args.max_range_m,
        min_range_m: args.min_range_m,
        body_diameter_m: args.body_diameter_m,
        clearance_m: args.clearance_m,
        formation_error_m: args.formation_error_m,
        heading_margin_rad: args.heading_margin_deg.to_radians(),
        shapes: args.shape,
        turn_radius_m: args.turn_radius_m,
    };
    let name = args
        .name
        .clone()
        .unwrap_or_else(|| format!("design-{}", args.robots));
    let output = args
        .output
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/design-{}", args.robots)));
    let failed = |e: DesignAppError| match e {
        DesignAppError::Design(_) | DesignAppError::NeedsRange { .. } => {
            Failure::BadInput(e.into())
        }
        other => Failure::Runtime(other.into()),
    };
    let mut report = tracker_app::design::run(&base, &options, &name, &output).map_err(failed)?;
    let figure = tracker_app::plot::design_figure::draw(&report.problem, &output.join("design"));
    report.files.extend(figure.map_err(failed)?);
    println!("{}", report.text);
    for file in &report.files {
        println!("wrote {}", file.display());
    }
    Ok(())
}

fn run_calibrate(command: &CalibrateCommand) -> Result<(), Failure> {
    use tracker_app::calibrate::{self, CameraOptions, Motion, WheelBaseOptions};
    let link = match command {
        CalibrateCommand::WheelBase(args) => &args.link,
        CalibrateCommand::Camera(args) => &args.link,
    };
    let motion = Motion {
        max_speed: link.speed,
        acceleration: link.acceleration,
        samples: link.samples as usize,
        ..Motion::default()
    };
    let bad = |message: String| Failure::BadInput(anyhow::anyhow!(message));
    if let CalibrateCommand::Camera(args) = command
        && !(args.range_m.is_finite() && (0.05..=0.5).contains(&args.range_m))
    {
        return Err(bad(format!(
            "--range-m {}: the target must be 5 to 50 cm from the turning axis",
            args.range_m
        )));
    }
    let mut robot = tracker_app::probe::connect(
        &link.port,
        link.baud,
        Some(calibrate::CALIBRATION_ACQUISITION_ID),
    )
    .map_err(|e| Failure::Runtime(e.into()))?;
    let extractor = tracker_core::bearing::BearingExtractor::default();
    let runtime = |e: calibrate::CalibrationError| Failure::Runtime(e.into());
    match command {
        CalibrateCommand::WheelBase(args) => {
            let options = WheelBaseOptions {
                nominal_m: args.nominal_mm * 1e-3,
                turns: args.turns,
                ..WheelBaseOptions::default()
            };
            let result = calibrate::wheel_base(&mut robot, &extractor, &motion, &options)
                .map_err(runtime)?;
            println!("{}", result.report());
        }
        CalibrateCommand::Camera(args) => {
            let options = CameraOptions {
                range_m: args.range_m,
                back_off_m: args.back_off_m,
                wheel_base_m: args.wheel_base_mm * 1e-3,
                steps: args.steps as usize,
                ..CameraOptions::default()
            };
            let result =
                calibrate::camera(&mut robot, &extractor, &motion, &options).map_err(runtime)?;
            println!("{}", result.report());
        }
    }
    Ok(())
}

fn run_khepera(cli: &RunArgs) -> Result<(), Failure> {
    let bad = |message: String| Failure::BadInput(anyhow::anyhow!(message));
    let port = cli.port.as_deref().ok_or_else(|| {
        bad("--backend khepera needs --port PATH (the robot's serial port)".into())
    })?;
    let robot_id = cli.robot_id.ok_or_else(|| {
        bad("--backend khepera needs --robot-id N (this robot's radio id)".into())
    })?;
    let path = cli.config.as_ref().ok_or_else(|| {
        bad("--backend khepera needs --config FILE with the team's robots (see config/)".into())
    })?;
    if let Some(duration) = cli.duration {
        team_file::check_duration(duration).map_err(|e| bad(format!("--duration {e}")))?;
    }
    // Loading checks the whole team file, before the port is touched.
    let mut config = Team::load(path).map_err(|e| Failure::BadInput(e.into()))?;
    apply_radio_key(cli, &mut config)?;
    config
        .index_of(robot_id)
        .map_err(|e| Failure::BadInput(e.into()))?;
    let Some(relay) = &cli.relay else {
        return supervise(cli, port, &config);
    };
    let output = match &cli.output {
        Some(dir) => dir.clone(),
        None => outputs::default_output(&format!("{}-robot{robot_id}", config.name)),
    };
    outputs::prepare(&output, cli.overwrite).map_err(|e| Failure::BadInput(e.into()))?;
    let stop = stop_on_ctrl_c().map_err(Failure::Runtime)?;
    tracing::info!(
        robot_id,
        port,
        baud = cli.baud,
        "running on a real robot; Ctrl-C stops"
    );
    let header = tracker_app::hardware::header(&config, robot_id, port);
    let mut sink = RunOutputs::create(
        &output,
        &header,
        &config,
        Exports {
            csv: cli.csv,
            mcap: cli.mcap,
        },
    )
    .map_err(|e| Failure::Runtime(e.into()))?;
    let started = Instant::now();
    let run = HardwareRun {
        config: &config,
        robot_id,
        port,
        baud: cli.baud,
        duration_s: cli.duration,
        stop,
        journal: Some(
            cli.journal
                .clone()
                .unwrap_or_else(|| journal::default_path(&config.name, robot_id)),
        ),
        resume: !cli.fresh,
        estimator: None,
    };
    let mut network = open_network_radio(cli, &config, robot_id)?;
    let result = match StreamTransport::connect(relay) {
        Ok(transport) => {
            // The box's 'static object lifetime, shortened to the borrow.
            let network = network
                .as_mut()
                .map(|radio| &mut **radio as &mut dyn NetworkRadio);
            run_hardware(&run, transport, network, &mut sink)
        }
        Err(error) => {
            return Err(Failure::Runtime(anyhow::anyhow!(
                "cannot reach the supervisor's relay at {}: {error}",
                relay.display()
            )));
        }
    };
    // Also after a failure: the cycles that ran are what the user needs to see.
    let summary = sink.finish().map_err(|e| Failure::Runtime(e.into()))?;
    result.map_err(|e| {
        // Bad input is found before the control loop runs: there is no record to name.
        if e.is_bad_input() {
            Failure::BadInput(anyhow::Error::new(e))
        } else {
            let recorded = format!("what ran is recorded in {}", output.display());
            Failure::Runtime(anyhow::Error::new(e).context(recorded))
        }
    })?;
    let title = format!("robot {robot_id} on {port} at {} baud", cli.baud);
    print_summary(&title, &summary, started.elapsed().as_secs_f64(), &output);
    if cli.plot {
        plot_into(&output)?;
    }
    Ok(())
}

/// `--radio zenoh`: the robot's network radio, degraded as asked (None: the turret).
fn open_network_radio(
    cli: &RunArgs,
    config: &Team,
    robot_id: u8,
) -> Result<Option<Box<dyn NetworkRadio>>, Failure> {
    let bad = |message: String| Failure::BadInput(anyhow::anyhow!(message));
    let zenoh_only = !cli.connect.is_empty()
        || !cli.listen.is_empty()
        || cli.multicast_scouting
        || cli.radio_loss != 0.0
        || cli.radio_latency_ms != 0.0;
    if cli.radio == RadioKind::Turret {
        if zenoh_only {
            return Err(bad(
                "--connect, --listen, --multicast-scouting, --radio-loss and --radio-latency-ms are for --radio zenoh".into(),
            ));
        }
        return Ok(None);
    }
    let latency = Span::from_secs_f64(cli.radio_latency_ms / 1e3).map_err(|_| {
        bad(format!(
            "--radio-latency-ms {}: not a time",
            cli.radio_latency_ms
        ))
    })?;
    let options = NetRadioOptions {
        connect: cli.connect.clone(),
        listen: cli.listen.clone(),
        multicast_scouting: cli.multicast_scouting,
        degradation: hal_net::Degradation {
            loss: cli.radio_loss,
            latency,
            jitter: Span::ZERO,
            seed: u64::from(robot_id),
        },
    };
    let clock = tracker_app::clock::WallClock::new(Arc::new(AtomicBool::new(false)));
    let radio = net_radio::open_zenoh(&options, &config.name, robot_id, clock)
        .map_err(|e| Failure::BadInput(e.into()))?;
    tracing::info!(
        connect = ?cli.connect,
        listen = ?cli.listen,
        "the team radio is zenoh: the radio turret is not used"
    );
    Ok(Some(radio))
}

/// The process the user starts: it holds the port and runs the control loop as a
/// second process (see `tracker_app::supervisor`), then stops the wheels.
fn supervise(cli: &RunArgs, port: &str, config: &Team) -> Result<(), Failure> {
    let stop = stop_on_ctrl_c().map_err(Failure::Runtime)?;
    let loop_args: Vec<std::ffi::OsString> = std::env::args_os().skip(1).collect();
    let link = config.khepera_config(0, cli.baud).link;
    let watchdog = std::time::Duration::from_secs_f64(config.link.watchdog_s);
    let supervised = supervisor::supervise(port, cli.baud, link, watchdog, loop_args, stop)
        .map_err(|e| match e {
            SupervisorError::Open { .. } => Failure::BadInput(e.into()),
            _ => Failure::Runtime(e.into()),
        })?;
    if let Some(relay) = &supervised.relay {
        if relay.stalls > 0 {
            tracing::warn!(
                stalls = relay.stalls,
                "the control loop stalled past link.watchdog_s; its wheels were commanded to stop each time"
            );
        }
        match &relay.wheels_stopped {
            Ok(()) => tracing::info!("wheels stopped (the robot confirmed)"),
            Err(error) => {
                tracing::error!(%error, "could not confirm that the wheels stopped: check the robot")
            }
        }
    }
    let status = supervised.status;
    match status.code() {
        Some(0) => Ok(()),
        Some(code) => Err(Failure::Reported(u8::try_from(code).unwrap_or(1))),
        None => {
            use std::os::unix::process::ExitStatusExt as _;
            let signal = status.signal().unwrap_or(0);
            let stopped = match supervised.relay.as_ref().map(|r| &r.wheels_stopped) {
                Some(Ok(())) => "the supervisor stopped the wheels (the robot confirmed)",
                _ => "the wheels may still turn: check the robot",
            };
            Err(Failure::Runtime(anyhow::anyhow!(
                "the control loop was killed by signal {signal}; {stopped}"
            )))
        }
    }
}

fn print_summary(title: &str, s: &Summary, elapsed_s: f64, dir: &Path) {
    print_summary_lines(title, s, elapsed_s);
    println!("  outputs in {}", dir.display());
}

fn print_summary_lines(title: &str, s: &Summary, elapsed_s: f64) {
    print!("{}", eval::report::summary_text(title, s, elapsed_s));
}
