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
mod tests {
    use super::*;

    const MPP: f64 = 0.08e-3;

    fn entry(time_ms: i64, left: i32, right: i32) -> JournalEntry {
        JournalEntry {
            time: Time::from_millis(time_ms),
            counts: EncoderCounts { left, right },
            pose: Pose::new(0.405, 0.117, 1.2),
        }
    }

    fn counts(left: i32, right: i32) -> EncoderCounts {
        EncoderCounts { left, right }
    }

    #[test]
    fn a_journal_is_read_back_at_its_last_whole_entry() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("r2.journal");
        let mut journal = Journal::create(&path, "pair", 2).expect("created");
        for (k, e) in [entry(100, 10, 12), entry(200, 20, 25)]
            .into_iter()
            .enumerate()
        {
            journal.write_entry(e).expect("written");
            assert_eq!(
                journal.written,
                Some(Time::from_millis(100 * (k as i64 + 1)))
            );
        }
        // A crash half-way through the next line.
        std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .and_then(|mut f| f.write_all(b"300000 30 3"))
            .expect("append");
        assert_eq!(
            read_last(&path, "pair", 2).expect("reads"),
            Previous::Entry(entry(200, 20, 25))
        );
        assert!(matches!(
            read_last(&path, "pair", 1).expect("reads"),
            Previous::Foreign(_)
        ));
        assert_eq!(
            read_last(&dir.path().join("none"), "pair", 2).expect("reads"),
            Previous::Nothing
        );
        let mut journal = Journal::resume(&path, "pair", 2).expect("resumed");
        // The torn line stays a line of its own, not the start of the next entry's.
        journal.write_entry(entry(400, 40, 45)).expect("written");
        assert_eq!(
            read_last(&path, "pair", 2).expect("reads"),
            Previous::Entry(entry(400, 40, 45))
        );
        assert_eq!(lines(&path)[3], "300000 30 3");
        journal.finish().expect("finished");
        assert_eq!(read_last(&path, "pair", 2).expect("reads"), Previous::Ended);
    }

    #[test]
    fn a_damaged_entry_is_an_error_naming_its_line() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("r1.journal");
        std::fs::write(
            &path,
            format!(
                "{}\n{}\n",
                sealed(&header("pair", 1)),
                sealed("100000 1 2 0.1 nan 0.0")
            ),
        )
        .expect("written");
        let error = read_last(&path, "pair", 1).expect_err("nan");
        assert!(
            error.to_string().contains("line 2") && error.to_string().contains("y"),
            "{error}"
        );
    }

    #[test]
    fn a_long_journal_is_rewritten_with_its_last_entry() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("r1.journal");
        let mut journal = Journal::create(&path, "pair", 1).expect("created");
        for k in 0..3000 {
            journal
                .write_entry(entry(k, k as i32, k as i32))
                .expect("written");
        }
        let size = std::fs::metadata(&path).expect("exists").len();
        assert!(size <= ROTATE_AT_BYTES, "{size} bytes");
        assert_eq!(
            read_last(&path, "pair", 1).expect("reads"),
            Previous::Entry(entry(2999, 2999, 2999))
        );
    }

    #[test]
    fn a_run_resumes_only_from_a_recent_journal_of_a_robot_that_did_not_reset() {
        let last = entry(10_000, 50_000, 52_000);
        let now = Time::from_millis(14_000);
        // Its counters moved a little (the wheels were stopping): resume.
        assert_eq!(
            decide(
                Previous::Entry(last),
                now,
                false,
                counts(50_300, 52_100),
                MPP
            ),
            Start::Resume(last)
        );
        let reason = |start: Start| match start {
            Start::Configured(Some(reason)) => reason,
            other => panic!("{other:?}"),
        };
        // Counters back near zero: reset (its banner lost while no one listened).
        assert!(
            reason(decide(Previous::Entry(last), now, false, counts(3, 0), MPP))
                .contains("moved 4.16 m")
        );
        // The banner while connecting.
        assert!(
            reason(decide(
                Previous::Entry(last),
                now,
                true,
                counts(50_000, 52_000),
                MPP
            ))
            .contains("boot banner")
        );
        // An old journal.
        let later = Time::from_millis(10_000 + 61_000);
        assert!(
            reason(decide(
                Previous::Entry(last),
                later,
                false,
                counts(50_000, 52_000),
                MPP
            ))
            .contains("old")
        );
        assert_eq!(
            decide(Previous::Ended, now, false, counts(0, 0), MPP),
            Start::Configured(None)
        );
    }

    fn lines(path: &Path) -> Vec<String> {
        std::fs::read_to_string(path)
            .expect("reads")
            .lines()
            .map(str::to_string)
            .collect()
    }

    #[test]
    fn the_file_format_is_the_documented_one() {
        // The header and the entry line are pinned, not only read back by this code:
        // a change to them must come with a new format number. The checksum is the
        // CRC-32C of the text before it (pinned by the line's own known value).
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("r2.journal");
        let mut journal = Journal::create(&path, "pair", 2).expect("created");
        assert_eq!(journal.path, path);
        journal.write_entry(entry(200, 20, -25)).expect("written");
        let header = "khepera-tracker journal 2 team=pair robot=2";
        let line = "200000 20 -25 0.405000 0.117000 1.200000";
        assert_eq!(
            lines(&path),
            [
                format!("{header} {:08x}", crc32c(header)),
                format!("{line} {:08x}", crc32c(line)),
            ]
        );
        assert_eq!(crc32c("123456789"), 0xe306_9283, "the CRC-32C check value");
    }

    /// CRC-32C bit by bit (Castagnoli, reflected 0x82F63B78), to pin the crate's.
    fn crc32c(text: &str) -> u32 {
        let mut crc = !0u32;
        for &byte in text.as_bytes() {
            crc ^= u32::from(byte);
            for _ in 0..8 {
                crc = if crc & 1 == 1 {
                    (crc >> 1) ^ 0x82f6_3b78
                } else {
                    crc >> 1
                };
            }
        }
        !crc
    }

    /// A journal of `pair` robot 1 whose last line is `line` as given.
    fn journal_ending(dir: &Path, line: &str) -> PathBuf {
        let path = dir.join("r1.journal");
        std::fs::write(
            &path,
            format!(
                "{}\n{}\n{}\n",
                sealed(&header("pair", 1)),
                sealed("100000 50000 52000 0.300000 0.100000 0.500000"),
                line
            ),
        )
        .expect("written");
        path
    }

    #[test]
    fn a_journal_with_one_digit_changed_is_refused_by_its_checksum() {
        let dir = tempfile::tempdir().expect("temp dir");
        let genuine = sealed("200000 50010 52010 0.368000 0.117000 1.200000");
        let path = journal_ending(dir.path(), &genuine);
        assert!(matches!(
            read_last(&path, "pair", 1).expect("reads"),
            Previous::Entry(_)
        ));
        // x 0.368 -> 0.868: the pose half a metre off, the checksum unchanged.
        let changed = genuine.replacen("0.368", "0.868", 1);
        let path = journal_ending(dir.path(), &changed);
        let error = read_last(&path, "pair", 1).expect_err("refused");
        assert!(
            matches!(error, JournalError::Corrupt { line: 3, .. })
                && error.to_string().contains("checksum"),
            "{error}"
        );
        // A line with no checksum at all (as format 1 wrote them).
        let path = journal_ending(dir.path(), "200000 50010 52010 0.368000 0.117000 1.200000");
        assert!(read_last(&path, "pair", 1).is_err());
        // Nor is a changed header trusted.
        std::fs::write(
            &path,
            format!(
                "{}\n",
                sealed(&header("pair", 1)).replace("robot=1", "robot=2")
            ),
        )
        .expect("written");
        let error = read_last(&path, "pair", 1).expect_err("refused");
        assert!(
            matches!(error, JournalError::Corrupt { line: 1, .. }),
            "{error}"
        );
    }

    #[test]
    fn a_journal_pose_outside_where_a_robot_may_start_is_not_resumed() {
        // A valid checksum and finite numbers, but x = 1e9 m: the start pose check of
        // the team file refuses it, as it would refuse it configured.
        let dir = tempfile::tempdir().expect("temp dir");
        let far = sealed("200000 50000 52000 1000000000.000000 0.117000 1.200000");
        let path = journal_ending(dir.path(), &far);
        let previous = read_last(&path, "pair", 1).expect("reads");
        assert!(matches!(previous, Previous::Entry(_)), "{previous:?}");
        // Recent, the counters where they were: only the pose is wrong.
        let start = decide(
            previous,
            Time::from_millis(201),
            false,
            counts(50_000, 52_000),
            MPP,
        );
        let Start::Configured(Some(reason)) = start else {
            panic!("resumed from {start:?}");
        };
        assert!(reason.contains("radio frame"), "{reason}");
        // The edge of the radio frame still resumes; just past it does not.
        let at = |x: f64| {
            decide(
                Previous::Entry(JournalEntry {
                    pose: Pose::new(0.0, x, 0.0),
                    ..entry(200, 50_000, 52_000)
                }),
                Time::from_millis(201),
                false,
                counts(50_000, 52_000),
                MPP,
            )
        };
        let limit = team_file::RADIO_POSITION_LIMIT_M;
        assert!(matches!(at(-limit), Start::Resume(_)));
        assert!(matches!(at(-limit - 1e-3), Start::Configured(Some(_))));
    }

    #[test]
    fn a_journal_of_the_format_before_the_checksums_is_refused_with_its_reason() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("r2.journal");
        std::fs::write(
            &path,
            "khepera-tracker journal 1 team=pair robot=2\n200000 20 -25 0.405000 0.117000 1.200000\n",
        )
        .expect("written");
        let previous = read_last(&path, "pair", 2).expect("reads");
        assert_eq!(
            previous,
            Previous::OtherFormat("khepera-tracker journal 1 team=pair robot=2".into())
        );
        let Start::Configured(Some(reason)) = decide(
            previous,
            Time::from_millis(201),
            false,
            counts(20, -25),
            MPP,
        ) else {
            panic!("format 1 resumed");
        };
        assert!(
            reason.contains("another format") && reason.contains("journal 2"),
            "{reason}"
        );
    }

    #[test]
    fn a_journal_on_a_symbolic_link_is_refused_and_the_links_target_kept() {
        let dir = tempfile::tempdir().expect("temp dir");
        let target = dir.path().join("precious.txt");
        std::fs::write(&target, "keep me\n").expect("written");
        let link = dir.path().join("r1.journal");
        std::os::unix::fs::symlink(&target, &link).expect("linked");
        let refused = |error: JournalError| {
            assert!(matches!(error, JournalError::Symlink { .. }), "{error}");
            assert!(error.to_string().contains("symbolic link"), "{error}");
        };
        refused(read_last(&link, "pair", 1).expect_err("not read through"));
        refused(
            Journal::create(&link, "pair", 1)
                .err()
                .expect("not created"),
        );
        refused(
            Journal::resume(&link, "pair", 1)
                .err()
                .expect("not resumed"),
        );
        assert_eq!(
            std::fs::read_to_string(&target).expect("reads"),
            "keep me\n"
        );
        // The rotation's temporary file is not written through a link either.
        let path = dir.path().join("r2.journal");
        let mut journal = Journal::create(&path, "pair", 2).expect("created");
        std::os::unix::fs::symlink(&target, path.with_extension("journal.new")).expect("linked");
        journal.bytes = ROTATE_AT_BYTES;
        refused(journal.write_entry(entry(100, 1, 1)).expect_err("refused"));
        assert_eq!(
            std::fs::read_to_string(&target).expect("reads"),
            "keep me\n"
        );
    }

    #[test]
    fn a_journal_that_cannot_be_opened_is_an_error_not_a_fresh_start() {
        // Only a missing journal means there was no earlier run; any other failure
        // must not silently start from the configured pose.
        let dir = tempfile::tempdir().expect("temp dir");
        let file = dir.path().join("a-file");
        std::fs::write(&file, "").expect("written");
        let error = read_last(&file.join("r1.journal"), "pair", 1).expect_err("not a dir");
        assert!(matches!(error, JournalError::Io { .. }), "{error}");
    }

    #[test]
    fn a_new_journal_replaces_the_old_one_and_creates_its_directory() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("runs").join("deeper").join("r1.journal");
        let mut journal = Journal::create(&path, "pair", 1).expect("directories made");
        for k in 0..3 {
            journal.write_entry(entry(k, 1, 1)).expect("written");
        }
        drop(journal);
        Journal::create(&path, "pair", 1).expect("created again");
        // Nothing of the earlier run is left behind the new header.
        assert_eq!(
            read_last(&path, "pair", 1).expect("reads"),
            Previous::Nothing
        );
        assert_eq!(lines(&path).len(), 1);
    }

    #[test]
    fn a_journal_rotates_only_once_it_would_pass_the_limit() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("r1.journal");
        let mut journal = Journal::create(&path, "pair", 1).expect("created");
        // A hundred entries (about 4 KB) stay whole, far below the limit.
        for k in 0..100 {
            journal.write_entry(entry(k, 1, 1)).expect("written");
        }
        assert_eq!(lines(&path).len(), 101);
        // An entry that ends exactly at the limit is appended...
        let at_limit = entry(100, 1, 1);
        journal.bytes = ROTATE_AT_BYTES - sealed(&entry_line(&at_limit)).len() as u64 - 1;
        journal.write_entry(at_limit).expect("written");
        assert_eq!(lines(&path).len(), 102);
        // ...and the next one, past it, rewrites the journal as the header and itself.
        journal.write_entry(entry(101, 1, 1)).expect("written");
        assert_eq!(lines(&path).len(), 2);
        assert_eq!(
            read_last(&path, "pair", 1).expect("reads"),
            Previous::Entry(entry(101, 1, 1))
        );
    }

    fn cycle(robot: u8, time_ms: i64, encoders: [i32; 2]) -> Entry {
        Entry::Cycle(run_record::Cycle {
            robot,
            time: Time::from_millis(time_ms),
            encoders,
            odometry: [0.405, 0.117, 1.2],
            bearing: run_record::Bearing::NotSeen { reason: None },
            estimate: None,
            reference: None,
            wheels: [0, 0],
        })
    }

    #[test]
    fn as_a_sink_the_journal_keeps_its_own_robots_newest_cycle_once_per_flush() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("r1.journal");
        let mut journal = Journal::create(&path, "pair", 1).expect("created");
        journal.record(&cycle(1, 100, [10, 12])).expect("recorded");
        // A teammate's cycle in the same record is not this robot's pose.
        journal.record(&cycle(2, 100, [70, 80])).expect("recorded");
        journal.flush().expect("flushed");
        assert_eq!(
            read_last(&path, "pair", 1).expect("reads"),
            Previous::Entry(entry(100, 10, 12))
        );
        // A flush with no new cycle writes nothing again.
        journal.flush().expect("flushed");
        assert_eq!(lines(&path).len(), 2);
        journal.record(&cycle(1, 200, [20, 25])).expect("recorded");
        journal.flush().expect("flushed");
        assert_eq!(lines(&path).len(), 3);
    }

    #[test]
    fn a_resume_needs_a_journal_no_older_than_a_minute_and_not_from_the_future() {
        let last = entry(10_000, 50_000, 52_000);
        let here = counts(50_000, 52_000);
        let at = |ms: i64| {
            decide(
                Previous::Entry(last),
                Time::from_millis(ms),
                false,
                here,
                MPP,
            )
        };
        assert_eq!(at(10_000), Start::Resume(last), "just written");
        assert_eq!(at(70_000), Start::Resume(last), "exactly a minute old");
        assert!(matches!(at(70_001), Start::Configured(Some(_))));
        // A clock that went back (the machine restarted): the age is unknown.
        assert!(matches!(at(9_999), Start::Configured(Some(_))));
        assert!(matches!(at(5_000), Start::Configured(Some(_))));
    }

    #[test]
    fn either_wheels_counter_moving_too_far_stops_a_resume() {
        let last = entry(10_000, 50_000, 52_000);
        let now = Time::from_millis(11_000);
        let start =
            |left, right, mpp| decide(Previous::Entry(last), now, false, counts(left, right), mpp);
        // 2000 pulses are 0.16 m: one wheel alone is enough, forwards or back.
        for (left, right) in [(52_000, 52_000), (50_000, 54_000), (48_000, 52_000)] {
            assert!(
                matches!(start(left, right, MPP), Start::Configured(Some(_))),
                "{left} {right}"
            );
        }
        // Exactly the limit (one pulse of 0.10 m) still resumes; two do not.
        assert_eq!(
            start(50_001, 52_000, RESUME_MAX_MOVE_M),
            Start::Resume(last)
        );
        assert!(matches!(
            start(50_002, 52_000, RESUME_MAX_MOVE_M),
            Start::Configured(Some(_))
        ));
    }

    #[test]
    fn the_default_journal_is_beside_the_runs() {
        assert_eq!(
            default_path("pair", 2),
            Path::new(run_record::dir::RUNS_DIR).join("pair-robot2.journal")
        );
    }
}
