//! `tracker-app design`: the formation with the smallest Cramer-Rao bound for a
//! camera, a body size and a team size; its report printed, its trade-off drawn, its
//! scenario written.

use std::path::PathBuf;

use crate::plot::design_figure;
use eval::design::{self, DesignAppError, DesignOptions, Shapes};
use team_file::DEFAULT_SCENARIO;

use super::run::{real, real_above};
use super::{Failure, bad_input, load_team};

pub const EXAMPLE: &str = "Examples:

    tracker-app design --robots 2
    tracker-app design --robots 4 --max-range-m 0.5 --name team-4 --output runs/design-4
    tracker-app --config runs/design-4/team-4.toml";

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Robots in the team (2 to 8).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(2..=8))]
    pub robots: u8,
    /// The scenario whose camera, noise, target and tuning the design starts from.
    #[arg(long, value_name = "NAME", default_value = DEFAULT_SCENARIO, conflicts_with = "config")]
    pub scenario: String,
    /// A scenario file instead.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Camera reach to design for, more than 0 and at most 0.6 m (default: the
    /// scenario's).
    ///
    /// A team larger than the camera holds is refused with the least range it needs.
    /// The search's time grows steeply with the reach (minutes at 1 m): a scenario
    /// whose camera reaches further (team-6, 0.85 m) is designed with --max-range-m.
    #[arg(long, value_name = "M", value_parser = real_above(0.0, design::MAX_DESIGN_RANGE_M, " m"))]
    pub max_range_m: Option<f64>,
    /// The nearest a robot may stand to the target, 0 to 0.6 m and below the reach
    /// (default: the camera's minimum).
    #[arg(long, value_name = "M", value_parser = real(0.0, design::MAX_DESIGN_RANGE_M, " m"))]
    pub min_range_m: Option<f64>,
    /// Robot body diameter, more than 0 and at most 0.5 m (the Khepera II: 70 mm).
    #[arg(long, value_name = "M", default_value_t = design::KHEPERA_BODY_DIAMETER_M,
          value_parser = real_above(0.0, 0.5, " m"))]
    pub body_diameter_m: f64,
    /// Clearance between two bodies side by side, 0 to 0.5 m.
    #[arg(long, value_name = "M", default_value_t = design::DEFAULT_CLEARANCE_M,
          value_parser = real(0.0, 0.5, " m"))]
    pub clearance_m: f64,
    /// How far a robot may be off its slot while it tracks, 0 to 0.1 m.
    #[arg(long, value_name = "M", default_value_t = design::DEFAULT_FORMATION_ERROR_M,
          value_parser = real(0.0, 0.1, " m"))]
    pub formation_error_m: f64,
    /// Fixed angle kept besides, for the robot's heading error, 0 to 90 deg.
    #[arg(long, value_name = "DEG", default_value_t = design::DEFAULT_HEADING_MARGIN_DEG,
          value_parser = real(0.0, 90.0, " deg"))]
    pub heading_margin_deg: f64,
    /// Formations to search: one, or both keeping the smaller bound.
    #[arg(long, value_enum, default_value_t = Shapes::Best)]
    pub shape: Shapes,
    /// The tightest turn the target makes, more than 0 and at most 1000 m (default:
    /// the scenario's target circle).
    ///
    /// On a turn an arc's slots ahead of or behind the midpoint head off the
    /// formation's heading, and keep that much more margin. A scenario whose target
    /// does not circle has none by default.
    #[arg(long, value_name = "M", value_parser = real_above(0.0, 1000.0, " m"))]
    pub turn_radius_m: Option<f64>,
    /// Name of the scenario written (default: `design-<robots>`).
    #[arg(long)]
    pub name: Option<String>,
    /// Directory for the scenario, design.md and design.svg (default:
    /// `runs/design-<robots>`).
    #[arg(long, value_name = "DIR")]
    pub output: Option<PathBuf>,
    /// Log level on stderr.
    #[arg(long, default_value = "warn")]
    pub log_level: String,
}

pub fn run(args: &Args) -> Result<(), Failure> {
    let base = load_team(args.config.as_deref(), &args.scenario)?;
    if let (Some(min), Some(max)) = (args.min_range_m, args.max_range_m)
        && min >= max
    {
        return Err(bad_input(format!(
            "--min-range-m {min} must be below --max-range-m {max}"
        )));
    }
    let options = DesignOptions {
        robots: usize::from(args.robots),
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
        DesignAppError::Design(_)
        | DesignAppError::NeedsRange { .. }
        | DesignAppError::Bounds(_) => Failure::BadInput(e.into()),
        other => Failure::Runtime(other.into()),
    };
    // A bar over the searches and the figure, on stderr (hidden unless a terminal).
    let shown = eval::progress::show(search_bar(design::searches(&options) + 1));
    let bar = shown.bar();
    let progress = |search| match search {
        design::Search::Started(stage) => bar.set_message(stage),
        design::Search::Done => bar.inc(1),
    };
    let mut report =
        design::run_with_progress(&base, &options, &name, &output, &progress).map_err(failed)?;
    bar.set_message("the figure");
    let figure = design_figure::draw(&report.problem, &output.join("design"));
    report.files.extend(figure.map_err(failed)?);
    drop(shown);
    println!("{}", report.text);
    for file in &report.files {
        println!("wrote {}", file.display());
    }
    Ok(())
}

/// A progress bar over the design's `searches`.
fn search_bar(searches: u64) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(searches);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{elapsed_precise} [{bar:40}] {pos}/{len} searches: {msg}",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}
