//! `record.bin`: the record as a file, written as the run goes.
//!
//! The file is the 8 bytes `KTREC\0\0\x01` then one frame per entry: the entry's
//! length as a 4-byte little-endian integer, then the entry in postcard (serde's
//! compact binary format). Frames are self-delimiting, so a file cut short by a crash
//! or a kill reads back up to its last whole entry, and the reader says so. The writer
//! buffers and flushes when the buffer fills and whenever asked (the hardware loop
//! asks every cycle), so memory stays bounded however long the run.

use std::fs::File;
use std::io::{BufReader, ErrorKind, Read, Write};
use std::path::{Path, PathBuf};

use crate::{Entry, FORMAT_VERSION, Header, Sink};

/// The oldest record format this program still reads.
const OLDEST_READABLE_FORMAT: u32 = 1;

/// The file's first bytes: a name and the format version.
const MAGIC: [u8; 8] = *b"KTREC\0\0\x01";
/// Largest entry accepted on reading: far above any real one, so a corrupt length
/// cannot make the reader allocate gigabytes.
const MAX_ENTRY_BYTES: u32 = 1 << 20;
/// The writer's buffer: a run loses at most this much when it is killed.
const BUFFER_BYTES: usize = 64 * 1024;

pub const RECORD_FILE: &str = "record.bin";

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
    /// The robot's journal, written with the record, failed.
    #[error("{0}")]
    Journal(String),
}

/// Streams entries to a file. Entries are encoded straight into the buffer, which is
/// written out when it fills and on every flush.
pub struct RecordWriter {
    path: PathBuf,
    file: File,
    buffer: Vec<u8>,
    entries: u64,
}

impl RecordWriter {
    /// Creates (truncating) the file and writes the magic bytes.
    pub fn create(path: &Path) -> Result<Self, RecordError> {
        let io = |source| RecordError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = File::create(path).map_err(io)?;
        let mut buffer = Vec::with_capacity(BUFFER_BYTES + 4096);
        buffer.extend_from_slice(&MAGIC);
        Ok(Self {
            path: path.to_path_buf(),
            file,
            buffer,
            entries: 0,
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

    /// Writes out the buffer. On a failure the buffer is dropped too: part of it may
    /// have reached the file, and writing it again would corrupt the frames after
    /// that; the file then ends in a cut frame, which the reader reports.
    fn write_buffer(&mut self) -> Result<(), RecordError> {
        let written = self.file.write_all(&self.buffer);
        self.buffer.clear();
        written.map_err(|e| self.io(e))
    }
}

/// Appends one entry's frame (length, then the entry) to `out`.
pub fn encode_entry(entry: &Entry, out: &mut Vec<u8>) -> Result<(), RecordError> {
    let start = out.len();
    // Room for the length, filled in once the entry's size is known.
    out.extend_from_slice(&[0; 4]);
    if let Err(error) = postcard::serialize_with_flavor(entry, Append(out)) {
        out.truncate(start);
        return Err(RecordError::Encode(error));
    }
    let length = (out.len() - start - 4) as u32;
    out[start..start + 4].copy_from_slice(&length.to_le_bytes());
    Ok(())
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

/// A whole record as the file holds it: magic bytes, then every entry's frame.
pub fn encode_record(entries: &[Entry]) -> Result<Vec<u8>, RecordError> {
    let mut bytes = MAGIC.to_vec();
    for entry in entries {
        encode_entry(entry, &mut bytes)?;
    }
    Ok(bytes)
}

impl Sink for RecordWriter {
    fn record(&mut self, entry: &Entry) -> Result<(), RecordError> {
        // On an error no part of the entry stays in the buffer.
        encode_entry(entry, &mut self.buffer)?;
        self.entries += 1;
        if self.buffer.len() >= BUFFER_BYTES {
            self.write_buffer()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), RecordError> {
        self.write_buffer()
    }
}

impl Drop for RecordWriter {
    fn drop(&mut self) {
        // Whatever the run recorded reaches the file on every way out.
        let _ = self.write_buffer();
    }
}

/// Reads entries back, one at a time.
pub struct RecordReader<R> {
    path: PathBuf,
    input: R,
    offset: u64,
    index: u64,
    buffer: Vec<u8>,
    /// Set when the file ended inside an entry: the run was cut short.
    truncated: bool,
}

impl RecordReader<BufReader<File>> {
    pub fn open(path: &Path) -> Result<Self, RecordError> {
        let file = File::open(path).map_err(|source| RecordError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        RecordReader::new(path, BufReader::new(file))
    }
}

impl<R: Read> RecordReader<R> {
    /// Reads and checks the magic bytes; `path` names the source in errors.
    pub fn new(path: &Path, mut input: R) -> Result<Self, RecordError> {
        let mut magic = [0u8; 8];
        match input.read_exact(&mut magic) {
            Ok(()) if magic[..5] == MAGIC[..5] => {}
            Ok(()) => {
                return Err(RecordError::NotARecord {
                    path: path.to_path_buf(),
                });
            }
            Err(e) if e.kind() == ErrorKind::UnexpectedEof => {
                return Err(RecordError::NotARecord {
                    path: path.to_path_buf(),
                });
            }
            Err(source) => {
                return Err(RecordError::Io {
                    path: path.to_path_buf(),
                    source,
                });
            }
        }
        let found = u32::from(magic[7]);
        // Format 2 only added entries, so a format 1 record still reads.
        if !(OLDEST_READABLE_FORMAT..=FORMAT_VERSION).contains(&found) {
            return Err(RecordError::Version {
                path: path.to_path_buf(),
                found,
            });
        }
        Ok(Self {
            path: path.to_path_buf(),
            input,
            offset: MAGIC.len() as u64,
            index: 0,
            buffer: Vec::new(),
            truncated: false,
        })
    }

    /// Whether the file ended in the middle of an entry (a run killed while writing).
    pub fn truncated(&self) -> bool {
        self.truncated
    }

    fn corrupt(&self, reason: String) -> RecordError {
        RecordError::Corrupt {
            path: self.path.clone(),
            index: self.index,
            offset: self.offset,
            reason,
        }
    }

    /// Reads `len` bytes into the buffer; returns how many there were (fewer only at
    /// the end of the input).
    fn fill(&mut self, len: usize) -> Result<usize, RecordError> {
        self.buffer.resize(len, 0);
        let mut filled = 0;
        while filled < len {
            match self.input.read(&mut self.buffer[filled..]) {
                Ok(0) => return Ok(filled),
                Ok(n) => filled += n,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(source) => {
                    return Err(RecordError::Io {
                        path: self.path.clone(),
                        source,
                    });
                }
            }
        }
        Ok(filled)
    }

    /// The next entry; None at the end (see [`truncated`](Self::truncated)).
    pub fn next_entry(&mut self) -> Result<Option<Entry>, RecordError> {
        if self.truncated {
            return Ok(None);
        }
        let got = self.fill(4)?;
        if got < 4 {
            // No byte of a length is a clean end; some bytes of one is not.
            self.truncated = got > 0;
            return Ok(None);
        }
        let length = u32::from_le_bytes([
            self.buffer[0],
            self.buffer[1],
            self.buffer[2],
            self.buffer[3],
        ]);
        if length == 0 || length > MAX_ENTRY_BYTES {
            return Err(self.corrupt(format!("length {length} is not an entry's")));
        }
        if self.fill(length as usize)? < length as usize {
            self.truncated = true;
            return Ok(None);
        }
        let entry = postcard::from_bytes(&self.buffer).map_err(|e| self.corrupt(e.to_string()))?;
        self.offset += 4 + u64::from(length);
        self.index += 1;
        Ok(Some(entry))
    }

    /// The header, which must be the first entry.
    pub fn header(&mut self) -> Result<Header, RecordError> {
        match self.next_entry()? {
            Some(Entry::Header(header)) => Ok(header),
            _ => Err(RecordError::NoHeader {
                path: self.path.clone(),
            }),
        }
    }
}

/// Reads a whole record: the header, every entry after it into `sink`, and whether the
/// file was cut short.
pub fn read_record(path: &Path, sink: &mut impl Sink) -> Result<(Header, bool), RecordError> {
    let mut reader = RecordReader::open(path)?;
    let header = reader.header()?;
    while let Some(entry) = reader.next_entry()? {
        sink.record(&entry)?;
    }
    Ok((header, reader.truncated()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Event, Happening, Truth};
    use tracker_core::time::{Span, Time};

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
                what: Happening::TargetReacquired {
                    after: Span::from_millis(300),
                },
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

    fn write(path: &Path) -> u64 {
        let mut writer = RecordWriter::create(path).expect("create");
        writer.record(&Entry::Header(header())).expect("header");
        for entry in entries() {
            writer.record(&entry).expect("entry");
        }
        writer.flush().expect("flush");
        std::fs::metadata(path).expect("written").len()
    }

    #[test]
    fn entries_read_back_as_written() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join(RECORD_FILE);
        write(&path);
        let mut back = Vec::new();
        let (read_header, truncated) = read_record(&path, &mut back).expect("read");
        assert_eq!(read_header, header());
        assert_eq!(back, entries());
        assert!(!truncated);
    }

    #[test]
    fn a_file_cut_inside_an_entry_reads_up_to_it_and_says_so() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join(RECORD_FILE);
        let full = write(&path);
        let bytes = std::fs::read(&path).expect("read");
        for cut in [full - 1, full - 5, full - 7] {
            std::fs::write(&path, &bytes[..cut as usize]).expect("cut");
            let mut back = Vec::new();
            let (_, truncated) = read_record(&path, &mut back).expect("read");
            assert!(truncated, "cut at {cut} of {full}");
            assert_eq!(back, entries()[..1].to_vec(), "cut at {cut}");
        }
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
