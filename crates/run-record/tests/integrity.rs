//! Every corruption of a record is reported: single-bit flips at many offsets, cuts at
//! entry and block boundaries, a duplicated tail and a record appended to itself. A
//! corrupted record never reads back as a whole one with different entries.

use std::path::Path;

use run_record::file::RunOutcome;
use run_record::{
    Bearing, CameraView, Cycle, Entry, Expectation, FORMAT_VERSION, Header, RecordStatus,
    RecordWriter, Sink, Source, Truth, read_record_checked,
};
use tracker_core::time::{Span, Time};

const ROBOTS: [u8; 2] = [1, 2];
const TICKS: i64 = 60;
/// A block every this many ticks, so the record has many blocks.
const TICKS_PER_BLOCK: i64 = 4;

fn header() -> Header {
    Header {
        format: FORMAT_VERSION,
        scenario: "integrity".into(),
        source: Source::Simulation { seed: 7 },
        robot_ids: ROBOTS.to_vec(),
        control_period: Span::from_millis(50),
        expectation: Expectation::paper_pair(),
        camera: CameraView {
            field_of_view_rad: 0.6,
            max_range_m: 0.25,
            mount_offset_m: 0.0,
        },
    }
}

fn tick(k: i64) -> Vec<Entry> {
    let time = Time::from_millis(50 * k);
    let mut entries = vec![Entry::Truth(Truth {
        time,
        target: [0.001 * k as f64, 0.2],
        robots: vec![[0.0, 0.0, 1.0], [0.09, 0.0, 1.5]],
    })];
    for robot in ROBOTS {
        entries.push(Entry::Cycle(Cycle {
            robot,
            time,
            encoders: [k as i32, -k as i32],
            odometry: [0.0, 0.0, 1.0],
            bearing: Bearing::Seen {
                alpha_rad: 0.01 * k as f64,
                sigma_rad: 0.01,
            },
            estimate: None,
            reference: None,
            wheels: [3, 4],
        }));
    }
    entries
}

/// The entries after the header, as written.
fn written() -> Vec<Entry> {
    (0..TICKS).flat_map(tick).collect()
}

/// Writes the record; returns the byte offsets at which each entry's frame ends
/// (entry boundaries) and at which each block ends (block boundaries).
fn write(path: &Path) -> (Vec<usize>, Vec<usize>) {
    let mut writer = RecordWriter::create(path).expect("create");
    writer.record(&Entry::Header(header())).expect("header");
    writer.flush().expect("flush");
    let mut blocks = vec![len(path)];
    for k in 0..TICKS {
        for entry in tick(k) {
            writer.record(&entry).expect("entry");
        }
        if (k + 1) % TICKS_PER_BLOCK == 0 {
            writer.flush().expect("flush");
            blocks.push(len(path));
        }
    }
    writer.end(RunOutcome::Completed).expect("end");
    blocks.push(len(path));
    drop(writer);
    // Entry boundaries inside blocks: each frame is its 4-byte length, then the rest.
    let bytes = std::fs::read(path).expect("read");
    let mut entries = Vec::new();
    let mut at = 8;
    while at < bytes.len() {
        let length = u32::from_le_bytes(bytes[at..at + 4].try_into().expect("4")) as usize;
        let payload = at + 20;
        let mut frame = payload;
        while frame < payload + length {
            let n = u32::from_le_bytes(bytes[frame..frame + 4].try_into().expect("4")) as usize;
            frame += 4 + n;
            entries.push(frame);
        }
        at = payload + length;
    }
    (entries, blocks)
}

fn len(path: &Path) -> usize {
    std::fs::metadata(path).expect("written").len() as usize
}

/// Reads `bytes` as a record: Err(message) when the reader refuses it, else the
/// entries and the status.
fn read(path: &Path, bytes: &[u8]) -> Result<(Vec<Entry>, RecordStatus), String> {
    std::fs::write(path, bytes).expect("write");
    let mut back = Vec::new();
    read_record_checked(path, &mut back)
        .map(|(_, status)| (back, status))
        .map_err(|e| e.to_string())
}

/// Whether the corrupted record is reported: refused, or read with a status that is
/// not "complete". A corruption that reads as complete must give the written entries
/// (none such is expected; counted apart).
fn reported(outcome: &Result<(Vec<Entry>, RecordStatus), String>) -> bool {
    match outcome {
        Err(_) => true,
        Ok((_, status)) => !status.is_complete(),
    }
}

struct Tally {
    tried: usize,
    reported: usize,
}

#[test]
fn every_corruption_of_a_record_is_reported() {
    let dir = tempfile::tempdir().expect("tempdir");
    let source = dir.path().join("source.bin");
    let path = dir.path().join("record.bin");
    let (entry_ends, block_ends) = write(&source);
    let bytes = std::fs::read(&source).expect("read");
    let whole = read(&path, &bytes).expect("the written record reads");
    assert!(whole.1.is_complete(), "{}", whole.1);
    assert_eq!(whole.1.to_string(), "complete");
    assert_eq!(whole.0, written());
    assert!(block_ends.len() > 10, "many blocks: {}", block_ends.len());

    let mut tallies = Vec::new();
    // Single-bit flips at 600 offsets spread over the file (seeded by a fixed stride).
    let mut flips = Tally {
        tried: 0,
        reported: 0,
    };
    let bits = bytes.len() * 8;
    for n in 0..600 {
        let bit = (n * 7919 + 13) % bits;
        let mut flipped = bytes.clone();
        flipped[bit / 8] ^= 1 << (bit % 8);
        let outcome = read(&path, &flipped);
        flips.tried += 1;
        if reported(&outcome) {
            flips.reported += 1;
        } else {
            panic!(
                "bit {bit} flipped reads as complete: {:?}",
                outcome.map(|o| o.1)
            );
        }
        // A flip skips what it damaged and reads the rest: never a changed entry.
        if let Ok((back, _)) = &outcome {
            let expected = written();
            assert!(
                back.iter().all(|e| expected.contains(e)),
                "bit {bit}: an entry that was never written"
            );
        }
    }
    tallies.push(("bit flips", flips));

    // Cuts at every entry boundary and every block boundary but the last.
    let mut cuts = Tally {
        tried: 0,
        reported: 0,
    };
    let last = *block_ends.last().expect("blocks");
    for &cut in entry_ends.iter().chain(&block_ends).filter(|&&c| c < last) {
        let outcome = read(&path, &bytes[..cut]);
        cuts.tried += 1;
        match &outcome {
            Ok((_, status)) if status.cut_short() => {
                assert!(
                    status.to_string().contains("ended without its trailer at"),
                    "{status}"
                );
                cuts.reported += 1;
            }
            Err(_) => cuts.reported += 1,
            Ok((_, status)) => panic!("cut at {cut} reads as {status}"),
        }
    }
    tallies.push(("cuts at entry and block boundaries", cuts));

    // A duplicated tail: the file's last N bytes written again after it.
    let mut tails = Tally {
        tried: 0,
        reported: 0,
    };
    for n in [1, 7, 20, 100, 500, 2000, bytes.len() - 8] {
        let mut twice = bytes.clone();
        twice.extend_from_slice(&bytes[bytes.len() - n..]);
        let outcome = read(&path, &twice);
        tails.tried += 1;
        if reported(&outcome) {
            tails.reported += 1;
        } else {
            panic!("a duplicated tail of {n} bytes reads as complete");
        }
    }
    // The same on a record cut short (no end to follow): the tail's blocks are copies.
    let cut = block_ends[block_ends.len() / 2];
    for n in [24, cut - block_ends[2], cut - 8] {
        let mut twice = bytes[..cut].to_vec();
        twice.extend_from_slice(&bytes[cut - n..cut]);
        let outcome = read(&path, &twice);
        tails.tried += 1;
        let Ok((back, status)) = &outcome else {
            tails.reported += 1;
            continue;
        };
        assert!(!status.is_complete());
        let text = status.to_string();
        assert!(
            text.contains("ended without its trailer")
                && (text.contains("copies of blocks")
                    || text.contains("copy of a block")
                    || text.contains("corrupt")),
            "a duplicated tail of {n} bytes on a cut record: {text}"
        );
        // No entry is read twice.
        let expected = written();
        let read_whole: Vec<&Entry> = back.iter().collect();
        assert!(
            read_whole.len() <= expected.len(),
            "{n}: entries read twice"
        );
        tails.reported += 1;
    }
    tallies.push(("duplicated tails", tails));

    // A record appended to itself, whole (magic and all), ended and cut short.
    let mut appended = Tally {
        tried: 0,
        reported: 0,
    };
    for prefix in [&bytes[..], &bytes[..cut]] {
        let mut twice = prefix.to_vec();
        twice.extend_from_slice(prefix);
        let outcome = read(&path, &twice);
        appended.tried += 1;
        let Ok((back, status)) = outcome else {
            appended.reported += 1;
            continue;
        };
        assert!(!status.is_complete(), "{status}");
        assert!(
            back.len() <= written().len(),
            "entries read twice: {status}"
        );
        appended.reported += 1;
    }
    tallies.push(("a record appended to itself", appended));

    for (what, tally) in &tallies {
        eprintln!("{what}: {} of {} reported", tally.reported, tally.tried);
        assert_eq!(tally.reported, tally.tried, "{what}");
    }
}

#[test]
fn entries_out_of_time_order_are_skipped_and_reported() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("record.bin");
    // A writer that was handed its own entries again (a record appended to itself at
    // the entry level): every block is good, the times go back.
    let mut writer = RecordWriter::create(&path).expect("create");
    writer.record(&Entry::Header(header())).expect("header");
    for _ in 0..2 {
        for entry in written() {
            writer.record(&entry).expect("entry");
        }
    }
    writer.end(RunOutcome::Completed).expect("end");
    drop(writer);
    let mut back = Vec::new();
    let (_, status) = read_record_checked(&path, &mut back).expect("read");
    assert_eq!(back, written(), "the copy is skipped");
    assert!(!status.is_complete());
    let text = status.to_string();
    assert!(text.contains("out of time order"), "{text}");
    assert!(
        text.starts_with(&format!("{} entries", TICKS * 3)),
        "{text}"
    );
}

#[test]
fn a_record_killed_between_blocks_says_when_it_ended() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("record.bin");
    let mut writer = RecordWriter::create(&path).expect("create");
    writer.record(&Entry::Header(header())).expect("header");
    for k in 0..41 {
        for entry in tick(k) {
            writer.record(&entry).expect("entry");
        }
    }
    writer.flush().expect("flush");
    // Killed here: no end.
    drop(writer);
    let (_, status) = read_record_checked(&path, &mut Vec::new()).expect("read");
    assert_eq!(
        status.to_string(),
        "ended without its trailer at 2.00 s (the process was killed or the disk filled)"
    );
}
