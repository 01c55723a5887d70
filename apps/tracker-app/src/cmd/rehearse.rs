//! `tracker-app rehearse`: the hardware flow rehearsed in simulated time on a range
//! of seeds, each seed's robot runs and truth written if asked, the shares printed.

use std::path::{Path, PathBuf};

use crate::outputs::{self, Exports, RunOutputs};
use run_record::{OutputError, RunSink};
use runner::rehearsal::{self, OracleKind, Rehearsal, SinkFactory};
use team_file::DEFAULT_SCENARIO;

use super::run::{probability, real_above};
use super::{Failure, bad_input, load_team};
use khepera_protocol::parse_baud;

pub const EXAMPLE: &str = "Example, the README's harsh fault mix on 100 seeds:

    tracker-app rehearse --config config/emulator-pair.toml --seed 1 --runs 100 \\
      --garble 0.05 --drop 0.05 --stall 0.02 --partial 0.05 --interleave 0.05 --not-found 0.02";

#[derive(Debug, clap::Args)]
pub struct Args {
    /// A team file, as `--backend khepera` reads it (its world is the emulator's).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// A scenario shipped with the program, by name, instead.
    #[arg(long, value_name = "NAME", default_value = DEFAULT_SCENARIO, conflicts_with = "config")]
    pub scenario: String,
    /// The emulator's world, as `khepera-emu --config FILE` runs it [default: the team
    /// file's own world; for a team file without a [target], the emulator's default
    /// scenario, as `khepera-emu` without --config runs it].
    #[arg(long, value_name = "FILE", conflicts_with = "world")]
    pub world_config: Option<PathBuf>,
    /// The emulator's world, as `khepera-emu --scenario NAME` runs it.
    #[arg(long, value_name = "NAME")]
    pub world: Option<String>,
    /// Seed of the first run (the world's and the faults'); run k uses seed + k (the
    /// last must fit in 64 bits).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// How many seeds to run, 1 to 10 000.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=10_000))]
    pub runs: u64,
    /// Seconds of world time per run, more than 0 and at most 3600.
    #[arg(long, value_name = "S", default_value_t = 60.0, value_parser = real_above(0.0, 3600.0, " s"))]
    pub duration: f64,
    /// Wire speed the replies' timing follows: a Khepera II rate (9600, 19200, 38400,
    /// 57600 or 115200).
    #[arg(long, value_name = "N", default_value_t = 38_400, value_parser = parse_baud)]
    pub baud: u32,
    /// Probability that a reply is garbled, 0 to 1.
    #[arg(long, value_name = "P", default_value_t = 0.0, value_parser = probability)]
    pub garble: f64,
    /// Probability that a reply is dropped, 0 to 1.
    #[arg(long, value_name = "P", default_value_t = 0.0, value_parser = probability)]
    pub drop: f64,
    /// Probability that a reply is delayed by --stall-ms, 0 to 1.
    #[arg(long, value_name = "P", default_value_t = 0.0, value_parser = probability)]
    pub stall: f64,
    /// How long a stalled reply is delayed, 0 to 60 000 milliseconds.
    #[arg(long, value_name = "N", default_value_t = khepera_firmware::faults::DEFAULT_STALL_MS,
          value_parser = clap::value_parser!(u64).range(0..=60_000))]
    pub stall_ms: u64,
    /// Probability that a reply is cut short, 0 to 1.
    #[arg(long, value_name = "P", default_value_t = 0.0, value_parser = probability)]
    pub partial: f64,
    /// Probability that a stale line comes before the reply, 0 to 1.
    #[arg(long, value_name = "P", default_value_t = 0.0, value_parser = probability)]
    pub interleave: f64,
    /// Probability that the robot answers "Command not found", 0 to 1.
    #[arg(long, value_name = "P", default_value_t = 0.0, value_parser = probability)]
    pub not_found: f64,
    /// Random faults start with reply number N (from 0) of each robot.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub faults_from: u64,
    /// Write each seed's ground truth as `DIR/truth-seed<N>.bin` (as `khepera-emu
    /// --truth` writes it).
    #[arg(long, value_name = "DIR")]
    pub truth: Option<PathBuf>,
    /// Write each seed's robot runs and its truth into `DIR/seed<N>`, to score them.
    ///
    /// The robot runs go to `DIR/seed<N>/robot<ID>` (record, summary.json, run.csv, as
    /// `--backend khepera --output` writes them) and the truth to
    /// `DIR/seed<N>/truth.bin`, replacing what is there; `tracker-app score
    /// DIR/seed<N>/robot* --truth DIR/seed<N>/truth.bin` then scores the seed.
    #[arg(long, value_name = "DIR")]
    pub output: Option<PathBuf>,
    /// Give every tracker the world's truth in place of its estimate (a diagnostic).
    ///
    /// Not a robot: it measures what the link, planning and control achieve with a
    /// perfect estimate, the limit for any better estimator. `position` or `velocity`
    /// replace only that part of the tracker's own filter's estimate.
    #[arg(long, value_name = "KIND", num_args = 0..=1, default_missing_value = "all")]
    pub oracle: Option<OracleKind>,
    /// Log level on stderr (quiet: the loops warn of every rejected frame).
    #[arg(long, default_value = "error")]
    pub log_level: String,
}

pub fn run(args: &Args) -> Result<(), Failure> {
    let team = load_team(args.config.as_deref(), &args.scenario)?;
    let world = match (&args.world_config, &args.world) {
        (Some(path), _) => load_team(Some(path), DEFAULT_SCENARIO)?,
        (None, Some(name)) => load_team(None, name)?,
        // As the emulator: a team file that does not say how the target moves runs in
        // khepera-emu's default world.
        (None, None) if team.target_path().is_err() => {
            eprintln!(
                "the team file has no [target]: rehearsing in the {DEFAULT_SCENARIO} world, as khepera-emu runs without --config (--world NAME or --world-config FILE to choose)"
            );
            load_team(None, DEFAULT_SCENARIO)?
        }
        (None, None) => team.clone(),
    };
    // In range by its parser; the team's control period is checked with the team.
    let duration = team_file::check_duration(args.duration)
        .map_err(|reason| bad_input(format!("--duration {reason}")))?;
    if args.seed.checked_add(args.runs - 1).is_none() {
        return Err(bad_input(format!(
            "--seed {} with --runs {}: the last run's seed would pass {}",
            args.seed,
            args.runs,
            u64::MAX
        )));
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
        .map_err(|e| bad_input(format!("the faults: {e}")))?;
    let mut shares = Vec::new();
    let mut silent_seeds = Vec::new();
    for seed in (0..args.runs).map(|k| args.seed + k) {
        // Each robot's run in `<output>/seed<N>/robot<id>`, as a hardware run writes it.
        let open_run = |header: &run_record::Header| -> Result<Box<dyn RunSink>, OutputError> {
            let base = args.output.as_deref().unwrap_or(Path::new("."));
            let id = match &header.source {
                run_record::Source::Hardware { robot_id, .. } => *robot_id,
                run_record::Source::Simulation { .. }
                | run_record::Source::EmulatorTruth { .. } => 0,
            };
            let dir = base.join(format!("seed{seed}")).join(format!("robot{id}"));
            outputs::prepare(&dir, true)?;
            let exports = Exports {
                csv: true,
                mcap: false,
            };
            Ok(Box::new(RunOutputs::create(&dir, header, &team, exports)?))
        };
        let outcome = rehearsal::rehearse(&Rehearsal {
            team: &team,
            world: &world,
            seed,
            baud: args.baud,
            duration,
            faults: faults.clone(),
            oracle: args.oracle,
            outputs: args.output.as_ref().map(|_| &open_run as &SinkFactory),
        })
        .map_err(|e| Failure::BadInput(e.into()))?;
        if let Some(dir) = &args.truth {
            let path = dir.join(format!("truth-seed{seed}.bin"));
            rehearsal::write_truth(&path, &team, &outcome).map_err(|e| {
                Failure::Runtime(
                    anyhow::Error::new(e).context(format!("--truth {}", dir.display())),
                )
            })?;
        }
        if let Some(dir) = &args.output {
            let path = dir.join(format!("seed{seed}")).join(rehearsal::TRUTH_FILE);
            rehearsal::write_truth(&path, &team, &outcome).map_err(|e| {
                Failure::Runtime(
                    anyhow::Error::new(e).context(format!("--output {}", dir.display())),
                )
            })?;
        }
        println!("{}", outcome.seed_line(seed, &team));
        shares.push(outcome.all_in_view_share());
        if outcome.no_robot_ran() {
            silent_seeds.push(seed);
        }
    }
    println!("{}", rehearsal::shares_line(&shares));
    // Every robot's run failed on a seed (no Khepera II answered, say): its share is
    // of a world that barely moved, not a result to pass as one.
    if !silent_seeds.is_empty() {
        return Err(Failure::Runtime(anyhow::anyhow!(
            "no robot ran to the end on {} of {} seeds (seed {}): every robot's run failed, see its line",
            silent_seeds.len(),
            args.runs,
            silent_seeds
                .iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    Ok(())
}
