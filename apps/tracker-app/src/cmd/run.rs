//! The options of a run (`tracker-app` without a subcommand), the simulator's and a
//! real robot's alike, and the radio key they both take.

use std::path::PathBuf;

use clap::ValueEnum;
use team_file::{DEFAULT_SCENARIO, MAX_DURATION_S, Team};

use super::{Failure, bad_input};
use khepera_protocol::parse_baud;

/// What a hardware robot shares its frames over.
///
/// The values' notes are plain comments, not doc comments: a value's doc comment is
/// long help, and any long help at the top level makes its `--help` long (three lines
/// and more an option), past the 60 lines it is kept to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RadioKind {
    // The robots' radio turrets (turret id 4).
    Turret,
    // zenoh over the network (a build with `--features zenoh`); the turret is unused.
    Zenoh,
}

/// Which robots a run drives; its values' notes are plain comments, as `RadioKind`'s.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Backend {
    // The deterministic simulated Khepera II world.
    Sim,
    // A real Khepera II (or the emulator) on a serial port: one process per robot.
    Khepera,
}

/// A run's options. Each help is one line, with no long help (see `RadioKind`): the
/// top level's `--help` is its `-h`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// Which robots to drive.
    #[arg(long, value_enum, default_value_t = Backend::Sim)]
    pub backend: Backend,
    /// A TOML scenario (sim) or team file (khepera); see scenarios/, config/.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// A scenario shipped with the program (sim).
    #[arg(long, value_name = "NAME", default_value = DEFAULT_SCENARIO)]
    pub scenario: String,
    /// Seed of the simulation's random generators (default: the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Seconds to run, at most 1e6 (default: the scenario's; khepera: until Ctrl-C).
    #[arg(long, value_name = "SECONDS", value_parser = run_seconds)]
    pub duration: Option<f64>,
    /// Directory for the run (default: `runs/<scenario>-seed<seed>` or
    /// `runs/<config>-robot<id>`; -2, -3 ... beside one that holds a run).
    #[arg(long, value_name = "DIR")]
    pub output: Option<PathBuf>,
    /// Replace the run in an --output directory that already holds one.
    #[arg(long)]
    pub overwrite: bool,
    /// Also write the record as CSV, run.csv and run_long.csv (see `export`).
    #[arg(long)]
    pub csv: bool,
    /// Also write run.mcap, to watch the run in Foxglove (see foxglove/).
    #[arg(long)]
    pub mcap: bool,
    /// Serial port of the robot (khepera).
    #[arg(long, value_name = "PATH")]
    pub port: Option<String>,
    /// Baud rate, set by the robot's mode switch (khepera).
    #[arg(long, default_value_t = 9600, value_parser = parse_baud)]
    pub baud: u32,
    /// This robot's radio id in the configuration (khepera).
    #[arg(long, value_name = "N")]
    pub robot_id: Option<u8>,
    /// Also draw the paper's figures into OUTPUT/figures (see `plot`).
    #[arg(long)]
    pub plot: bool,
    /// Log level on stderr, error to trace (RUST_LOG wins).
    #[arg(long, default_value = "info")]
    pub log_level: String,
    /// Journal of pose and counters: a run that did not end cleanly resumes from it within
    /// 60 s (khepera; default: `runs/<team>-robot<id>.journal`).
    #[arg(long, value_name = "FILE")]
    pub journal: Option<PathBuf>,
    /// Start from the configured pose, not from the journal (khepera)
    #[arg(long)]
    pub fresh: bool,
    /// The team radio's key, 32 hex digits (see `team-key`), for the team file's: frames
    /// then carry a MAC, and frames without one are rejected.
    #[arg(long, value_name = "FILE")]
    pub radio_key_file: Option<PathBuf>,
    /// The team radio (khepera): the turrets, or zenoh over the network (a build with
    /// `--features zenoh`).
    #[arg(long, value_enum, default_value_t = RadioKind::Turret)]
    pub radio: RadioKind,
    /// zenoh: endpoint to connect to, e.g. tcp/192.0.2.10:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// zenoh: endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// zenoh: also find peers by multicast scouting, not only the endpoints.
    #[arg(long)]
    pub multicast_scouting: bool,
    /// zenoh: lose this share (0 to 1) of the frames received (seeded by the robot id).
    #[arg(long, value_name = "P", default_value_t = 0.0, value_parser = probability)]
    pub radio_loss: f64,
    /// zenoh: delay each frame received by MS (at most 10 000).
    #[arg(long, value_name = "MS", default_value_t = 0.0, value_parser = real(0.0, 10_000.0, ""))]
    pub radio_latency_ms: f64,
    /// Internal (khepera): the supervisor's relay and guard for the control loop.
    #[command(flatten)]
    pub loop_side: super::supervised::LoopSide,
}

impl RunArgs {
    /// The options given that only a robot's run reads: refused with the simulator,
    /// which would ignore them (the baud has a default, so it cannot be told given).
    pub fn khepera_only_given(&self) -> Vec<&'static str> {
        [
            ("--port", self.port.is_some()),
            ("--robot-id", self.robot_id.is_some()),
            ("--journal", self.journal.is_some()),
            ("--fresh", self.fresh),
            ("--relay", self.loop_side.relay.is_some()),
            ("--radio zenoh", self.radio != RadioKind::Turret),
            ("--connect", !self.connect.is_empty()),
            ("--listen", !self.listen.is_empty()),
            ("--multicast-scouting", self.multicast_scouting),
            ("--radio-loss", self.radio_loss != 0.0),
            ("--radio-latency-ms", self.radio_latency_ms != 0.0),
        ]
        .into_iter()
        .filter_map(|(name, given)| given.then_some(name))
        .collect()
    }
}

/// Refuses a simulated run given options of a robot's run (exit 2): silently ignored,
/// a `--port` would let a user believe a robot was driven.
pub fn check_sim_options(cli: &RunArgs) -> Result<(), Failure> {
    let given = cli.khepera_only_given();
    if given.is_empty() {
        return Ok(());
    }
    Err(bad_input(format!(
        "{} {} for --backend khepera: the simulator runs the whole team in one process on its simulated radio",
        given.join(", "),
        if given.len() == 1 { "is" } else { "are" }
    )))
}

/// A value parser of real numbers from `low` to `high` (both included), `unit` after
/// the numbers in its message: clap names the option, the message its range.
pub fn real(
    low: f64,
    high: f64,
    unit: &'static str,
) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
    move |text| {
        let value = number(text)?;
        if (low..=high).contains(&value) {
            Ok(value)
        } else {
            Err(format!("must be from {low} to {high}{unit}"))
        }
    }
}

/// A value parser of real numbers above `low` (excluded) and at most `high`.
pub fn real_above(
    low: f64,
    high: f64,
    unit: &'static str,
) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
    move |text| {
        let value = number(text)?;
        if value > low && value <= high {
            Ok(value)
        } else {
            Err(format!("must be more than {low} and at most {high}{unit}"))
        }
    }
}

fn number(text: &str) -> Result<f64, String> {
    text.trim()
        .parse::<f64>()
        .map_err(|_| "not a number".to_string())
}

/// A probability, 0 to 1.
pub fn probability(text: &str) -> Result<f64, String> {
    real(0.0, 1.0, "")(text)
}

/// A run's length: positive and at most [`MAX_DURATION_S`] (the team file's bound; the
/// control period's lower bound needs the team, and is checked with it).
pub fn run_seconds(text: &str) -> Result<f64, String> {
    real_above(0.0, MAX_DURATION_S, " s")(text)
}

/// `--radio-key-file`, in place of the team file's key.
pub fn apply_radio_key(cli: &RunArgs, team: &mut Team) -> Result<(), Failure> {
    if let Some(path) = &cli.radio_key_file {
        let key = team_file::read_key_file(path)
            .map_err(|reason| bad_input(format!("--radio-key-file {reason}")))?;
        team.set_radio_key(key);
    }
    Ok(())
}
