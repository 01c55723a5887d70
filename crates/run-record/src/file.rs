//! `record.bin`: the record as a file, written as the run goes.
//!
//! Formats 5 and 6 (6 written now): the 8 bytes `KTREC\0\0` and the format's
//! number, then blocks. A block is a
//! 20-byte head (the payload's length, the block's index from 0, the record's id, and
//! a CRC-32C of the index, the id and the payload, each little-endian) and its
//! payload: frames, each the frame's length (4 bytes), its kind (1 byte: 0 an entry,
//! 1 the record's end) and the entry or the end in postcard (serde's compact binary
//! format). The writer makes one block of whatever it holds when its buffer fills or
//! is flushed (every cycle on hardware), so memory stays bounded however long the run.
//! The record's id is a CRC-64 of its header's frame. A run that ends in a way the
//! program handles (completed, stopped, failed) closes the record with an end frame
//! ([`End`]); a record without one was cut short (killed, crashed, a full disk).
//!
//! So the reader ([`read`]) tells apart a record that is whole, one cut short (it reads
//! up to the last whole block and says when it ended), one that was changed (a block
//! fails its checksum: it is skipped to the next good block of the record), one with
//! blocks missing, repeated or spliced from another record, bytes after the end, and
//! entries out of time order; it reads what is good and says the rest in its
//! [`RecordStatus`](crate::RecordStatus).
//!
//! Formats 1 to 4 (read still): `KTREC\0\0\x01`, then one frame per entry, the
//! entry's length (4 bytes) then the entry, with no checksum and no end.
//!
//! Formats 1 to 5 hold the entries of [`legacy`] (events with their reasons as text);
//! format 6 holds today's, with the tracker's events as it typed them.

mod read;

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use crc::{CRC_32_ISCSI, CRC_64_ECMA_182, Crc};
use serde::{Deserialize, Serialize};

use crate::{Entry, FORMAT_VERSION, Sink};
pub use read::{RecordReader, read_record, read_record_checked};

/// The oldest record format this program still reads.
const OLDEST_READABLE_FORMAT: u32 = 1;

/// The file's first bytes: a name and the format's number.
const MAGIC: [u8; 8] = *b"KTREC\0\0\x06";
/// The first format of blocks, whose entries were still those of [`legacy`].
const FIRST_BLOCK_FORMAT: u32 = 5;
/// The framing's version byte of formats 1 to 4: one frame per entry, no blocks.
const LEGACY_FRAMING: u8 = 1;
/// Largest entry accepted on reading: far above any real one, so a corrupt length
/// cannot make the reader allocate gigabytes.
const MAX_ENTRY_BYTES: u32 = 1 << 20;
/// Largest block accepted on reading: the writer's buffer and one entry over it.
const MAX_BLOCK_BYTES: u32 = BUFFER_BYTES as u32 + MAX_ENTRY_BYTES;
/// The writer's buffer: a run loses at most this much when it is killed.
const BUFFER_BYTES: usize = 64 * 1024;
/// A block's head: length, index, record id, checksum.
const BLOCK_HEAD_BYTES: usize = 4 + 4 + 8 + 4;
/// A frame's kinds.
const ENTRY_FRAME: u8 = 0;
const END_FRAME: u8 = 1;

const CRC32C: Crc<u32> = Crc::<u32>::new(&CRC_32_ISCSI);
const CRC64: Crc<u64> = Crc::<u64>::new(&CRC_64_ECMA_182);

pub const RECORD_FILE: &str = "record.bin";

/// How a run ended, as its record's last frame says.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum RunOutcome {
    /// It ran its whole duration.
    Completed,
    /// It was stopped before its end (Ctrl-C, a signal), and ended its record.
    Stopped,
    /// It failed, and said why.
    Failed { error: String },
}

/// The end of a record, written when its run ends in a way the program handles.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct End {
    /// Entries before the end, the header included.
    pub entries: u64,
    pub outcome: RunOutcome,
}

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot encode a record entry: {0}")]
    Encode(postcard::Error),
    #[error(
        "{path}: not a khepera-tracker record (it does not start with the record's magic bytes)"
    )]
    NotARecord { path: PathBuf },
    #[error("{path}: entry {index} at byte {offset} is corrupt: {reason}")]
    Corrupt {
        path: PathBuf,
        index: u64,
        offset: u64,
        reason: String,
    },
    #[error(
        "{path}: record format {found}, this program reads formats {OLDEST_READABLE_FORMAT} to {FORMAT_VERSION}; re-run to record again"
    )]
    Version { path: PathBuf, found: u32 },
    #[error("{path}: the record has no header entry")]
    NoHeader { path: PathBuf },
    #[error(
        "{path}: entries follow the record's end at byte {offset}: another record's entries were appended"
    )]
    AfterEnd { path: PathBuf, offset: u64 },
    /// The robot's journal, written with the record, failed.
    #[error("{0}")]
    Journal(String),
}

/// Streams entries to a file. Entries are encoded straight into the current block's
/// payload, which is written out when it fills and on every flush.
pub struct RecordWriter {
    path: PathBuf,
    file: File,
    payload: Vec<u8>,
    /// The next block's index.
    block: u32,
    /// The record's id: a CRC-64 of the header's frame (0 until the header).
    id: u64,
    entries: u64,
    ended: bool,
}

impl RecordWriter {
    /// Creates (truncating) the file; the magic bytes go out with the first block, so
    /// that a file that cannot be written (a full disk) fails the run as any later
    /// write does, at a tick, with the run's summary saying so.
    pub fn create(path: &Path) -> Result<Self, RecordError> {
        let file = File::create(path).map_err(|source| RecordError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
            payload: Vec::with_capacity(BUFFER_BYTES + 4096),
            block: 0,
            id: 0,
            entries: 0,
            ended: false,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn entries(&self) -> u64 {
        self.entries
    }

    fn io(&self, source: std::io::Error) -> RecordError {
        RecordError::Io {
            path: self.path.clone(),
            source,
        }
    }

    /// Writes out the current block. On a failure the block is dropped too: part of
    /// it may have reached the file, and writing it again would corrupt the blocks
    /// after it; the file then ends in a cut block, which the reader reports.
    fn write_block(&mut self) -> Result<(), RecordError> {
        if self.payload.is_empty() {
            return Ok(());
        }
        let head = block_head(&self.payload, self.block, self.id);
        let first = self.block == 0;
        self.block = self.block.wrapping_add(1);
        let written = (if first {
            self.file.write_all(&MAGIC)
        } else {
            Ok(())
        })
        .and_then(|()| self.file.write_all(&head))
        .and_then(|()| self.file.write_all(&self.payload));
        self.payload.clear();
        written.map_err(|e| self.io(e))
    }

    /// Ends the record with `outcome` and writes out what it holds.
    pub fn end(&mut self, outcome: RunOutcome) -> Result<(), RecordError> {
        if self.ended {
            return Ok(());
        }
        let end = End {
            entries: self.entries,
            outcome,
        };
        encode_frame(END_FRAME, &end, &mut self.payload)?;
        self.ended = true;
        self.write_block()
    }
}

/// A block's head for `payload`: its length, index, the record's id and the checksum.
fn block_head(payload: &[u8], index: u32, id: u64) -> [u8; BLOCK_HEAD_BYTES] {
    let mut head = [0u8; BLOCK_HEAD_BYTES];
    head[0..4].copy_from_slice(&(payload.len() as u32).to_le_bytes());
    head[4..8].copy_from_slice(&index.to_le_bytes());
    head[8..16].copy_from_slice(&id.to_le_bytes());
    let crc = block_checksum(&head[4..16], payload);
    head[16..20].copy_from_slice(&crc.to_le_bytes());
    head
}

fn block_checksum(index_and_id: &[u8], payload: &[u8]) -> u32 {
    let mut digest = CRC32C.digest();
    digest.update(index_and_id);
    digest.update(payload);
    digest.finalize()
}

/// Appends one frame (length, kind, then the value) to `out`; on an error nothing.
fn encode_frame(kind: u8, value: &impl Serialize, out: &mut Vec<u8>) -> Result<(), RecordError> {
    let start = out.len();
    // Room for the length, filled in once the value's size is known.
    out.extend_from_slice(&[0; 4]);
    out.push(kind);
    if let Err(error) = postcard::serialize_with_flavor(value, Append(out)) {
        out.truncate(start);
        return Err(RecordError::Encode(error));
    }
    let length = (out.len() - start - 4) as u32;
    out[start..start + 4].copy_from_slice(&length.to_le_bytes());
    Ok(())
}

/// Appends one entry's frame to `out`.
pub fn encode_entry(entry: &Entry, out: &mut Vec<u8>) -> Result<(), RecordError> {
    encode_frame(ENTRY_FRAME, entry, out)
}

/// A postcard output that appends to a borrowed vector, so the caller keeps it on an
/// error.
struct Append<'a>(&'a mut Vec<u8>);

impl postcard::ser_flavors::Flavor for Append<'_> {
    type Output = ();

    fn try_push(&mut self, byte: u8) -> postcard::Result<()> {
        self.0.push(byte);
        Ok(())
    }

    fn try_extend(&mut self, bytes: &[u8]) -> postcard::Result<()> {
        self.0.extend_from_slice(bytes);
        Ok(())
    }

    fn finalize(self) -> postcard::Result<()> {
        Ok(())
    }
}

/// A whole record as the file holds it: magic bytes, then the entries in one block,
/// ended as completed.
pub fn encode_record(entries: &[Entry]) -> Result<Vec<u8>, RecordError> {
    let header_first = matches!(entries.first(), Some(Entry::Header(_)));
    encode_blocks(MAGIC[7], entries, header_first)
}

/// Magic bytes of `format`, then `entries` (`header_first`: the first is the header,
/// which gives the record its id) in one block, ended as completed.
fn encode_blocks(
    format: u8,
    entries: &[impl Serialize],
    header_first: bool,
) -> Result<Vec<u8>, RecordError> {
    let mut payload = Vec::new();
    let mut id = 0;
    for (index, entry) in entries.iter().enumerate() {
        encode_frame(ENTRY_FRAME, entry, &mut payload)?;
        if index == 0 && header_first {
            id = CRC64.checksum(&payload);
        }
    }
    let end = End {
        entries: entries.len() as u64,
        outcome: RunOutcome::Completed,
    };
    encode_frame(END_FRAME, &end, &mut payload)?;
    let mut bytes = MAGIC.to_vec();
    bytes[7] = format;
    bytes.extend_from_slice(&block_head(&payload, 0, id));
    bytes.extend_from_slice(&payload);
    Ok(bytes)
}

impl Sink for RecordWriter {
    fn record(&mut self, entry: &Entry) -> Result<(), RecordError> {
        if self.ended {
            return Err(RecordError::AfterEnd {
                path: self.path.clone(),
                offset: 0,
            });
        }
        let start = self.payload.len();
        // On an error no part of the entry stays in the buffer.
        encode_entry(entry, &mut self.payload)?;
        // The record's id is its header's frame's checksum.
        if let (0, 0, 0, Entry::Header(_)) = (self.entries, self.block, start, entry) {
            self.id = CRC64.checksum(&self.payload);
        }
        self.entries += 1;
        if self.payload.len() >= BUFFER_BYTES {
            self.write_block()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), RecordError> {
        self.write_block()
    }

    fn close(&mut self, outcome: &RunOutcome) -> Result<(), RecordError> {
        self.end(outcome.clone())
    }
}

impl Drop for RecordWriter {
    fn drop(&mut self) {
        // Whatever the run recorded reaches the file on every way out; without an end
        // it reads as cut short, which it was.
        let _ = self.write_block();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Event, Happening, Header, Truth, legacy};
    use tracker_core::time::{Span, Time};
    use tracker_core::tracker::TrackerEvent;

    fn entries() -> Vec<Entry> {
        vec![
            Entry::Truth(Truth {
                time: Time::from_millis(50),
                target: [0.1, 0.2],
                robots: vec![[0.0, 0.0, 1.0], [0.09, 0.0, 1.5]],
            }),
            Entry::Event(Event {
                robot: 2,
                time: Time::from_millis(50),
                what: Happening::Tracker(TrackerEvent::TargetReacquired {
                    after: Span::from_millis(300),
                }),
            }),
        ]
    }

    fn header() -> Header {
        Header {
            format: FORMAT_VERSION,
            scenario: "test".into(),
            source: crate::Source::Simulation { seed: 3 },
            robot_ids: vec![1, 2],
            control_period: Span::from_millis(50),
            expectation: crate::Expectation::paper_pair(),
            camera: crate::CameraView {
                field_of_view_rad: 0.6,
                max_range_m: 0.25,
                mount_offset_m: 0.0,
            },
        }
    }

    /// Writes the header and the entries, one block for the header and one for the
    /// rest, and ends the record as completed; returns the file's length.
    fn write(path: &Path) -> u64 {
        let mut writer = RecordWriter::create(path).expect("create");
        writer.record(&Entry::Header(header())).expect("header");
        writer.flush().expect("the first block");
        for entry in entries() {
            writer.record(&entry).expect("entry");
        }
        writer.end(RunOutcome::Completed).expect("ended");
        std::fs::metadata(path).expect("written").len()
    }

    fn read(path: &Path) -> Result<(Header, Vec<Entry>, bool), RecordError> {
        let mut back = Vec::new();
        let (header, cut_short) = read_record(path, &mut back)?;
        Ok((header, back, cut_short))
    }

    #[test]
    fn entries_read_back_as_written_with_their_end() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join(RECORD_FILE);
        write(&path);
        let (read_header, back, cut_short) = read(&path).expect("read");
        assert_eq!(read_header, header());
        assert_eq!(back, entries());
        assert!(!cut_short);
        let mut reader = RecordReader::open(&path).expect("open");
        while reader.next_entry().expect("entry").is_some() {}
        assert_eq!(
            reader.end(),
            Some(&End {
                entries: 3,
                outcome: RunOutcome::Completed
            })
        );
    }

    #[test]
    fn a_file_cut_anywhere_reads_its_whole_blocks_and_says_so() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join(RECORD_FILE);
        let full = write(&path);
        let bytes = std::fs::read(&path).expect("read");
        let first_block = MAGIC.len()
            + BLOCK_HEAD_BYTES
            + u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize;
        for cut in (first_block as u64..full).chain([full - 1]) {
            std::fs::write(&path, &bytes[..cut as usize]).expect("cut");
            let (_, back, cut_short) = read(&path).expect("read");
            assert!(cut_short, "cut at {cut} of {full}");
            assert!(
                back.is_empty(),
                "cut at {cut}: the second block is lost whole"
            );
        }
    }

    #[test]
    fn a_record_without_its_end_is_cut_short_even_at_a_block_boundary() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join(RECORD_FILE);
        let mut writer = RecordWriter::create(&path).expect("create");
        writer.record(&Entry::Header(header())).expect("header");
        for entry in entries() {
            writer.record(&entry).expect("entry");
        }
        // Killed here: the block reached the file, the end never did.
        drop(writer);
        let (_, back, cut_short) = read(&path).expect("read");
        assert_eq!(back, entries());
        assert!(cut_short);
    }

    #[test]
    fn no_flipped_bit_reads_as_a_whole_record() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join(RECORD_FILE);
        write(&path);
        let bytes = std::fs::read(&path).expect("read");
        for bit in 0..bytes.len() * 8 {
            let mut flipped = bytes.clone();
            flipped[bit / 8] ^= 1 << (bit % 8);
            std::fs::write(&path, &flipped).expect("write");
            // An error, or a record that says what is wrong with it: never a whole one.
            if let Ok((_, status)) = read_record_checked(&path, &mut Vec::new()) {
                assert!(!status.is_complete(), "bit {bit} flipped reads as whole");
            }
        }
    }

    #[test]
    fn blocks_repeated_spliced_or_after_the_end_are_skipped_and_reported() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join(RECORD_FILE);
        write(&path);
        let bytes = std::fs::read(&path).expect("read");
        // The record followed by a copy of its own blocks.
        let mut twice = bytes.clone();
        twice.extend_from_slice(&bytes[MAGIC.len()..]);
        std::fs::write(&path, &twice).expect("write");
        let (_, status) = read_record_checked(&path, &mut Vec::new()).expect("read");
        assert!(
            matches!(
                status.damage.as_slice(),
                [crate::Damage {
                    kind: crate::DamageKind::AfterEnd,
                    ..
                }]
            ),
            "{status:?}"
        );
        assert!(
            status.to_string().contains("after the record's end"),
            "{status}"
        );
        // This record's first block, then another record's second.
        let first_len = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize;
        let second_at = MAGIC.len() + BLOCK_HEAD_BYTES + first_len;
        let mut other = RecordWriter::create(&dir.path().join("other.bin")).expect("create");
        let mut header = header();
        header.scenario = "another run".into();
        other.record(&Entry::Header(header)).expect("header");
        other.flush().expect("block 0");
        other.record(&entries()[0]).expect("entry");
        other.end(RunOutcome::Stopped).expect("ended");
        drop(other);
        let other_bytes = std::fs::read(dir.path().join("other.bin")).expect("read");
        let other_first = u32::from_le_bytes([
            other_bytes[8],
            other_bytes[9],
            other_bytes[10],
            other_bytes[11],
        ]) as usize;
        // This record's header block, then the other record's second block.
        let mut spliced = bytes[..second_at].to_vec();
        spliced.extend_from_slice(&other_bytes[MAGIC.len() + BLOCK_HEAD_BYTES + other_first..]);
        std::fs::write(&path, &spliced).expect("write");
        let mut back = Vec::new();
        let (_, status) = read_record_checked(&path, &mut back).expect("read");
        assert!(
            back.is_empty(),
            "the other record's entries are not read: {back:?}"
        );
        assert!(!status.is_complete());
        assert!(status.to_string().contains("another record"), "{status}");
    }

    #[test]
    fn records_of_formats_1_to_4_still_read() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join(RECORD_FILE);
        // One frame per entry: the length, then the entry, and no end.
        let mut bytes = b"KTREC\0\0\x01".to_vec();
        let mut header = header();
        header.format = 4;
        // As format 4 wrote them: the event's reason as text, and a missing bearing's.
        let earlier = legacy::Happening::TargetLost {
            reason: "no target: more than half of the scan is saturated at 255".into(),
        };
        let written = [
            legacy::Entry::Header(header.clone()),
            legacy::Entry::Truth(Truth {
                time: Time::from_millis(50),
                target: [0.1, 0.2],
                robots: vec![[0.0, 0.0, 1.0]],
            }),
            legacy::Entry::Cycle(legacy::Cycle {
                robot: 1,
                time: Time::from_millis(50),
                encoders: [3, 4],
                odometry: [0.0, 0.0, 1.0],
                bearing: legacy::Bearing::NotSeen {
                    reason: "saturated".into(),
                },
                estimate: None,
                reference: None,
                wheels: [1, 2],
            }),
            legacy::Entry::Event(legacy::Event {
                robot: 2,
                time: Time::from_millis(50),
                what: earlier.clone(),
            }),
        ];
        for entry in &written {
            let encoded = postcard::to_stdvec(entry).expect("encodes");
            bytes.extend_from_slice(&(encoded.len() as u32).to_le_bytes());
            bytes.extend_from_slice(&encoded);
        }
        std::fs::write(&path, &bytes).expect("write");
        let (read_header, back, cut_short) = read(&path).expect("read");
        assert_eq!(read_header, header);
        let expected: Vec<Entry> = written[1..].iter().cloned().map(Entry::from).collect();
        assert_eq!(back, expected);
        let Entry::Event(event) = &back[2] else {
            panic!("an event: {back:?}")
        };
        assert_eq!(event.what, Happening::Earlier(earlier));
        assert_eq!(event.what.kind(), crate::EventKind::TargetLost);
        assert_eq!(
            event.what.text().as_deref(),
            Some("target lost: no target: more than half of the scan is saturated at 255")
        );
        let Entry::Cycle(cycle) = &back[1] else {
            panic!("a cycle: {back:?}")
        };
        assert_eq!(cycle.bearing, crate::Bearing::NotSeen { reason: None });
        assert!(!cut_short, "a format 4 record has no end to miss");
        std::fs::write(&path, &bytes[..bytes.len() - 3]).expect("cut");
        let (_, back, cut_short) = read(&path).expect("read");
        assert!(cut_short);
        assert_eq!(back.len(), expected.len() - 1);
    }

    #[test]
    fn records_of_format_5_read_their_blocks_of_earlier_entries() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join(RECORD_FILE);
        let mut header = header();
        header.format = 5;
        let earlier = legacy::Happening::NoFix {
            fix_time: Time::from_millis(50),
            reason: "bearings too close to parallel".into(),
        };
        let written = [
            legacy::Entry::Header(header.clone()),
            legacy::Entry::Event(legacy::Event {
                robot: 1,
                time: Time::from_millis(100),
                what: earlier.clone(),
            }),
        ];
        let bytes = encode_blocks(5, &written, true).expect("encodes");
        std::fs::write(&path, &bytes).expect("write");
        let (read_header, back, cut_short) = read(&path).expect("read");
        assert_eq!(read_header, header);
        assert!(!cut_short, "the record has its end");
        let [Entry::Event(event)] = back.as_slice() else {
            panic!("one event: {back:?}")
        };
        assert_eq!(event.what, Happening::Earlier(earlier));
        assert_eq!(event.what.kind(), crate::EventKind::NoFix);
        // The reader goes by the format's number: today's entries do not read as format 5's.
        let mut today_entries = vec![Entry::Header(read_header.clone())];
        today_entries.push(Entry::Event(Event {
            robot: 1,
            time: Time::from_millis(100),
            what: Happening::Tracker(TrackerEvent::TargetLost {
                reason: tracker_core::bearing::NoTarget::Saturated,
            }),
        }));
        let mut today = encode_record(&today_entries).expect("encodes");
        today[7] = 5;
        std::fs::write(&path, &today).expect("write");
        let misread = read(&path).map(|(_, back, _)| back);
        assert!(
            misread
                .as_ref()
                .map_or(true, |back| back[..] != today_entries[1..]),
            "typed events read as format 5's: {misread:?}"
        );
        // And read back as format 6, they are what was written.
        today[7] = 6;
        std::fs::write(&path, &today).expect("write");
        let (_, back, _) = read(&path).expect("read");
        assert_eq!(back[..], today_entries[1..]);
    }

    #[test]
    fn other_files_and_versions_are_refused_by_name() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("run.csv");
        std::fs::write(&path, "time_s,target_x_m\n0.0,1.0\n").expect("write");
        let error = read_record(&path, &mut Vec::new()).expect_err("not a record");
        assert!(matches!(error, RecordError::NotARecord { .. }), "{error}");
        assert!(error.to_string().contains("run.csv"), "{error}");
        let mut old = MAGIC.to_vec();
        old[7] = 0;
        std::fs::write(&path, &old).expect("write");
        let error = read_record(&path, &mut Vec::new()).expect_err("old version");
        assert!(
            matches!(error, RecordError::Version { found: 0, .. }),
            "{error}"
        );
    }

    #[test]
    fn a_corrupt_length_is_an_error_not_an_allocation() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join(RECORD_FILE);
        write(&path);
        let mut bytes = std::fs::read(&path).expect("read");
        // The header's length field: claim 4 GB.
        bytes[8..12].copy_from_slice(&u32::MAX.to_le_bytes());
        std::fs::write(&path, &bytes).expect("write");
        let error = read_record(&path, &mut Vec::new()).expect_err("corrupt");
        assert!(
            matches!(
                error,
                RecordError::Corrupt {
                    index: 0,
                    offset: 8,
                    ..
                }
            ),
            "{error}"
        );
    }
}
