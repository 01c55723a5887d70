//! Each robot's journal: its pose with the encoder counters it belongs to, appended and
//! flushed every cycle, so that a restarted process carries on from where the robot is
//! (the firmware keeps its counters) instead of from the configured start pose.
//!
//! The file is text, one line per cycle: `<time µs> <left> <right> <x> <y> <heading>`
//! after a header naming the team and the robot; `end` closes a run that ended
//! cleanly, which is then not resumed. Every line ends with the CRC-32C of the text
//! before it (8 hexadecimal digits), so that a changed digit is refused rather than
//! resumed from. It is rewritten with its last line when it passes
//! [`ROTATE_AT_BYTES`], so it stays small. It is never opened through a symbolic
//! link: a journal on a link would write over whatever the link points at.

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::os::unix::fs::{FileExt as _, OpenOptionsExt as _};
use std::path::{Path, PathBuf};

use crc::{CRC_32_ISCSI, Crc};
use thiserror::Error;
use tracker_core::geometry::Pose;
use tracker_core::robot::EncoderCounts;
use tracker_core::time::{Span, Time};

use run_record::{Entry, RecordError, Sink};

/// Format 2 added the line checksums. Format 1 is refused, not read: without a
/// checksum its pose cannot be told from a damaged one, and refusing costs only a start
/// from the configured pose, as a journal older than [`RESUME_WITHIN`] gets anyway.
const FORMAT: &str = "khepera-tracker journal 2";
/// What every format's header starts with.
const FORMAT_NAME: &str = "khepera-tracker journal ";
const LINE_CRC: Crc<u32> = Crc::<u32>::new(&CRC_32_ISCSI);
const END: &str = "end";
/// A journal past this size is rewritten with its last entry.
pub const ROTATE_AT_BYTES: u64 = 64 * 1024;
/// A journal older than this is not resumed: the robot has been handled since.
pub const RESUME_WITHIN: Span = Span::from_millis(60_000);
/// Counters that moved further than this since the journal's last entry mean the
/// robot was reset (its counters zeroed) or carried: the journal's pose is not where
/// it is.
pub const RESUME_MAX_MOVE_M: f64 = 0.10;

#[derive(Debug, Error)]
pub enum JournalError {
    #[error("journal {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("journal {path}, line {line}: {reason}")]
    Corrupt {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    #[error(
        "journal {path} is a symbolic link: refused, since writing it would change the file it points at; give the journal's own path (--journal)"
    )]
    Symlink { path: PathBuf },
}

impl JournalError {
    /// `source` from opening `path`, said as a link when `path` is one (the open
    /// refused to follow it).
    fn opening(path: &Path, source: std::io::Error) -> Self {
        let path = path.to_path_buf();
        if std::fs::symlink_metadata(&path).is_ok_and(|m| m.file_type().is_symlink()) {
            Self::Symlink { path }
        } else {
            Self::Io { path, source }
        }
    }
}

/// One cycle's pose and the counters (as the tracker read them) it belongs to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JournalEntry {
    pub time: Time,
    pub counts: EncoderCounts,
    pub pose: Pose,
}

/// What an earlier run left.
#[derive(Debug, Clone, PartialEq)]
pub enum Previous {
    Nothing,
    /// The run ended cleanly.
    Ended,
    /// The journal is another team's or robot's.
    Foreign(String),
    /// The journal is of another format (its header).
    OtherFormat(String),
    Entry(JournalEntry),
}

/// Where a run starts.
#[derive(Debug, Clone, PartialEq)]
pub enum Start {
    /// From the configured pose; the reason, when a journal was there but not used.
    Configured(Option<String>),
    Resume(JournalEntry),
}

fn header(team: &str, robot: u8) -> String {
    format!("{FORMAT} team={team} robot={robot}")
}

/// `text` as a journal line: followed by its checksum.
fn sealed(text: &str) -> String {
    format!("{text} {:08x}", LINE_CRC.checksum(text.as_bytes()))
}

/// The text of a journal `line`, if its checksum matches.
fn checked(line: &str) -> Result<&str, String> {
    let (text, sum) = line
        .rsplit_once(' ')
        .ok_or_else(|| "no checksum at the line's end".to_string())?;
    let expected = LINE_CRC.checksum(text.as_bytes());
    match u32::from_str_radix(sum, 16) {
        Ok(found) if found == expected && sum.len() == 8 => Ok(text),
        _ => Err(format!(
            "checksum {sum:?} does not match the line's text (its checksum is {expected:08x}): the journal was changed or damaged"
        )),
    }
}

/// The last entry of the journal at `path`, if it is this team's and robot's. A line
/// cut short by a crash (no line end) is ignored. The header and the last line must
/// carry their checksums; the lines between are not used, so not checked.
pub fn read_last(path: &Path, team: &str, robot: u8) -> Result<Previous, JournalError> {
    let io = |source| JournalError::Io {
        path: path.to_path_buf(),
        source,
    };
    let opened = OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOFOLLOW)
        .open(path);
    let file = match opened {
        Ok(file) => file,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Previous::Nothing),
        Err(e) => return Err(JournalError::opening(path, e)),
    };
    let corrupt = |line: usize, reason: String| JournalError::Corrupt {
        path: path.to_path_buf(),
        line,
        reason,
    };
    let mut reader = BufReader::new(file);
    let mut line = String::new();
    let mut last = None;
    let mut number = 0;
    loop {
        line.clear();
        if reader.read_line(&mut line).map_err(io)? == 0 {
            break;
        }
        number += 1;
        let Some(text) = line.strip_suffix('\n') else {
            break;
        };
        if number == 1 {
            // Another format's header says which it is; its lines are not this one's.
            if let Some(rest) = text.strip_prefix(FORMAT_NAME)
                && FORMAT.strip_prefix(FORMAT_NAME) != rest.split(' ').next()
            {
                return Ok(Previous::OtherFormat(text.to_string()));
            }
            let text = checked(text).map_err(|reason| corrupt(1, reason))?;
            if text != header(team, robot) {
                return Ok(Previous::Foreign(text.to_string()));
            }
            continue;
        }
        last = Some((number, text.to_string()));
    }
    let Some((number, line)) = last else {
        return Ok(Previous::Nothing);
    };
    let text = checked(&line).map_err(|reason| corrupt(number, reason))?;
    if text == END {
        return Ok(Previous::Ended);
    }
    parse_entry(text)
        .map(Previous::Entry)
        .map_err(|reason| corrupt(number, reason))
}

fn parse_entry(text: &str) -> Result<JournalEntry, String> {
    let fields: Vec<&str> = text.split_whitespace().collect();
    let [time, left, right, x, y, heading] = fields[..] else {
        return Err(format!("expected 6 fields, found {}", fields.len()));
    };
    let int = |name: &str, v: &str| v.parse::<i64>().map_err(|e| format!("{name} {v:?}: {e}"));
    let count = |name: &str, v: &str| v.parse::<i32>().map_err(|e| format!("{name} {v:?}: {e}"));
    let real = |name: &str, v: &str| {
        v.parse::<f64>()
            .ok()
            .filter(|r| r.is_finite())
            .ok_or_else(|| format!("{name} {v:?} is not a finite number"))
    };
    Ok(JournalEntry {
        time: Time::from_micros(int("time", time)?),
        counts: EncoderCounts {
            left: count("left", left)?,
            right: count("right", right)?,
        },
        pose: Pose::new(real("x", x)?, real("y", y)?, real("heading", heading)?),
    })
}

/// Decides where a run starts, from what the last run left and what the robot says
/// now: `booted` (its banner came while connecting) and its counters.
pub fn decide(
    previous: Previous,
    now: Time,
    booted: bool,
    counts_now: EncoderCounts,
    metres_per_pulse: f64,
) -> Start {
    let entry = match previous {
        Previous::Nothing | Previous::Ended => return Start::Configured(None),
        Previous::Foreign(header) => {
            return Start::Configured(Some(format!(
                "the journal is another team's or robot's ({header})"
            )));
        }
        Previous::OtherFormat(header) => {
            return Start::Configured(Some(format!(
                "the journal is of another format ({header}; this version writes and reads {FORMAT}, with a checksum on every line), so its pose is not trusted"
            )));
        }
        Previous::Entry(entry) => entry,
    };
    // Checked as a configured start is: a pose the loop could not run from (its
    // frames cannot carry it) is refused here rather than failing at the first cycle.
    if let Err(why) = team_file::check_start_pose(&entry.pose) {
        return Start::Configured(Some(format!(
            "the journal's last entry puts the robot {why}, where no start may be"
        )));
    }
    let age = now - entry.time;
    if age > RESUME_WITHIN || age < Span::ZERO {
        return Start::Configured(Some(format!(
            "the journal's last entry is {age} old (resumed only within {RESUME_WITHIN})"
        )));
    }
    if booted {
        return Start::Configured(Some(
            "the robot printed its boot banner: it was reset or switched off, its counters are zero".into(),
        ));
    }
    let pulses = (i64::from(counts_now.left) - i64::from(entry.counts.left))
        .abs()
        .max((i64::from(counts_now.right) - i64::from(entry.counts.right)).abs());
    let moved_m = pulses as f64 * metres_per_pulse;
    if moved_m > RESUME_MAX_MOVE_M {
        return Start::Configured(Some(format!(
            "the counters moved {moved_m:.2} m since the journal's last entry: the robot was reset or carried"
        )));
    }
    Start::Resume(entry)
}

/// The journal being written: a sink that keeps each cycle's pose and counters and
/// appends them when the record is flushed (once a cycle).
pub struct Journal {
    path: PathBuf,
    file: File,
    bytes: u64,
    team: String,
    robot: u8,
    latest: Option<JournalEntry>,
    written: Option<Time>,
}

impl Journal {
    /// A new journal (an earlier one is replaced).
    pub fn create(path: &Path, team: &str, robot: u8) -> Result<Self, JournalError> {
        let mut journal = Self::open(path, team, robot, false)?;
        journal.write_line(&header(team, robot))?;
        Ok(journal)
    }

    /// The journal of a run that resumes: its entries go on after the earlier ones,
    /// on a line of their own after a line a crash cut short.
    pub fn resume(path: &Path, team: &str, robot: u8) -> Result<Self, JournalError> {
        let mut journal = Self::open(path, team, robot, true)?;
        let mut last = [0u8; 1];
        if journal.bytes > 0 {
            journal
                .file
                .read_exact_at(&mut last, journal.bytes - 1)
                .map_err(|e| journal.io(e))?;
            if last[0] != b'\n' {
                journal.write_raw("\n")?;
            }
        }
        Ok(journal)
    }

    fn open(path: &Path, team: &str, robot: u8, append: bool) -> Result<Self, JournalError> {
        let io = |source| JournalError::Io {
            path: path.to_path_buf(),
            source,
        };
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(io)?;
        }
        let file = OpenOptions::new()
            .create(true)
            .read(true)
            .write(true)
            .append(append)
            .truncate(!append)
            .custom_flags(libc::O_NOFOLLOW)
            .open(path)
            .map_err(|e| JournalError::opening(path, e))?;
        let bytes = file.metadata().map_err(io)?.len();
        Ok(Self {
            path: path.to_path_buf(),
            file,
            bytes,
            team: team.to_string(),
            robot,
            latest: None,
            written: None,
        })
    }

    /// Says the run ended cleanly: the next run starts from the configured pose.
    pub fn finish(mut self) -> Result<(), JournalError> {
        self.write_line(END)
    }

    fn io(&self, source: std::io::Error) -> JournalError {
        JournalError::Io {
            path: self.path.clone(),
            source,
        }
    }

    fn write_line(&mut self, line: &str) -> Result<(), JournalError> {
        self.write_raw(&format!("{}\n", sealed(line)))
    }

    fn write_raw(&mut self, text: &str) -> Result<(), JournalError> {
        self.file
            .write_all(text.as_bytes())
            .and_then(|()| self.file.flush())
            .map_err(|e| self.io(e))?;
        self.bytes += text.len() as u64;
        Ok(())
    }

    fn write_entry(&mut self, entry: JournalEntry) -> Result<(), JournalError> {
        let line = entry_line(&entry);
        // The line, its checksum and its line end.
        if self.bytes + sealed(&line).len() as u64 + 1 > ROTATE_AT_BYTES {
            self.rotate(&line)?;
        } else {
            self.write_line(&line)?;
        }
        self.written = Some(entry.time);
        Ok(())
    }

    /// Rewrites the journal as its header and `line`, by a rename, so that a crash
    /// meanwhile leaves one whole journal or the other. The new file is written
    /// without following a link and kept open: the rename replaces the journal's
    /// name (a link put there meanwhile included), never a file a link points at.
    fn rotate(&mut self, line: &str) -> Result<(), JournalError> {
        let fresh = self.path.with_extension("journal.new");
        let text = format!(
            "{}\n{}\n",
            sealed(&header(&self.team, self.robot)),
            sealed(line)
        );
        let mut file = OpenOptions::new()
            .create(true)
            .read(true)
            .write(true)
            .truncate(true)
            .custom_flags(libc::O_NOFOLLOW)
            .open(&fresh)
            .map_err(|e| JournalError::opening(&fresh, e))?;
        file.write_all(text.as_bytes())
            .and_then(|()| file.flush())
            .and_then(|()| std::fs::rename(&fresh, &self.path))
            .map_err(|e| self.io(e))?;
        // Written from the start, so its position is at its end: the next lines
        // append.
        self.file = file;
        self.bytes = text.len() as u64;
        Ok(())
    }
}

fn entry_line(entry: &JournalEntry) -> String {
    format!(
        "{} {} {} {:.6} {:.6} {:.6}",
        entry.time.as_micros(),
        entry.counts.left,
        entry.counts.right,
        entry.pose.x(),
        entry.pose.y(),
        entry.pose.heading
    )
}

impl Sink for Journal {
    fn record(&mut self, entry: &Entry) -> Result<(), RecordError> {
        if let Entry::Cycle(cycle) = entry
            && cycle.robot == self.robot
        {
            let [x, y, heading] = cycle.odometry;
            self.latest = Some(JournalEntry {
                time: cycle.time,
                counts: EncoderCounts {
                    left: cycle.encoders[0],
                    right: cycle.encoders[1],
                },
                pose: Pose::new(x, y, heading),
            });
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), RecordError> {
        match self.latest {
            Some(entry) if self.written != Some(entry.time) => self
                .write_entry(entry)
                .map_err(|e| RecordError::Journal(e.to_string())),
            _ => Ok(()),
        }
    }
}

/// `runs/<team>-robot<id>.journal`: beside the runs, so that a restart's new output
/// directory finds it.
pub fn default_path(team: &str, robot: u8) -> PathBuf {
    Path::new(run_record::dir::RUNS_DIR).join(format!(
        "{}-robot{robot}.journal",
        run_record::dir::safe_name(team)
    ))
}

#[cfg(test)]
#[path = "journal_tests.rs"]
mod tests;
