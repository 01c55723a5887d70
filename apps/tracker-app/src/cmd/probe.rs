//! `tracker-app probe`: a robot's serial link checked (versions, sensors, the scan),
//! and the camera's image rate, 4-bit nibble order and brightest-pixel index base.

use hal_khepera::LinkConfig;
use khepera_protocol::parse_baud;

use super::Failure;
use super::supervised::{self, LoopSide};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Serial port of the robot.
    #[arg(long, value_name = "PATH")]
    pub port: String,
    /// Baud rate, as set by the robot's mode switch.
    #[arg(long, default_value_t = 9600, value_parser = parse_baud)]
    pub baud: u32,
    /// K213 acquisition period id set for the image-rate check (0 to 7; 1 = 50 ms by
    /// KiKS's table, what team files set unless they say otherwise).
    #[arg(
        long,
        value_name = "ID",
        default_value_t = team_file::DEFAULT_ACQUISITION_PERIOD_ID,
        value_parser = clap::value_parser!(u8).range(0..=i64::from(team_file::MAX_ACQUISITION_PERIOD_ID))
    )]
    pub acquisition_period_id: u8,
    /// Log level on stderr.
    #[arg(long, default_value = "warn")]
    pub log_level: String,
    #[command(flatten)]
    pub loop_side: LoopSide,
}

/// Under a supervisor, as every command that talks to a robot runs.
pub fn run(args: &Args) -> Result<(), Failure> {
    let link = LinkConfig {
        baud: args.baud,
        ..LinkConfig::default()
    };
    let watchdog = supervised::default_watchdog();
    let Some(relay) = &args.loop_side.relay else {
        return supervised::supervise(&args.port, link, watchdog);
    };
    let stop = super::stop_on_ctrl_c()?;
    let ends = supervised::connect_loop(relay, args.loop_side.guard.as_deref(), watchdog, stop)?;
    let report = supervised::on_robot(ends, args.baud, None, |robot| {
        runner::probe::probe(robot, args.acquisition_period_id)
            .map_err(|e| Failure::Runtime(e.into()))
    })?;
    println!("{report}");
    Ok(())
}
