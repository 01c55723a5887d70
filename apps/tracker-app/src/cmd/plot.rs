//! `tracker-app plot`: the paper's figures of a run directory, and its animation;
//! also the figures a run draws when given `--plot`.

use std::path::{Path, PathBuf};

use crate::plot;

use super::Failure;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// A directory a run wrote (record.bin and config.toml).
    pub run_dir: PathBuf,
    /// Where to write the figures (default: RUN_DIR/figures).
    #[arg(long, value_name = "DIR")]
    pub output: Option<PathBuf>,
    /// Leave out the figures' titles (for a paper, whose captions say it).
    #[arg(long)]
    pub no_title: bool,
    /// Also draw the run as an animated GIF (run.gif).
    ///
    /// Target, robots, view wedges, bearing rays and estimates on axes in metres, with a
    /// legend and the time; at most 300 frames.
    #[arg(long)]
    pub animate: bool,
    /// Log level on stderr.
    #[arg(long, default_value = "warn")]
    pub log_level: String,
}

/// `--plot`: the figures of the run just written, into `run_dir/figures` (this process
/// wrote the directory, so a failure is at run time, not bad input).
pub fn plot_into(run_dir: &Path) -> Result<(), Failure> {
    let files = plot::plot_run(run_dir, None, plot::PlotOptions::default())
        .map_err(|e| Failure::Runtime(e.into()))?;
    println!(
        "  figures: {} files in {}",
        files.len(),
        run_dir.join("figures").display()
    );
    Ok(())
}

pub fn run(args: &Args) -> Result<(), Failure> {
    let options = plot::PlotOptions {
        titles: !args.no_title,
    };
    let files = plot::plot_run(&args.run_dir, args.output.as_deref(), options)
        .map_err(|e| Failure::BadInput(e.into()))?;
    for file in files {
        println!("{}", file.display());
    }
    if args.animate {
        let shown = eval::progress::show(frame_bar());
        let gif = plot::animate_run(
            &args.run_dir,
            args.output.as_deref(),
            plot::MAX_FRAMES,
            shown.bar(),
        )
        .map_err(|e| Failure::Runtime(e.into()))?;
        drop(shown);
        println!("{}", gif.display());
    }
    Ok(())
}

/// A progress bar over the animation's frames, on stderr (hidden unless it is a
/// terminal).
fn frame_bar() -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(0);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{elapsed_precise} [{bar:40}] {pos}/{len} frames, eta {eta}",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}
