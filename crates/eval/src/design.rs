//! `tracker-app design`: the formation with the smallest bound for a camera, a body
//! size and a team size, the trade-off tables, a figure, and a scenario file of the
//! chosen design that runs as it is.
//!
//! The search is the core's ([`tracker_core::planning::design`]); this module takes
//! the camera from a scenario, prints, draws and writes.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use hal_sim::target::TargetMotion;
use team_file::{PoseConfig, StartConfig, Team, TeamError};
use tracker_core::planning::design::{
    Design, DesignError, DesignProblem, MAX_DESIGN_ROBOTS, Shape,
};
use tracker_core::planning::{MIN_SEPARATION_M, Role};

/// The design's inputs besides the base scenario (its camera, noise and target).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DesignOptions {
    pub robots: usize,
    /// Camera reach to design for (default: the scenario's).
    pub max_range_m: Option<f64>,
    /// The nearest a robot may stand to the target (at least the camera's minimum).
    pub min_range_m: Option<f64>,
    pub body_diameter_m: f64,
    pub clearance_m: f64,
    pub formation_error_m: f64,
    pub heading_margin_rad: f64,
    /// Which formations to search.
    pub shapes: Shapes,
    /// The tightest turn of the target to keep margin for (default: the base
    /// scenario's circle, if its target goes round one).
    pub turn_radius_m: Option<f64>,
}

/// Which formations the design searches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Shapes {
    /// Side by side at one distance, evenly spaced.
    Abreast,
    /// Each robot at its own distance.
    Arc,
    /// Both, keeping the one with the smaller bound.
    Best,
}

/// A Khepera II's body and the design's default margins (the CLI's defaults).
pub const KHEPERA_BODY_DIAMETER_M: f64 = 0.07;
pub const DEFAULT_CLEARANCE_M: f64 = 0.01;
pub const DEFAULT_FORMATION_ERROR_M: f64 = 0.01;
pub const DEFAULT_HEADING_MARGIN_DEG: f64 = 1.0;

/// The farthest camera reach a design is searched for, m: a little past the shipped
/// teams' 0.55 m, since the search's time grows steeply with the reach (a few seconds
/// at 0.25 m, minutes at 1 m, hours at 5 m).
pub const MAX_DESIGN_RANGE_M: f64 = 0.6;

impl DesignOptions {
    /// `robots` Khepera IIs with the default margins and the scenario's camera.
    pub fn khepera(robots: usize) -> Self {
        Self {
            robots,
            max_range_m: None,
            min_range_m: None,
            body_diameter_m: KHEPERA_BODY_DIAMETER_M,
            clearance_m: DEFAULT_CLEARANCE_M,
            formation_error_m: DEFAULT_FORMATION_ERROR_M,
            heading_margin_rad: DEFAULT_HEADING_MARGIN_DEG.to_radians(),
            shapes: Shapes::Best,
            turn_radius_m: None,
        }
    }
}

/// Heading margins of the trade-off table, in degrees.
pub const MARGIN_SWEEP_DEG: [f64; 7] = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0];

#[derive(Debug, thiserror::Error)]
pub enum DesignAppError {
    #[error(transparent)]
    Design(#[from] DesignError),
    #[error(
        "no formation of {robots} robots fits a camera that reaches {max_m:.3} m: line abreast needs {abreast_m:.3} m{}; set --max-range-m (and the scenario's camera) to at least that",
        arc_m.map_or(String::new(), |m| format!(", an arc {m:.3} m"))
    )]
    NeedsRange {
        robots: usize,
        max_m: f64,
        abreast_m: f64,
        arc_m: Option<f64>,
    },
    #[error("{0}")]
    Bounds(String),
    #[error("the written scenario does not load: {0}")]
    Scenario(#[from] TeamError),
    #[error("writing {}: {source}", .path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("drawing {}: {reason}", .path.display())]
    Draw { path: PathBuf, reason: String },
    #[error("serialising the scenario: {0}")]
    Serialise(#[from] toml::ser::Error),
}

/// What `design` found and wrote.
#[derive(Debug, Clone)]
pub struct DesignReport {
    pub problem: DesignProblem,
    pub design: Design,
    /// The report as markdown (also in design.md).
    pub text: String,
    pub files: Vec<PathBuf>,
}

/// The problem `options` pose with the camera, noise and target of `base`.
pub fn problem_of(base: &Team, options: &DesignOptions) -> DesignProblem {
    let camera = &base.world.camera;
    let min_range = base.tracker.camera.min_range_m.max(camera.min_range_m);
    DesignProblem {
        robots: options.robots,
        field_of_view_rad: camera.field_of_view_rad,
        min_range_m: options.min_range_m.map_or(min_range, |m| m.max(min_range)),
        max_range_m: options.max_range_m.unwrap_or(camera.max_range_m),
        bearing_sigma_rad: base.true_bearing_sigma(),
        min_spacing_m: options.body_diameter_m + options.clearance_m,
        formation_error_m: options.formation_error_m,
        target_radius_m: camera.target_radius_m,
        heading_margin_rad: options.heading_margin_rad,
        turn_radius_m: options.turn_radius_m.or_else(|| circle_radius(base)),
    }
}

/// The reach and the nearest range, from the options or the base scenario's camera,
/// within what the search takes in reasonable time and memory (a reach of 1e300 m
/// once grew to 24 GB; a nearest range beyond the reach once panicked).
pub fn check_bounds(problem: &DesignProblem) -> Result<(), DesignAppError> {
    let (min, max) = (problem.min_range_m, problem.max_range_m);
    if !(max.is_finite() && max > 0.0 && max <= MAX_DESIGN_RANGE_M) {
        return Err(DesignAppError::Bounds(format!(
            "the camera reach to design for is {max} m (--max-range-m, or the scenario's camera max_range_m): it must be more than 0 and at most {MAX_DESIGN_RANGE_M} m"
        )));
    }
    // The written scenario's formation is checked against two bodies' spacing: a
    // design closer than that writes a file that does not load.
    if problem.min_spacing_m.is_nan() || problem.min_spacing_m < MIN_SEPARATION_M - 1e-9 {
        return Err(DesignAppError::Bounds(format!(
            "--body-diameter-m + --clearance-m is {} m: a formation needs at least {MIN_SEPARATION_M} m between two robots",
            problem.min_spacing_m
        )));
    }
    if !(min.is_finite() && min < max) {
        return Err(DesignAppError::Bounds(format!(
            "the nearest range is {min} m (--min-range-m, or the scenario's camera min_range_m): it must be below the reach, {max} m"
        )));
    }
    Ok(())
}

/// The radius of the base scenario's target circle, if it goes round one.
fn circle_radius(base: &Team) -> Option<f64> {
    match base.target {
        Some(TargetMotion::Circle { radius_m, .. }) => Some(radius_m),
        _ => None,
    }
}

/// The best design of the shapes asked for: an arc only where it lowers the bound
/// (by more than a thousandth; a tie stays side by side, which needs no turn margin).
/// When none fits, the error says the least camera range each shape would need.
pub fn best_design(problem: &DesignProblem, shapes: Shapes) -> Result<Design, DesignAppError> {
    match pick(problem, shapes) {
        Err(DesignError::NeedsRange { least_m, .. }) if shapes != Shapes::Abreast => {
            Err(DesignAppError::NeedsRange {
                robots: problem.robots,
                max_m: problem.max_range_m,
                abreast_m: least_m,
                arc_m: least_arc_range_m(problem, least_m),
            })
        }
        other => other.map_err(DesignAppError::from),
    }
}

/// [`best_design`] without the least ranges: what the trade-off tables take.
fn pick(problem: &DesignProblem, shapes: Shapes) -> Result<Design, DesignError> {
    match shapes {
        Shapes::Abreast => problem.best(),
        Shapes::Arc => problem.best_arc(),
        Shapes::Best => match (problem.best(), problem.best_arc()) {
            (Ok(abreast), Ok(arc)) if arc.bound_m < 0.999 * abreast.bound_m => Ok(arc),
            (Ok(abreast), _) => Ok(abreast),
            (Err(_), Ok(arc)) => Ok(arc),
            (Err(error), Err(_)) => Err(error),
        },
    }
}

/// Bisections of [`least_arc_range_m`]: a millimetre over the few centimetres between
/// the camera's range and line abreast's need.
const ARC_RANGE_BISECTIONS: usize = 7;

/// The least camera range at which an arc fits, between the problem's (where none
/// does) and `abreast_m` (where line abreast does); None when an arc does not fit
/// there either.
fn least_arc_range_m(problem: &DesignProblem, abreast_m: f64) -> Option<f64> {
    let fits = |max_range_m: f64| {
        DesignProblem {
            max_range_m,
            ..*problem
        }
        .best_arc()
        .ok()
        .map(|design| design.needed_range_m)
    };
    let mut needed = fits(abreast_m)?;
    let (mut short, mut long) = (problem.max_range_m, abreast_m);
    for _ in 0..ARC_RANGE_BISECTIONS {
        let middle = 0.5 * (short + long);
        match fits(middle) {
            Some(range) => {
                long = middle;
                needed = needed.min(range);
            }
            None => short = middle,
        }
    }
    Some(needed)
}

/// The design for `options` and the scenario file of it, named `name`, checked to
/// load: what `run` writes as `<name>.toml`.
pub fn designed_scenario(
    base: &Team,
    options: &DesignOptions,
    name: &str,
) -> Result<(Design, String), DesignAppError> {
    let problem = problem_of(base, options);
    check_bounds(&problem)?;
    let design = best_design(&problem, options.shapes)?;
    let scenario = scenario_text(base, &problem, &design, name)?;
    // What is written must run as it is: it is loaded back before it is kept.
    Team::from_toml(&scenario, name)?;
    Ok((design, scenario))
}

/// A search of the design's as it starts and as it ends: the steps of a progress bar
/// (the whole design takes some seconds, 14 s for three robots on a 0.6 m camera).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Search {
    /// A search starts, for the part of the report named.
    Started(&'static str),
    /// The search that started last is done.
    Done,
}

/// The searches [`run`] makes for `options` (each a [`Search::Done`]).
pub fn searches(options: &DesignOptions) -> u64 {
    let sizes = (MAX_DESIGN_ROBOTS - 1) as u64;
    let arcs = if options.shapes == Shapes::Abreast {
        0
    } else {
        sizes
    };
    1 + MARGIN_SWEEP_DEG.len() as u64 + sizes + arcs
}

/// Finds the design and writes design.md and `<name>.toml` into `out_dir` (the
/// figure of [`bound_by_margin`] is the caller's to draw).
pub fn run(
    base: &Team,
    options: &DesignOptions,
    name: &str,
    out_dir: &Path,
) -> Result<DesignReport, DesignAppError> {
    run_with_progress(base, options, name, out_dir, &|_| {})
}

/// [`run`], telling `progress` as each of its [`searches`] starts and ends.
pub fn run_with_progress(
    base: &Team,
    options: &DesignOptions,
    name: &str,
    out_dir: &Path,
    progress: &dyn Fn(Search),
) -> Result<DesignReport, DesignAppError> {
    let problem = problem_of(base, options);
    progress(Search::Started("the chosen design"));
    let (design, scenario) = designed_scenario(base, options, name)?;
    progress(Search::Done);
    std::fs::create_dir_all(out_dir).map_err(|source| DesignAppError::Write {
        path: out_dir.to_path_buf(),
        source,
    })?;
    let by_margin = margin_sweep(&problem, options.shapes, progress);
    let by_size = size_sweep(&problem, progress)?;
    let arcs_by_size = if options.shapes == Shapes::Abreast {
        Vec::new()
    } else {
        arc_size_sweep(&problem, progress)
    };
    let scenario_path = out_dir.join(format!("{name}.toml"));
    write(&scenario_path, &scenario)?;
    let text = report(
        &problem,
        &design,
        &by_margin,
        (&by_size, &arcs_by_size),
        &scenario_path,
    );
    let report_path = out_dir.join("design.md");
    write(&report_path, &text)?;
    let files = vec![scenario_path, report_path];
    Ok(DesignReport {
        problem,
        design,
        text,
        files,
    })
}

/// `search` between a [`Search::Started`] of `stage` and a [`Search::Done`].
fn step<T>(progress: &dyn Fn(Search), stage: &'static str, search: impl FnOnce() -> T) -> T {
    progress(Search::Started(stage));
    let found = search();
    progress(Search::Done);
    found
}

fn write(path: &Path, text: &str) -> Result<(), DesignAppError> {
    std::fs::write(path, text).map_err(|source| DesignAppError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// The best design at each heading margin of [`MARGIN_SWEEP_DEG`] (None: none fits).
fn margin_sweep(
    problem: &DesignProblem,
    shapes: Shapes,
    progress: &dyn Fn(Search),
) -> Vec<(f64, Option<Design>)> {
    MARGIN_SWEEP_DEG
        .iter()
        .map(|&deg| {
            let at = DesignProblem {
                heading_margin_rad: deg.to_radians(),
                ..*problem
            };
            (
                deg,
                step(progress, "bound against margin", || pick(&at, shapes).ok()),
            )
        })
        .collect()
}

/// For each team size: the best arc with this problem's camera (None: none fits).
fn arc_size_sweep(problem: &DesignProblem, progress: &dyn Fn(Search)) -> Vec<SizedDesign> {
    (2..=MAX_DESIGN_ROBOTS)
        .map(|robots| {
            let arc = step(progress, "arcs by team size", || {
                DesignProblem { robots, ..*problem }.best_arc().ok()
            });
            (robots, arc)
        })
        .collect()
}

/// The best design of `problem` with the least camera range it needs (or the
/// problem's, if farther); None when none fits at any range.
fn best_at_needed_range(problem: &DesignProblem) -> Result<Option<Design>, DesignError> {
    let Some(least) = problem.least_range_m()? else {
        return Ok(None);
    };
    let reach = DesignProblem {
        max_range_m: least.max(problem.max_range_m),
        ..*problem
    };
    Ok(reach.best().ok())
}

/// For each team size: its best design at the least camera range it needs.
fn size_sweep(
    problem: &DesignProblem,
    progress: &dyn Fn(Search),
) -> Result<Vec<SizedDesign>, DesignError> {
    (2..=MAX_DESIGN_ROBOTS)
        .map(|robots| {
            let best = step(progress, "bound against team size", || {
                best_at_needed_range(&DesignProblem { robots, ..*problem })
            })?;
            Ok((robots, best))
        })
        .collect()
}

/// A team size and its best design (None: none fits).
type SizedDesign = (usize, Option<Design>);

/// The design's shape in words.
fn shape_name(design: &Design) -> &'static str {
    match design.shape {
        Shape::Abreast => "line abreast",
        Shape::Arc => "on an arc",
    }
}

fn report(
    problem: &DesignProblem,
    design: &Design,
    by_margin: &[(f64, Option<Design>)],
    (by_size, arcs_by_size): (&[SizedDesign], &[SizedDesign]),
    scenario: &Path,
) -> String {
    let mut text = String::new();
    let mm = |m: f64| m * 1000.0;
    let _ = writeln!(
        text,
        "# Formation design: {} robots, {}\n",
        problem.robots,
        shape_name(design)
    );
    let _ = writeln!(
        text,
        "Camera: {:.1} deg view, range {:.3} to {:.3} m, bearing sigma {:.4} rad. Bodies {:.3} m apart at least. Margin kept by every robot: {:.1} deg of heading, atan({:.3} m / range) of formation error, atan({:.3} m / range) of target radius.\n",
        problem.field_of_view_rad.to_degrees(),
        problem.min_range_m,
        problem.max_range_m,
        problem.bearing_sigma_rad,
        problem.min_spacing_m,
        problem.heading_margin_rad.to_degrees(),
        problem.formation_error_m,
        problem.target_radius_m,
    );
    if let Some(radius) = problem.turn_radius_m {
        let _ = writeln!(
            text,
            "Turns: the target's tightest turn is taken as {radius:.2} m; a slot ahead of or behind the midpoint by f keeps atan(f / {radius:.2} m) more.\n"
        );
    }
    match design.shape {
        Shape::Abreast => {
            let offsets: Vec<String> = design
                .offsets_m
                .iter()
                .map(|o| format!("{o:+.3}"))
                .collect();
            let _ = writeln!(
                text,
                "**Chosen:** line abreast, spacing {:.3} m (offsets {} m), target {:.3} m ahead; bound {:.2} mm; the outer robots keep {:.2} deg to the view's edge, {:.2} deg needed; camera range needed {:.3} m.\n",
                design.spacing_m,
                offsets.join(", "),
                design.distance_m,
                mm(design.bound_m),
                design.margin_rad.to_degrees(),
                design.required_margin_rad.to_degrees(),
                design.needed_range_m,
            );
        }
        Shape::Arc => {
            let slots: Vec<String> = design
                .offsets_m
                .iter()
                .zip(&design.distances_m)
                .map(|(o, d)| format!("({o:+.3}, {d:.3})"))
                .collect();
            let _ = writeln!(
                text,
                "**Chosen:** on an arc, slots (offset, distance behind the target) {} m, midpoint {:.3} m behind; closest two {:.3} m apart; bound {:.2} mm; the tightest robot keeps {:.2} deg to the view's edge, {:.2} deg needed; camera range needed {:.3} m.\n",
                slots.join(", "),
                design.distance_m,
                design.spacing_m,
                mm(design.bound_m),
                design.margin_rad.to_degrees(),
                design.required_margin_rad.to_degrees(),
                design.needed_range_m,
            );
        }
    }
    let _ = writeln!(text, "Scenario: `{}`\n", scenario.display());
    let _ = writeln!(
        text,
        "## Bound against margin ({} robots)\n",
        problem.robots
    );
    let _ = writeln!(
        text,
        "| heading margin (deg) | shape | total margin, tightest robot (deg) | spacing (m) | distance (m) | bound (mm) |"
    );
    let _ = writeln!(text, "|---:|---|---:|---:|---:|---:|");
    for (deg, best) in by_margin {
        match best {
            Some(d) => {
                let _ = writeln!(
                    text,
                    "| {deg:.0} | {} | {:.2} | {:.3} | {:.3} | {:.2} |",
                    shape_name(d),
                    d.required_margin_rad.to_degrees(),
                    d.spacing_m,
                    d.distance_m,
                    mm(d.bound_m)
                );
            }
            None => {
                let _ = writeln!(text, "| {deg:.0} | does not fit | | | | |");
            }
        }
    }
    let _ = writeln!(
        text,
        "\n## Bound against team size (at the least range each needs)\n"
    );
    let _ = writeln!(
        text,
        "| robots | least camera range (m) | spacing (m) | distance (m) | bound (mm) | bound / best pair |"
    );
    let _ = writeln!(text, "|---:|---:|---:|---:|---:|---:|");
    let pair = by_size
        .iter()
        .find(|(n, _)| *n == 2)
        .and_then(|(_, d)| d.as_ref().map(|d| d.bound_m));
    for (robots, best) in by_size {
        match best {
            Some(d) => {
                let ratio = pair.map_or(String::new(), |p| format!("{:.2}", d.bound_m / p));
                let _ = writeln!(
                    text,
                    "| {robots} | {:.3} | {:.3} | {:.3} | {:.2} | {ratio} |",
                    d.needed_range_m,
                    d.spacing_m,
                    d.distance_m,
                    mm(d.bound_m)
                );
            }
            None => {
                let _ = writeln!(text, "| {robots} | does not fit | | | | |");
            }
        }
    }
    let _ = writeln!(
        text,
        "\nLine abreast: every robot stands at the same distance, so a larger team needs the target farther ahead to keep its outer robots' bearings in view, and its bound grows with that distance."
    );
    if !arcs_by_size.is_empty() {
        let _ = writeln!(
            text,
            "\n## On an arc, with this camera ({:.3} m)\n",
            problem.max_range_m
        );
        let _ = writeln!(
            text,
            "| robots | camera range needed (m) | nearest / farthest slot (m) | bound (mm) | bound / best pair (line abreast) |"
        );
        let _ = writeln!(text, "|---:|---:|---:|---:|---:|");
        for (robots, best) in arcs_by_size {
            match best {
                Some(d) => {
                    let ratio = pair.map_or(String::new(), |p| format!("{:.2}", d.bound_m / p));
                    let _ = writeln!(
                        text,
                        "| {robots} | {:.3} | {:.3} / {:.3} | {:.2} | {ratio} |",
                        d.needed_range_m,
                        d.distances_m.iter().copied().fold(f64::INFINITY, f64::min),
                        d.distances_m.iter().copied().fold(0.0, f64::max),
                        mm(d.bound_m)
                    );
                }
                None => {
                    let _ = writeln!(text, "| {robots} | does not fit | | | |");
                }
            }
        }
        let _ = writeln!(
            text,
            "\nOn an arc each robot has its own distance, found by a local search with restarts (not proven best). No robot may stand within {:.3} m of a teammate's line of sight to the target, so the wedge behind a near robot is closed to the others.",
            tracker_core::planning::LINE_OF_SIGHT_CLEARANCE_M
        );
    }
    text
}

/// The base scenario with the design's team, formation and camera reach.
fn scenario_text(
    base: &Team,
    problem: &DesignProblem,
    design: &Design,
    name: &str,
) -> Result<String, DesignAppError> {
    let mut file = (**base).clone();
    let template = file.robots.first().cloned();
    let outer = design.offsets_m.first().copied().unwrap_or(0.0);
    let last = design.offsets_m.len().saturating_sub(1);
    file.robots = design
        .offsets_m
        .iter()
        .zip(&design.distances_m)
        .enumerate()
        .filter_map(|(index, (&offset_m, &distance_m))| {
            let mut robot = template.clone()?;
            robot.id = u8::try_from(index + 1).ok()?;
            robot.role = match (design.shape, index) {
                // Micrometres: the search keeps more slack than that to every limit.
                (Shape::Arc, _) => Role::Slot {
                    offset_m: micrometres(offset_m),
                    distance_m: micrometres(distance_m),
                },
                (Shape::Abreast, 0) => Role::Left,
                (Shape::Abreast, i) if i == last => Role::Right,
                (Shape::Abreast, _) => Role::Offset(offset_m),
            };
            robot.start = None;
            Some(robot)
        })
        .collect();
    // Each robot starts a centimetre behind its slot, as the shipped teams do.
    file.start = StartConfig::Formation {
        offset: PoseConfig {
            x_m: -0.01,
            y_m: 0.0,
            heading_rad: 0.0,
        },
    };
    file.name = name.to_string();
    file.description = match design.shape {
        Shape::Abreast => format!(
            "Designed by tracker-app design: {} robots line abreast, spacing {:.3} m, d_m = {:.3} m, camera range {:.3} m; bound {:.2} mm",
            design.offsets_m.len(),
            design.spacing_m,
            design.distance_m,
            problem.max_range_m,
            design.bound_m * 1000.0
        ),
        Shape::Arc => format!(
            "Designed by tracker-app design: {} robots on an arc, {:.3} to {:.3} m behind the target (midpoint {:.3} m), camera range {:.3} m{}; bound {:.2} mm",
            design.offsets_m.len(),
            design
                .distances_m
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min),
            design.distances_m.iter().copied().fold(0.0, f64::max),
            design.distance_m,
            problem.max_range_m,
            problem
                .turn_radius_m
                .map_or(String::new(), |r| format!(", turns of {r:.2} m")),
            design.bound_m * 1000.0
        ),
    };
    file.tracker.formation.separation_m = 2.0 * outer.abs().max(0.5 * design.spacing_m);
    file.tracker.formation.target_distance_m = micrometres(design.distance_m);
    // The tracker's own check wants each bearing plus one margin strictly inside the
    // view: a hair less than what the widest robot keeps.
    let widest = design
        .offsets_m
        .iter()
        .zip(&design.distances_m)
        .map(|(o, d)| o.abs().atan2(*d))
        .fold(0.0, f64::max);
    let kept = (0.5 * problem.field_of_view_rad - widest).min(design.margin_rad);
    file.tracker.view_margin_rad = ((kept - 1e-4) * 1e4).floor() / 1e4;
    file.tracker.camera.max_range_m = problem.max_range_m;
    file.world.camera.max_range_m = problem.max_range_m;
    let body = toml::to_string(&file)?;
    Ok(format!(
        "# Written by `tracker-app design --robots {}`: see design.md next to it for the\n# trade-off. The camera is the base scenario's with a reach of {:.3} m.\n{body}",
        design.offsets_m.len(),
        problem.max_range_m
    ))
}

fn micrometres(m: f64) -> f64 {
    (m * 1e6).round() / 1e6
}

/// The best line-abreast bound (mm) against the heading margin (deg), one series
/// per team size (each at the range it needs): the design command's figure.
pub fn bound_by_margin(problem: &DesignProblem) -> Vec<(usize, Vec<(f64, f64)>)> {
    (2..=MAX_DESIGN_ROBOTS)
        .filter_map(|robots| {
            let points = MARGIN_SWEEP_DEG
                .iter()
                .filter_map(|&deg| {
                    let at = DesignProblem {
                        robots,
                        heading_margin_rad: deg.to_radians(),
                        ..*problem
                    };
                    let best = best_at_needed_range(&at).ok()??;
                    Some((deg, best.bound_m * 1000.0))
                })
                .collect::<Vec<_>>();
            (!points.is_empty()).then_some((robots, points))
        })
        .collect()
}

#[cfg(test)]
#[path = "design_tests.rs"]
mod tests;
