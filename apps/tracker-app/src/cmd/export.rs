//! `tracker-app export`: a run's record (or the emulator's truth) written again as CSV
//! or MCAP.

use std::path::PathBuf;

use crate::outputs::{self, Exports};

use super::Failure;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// A directory a run wrote (it holds record.bin), or a record file.
    ///
    /// A record file (such as the truth `khepera-emu --truth FILE` wrote) has its
    /// exports beside it, named after it.
    #[arg(value_name = "RUN_DIR|RECORD")]
    pub run_dir: PathBuf,
    /// Write run.csv and run_long.csv (the default when no format is given).
    #[arg(long)]
    pub csv: bool,
    /// Write run.mcap, which Foxglove opens (see foxglove/layout.json).
    #[arg(long)]
    pub mcap: bool,
    /// Log level on stderr.
    #[arg(long, default_value = "warn")]
    pub log_level: String,
}

pub fn run(args: &Args) -> Result<(), Failure> {
    let exports = Exports {
        csv: args.csv || !args.mcap,
        mcap: args.mcap,
    };
    // A record that cannot be read is bad input; an export that cannot be written is
    // a failure at run time.
    let files = outputs::export(&args.run_dir, exports).map_err(|e| match e {
        outputs::OutputError::Write { .. } => Failure::Runtime(e.into()),
        other => Failure::BadInput(other.into()),
    })?;
    for file in files {
        println!("{}", file.display());
    }
    Ok(())
}
