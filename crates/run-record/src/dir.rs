//! A run's directory: what its files are called, where runs go by default, and
//! getting a directory ready without replacing a run by accident.

use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::RecordError;
pub use crate::file::RECORD_FILE;

pub const CONFIG_FILE: &str = "config.toml";
pub const SUMMARY_FILE: &str = "summary.json";
pub const WIDE_CSV_FILE: &str = "run.csv";
pub const LONG_CSV_FILE: &str = "run_long.csv";
pub const MCAP_FILE: &str = "run.mcap";
/// Default outputs go under here.
pub const RUNS_DIR: &str = "runs";

#[derive(Debug, Error)]
pub enum OutputError {
    #[error(
        "{0} already holds a run's record; pass --overwrite to replace it, or choose another --output"
    )]
    Exists(PathBuf),
    #[error("cannot write to the output directory {path}: {source}")]
    Unwritable {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write {path}: {reason}")]
    Write { path: PathBuf, reason: String },
    #[error(transparent)]
    Record(#[from] RecordError),
}

/// A scenario or team name as a directory name: letters, digits, `-`, `_` and `.`
/// only, so a name such as `../../etc` stays inside `runs/`.
pub fn safe_name(name: &str) -> String {
    let cleaned: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .take(64)
        .collect();
    if cleaned.is_empty() {
        "run".into()
    } else {
        cleaned
    }
}

/// `runs/<stem>`, or `runs/<stem>-2`, `-3`... when that already holds a run: a
/// default output never replaces an earlier run.
pub fn default_output(stem: &str) -> PathBuf {
    let base = Path::new(RUNS_DIR).join(safe_name(stem));
    if !holds_a_run(&base) {
        return base;
    }
    (2..)
        .map(|k| Path::new(RUNS_DIR).join(format!("{}-{k}", safe_name(stem))))
        .find(|dir| !holds_a_run(dir))
        .unwrap_or(base)
}

fn holds_a_run(dir: &Path) -> bool {
    dir.join(RECORD_FILE).exists() || dir.join(SUMMARY_FILE).exists()
}

/// Creates `dir` and checks that a file can be written there, before anything runs;
/// refuses a directory that holds a run unless `overwrite`.
pub fn prepare(dir: &Path, overwrite: bool) -> Result<(), OutputError> {
    if holds_a_run(dir) && !overwrite {
        return Err(OutputError::Exists(dir.to_path_buf()));
    }
    let unwritable = |source| OutputError::Unwritable {
        path: dir.to_path_buf(),
        source,
    };
    std::fs::create_dir_all(dir).map_err(unwritable)?;
    let probe = dir.join(".write-test");
    std::fs::write(&probe, b"").map_err(unwritable)?;
    std::fs::remove_file(&probe).map_err(unwritable)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_cannot_leave_the_runs_directory() {
        assert_eq!(safe_name("paper-simulation"), "paper-simulation");
        assert_eq!(safe_name("../../etc/passwd"), "______etc_passwd");
        assert_eq!(safe_name("/abs"), "_abs");
        assert_eq!(safe_name(""), "run");
        assert_eq!(safe_name(&"x".repeat(300)).len(), 64);
    }

    #[test]
    fn a_directory_holding_a_run_is_not_overwritten_silently() {
        let dir = tempfile::tempdir().expect("tempdir");
        let out = dir.path().join("r");
        prepare(&out, false).expect("fresh");
        std::fs::write(out.join(SUMMARY_FILE), "{}").expect("write");
        assert!(matches!(prepare(&out, false), Err(OutputError::Exists(_))));
        prepare(&out, true).expect("asked to overwrite");
    }

    #[test]
    fn an_unwritable_directory_is_found_before_the_run() {
        let dir = tempfile::tempdir().expect("tempdir");
        let file = dir.path().join("plain-file");
        std::fs::write(&file, "x").expect("write");
        let error = prepare(&file.join("sub"), false).expect_err("under a file");
        assert!(matches!(error, OutputError::Unwritable { .. }), "{error}");
    }
}
