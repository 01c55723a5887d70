//! `tracker-app plot RUN_DIR`: the paper's figures 4 to 7 from a run directory.
//!
//! Reads the run's record and `config.toml` (a simulation scenario or a hardware team
//! configuration) and writes each figure as PNG and SVG, and as PDF when built with the
//! `pdf` feature:
//!
//! - `fig4_trajectories`: the target (thick) and the robots (thin), with the formation
//!   triangle at the first event and four more spread over the run;
//! - `fig5_robot2_zoom`: robot 2's (or a one-robot record's robot N's, then named
//!   `fig5_robotN_zoom`, as fig6 is) first seconds, its planned path (the reference
//!   points, thick dashed, one piece per event), the reference at each event (circles,
//!   the corrected start point), the robot at each event (asterisks) and where each
//!   arc would have ended (triangles);
//! - `fig6_d2_alpha2`: robot 2's true distance to the target and relative bearing
//!   against the formation's desired values (dashed);
//! - `fig7_estimate`: the target path robot 1 estimated (dashed) against the true one.
//!
//! A hardware run has no ground truth: figures 4 and 5 then use odometry (and the
//! estimated target), figure 6 is skipped and figure 7 shows the estimate alone.
//!
//! Each legend goes where it covers none of its chart's data (the plot grows beside
//! the data when no spot is free), and Fig. 4's notes where they cover the fewest of
//! its lines; `--no-title` leaves the titles out. `--animate` adds `run.gif`, written
//! by [`gif_writer`] frame by frame, each frame only what changed.

mod data;
pub mod design_figure;
mod figures;
mod gif_writer;
mod labels;
#[cfg(feature = "pdf")]
mod pdf;

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::FontStyle;

use figures::{Animation, DistanceBearing, Estimate, Figure, RobotZoom, Trajectories, pick_robot};
use gif_writer::{GifWriter, Palette};

/// Frames an animation has at most (a frame of the default run: some 4 kB, 5 ms).
pub const MAX_FRAMES: usize = 300;
/// Each frame shows this long, in milliseconds (10 frames a second).
pub const FRAME_DELAY_MS: u32 = 100;

/// How the figures are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlotOptions {
    /// Each figure's title above it (`--no-title` leaves them out, for a paper's own
    /// captions).
    pub titles: bool,
}

impl Default for PlotOptions {
    fn default() -> Self {
        Self { titles: true }
    }
}

const FONT_BYTES: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error(transparent)]
    Record(#[from] run_record::RecordError),
    #[error("{}: no ticks recorded after the header", .path.display())]
    NoRows { path: PathBuf },
    #[error("{}: the record names no robots", .path.display())]
    NoRobots { path: PathBuf },
    #[error("the run's team file {}: {reason}", .path.display())]
    Config { path: PathBuf, reason: String },
    #[error("cannot create the figure directory {}: {source}", .path.display())]
    CreateDir {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot draw {}: {reason}", .path.display())]
    Draw { path: PathBuf, reason: String },
}

/// Registers the bundled DejaVu Sans as "sans-serif", once per process.
pub(crate) fn register_font() {
    static REGISTER: Once = Once::new();
    REGISTER.call_once(|| {
        if plotters::style::register_font("sans-serif", FontStyle::Normal, FONT_BYTES).is_err() {
            tracing::error!("the bundled font could not be loaded; text will be missing");
        }
    });
}

/// Draws `figure` into `out_dir/name.png` and `out_dir/name.svg` (and `name.pdf` with
/// the `pdf` feature).
fn write_both<F: Figure>(
    figure: &F,
    options: PlotOptions,
    out_dir: &Path,
    name: &str,
    files: &mut Vec<PathBuf>,
) -> Result<(), PlotError> {
    let size = figure.size();
    // Each file is drawn under a temporary name (its extension kept, which says the
    // format) and renamed once whole: a failure (a full disk) leaves no part of one.
    let png = out_dir.join(format!("{name}.png"));
    let png_temp = out_dir.join(format!(".{name}.partial.png"));
    let drawn = {
        let root = BitMapBackend::new(&png_temp, size).into_drawing_area();
        figure
            .draw(&root, options.titles)
            .and_then(|()| root.present().map_err(Into::into))
    };
    whole(&png_temp, &png, drawn.map_err(|e| e.to_string()))?;
    files.push(png);
    let svg = out_dir.join(format!("{name}.svg"));
    let svg_temp = out_dir.join(format!(".{name}.partial.svg"));
    let drawn = {
        let root = SVGBackend::new(&svg_temp, size).into_drawing_area();
        figure
            .draw(&root, options.titles)
            .and_then(|()| root.present().map_err(Into::into))
    };
    whole(&svg_temp, &svg, drawn.map_err(|e| e.to_string()))?;
    files.push(svg.clone());
    #[cfg(feature = "pdf")]
    {
        let pdf = out_dir.join(format!("{name}.pdf"));
        pdf::convert(&svg, &pdf)?;
        files.push(pdf);
    }
    Ok(())
}

/// Renames the drawn `temp` to `path`, or removes it when the drawing failed; the
/// error names `path`.
fn whole(temp: &Path, path: &Path, drawn: Result<(), String>) -> Result<(), PlotError> {
    let done = drawn.and_then(|()| std::fs::rename(temp, path).map_err(|e| e.to_string()));
    done.map_err(|reason| {
        let _ = std::fs::remove_file(temp);
        PlotError::Draw {
            path: path.to_path_buf(),
            reason,
        }
    })
}

/// The run's record, and the figure directory (default `run_dir/figures`), created
/// and ready to draw in.
fn open_run(run_dir: &Path, out_dir: Option<&Path>) -> Result<(data::Run, PathBuf), PlotError> {
    let run = data::load_run(&run_dir.join(run_record::file::RECORD_FILE))?;
    let out_dir = out_dir.map_or_else(|| run_dir.join("figures"), Path::to_path_buf);
    std::fs::create_dir_all(&out_dir).map_err(|source| PlotError::CreateDir {
        path: out_dir.clone(),
        source,
    })?;
    register_font();
    Ok((run, out_dir))
}

/// Draws the figures of the run in `run_dir` into `out_dir` (default
/// `run_dir/figures`) and returns the files written.
pub fn plot_run(
    run_dir: &Path,
    out_dir: Option<&Path>,
    options: PlotOptions,
) -> Result<Vec<PathBuf>, PlotError> {
    let (run, out_dir) = open_run(run_dir, out_dir)?;
    let setup = data::load_setup(&run_dir.join("config.toml"))?;

    let mut files = Vec::new();
    let robot1 = pick_robot(&run, 1, 0);
    let robot2 = pick_robot(&run, 2, 1);
    write_both(
        &Trajectories {
            run: &run,
            zoom_robot: robot2,
        },
        options,
        &out_dir,
        "fig4_trajectories",
        &mut files,
    )?;
    if let Some(robot) = robot2 {
        // Named for the robot they show: robot 2 in the paper's pair, the only robot
        // of a hardware run's own record.
        let id = robot.id;
        write_both(
            &RobotZoom { run: &run, robot },
            options,
            &out_dir,
            &format!("fig5_robot{id}_zoom"),
            &mut files,
        )?;
        let fig6 = DistanceBearing {
            run: &run,
            robot,
            setup: &setup,
        };
        let name = format!("fig6_d{id}_alpha{id}");
        if fig6.available() {
            write_both(&fig6, options, &out_dir, &name, &mut files)?;
        } else {
            tracing::warn!("no ground truth in the run: skipping {name}");
        }
    }
    if let Some(robot) = robot1 {
        let fig7 = Estimate { run: &run, robot };
        if fig7.available() {
            write_both(&fig7, options, &out_dir, "fig7_estimate", &mut files)?;
        } else {
            tracing::warn!(
                "robot {} never estimated the target: skipping fig7_estimate",
                robot.id
            );
        }
    }
    Ok(files)
}

/// The rows an animation of `rows` rows draws: at most `max_frames`, evenly spread
/// from the first.
pub fn frame_rows(rows: usize, max_frames: usize) -> Vec<usize> {
    let stride = rows.div_ceil(max_frames.max(1)).max(1);
    (0..rows).step_by(stride).collect()
}

/// Draws the run in `run_dir` as an animated GIF (`run.gif` in `out_dir`, default
/// `run_dir/figures`): at most `max_frames` frames spread evenly over the run, each
/// frame only what changed since the one before, on one palette (the most frequent
/// colours of the first, the middle and the last frame). `progress` counts the frames
/// written (its length is set here).
pub fn animate_run(
    run_dir: &Path,
    out_dir: Option<&Path>,
    max_frames: usize,
    progress: &indicatif::ProgressBar,
) -> Result<PathBuf, PlotError> {
    let (run, out_dir) = open_run(run_dir, out_dir)?;
    let path = out_dir.join("run.gif");
    let failed = |reason: String| PlotError::Draw {
        path: path.clone(),
        reason,
    };
    let animation = Animation::new(&run, frame_rows(run.time.len(), max_frames))
        .map_err(|e| failed(e.to_string()))?;
    let size = Animation::SIZE;
    let render = |row: usize, rgb: &mut Vec<u8>| {
        rgb.resize(3 * size.0 as usize * size.1 as usize, 0);
        let root = BitMapBackend::with_buffer(rgb, size).into_drawing_area();
        animation
            .draw_frame(&root, row)
            .and_then(|()| root.present().map_err(Into::into))
            .map_err(|e| failed(e.to_string()))
    };
    let rows = animation.frames();
    let mut samples = Vec::new();
    for k in [0, rows.len() / 2, rows.len().saturating_sub(1)] {
        if let Some(&row) = rows.get(k) {
            let mut rgb = Vec::new();
            render(row, &mut rgb)?;
            samples.push(rgb);
        }
    }
    let mut palette = Palette::from_samples(samples.iter().map(Vec::as_slice));
    // Written under a temporary name and renamed once whole, as the figures are.
    let temp = out_dir.join(".run.partial.gif");
    let written = write_gif(&temp, rows, &mut palette, progress, &render);
    whole(&temp, &path, written)?;
    Ok(path)
}

/// The animation's frames into the GIF at `path`.
fn write_gif(
    path: &Path,
    rows: &[usize],
    palette: &mut Palette,
    progress: &indicatif::ProgressBar,
    render: &impl Fn(usize, &mut Vec<u8>) -> Result<(), PlotError>,
) -> Result<(), String> {
    use std::io::Write as _;
    let size = Animation::SIZE;
    let io_failed = |e: std::io::Error| e.to_string();
    let file = std::fs::File::create(path).map_err(io_failed)?;
    let gif_size = (size.0 as u16, size.1 as u16);
    let delay_cs = (FRAME_DELAY_MS / 10) as u16;
    let mut gif = GifWriter::new(std::io::BufWriter::new(file), gif_size, palette, delay_cs)
        .map_err(io_failed)?;
    progress.set_length(rows.len() as u64);
    let (mut rgb, mut indices) = (Vec::new(), Vec::new());
    for &row in rows {
        render(row, &mut rgb).map_err(|e| e.to_string())?;
        palette.map(&rgb, &mut indices);
        gif.frame(&indices).map_err(io_failed)?;
        progress.inc(1);
    }
    let mut out = gif.finish().map_err(io_failed)?;
    out.flush().map_err(io_failed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::outputs::{Exports, RunOutputs};
    use run_record::file::RECORD_FILE;
    use run_record::{Entry, RecordWriter, Sink};
    use runner::sim_run::{RunOptions, header, run_simulation};
    use team_file::Team;

    /// A 10 s paper simulation written into a fresh directory.
    fn short_run() -> tempfile::TempDir {
        run_of(10.0)
    }

    /// A paper simulation of `duration_s`, seed 1, written into a fresh directory (120 s
    /// is the default run).
    fn run_of(duration_s: f64) -> tempfile::TempDir {
        let scenario = Team::built_in("paper-simulation").expect("built-in scenario");
        let dir = tempfile::tempdir().expect("temporary directory");
        let mut outputs = RunOutputs::create(
            dir.path(),
            &header(&scenario, 1),
            &scenario,
            Exports::default(),
        )
        .expect("outputs");
        run_simulation(
            &scenario,
            RunOptions {
                seed: 1,
                duration_s,
            },
            &mut outputs,
        )
        .expect("simulation runs");
        outputs.finish().expect("outputs written");
        dir
    }

    /// The files each figure is written as, in order.
    const FORMATS: &[&str] = if cfg!(feature = "pdf") {
        &["png", "svg", "pdf"]
    } else {
        &["png", "svg"]
    };

    #[test]
    fn plot_run_writes_each_figure_in_every_format() {
        let dir = short_run();
        let files = plot_run(dir.path(), None, PlotOptions::default()).expect("figures drawn");
        assert_eq!(files.len(), 4 * FORMATS.len(), "{files:?}");
        for name in [
            "fig4_trajectories",
            "fig5_robot2_zoom",
            "fig6_d2_alpha2",
            "fig7_estimate",
        ] {
            let png = dir.path().join("figures").join(format!("{name}.png"));
            let svg = dir.path().join("figures").join(format!("{name}.svg"));
            assert!(files.contains(&png) && files.contains(&svg), "{name}");
            let bytes = std::fs::read(&png).expect("PNG readable");
            assert!(
                bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
                "{name}.png signature"
            );
            assert!(bytes.len() > 5_000, "{name}.png only {} bytes", bytes.len());
            let text = std::fs::read_to_string(&svg).expect("SVG readable");
            assert!(text.contains("<svg"), "{name}.svg");
            #[cfg(feature = "pdf")]
            {
                let pdf = dir.path().join("figures").join(format!("{name}.pdf"));
                assert!(files.contains(&pdf), "{name}.pdf");
                let bytes = std::fs::read(&pdf).expect("PDF readable");
                assert!(bytes.starts_with(b"%PDF-"), "{name}.pdf signature");
                // The font is embedded: the text stays text, not lost or outlined.
                let font = b"/FontFile2";
                assert!(
                    bytes.windows(font.len()).any(|w| w == font),
                    "{name}.pdf embeds no font"
                );
            }
        }
    }

    #[test]
    fn a_one_robot_record_s_figures_are_named_for_its_robot() {
        let dir = short_run();
        // Robot 1's own record, as a hardware run writes it: no truth, no robot 2.
        let path = dir.path().join(RECORD_FILE);
        let mut entries = Vec::new();
        let (mut head, _) = run_record::read_record(&path, &mut entries).expect("read");
        head.robot_ids = vec![1];
        let mut writer = RecordWriter::create(&path).expect("rewrite");
        writer.record(&Entry::Header(head)).expect("header");
        for entry in &entries {
            let robot = match entry {
                Entry::Cycle(cycle) => Some(cycle.robot),
                Entry::Fix(fix) => Some(fix.robot),
                Entry::Truth(_) => continue,
                _ => None,
            };
            if robot.is_none_or(|id| id == 1) {
                writer.record(entry).expect("entry");
            }
        }
        drop(writer);
        let files = plot_run(dir.path(), None, PlotOptions::default()).expect("figures drawn");
        let names: Vec<String> = files
            .iter()
            .filter_map(|f| f.file_stem().map(|n| n.to_string_lossy().into_owned()))
            .collect();
        assert!(names.iter().any(|n| n == "fig5_robot1_zoom"), "{names:?}");
        assert!(!names.iter().any(|n| n.contains("robot2")), "{names:?}");
    }

    #[test]
    fn plot_run_into_a_chosen_directory_without_ground_truth() {
        let dir = short_run();
        // Drop the truth as a hardware run would have none.
        let path = dir.path().join(RECORD_FILE);
        let mut entries = Vec::new();
        let (head, _) = run_record::read_record(&path, &mut entries).expect("read");
        let mut writer = RecordWriter::create(&path).expect("rewrite");
        writer.record(&Entry::Header(head)).expect("header");
        for entry in entries.iter().filter(|e| !matches!(e, Entry::Truth(_))) {
            writer.record(entry).expect("entry");
        }
        drop(writer);
        std::fs::remove_file(dir.path().join("config.toml")).expect("remove config");
        let target = dir.path().join("elsewhere");
        let files =
            plot_run(dir.path(), Some(&target), PlotOptions::default()).expect("figures drawn");
        let names: Vec<String> = files
            .iter()
            .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        let expected: Vec<String> = ["fig4_trajectories", "fig5_robot2_zoom", "fig7_estimate"]
            .iter()
            .flat_map(|name| FORMATS.iter().map(move |ext| format!("{name}.{ext}")))
            .collect();
        assert_eq!(names, expected);
        assert!(files.iter().all(|f| f.starts_with(&target) && f.exists()));
    }

    #[test]
    fn animate_writes_a_gif_with_a_frame_per_sample() {
        let dir = short_run();
        let progress = indicatif::ProgressBar::hidden();
        let path = animate_run(dir.path(), None, 20, &progress).expect("animated");
        let file = std::fs::File::open(&path).expect("GIF readable");
        let mut decoder = gif::DecodeOptions::new().read_info(file).expect("a GIF");
        assert_eq!(
            (decoder.width(), decoder.height()),
            (Animation::SIZE.0 as u16, Animation::SIZE.1 as u16)
        );
        let mut frames = 0;
        while let Some(frame) = decoder.read_next_frame().expect("a frame") {
            assert_eq!(frame.delay, (FRAME_DELAY_MS / 10) as u16, "in hundredths");
            frames += 1;
        }
        // 201 ticks over 10 s, every 11th drawn.
        assert_eq!(frames, 19);
        assert_eq!(progress.position(), 19, "a step a frame");
        // The first frame whole, then only what changed: 160 kB here, under 10 kB a
        // frame (the default run's 267 frames, drawn every 9th tick: 1.1 MB).
        let bytes = std::fs::metadata(&path).expect("GIF written").len();
        assert!(bytes < 19 * 10_000, "{bytes} bytes");
    }

    #[test]
    fn frames_are_spread_evenly_and_capped() {
        assert_eq!(frame_rows(10, 300), (0..10).collect::<Vec<_>>());
        let rows = frame_rows(2401, MAX_FRAMES);
        assert!(rows.len() <= MAX_FRAMES && rows.len() > MAX_FRAMES / 2);
        assert_eq!(rows[1] - rows[0], 9);
        assert_eq!(frame_rows(0, 300), Vec::<usize>::new());
    }

    /// Where `figure` put its legends and notes, drawn in memory with its title.
    fn placement_of<F: Figure>(figure: &F) -> figures::Placement {
        register_font();
        let (w, h) = figure.size();
        let mut rgb = vec![0; 3 * w as usize * h as usize];
        let mut placed = figures::Placement::default();
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        figure.draw_placed(&root, true, &mut placed).expect("drawn");
        placed
    }

    /// How many of `points` `rect` covers, with the room a legend keeps around it.
    fn covered(rect: &labels::Rect, points: &[labels::Px]) -> usize {
        rect.grown(figures::LEGEND_CLEARANCE).count(points)
    }

    #[test]
    fn fig4_legend_and_notes_sit_clear_of_the_default_run() {
        let dir = run_of(120.0);
        let run = data::load_run(&dir.path().join(RECORD_FILE)).expect("run");
        let fig4 = Trajectories {
            run: &run,
            zoom_robot: pick_robot(&run, 2, 1),
        };
        let placed = placement_of(&fig4);
        let [(legend, points)] = placed.legends.as_slice() else {
            panic!("one legend: {:?}", placed.legends.len());
        };
        // The paths, the triangles and the zoom box, a point every 3 pixels.
        assert!(points.len() > 2_000, "{} points", points.len());
        assert_eq!(covered(legend, points), 0, "legend {legend:?}");
        // The five events' times and the zoom box's name.
        let [notes] = placed.notes.as_slice() else {
            panic!("one chart's notes");
        };
        assert_eq!(notes.boxes.len(), 6);
        let counts: Vec<usize> = notes.boxes.iter().map(|b| b.count(&notes.points)).collect();
        // Placed blind to the data, as they were, they sit on the paths.
        let blind: usize = labels::place(&notes.labels, notes.bounds, &notes.obstacles, &[])
            .into_iter()
            .zip(&notes.labels)
            .map(|(offset, label)| label.boxed(offset).count(&notes.points))
            .sum();
        // Four are clear of every line (within 4 pixels). Near "t = 0 s" the paths of
        // the start, the zoom box and the legend leave no room: it crosses robot 1's
        // path; "t = 48 s" touches the end of its triangle's side. Together they cover
        // less than half the points they did placed blind (114 against 274).
        let clear = counts.iter().filter(|&&c| c == 0).count();
        assert!(clear >= 4, "{counts:?}");
        let total: usize = counts.iter().sum();
        assert!(
            2 * total < blind,
            "{counts:?}: {total} points covered, {blind} blind"
        );
        for (k, note) in notes.boxes.iter().enumerate() {
            assert!(!note.overlaps(legend), "note {k} {note:?} on the legend");
            assert!(note.inside(&notes.bounds), "note {k} {note:?}");
        }
    }

    #[test]
    fn fig7_legend_sits_clear_of_the_circle() {
        let dir = run_of(120.0);
        let run = data::load_run(&dir.path().join(RECORD_FILE)).expect("run");
        let robot = pick_robot(&run, 1, 0).expect("robot 1");
        let placed = placement_of(&Estimate { run: &run, robot });
        let [(legend, points)] = placed.legends.as_slice() else {
            panic!("one legend: {:?}", placed.legends.len());
        };
        // A whole circle, estimated and true: no corner of the plot is free until the
        // plot grows beside it.
        assert!(points.len() > 1_000, "{} points", points.len());
        assert_eq!(covered(legend, points), 0, "legend {legend:?}");
    }

    #[test]
    fn fig5_and_fig6_legends_sit_clear_of_their_data() {
        let dir = run_of(30.0);
        let run = data::load_run(&dir.path().join(RECORD_FILE)).expect("run");
        let robot = pick_robot(&run, 2, 1).expect("robot 2");
        let setup = data::load_setup(&dir.path().join("config.toml")).expect("setup");
        let fig5 = placement_of(&RobotZoom { run: &run, robot });
        let fig6 = placement_of(&DistanceBearing {
            run: &run,
            robot,
            setup: &setup,
        });
        assert_eq!((fig5.legends.len(), fig6.legends.len()), (1, 2));
        for (legend, points) in fig5.legends.iter().chain(&fig6.legends) {
            assert!(!points.is_empty());
            assert_eq!(covered(legend, points), 0, "legend {legend:?}");
        }
    }

    #[test]
    fn the_animation_legend_sits_clear_of_every_path() {
        let dir = run_of(120.0);
        let run = data::load_run(&dir.path().join(RECORD_FILE)).expect("run");
        register_font();
        let animation = Animation::new(&run, vec![0]).expect("laid out");
        let [(legend, points)] = animation.placement().legends.as_slice() else {
            panic!("one legend");
        };
        assert!(points.len() > 1_000, "{} points", points.len());
        assert_eq!(covered(legend, points), 0, "legend {legend:?}");
    }

    #[test]
    fn no_title_leaves_the_titles_out() {
        let dir = short_run();
        let titled = dir.path().join("titled");
        let bare = dir.path().join("bare");
        plot_run(dir.path(), Some(&titled), PlotOptions::default()).expect("drawn");
        plot_run(dir.path(), Some(&bare), PlotOptions { titles: false }).expect("drawn");
        let svg = |dir: &Path, name: &str| {
            std::fs::read_to_string(dir.join(format!("{name}.svg"))).expect("SVG")
        };
        for (name, title) in [
            ("fig4_trajectories", "Trajectories of the target"),
            ("fig5_robot2_zoom", "Robot 2, first 8 s"),
            ("fig6_d2_alpha2", "first 10 s"),
            ("fig7_estimate", "Estimated against true target path"),
        ] {
            assert!(svg(&titled, name).contains(title), "{name} has its title");
            let text = svg(&bare, name);
            assert!(!text.contains(title), "{name} has no title");
            assert!(
                text.contains("x [m]") || text.contains("time [s]"),
                "{name} axes"
            );
        }
    }

    #[test]
    fn plot_missing_record_names_the_path() {
        let dir = tempfile::tempdir().unwrap();
        let error = plot_run(dir.path(), None, PlotOptions::default()).unwrap_err();
        let path = dir.path().join(RECORD_FILE);
        assert!(
            error.to_string().contains(&path.display().to_string()),
            "{error}"
        );
    }

    #[test]
    fn plot_marks_every_event_tick_from_the_record_not_from_text() {
        let dir = short_run();
        let run = data::load_run(&dir.path().join(RECORD_FILE)).expect("run");
        let robot = &run.robots[1];
        // 10 s at 0.5 s per event: events at t = 0, 0.5, ... 10 (21 ticks).
        let events = robot.event_tick.iter().filter(|&&e| e).count();
        assert_eq!(events, 21, "{events} event ticks");
        assert_eq!(run.time.len(), robot.event_tick.len());
    }
}
