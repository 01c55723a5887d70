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
