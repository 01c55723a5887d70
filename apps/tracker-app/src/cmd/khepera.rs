//! `tracker-app --backend khepera`: one real robot. The process the user starts is
//! the supervisor, which holds the serial port and runs the control loop as a second
//! process of the same command line (with `--relay`); that one opens the robot's
//! outputs and its network radio if asked, and runs the loop.

use std::time::Instant;

use crate::outputs::{self, Exports, RunOutputs};
use runner::hardware::{self, HardwareRun, run_hardware};
use runner::journal;
use runner::net_radio::{self, NetRadioOptions, NetworkRadio};
use team_file::Team;
use tracker_core::time::Span;

use super::run::{RadioKind, RunArgs, apply_radio_key};
use super::supervised::{self, LoopEnds};
use super::{Failure, bad_input, plot, print_summary, stop_on_ctrl_c};

pub fn run(cli: &RunArgs) -> Result<(), Failure> {
    let port = cli.port.as_deref().ok_or_else(|| {
        bad_input("--backend khepera needs --port PATH (the robot's serial port)".into())
    })?;
    let robot_id = cli.robot_id.ok_or_else(|| {
        bad_input("--backend khepera needs --robot-id N (this robot's radio id)".into())
    })?;
    let path = cli.config.as_ref().ok_or_else(|| {
        bad_input(
            "--backend khepera needs --config FILE with the team's robots (see config/)".into(),
        )
    })?;
    if let Some(duration) = cli.duration {
        team_file::check_duration(duration).map_err(|e| bad_input(format!("--duration {e}")))?;
    }
    // Loading checks the whole team file, before the port is touched.
    let mut config = Team::load(path).map_err(|e| Failure::BadInput(e.into()))?;
    apply_radio_key(cli, &mut config)?;
    let Some(relay) = &cli.loop_side.relay else {
        // Before the port is opened: a line too slow for the period is bad input.
        let index = config
            .index_of(robot_id)
            .map_err(|e| Failure::BadInput(e.into()))?;
        hardware::check_link_budget(&config, index, cli.baud)
            .map_err(|e| Failure::BadInput(e.into()))?;
        let link = hardware::khepera_config(&config, index, cli.baud).link;
        return supervised::supervise(port, link, config.link_timing().watchdog);
    };
    let output = match &cli.output {
        Some(dir) => dir.clone(),
        None => outputs::default_output(&format!("{}-robot{robot_id}", config.name)),
    };
    // One writer per directory: held for the whole run.
    let _lock = outputs::claim(&output, cli.overwrite).map_err(|e| Failure::BadInput(e.into()))?;
    let stop = stop_on_ctrl_c()?;
    tracing::info!(
        robot_id,
        port,
        baud = cli.baud,
        "running on a real robot; Ctrl-C stops"
    );
    let header = hardware::header(&config, robot_id, port);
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
    // From here on, a supervisor that dies or freezes has the wheels stopped by this
    // process.
    let LoopEnds {
        transport, guard, ..
    } = supervised::connect_loop(
        relay,
        cli.loop_side.guard.as_deref(),
        config.link_timing().watchdog,
        stop.clone(),
    )?;
    let run = HardwareRun {
        config: &config,
        robot_id,
        port,
        baud: cli.baud,
        duration: cli
            .duration
            .map(team_file::check_duration)
            .transpose()
            .map_err(|e| Failure::BadInput(anyhow::anyhow!("--duration {e}")))?,
        stop,
        journal: Some(
            cli.journal
                .clone()
                .unwrap_or_else(|| journal::default_path(&config.name, robot_id)),
        ),
        resume: !cli.fresh,
        estimator: None,
        guard: guard.as_ref(),
    };
    let mut network = open_network_radio(cli, &config, robot_id)?;
    // The box's 'static object lifetime, shortened to the borrow.
    let network = network
        .as_mut()
        .map(|radio| &mut **radio as &mut dyn NetworkRadio);
    let result = run_hardware(&run, transport, network, &mut sink);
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
        plot::plot_into(&output)?;
    }
    Ok(())
}

/// `--radio zenoh`: the robot's network radio, degraded as asked (None: the turret).
fn open_network_radio(
    cli: &RunArgs,
    config: &Team,
    robot_id: u8,
) -> Result<Option<Box<dyn NetworkRadio>>, Failure> {
    let zenoh_only = !cli.connect.is_empty()
        || !cli.listen.is_empty()
        || cli.multicast_scouting
        || cli.radio_loss != 0.0
        || cli.radio_latency_ms != 0.0;
    if cli.radio == RadioKind::Turret {
        if zenoh_only {
            return Err(bad_input(
                "--connect, --listen, --multicast-scouting, --radio-loss and --radio-latency-ms are for --radio zenoh".into(),
            ));
        }
        return Ok(None);
    }
    let latency = Span::from_secs_f64(cli.radio_latency_ms / 1e3).map_err(|_| {
        bad_input(format!(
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
    let clock = runner::clock::WallClock;
    let radio = net_radio::open_zenoh(&options, &config.name, robot_id, clock)
        .map_err(|e| Failure::BadInput(e.into()))?;
    tracing::info!(
        connect = ?cli.connect,
        listen = ?cli.listen,
        "the team radio is zenoh: the radio turret is not used"
    );
    Ok(Some(radio))
}
