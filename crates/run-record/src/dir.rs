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
/// The figures' directory, which `--overwrite` clears with the rest.
pub const FIGURES_DIR: &str = "figures";
/// The lock a run holds on its directory for its whole life; it holds the writer's
/// process id. It stays after the run (removing it would let two runs lock two files).
pub const LOCK_FILE: &str = ".tracker-app.lock";
/// What a run leaves in its directory: `--overwrite` removes these, and nothing else
/// (a file the user put there stays).
const RUN_FILES: [&str; 6] = [
    RECORD_FILE,
    CONFIG_FILE,
    SUMMARY_FILE,
    WIDE_CSV_FILE,
    LONG_CSV_FILE,
    MCAP_FILE,
];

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
    #[error(
        "{dir} is being written by another run (process {holder}): one run per output directory; wait for it, or choose another --output"
    )]
    Locked { dir: PathBuf, holder: String },
    #[error("cannot clear the old run's {path} for --overwrite: {source}")]
    Clear {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Record(#[from] RecordError),
}

/// A run directory held for writing: one writer at a time. The lock is the file's
/// advisory lock (`flock`), which the system releases when the process ends, however
/// it ends, so a killed run never leaves its directory locked.
#[derive(Debug)]
#[must_use = "the directory is unlocked when this is dropped"]
pub struct RunDirLock {
    _file: std::fs::File,
    dir: PathBuf,
}

impl RunDirLock {
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

/// Creates `dir` and takes its lock for this process, or says which process holds it.
pub fn lock(dir: &Path) -> Result<RunDirLock, OutputError> {
    use std::io::{Read as _, Seek as _, Write as _};
    let unwritable = |source| OutputError::Unwritable {
        path: dir.to_path_buf(),
        source,
    };
    std::fs::create_dir_all(dir).map_err(unwritable)?;
    let path = dir.join(LOCK_FILE);
    let mut file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .map_err(unwritable)?;
    match file.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            let mut holder = String::new();
            // The holder writes its id just after locking: it may not be there yet.
            let _ = file.read_to_string(&mut holder);
            let holder = holder.trim();
            return Err(OutputError::Locked {
                dir: dir.to_path_buf(),
                holder: if holder.is_empty() {
                    "not known yet".into()
                } else {
                    holder.to_string()
                },
            });
        }
        Err(std::fs::TryLockError::Error(source)) => return Err(unwritable(source)),
    }
    file.set_len(0)
        .and_then(|()| file.rewind())
        .and_then(|()| writeln!(file, "{}", std::process::id()))
        .and_then(|()| file.flush())
        .map_err(unwritable)?;
    Ok(RunDirLock {
        _file: file,
        dir: dir.to_path_buf(),
    })
}

/// Locks `dir` ([`lock`]), then [`prepare`]s it: a run's way into its directory.
pub fn claim(dir: &Path, overwrite: bool) -> Result<RunDirLock, OutputError> {
    let lock = lock(dir)?;
    prepare(dir, overwrite)?;
    Ok(lock)
}

/// Writes `bytes` to `path` whole or not at all: into a temporary file beside it,
/// synced, then renamed over it. On an error the temporary file is removed and the
/// error names `path`.
pub fn write_whole(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    use std::io::Write as _;
    let temp = temp_path(path);
    let written = std::fs::File::create(&temp).and_then(|mut file| {
        file.write_all(bytes)?;
        file.sync_all()
    });
    finish_whole(&temp, path, written)
}

/// Where a file is written before it is renamed to `path`: hidden, beside it.
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "output".into(), |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!(".{name}.partial"))
}

/// Renames the temporary file `temp` to `path` if `written` succeeded; else removes
/// it. Either way the error names `path`.
pub fn finish_whole(
    temp: &Path,
    path: &Path,
    written: std::io::Result<()>,
) -> Result<(), OutputError> {
    let done = written.and_then(|()| std::fs::rename(temp, path));
    done.map_err(|e| {
        let _ = std::fs::remove_file(temp);
        OutputError::Write {
            path: path.to_path_buf(),
            reason: e.to_string(),
        }
    })
}

/// Removes what an earlier run left in `dir` (its record, config, summary, exports
/// and figures), for `--overwrite`.
fn clear_old_run(dir: &Path) -> Result<(), OutputError> {
    let gone = |path: PathBuf, result: std::io::Result<()>| match result {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(OutputError::Clear { path, source: e })
        }
        _ => Ok(()),
    };
    for name in RUN_FILES {
        let path = dir.join(name);
        gone(path.clone(), std::fs::remove_file(&path))?;
    }
    let figures = dir.join(FIGURES_DIR);
    gone(figures.clone(), std::fs::remove_dir_all(&figures))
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

/// A run's record or summary is a file (not, say, a device a name points to).
fn holds_a_run(dir: &Path) -> bool {
    dir.join(RECORD_FILE).is_file() || dir.join(SUMMARY_FILE).is_file()
}

/// Creates `dir` and checks that a file can be written there, before anything runs;
/// refuses a directory that holds a run unless `overwrite`, which clears what the old
/// run left. A run takes the directory's lock first ([`claim`]).
pub fn prepare(dir: &Path, overwrite: bool) -> Result<(), OutputError> {
    if holds_a_run(dir) && !overwrite {
        return Err(OutputError::Exists(dir.to_path_buf()));
    }
    if overwrite && dir.is_dir() {
        clear_old_run(dir)?;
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
    fn a_locked_directory_is_refused_naming_its_holder_and_free_once_unlocked() {
        let dir = tempfile::tempdir().expect("tempdir");
        let out = dir.path().join("r");
        let held = claim(&out, false).expect("first");
        // A second open file description, as another process has: refused.
        let error = lock(&out).expect_err("held");
        assert!(
            matches!(&error, OutputError::Locked { holder, .. } if *holder == std::process::id().to_string()),
            "{error}"
        );
        assert!(error.to_string().contains("another run"), "{error}");
        drop(held);
        let _again = lock(&out).expect("free again");
    }

    #[test]
    fn overwrite_clears_the_old_runs_files_and_figures_only() {
        let dir = tempfile::tempdir().expect("tempdir");
        let out = dir.path().join("r");
        prepare(&out, false).expect("fresh");
        for name in RUN_FILES {
            std::fs::write(out.join(name), "old").expect("write");
        }
        std::fs::create_dir_all(out.join(FIGURES_DIR)).expect("figures");
        std::fs::write(out.join(FIGURES_DIR).join("fig4.png"), "old").expect("write");
        std::fs::write(out.join("notes.txt"), "mine").expect("write");
        prepare(&out, true).expect("overwrite");
        for name in RUN_FILES {
            assert!(!out.join(name).exists(), "{name} left");
        }
        assert!(!out.join(FIGURES_DIR).exists());
        assert!(out.join("notes.txt").exists(), "not the run's: kept");
    }

    #[test]
    fn a_file_written_whole_replaces_the_old_or_leaves_it() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join(SUMMARY_FILE);
        write_whole(&path, b"one").expect("write");
        write_whole(&path, b"two").expect("write");
        assert_eq!(std::fs::read(&path).expect("read"), b"two");
        assert!(!temp_path(&path).exists());
        // A directory in the way of the rename: the error names the file, the old
        // content is kept and no temporary file stays.
        let blocked = dir.path().join("blocked");
        std::fs::create_dir_all(blocked.join("x")).expect("dir");
        let error = write_whole(&blocked, b"three").expect_err("a directory");
        assert!(error.to_string().contains("blocked"), "{error}");
        assert!(!temp_path(&blocked).exists());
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
