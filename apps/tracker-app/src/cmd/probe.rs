//! `tracker-app probe`: a robot's serial link checked (versions, sensors, the scan).

use super::Failure;
use khepera_protocol::parse_baud;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Serial port of the robot.
    #[arg(long, value_name = "PATH")]
    pub port: String,
    /// Baud rate, as set by the robot's mode switch.
    #[arg(long, default_value_t = 9600, value_parser = parse_baud)]
    pub baud: u32,
    /// Log level on stderr.
    #[arg(long, default_value = "warn")]
    pub log_level: String,
}

pub fn run(args: &Args) -> Result<(), Failure> {
    runner::probe::run(&args.port, args.baud).map_err(|e| {
        if e.is_bad_input() {
            Failure::BadInput(e.into())
        } else {
            Failure::Runtime(e.into())
        }
    })
}
