//! `tracker-app calibrate`: a robot's wheel base measured, or its camera table
//! fitted, against a still target, and the team-file lines printed.

use runner::calibrate::{self, CameraOptions, Motion, WheelBaseOptions};

use hal_khepera::LinkConfig;
use khepera_protocol::parse_baud;

use super::Failure;
use super::run::real;
use super::supervised::{self, LoopSide};

/// A Khepera II's wheel base, in millimetres: 53 nominal, and the calibration's own
/// range (a real one is within a few millimetres of it).
fn wheel_base_mm(text: &str) -> Result<f64, String> {
    // Below 80: the calibration's range is half-open.
    real(30.0, 79.999, " mm")(text)
}

#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Print the wheel base, from whole turns on the spot before a still target.
    ///
    /// The robot turns on the spot, whole turns, with the target (or any bright
    /// stripe) 10 to 20 cm ahead; the wheel base comes from the encoders and the camera.
    WheelBase(WheelBaseArgs),
    /// Print the camera table and the lens's offset, from sweeps across a still target.
    ///
    /// With the target straight ahead at a measured range, the robot sweeps it across
    /// the view at two ranges; the table and the lens's offset from the axis follow.
    Camera(CameraArgs),
}

#[derive(Debug, clap::Args)]
pub struct Link {
    /// Serial port of the robot.
    #[arg(long, value_name = "PATH")]
    pub port: String,
    /// Baud rate, as set by the robot's mode switch.
    #[arg(long, default_value_t = 9600, value_parser = parse_baud)]
    pub baud: u32,
    /// Maximum wheel speed of the moves, pulses per 10 ms (the firmware's J profile).
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(i32).range(1..=127))]
    pub speed: i32,
    /// Acceleration of the moves, J profile units (64 is the firmware's default).
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(i32).range(1..=255))]
    pub acceleration: i32,
    /// Scans averaged for each bearing.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..=100))]
    pub samples: u32,
    /// Log level on stderr (info shows each step).
    #[arg(long, default_value = "info")]
    pub log_level: String,
    #[command(flatten)]
    pub loop_side: LoopSide,
}

#[derive(Debug, clap::Args)]
pub struct WheelBaseArgs {
    #[command(flatten)]
    pub link: Link,
    /// The wheel base the first turn assumes, 30 to 80 millimetres.
    #[arg(long, default_value_t = 53.0, value_parser = wheel_base_mm)]
    pub nominal_mm: f64,
    /// Whole turns of the refining move.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=20))]
    pub turns: u32,
}

#[derive(Debug, clap::Args)]
pub struct CameraArgs {
    #[command(flatten)]
    pub link: Link,
    /// Distance from the robot's turning axis to the target, straight ahead, 0.05 to
    /// 0.5 metres.
    #[arg(long, value_name = "M", value_parser = real(0.05, 0.5, " m"))]
    pub range_m: f64,
    /// How far the robot backs away for the second sweep, 0.01 to 0.3 metres.
    #[arg(long, default_value_t = 0.08, value_name = "M", value_parser = real(0.01, 0.3, " m"))]
    pub back_off_m: f64,
    /// This robot's wheel base, 30 to 80 millimetres (measure it first with
    /// wheel-base).
    #[arg(long, default_value_t = 53.0, value_parser = wheel_base_mm)]
    pub wheel_base_mm: f64,
    /// Rotations per sweep.
    #[arg(long, default_value_t = 15, value_parser = clap::value_parser!(u32).range(5..=60))]
    pub steps: u32,
}

impl Command {
    /// The robot's link and the moves' options, either calibration's.
    pub fn link(&self) -> &Link {
        match self {
            Command::WheelBase(args) => &args.link,
            Command::Camera(args) => &args.link,
        }
    }
}

pub fn run(command: &Command) -> Result<(), Failure> {
    let link = command.link();
    let motion = Motion {
        max_speed: link.speed,
        acceleration: link.acceleration,
        samples: link.samples as usize,
        ..Motion::default()
    };
    let watchdog = supervised::default_watchdog();
    let Some(relay) = &link.loop_side.relay else {
        let line = LinkConfig {
            baud: link.baud,
            ..LinkConfig::default()
        };
        return supervised::supervise(&link.port, line, watchdog);
    };
    let stop = super::stop_on_ctrl_c()?;
    let ends = supervised::connect_loop(relay, link.loop_side.guard.as_deref(), watchdog, stop)?;
    let extractor = tracker_core::bearing::BearingExtractor::default();
    let runtime = |e: calibrate::CalibrationError| Failure::Runtime(e.into());
    let acquisition = Some(calibrate::CALIBRATION_ACQUISITION_ID);
    let report = supervised::on_robot(ends, link.baud, acquisition, |robot| match command {
        Command::WheelBase(args) => {
            let options = WheelBaseOptions {
                nominal_m: args.nominal_mm * 1e-3,
                turns: args.turns,
                ..WheelBaseOptions::default()
            };
            calibrate::wheel_base(robot, &extractor, &motion, &options)
                .map(|result| result.report())
                .map_err(runtime)
        }
        Command::Camera(args) => {
            let options = CameraOptions {
                range_m: args.range_m,
                back_off_m: args.back_off_m,
                wheel_base_m: args.wheel_base_mm * 1e-3,
                steps: args.steps as usize,
                ..CameraOptions::default()
            };
            calibrate::camera(robot, &extractor, &motion, &options)
                .map(|result| result.report())
                .map_err(runtime)
        }
    })?;
    println!("{report}");
    Ok(())
}
