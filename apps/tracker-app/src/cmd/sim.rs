//! `tracker-app --backend sim` (the default): a scenario run in the simulator, its
//! outputs written as it goes, its summary printed.

use std::io::IsTerminal as _;
use std::time::Instant;

use crate::outputs::{self, Exports, RunOutputs};
use runner::sim_run::{self, RunOptions, run_simulation_until};

use super::run::{RadioKind, RunArgs, apply_radio_key};
use super::{Failure, bad_input, load_team, plot, print_summary, stop_on_ctrl_c};

pub fn run(cli: &RunArgs) -> Result<(), Failure> {
    let mut scenario = load_team(cli.config.as_deref(), &cli.scenario)?;
    if cli.radio != RadioKind::Turret || !cli.connect.is_empty() || !cli.listen.is_empty() {
        return Err(bad_input(
            "--radio zenoh, --connect and --listen are for --backend khepera: the simulator runs the whole team in one process on its simulated radio".into(),
        ));
    }
    apply_radio_key(cli, &mut scenario)?;
    if let Some(seed) = cli.seed {
        scenario.set_seed(seed);
    }
    if let Some(duration) = cli.duration {
        scenario
            .set_duration(duration)
            .map_err(|reason| bad_input(format!("--duration {reason}")))?;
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
    // Held until the run's outputs are written: a second run into the directory is
    // refused, naming this process.
    let _lock = outputs::claim(&output, cli.overwrite).map_err(|e| Failure::BadInput(e.into()))?;
    let stop = stop_on_ctrl_c()?;

    tracing::info!(
        scenario = %scenario.name,
        seed = scenario.seed,
        duration_s = scenario.duration_s,
        "running in simulation"
    );
    let header = sim_run::header(&scenario, scenario.seed);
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
            if let Some(shown) = &progress {
                shown.bar().set_position(time.as_secs_f64() as u64);
            }
        },
    );
    drop(progress);
    let elapsed = started.elapsed().as_secs_f64();
    // The summary covers what was recorded, also when the run failed or was stopped,
    // and says how it ended; it is printed before the run's error.
    let finished = sink.finish();
    let title = format!("scenario {} seed {}", scenario.name, scenario.seed);
    let outcome = match (result, finished) {
        (Ok(outcome), Ok(summary)) => (outcome, summary),
        (Ok(_), Err(error)) => return Err(Failure::Runtime(error.into())),
        (Err(error), finished) => {
            let context = match &finished {
                Ok(summary) => {
                    print_summary(&title, summary, elapsed, &output);
                    format!(
                        "the run failed and stopped; what it recorded is in {}",
                        output.display()
                    )
                }
                Err(summary_error) => format!(
                    "the run failed and stopped, and its summary could not be written either ({summary_error}); what it recorded is in {}",
                    output.display()
                ),
            };
            return Err(Failure::Runtime(anyhow::Error::new(error).context(context)));
        }
    };
    let (outcome, summary) = outcome;
    if outcome.interrupted {
        eprintln!(
            "stopped by Ctrl-C after {:.1} s of robot time; what ran is recorded",
            summary.duration_s
        );
    }
    print_summary(&title, &summary, elapsed, &output);
    if cli.plot {
        plot::plot_into(&output)?;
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

/// A progress bar over the simulated seconds, for runs long enough to wait for and
/// only on a terminal.
fn progress_bar(duration_s: f64) -> Option<eval::progress::Shown> {
    if duration_s < 3600.0 || !std::io::stderr().is_terminal() {
        return None;
    }
    let bar = indicatif::ProgressBar::new(duration_s as u64);
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} s simulated, {eta} left")
    {
        bar.set_style(style);
    }
    Some(eval::progress::show(bar))
}
