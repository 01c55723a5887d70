//! Reading a record back: its blocks checked one by one, a damaged stretch skipped to
//! the next good block of the same record and reported, never taken silently.

use std::fs::File;
use std::io::{BufReader, ErrorKind, Read};
use std::path::{Path, PathBuf};

use tracker_core::time::Time;

use super::{
    BLOCK_HEAD_BYTES, END_FRAME, ENTRY_FRAME, End, FIRST_BLOCK_FORMAT, LEGACY_FRAMING, MAGIC,
    MAX_BLOCK_BYTES, MAX_ENTRY_BYTES, OLDEST_READABLE_FORMAT, RecordError, block_checksum,
};
use crate::status::{Damage, DamageKind, Ending, RecordStatus};
use crate::{Entry, FORMAT_VERSION, Header, legacy};

/// The input with the bytes not yet consumed held, so that the reader can look ahead
/// for the next good block after a damaged one.
struct Lookahead<R> {
    input: R,
    held: Vec<u8>,
    /// Where `held[start]` is in the file.
    start: usize,
    offset: u64,
    eof: bool,
}

impl<R: Read> Lookahead<R> {
    /// Holds at least `n` unconsumed bytes if the input has them; returns how many
    /// are held.
    fn want(&mut self, n: usize) -> std::io::Result<usize> {
        while self.held.len() - self.start < n && !self.eof {
            if self.start > 0 && self.start >= self.held.len() / 2 {
                self.held.drain(..self.start);
                self.start = 0;
            }
            let old = self.held.len();
            let more = (n - (old - self.start)).max(64 * 1024);
            self.held.resize(old + more, 0);
            match self.input.read(&mut self.held[old..]) {
                Ok(0) => {
                    self.held.truncate(old);
                    self.eof = true;
                }
                Ok(got) => self.held.truncate(old + got),
                Err(e) if e.kind() == ErrorKind::Interrupted => self.held.truncate(old),
                Err(e) => {
                    self.held.truncate(old);
                    return Err(e);
                }
            }
        }
        Ok(self.held.len() - self.start)
    }

    fn bytes(&self) -> &[u8] {
        &self.held[self.start..]
    }

    fn consume(&mut self, n: usize) {
        let n = n.min(self.held.len() - self.start);
        self.start += n;
        self.offset += n as u64;
    }

    /// Consumes everything to the end of the input; returns how many bytes.
    fn consume_all(&mut self) -> std::io::Result<u64> {
        let mut count = 0;
        loop {
            let held = self.want(64 * 1024)?;
            if held == 0 {
                return Ok(count);
            }
            self.consume(held);
            count += held as u64;
        }
    }
}

/// A block head as the bytes give it.
struct Head {
    length: u32,
    index: u64,
    id: u64,
    checksum: u32,
}

fn head(bytes: &[u8]) -> Option<Head> {
    let word = |at: usize| -> Option<u32> {
        Some(u32::from_le_bytes(bytes.get(at..at + 4)?.try_into().ok()?))
    };
    Some(Head {
        length: word(0)?,
        index: u64::from(word(4)?),
        id: u64::from_le_bytes(bytes.get(8..16)?.try_into().ok()?),
        checksum: word(16)?,
    })
}

/// Reads entries back, one at a time, and what was wrong ([`RecordReader::status`]).
pub struct RecordReader<R> {
    path: PathBuf,
    input: Lookahead<R>,
    /// Formats 1 to 4: one frame per entry, no blocks.
    legacy: bool,
    /// Formats 1 to 5: the entries of [`legacy`].
    earlier_entries: bool,
    index: u64,
    /// The current block's payload, where it starts in the file, and how far into it
    /// the entries have been read.
    block: Vec<u8>,
    block_at: u64,
    in_block: usize,
    /// The next block's index, and the record's id (from its first block).
    next_block: u64,
    id: Option<u64>,
    /// Whether bytes were skipped since the last good block (they explain a gap in
    /// the blocks' indices).
    skipped: bool,
    /// Where the file ended inside a frame or a block: the run was cut short.
    cut_at: Option<u64>,
    done: bool,
    end: Option<End>,
    damage: Vec<Damage>,
    /// The last time of the truth (0) and of each robot's cycles (its id + 1).
    last: Vec<(u16, Time)>,
    first_time: Option<Time>,
    last_time: Option<Time>,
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
            Ok(()) if magic[..7] == MAGIC[..7] => {}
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
        let legacy = magic[7] == LEGACY_FRAMING;
        let blocks = (FIRST_BLOCK_FORMAT..=FORMAT_VERSION).contains(&found);
        if !(legacy || blocks) || found < OLDEST_READABLE_FORMAT {
            return Err(RecordError::Version {
                path: path.to_path_buf(),
                found,
            });
        }
        Ok(Self {
            path: path.to_path_buf(),
            input: Lookahead {
                input,
                held: Vec::new(),
                start: 0,
                offset: MAGIC.len() as u64,
                eof: false,
            },
            legacy,
            earlier_entries: found < FORMAT_VERSION,
            index: 0,
            block: Vec::new(),
            block_at: 0,
            in_block: 0,
            next_block: 0,
            id: None,
            skipped: false,
            cut_at: None,
            done: false,
            end: None,
            damage: Vec::new(),
            last: Vec::new(),
            first_time: None,
            last_time: None,
        })
    }

    /// Whether the file ended in the middle of an entry or a block (a run killed while
    /// writing).
    pub fn truncated(&self) -> bool {
        self.cut_at.is_some()
    }

    /// The record's end, once read: None before it, or for a record cut short (or of
    /// formats 1 to 4, which have none).
    pub fn end(&self) -> Option<&End> {
        self.end.as_ref()
    }

    /// Whether the record was cut short: it ended inside a frame or a block, or (from
    /// format 5) it has no end. Meaningful once every entry was read.
    pub fn cut_short(&self) -> bool {
        self.cut_at.is_some() || (!self.legacy && self.end.is_none())
    }

    /// What the reading found: whole, cut short, or what it skipped. Meaningful once
    /// every entry was read.
    pub fn status(&self) -> RecordStatus {
        let ending = match (&self.end, self.legacy) {
            (Some(end), _) => Ending::Ended(end.clone()),
            (None, true) => Ending::Unframed {
                cut_at: self.cut_at,
            },
            (None, false) => Ending::NoEnd {
                cut_at: self.cut_at,
            },
        };
        RecordStatus {
            ending,
            first_time: self.first_time,
            last_time: self.last_time,
            damage: self.damage.clone(),
        }
    }

    fn corrupt(&self, offset: u64, reason: String) -> RecordError {
        RecordError::Corrupt {
            path: self.path.clone(),
            index: self.index,
            offset,
            reason,
        }
    }

    fn io(&self, source: std::io::Error) -> RecordError {
        RecordError::Io {
            path: self.path.clone(),
            source,
        }
    }

    fn note(&mut self, offset: u64, bytes: u64, kind: DamageKind) {
        self.damage.push(Damage {
            offset,
            bytes,
            kind,
        });
    }

    /// The next entry; None at the end (see [`status`](Self::status)).
    pub fn next_entry(&mut self) -> Result<Option<Entry>, RecordError> {
        loop {
            let found = if self.legacy {
                self.next_legacy_entry()?
            } else {
                self.next_block_entry()?
            };
            let Some((entry, offset)) = found else {
                return Ok(None);
            };
            if self.in_order(&entry, offset) {
                return Ok(Some(entry));
            }
        }
    }

    /// Whether `entry` is later than the one before it of its stream (the truth, or
    /// its robot's cycles); notes it as damage if not.
    fn in_order(&mut self, entry: &Entry, offset: u64) -> bool {
        let (stream, time) = match entry {
            Entry::Truth(t) => (0, t.time),
            Entry::Cycle(c) => (u16::from(c.robot) + 1, c.time),
            other => {
                if let Some(time) = other.time() {
                    self.first_time.get_or_insert(time);
                }
                return true;
            }
        };
        match self.last.iter_mut().find(|(s, _)| *s == stream) {
            // No stream has two entries of one instant: a repeat is a copy too.
            Some((_, last)) if time <= *last => {
                let after = *last;
                self.note(offset, 0, DamageKind::OutOfOrder { at: time, after });
                return false;
            }
            Some((_, last)) => *last = time,
            None => self.last.push((stream, time)),
        }
        self.first_time.get_or_insert(time);
        self.last_time = Some(self.last_time.map_or(time, |l| l.max(time)));
        true
    }

    /// The next entry of the blocks, and where its frame is in the file.
    fn next_block_entry(&mut self) -> Result<Option<(Entry, u64)>, RecordError> {
        loop {
            if self.done {
                return Ok(None);
            }
            if self.in_block < self.block.len() {
                if let Some(found) = self.next_frame_in_block()? {
                    return Ok(Some(found));
                }
                continue;
            }
            if !self.next_block()? {
                self.done = true;
                return Ok(None);
            }
        }
    }

    /// Whether a good block of this record starts at `at` bytes into what is held:
    /// its head, length and checksum (and id, once known).
    fn good_block_at(&mut self, at: usize) -> Result<Option<Head>, RecordError> {
        let held = self
            .input
            .want(at + BLOCK_HEAD_BYTES)
            .map_err(|e| self.io(e))?;
        if held < at + BLOCK_HEAD_BYTES {
            return Ok(None);
        }
        let Some(h) = head(&self.input.bytes()[at..]) else {
            return Ok(None);
        };
        if h.length == 0 || h.length > MAX_BLOCK_BYTES {
            return Ok(None);
        }
        let whole = at + BLOCK_HEAD_BYTES + h.length as usize;
        if self.input.want(whole).map_err(|e| self.io(e))? < whole {
            return Ok(None);
        }
        let bytes = &self.input.bytes()[at..whole];
        let sum = block_checksum(&bytes[4..16], &bytes[BLOCK_HEAD_BYTES..]);
        Ok((sum == h.checksum).then_some(h))
    }

    /// Consumes the bytes up to the next good block of this record (found by its id)
    /// and returns how many; None when no good block follows (nothing consumed then).
    fn resync(&mut self, id: u64) -> Result<Option<u64>, RecordError> {
        // Bytes already passed over are dropped as the search goes, so that a long
        // damaged stretch is not held whole.
        const HOLD: usize = 4 * MAX_BLOCK_BYTES as usize;
        let mut passed = 0u64;
        let mut at = 1;
        loop {
            let held = self
                .input
                .want(at + BLOCK_HEAD_BYTES)
                .map_err(|e| self.io(e))?;
            if held < at + BLOCK_HEAD_BYTES {
                // Part of a long stretch may be dropped already: that part is skipped.
                return Ok((passed > 0).then_some(passed));
            }
            if self.input.bytes()[at + 8..at + 16] == id.to_le_bytes()
                && self.good_block_at(at)?.is_some()
            {
                self.input.consume(at);
                return Ok(Some(passed + at as u64));
            }
            at += 1;
            if at >= HOLD {
                self.input.consume(at);
                passed += at as u64;
                at = 0;
            }
        }
    }

    /// Reads the next good block into `block`, skipping and noting what is not one;
    /// false at the end of the file or of the record.
    fn next_block(&mut self) -> Result<bool, RecordError> {
        loop {
            let offset = self.input.offset;
            let held = self.input.want(BLOCK_HEAD_BYTES).map_err(|e| self.io(e))?;
            if held == 0 {
                return Ok(false);
            }
            if self.end.is_some() {
                let bytes = self.input.consume_all().map_err(|e| self.io(e))?;
                self.note(offset, bytes, DamageKind::AfterEnd);
                return Ok(false);
            }
            let Some(h) = self.good_block_at(0)? else {
                // Whether the block's bytes are all there (then they were changed) or
                // the file ends inside it (the run was cut while writing it).
                let claimed = head(self.input.bytes())
                    .map(|h| h.length)
                    .filter(|&l| l > 0 && l <= MAX_BLOCK_BYTES)
                    .map(|l| BLOCK_HEAD_BYTES + l as usize);
                let whole_there = held >= BLOCK_HEAD_BYTES
                    && match claimed {
                        Some(whole) => self.input.want(whole).map_err(|e| self.io(e))? >= whole,
                        None => true,
                    };
                let Some(id) = self.id else {
                    if !whole_there {
                        self.input.consume_all().map_err(|e| self.io(e))?;
                        self.cut_at = Some(offset);
                        return Ok(false);
                    }
                    return Err(self.corrupt(
                        offset,
                        "the record's first block, which holds its header, fails its checksum"
                            .into(),
                    ));
                };
                match self.resync(id)? {
                    Some(skipped) => {
                        self.skipped = true;
                        self.note(offset, skipped, DamageKind::Corrupt);
                    }
                    None if whole_there => {
                        let bytes = self.input.consume_all().map_err(|e| self.io(e))?;
                        self.note(offset, bytes, DamageKind::Corrupt);
                        return Ok(false);
                    }
                    None => {
                        self.input.consume_all().map_err(|e| self.io(e))?;
                        self.cut_at = Some(offset);
                        return Ok(false);
                    }
                }
                continue;
            };
            let whole = BLOCK_HEAD_BYTES + h.length as usize;
            if self.id.is_some_and(|id| id != h.id) {
                self.input.consume(whole);
                self.note(offset, whole as u64, DamageKind::Foreign);
                continue;
            }
            if h.index < self.next_block {
                self.input.consume(whole);
                self.note(
                    offset,
                    whole as u64,
                    DamageKind::Repeated { index: h.index },
                );
                continue;
            }
            if h.index > self.next_block && !self.skipped {
                self.note(
                    offset,
                    0,
                    DamageKind::Missing {
                        from: self.next_block,
                        to: h.index - 1,
                    },
                );
            }
            if self.id.is_none() && h.index != 0 {
                return Err(self.corrupt(offset, "the record's first block is missing".into()));
            }
            self.id = Some(h.id);
            self.next_block = h.index + 1;
            self.skipped = false;
            self.block.clear();
            self.block
                .extend_from_slice(&self.input.bytes()[BLOCK_HEAD_BYTES..whole]);
            self.input.consume(whole);
            self.block_at = offset;
            self.in_block = 0;
            return Ok(true);
        }
    }

    /// The next frame of the current block: an entry, or None after the record's end
    /// or a frame that does not decode (noted; the block's rest is skipped).
    fn next_frame_in_block(&mut self) -> Result<Option<(Entry, u64)>, RecordError> {
        let at = self.block_at + (BLOCK_HEAD_BYTES + self.in_block) as u64;
        let rest = self.block.len() - self.in_block;
        let decoded = self.decode_frame();
        match decoded {
            Some(Frame::Entry(entry)) => {
                self.index += 1;
                Ok(Some((entry, at)))
            }
            Some(Frame::End(end)) => {
                if self.in_block < self.block.len() {
                    let bytes = (self.block.len() - self.in_block) as u64;
                    self.note(
                        self.block_at + (BLOCK_HEAD_BYTES + self.in_block) as u64,
                        bytes,
                        DamageKind::AfterEnd,
                    );
                    self.in_block = self.block.len();
                }
                self.end = Some(end);
                Ok(None)
            }
            None => {
                self.note(at, rest as u64, DamageKind::BadEntry);
                self.in_block = self.block.len();
                Ok(None)
            }
        }
    }

    fn decode_frame(&mut self) -> Option<Frame> {
        let rest = &self.block[self.in_block..];
        let length = u32::from_le_bytes(rest.get(0..4)?.try_into().ok()?) as usize;
        let frame = rest
            .get(4..4usize.checked_add(length)?)
            .filter(|f| !f.is_empty())?;
        let (kind, value) = (frame[0], &frame[1..]);
        let decoded = match kind {
            ENTRY_FRAME if self.earlier_entries => postcard::from_bytes::<legacy::Entry>(value)
                .ok()
                .map(|e| Frame::Entry(e.into())),
            ENTRY_FRAME => postcard::from_bytes::<Entry>(value).ok().map(Frame::Entry),
            END_FRAME => postcard::from_bytes::<End>(value).ok().map(Frame::End),
            _ => None,
        };
        if decoded.is_some() {
            self.in_block += 4 + length;
        }
        decoded
    }

    /// Formats 1 to 4: the next frame of the file, an entry. Without checksums a
    /// corrupt frame cannot be skipped to the next: it is an error.
    fn next_legacy_entry(&mut self) -> Result<Option<(Entry, u64)>, RecordError> {
        if self.done {
            return Ok(None);
        }
        let offset = self.input.offset;
        let held = self.input.want(4).map_err(|e| self.io(e))?;
        if held < 4 {
            // No byte of a length is a clean end; some bytes of one is not.
            self.done = true;
            if held > 0 {
                self.cut_at = Some(offset);
            }
            return Ok(None);
        }
        let b = self.input.bytes();
        let length = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        if length == 0 || length > MAX_ENTRY_BYTES {
            return Err(self.corrupt(offset, format!("length {length} is not an entry's")));
        }
        let whole = 4 + length as usize;
        if self.input.want(whole).map_err(|e| self.io(e))? < whole {
            self.done = true;
            self.cut_at = Some(offset);
            return Ok(None);
        }
        let entry: legacy::Entry = postcard::from_bytes(&self.input.bytes()[4..whole])
            .map_err(|e| self.corrupt(offset, e.to_string()))?;
        self.input.consume(whole);
        self.index += 1;
        Ok(Some((entry.into(), offset)))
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

enum Frame {
    Entry(Entry),
    End(End),
}

/// Reads a whole record: the header, every entry after it into `sink`, and whether the
/// record was cut short ([`RecordReader::cut_short`]).
pub fn read_record(
    path: &Path,
    sink: &mut impl crate::Sink,
) -> Result<(Header, bool), RecordError> {
    let (header, status) = read_record_checked(path, sink)?;
    Ok((header, status.cut_short()))
}

/// [`read_record`], with what the reading found.
pub fn read_record_checked(
    path: &Path,
    sink: &mut impl crate::Sink,
) -> Result<(Header, RecordStatus), RecordError> {
    let mut reader = RecordReader::open(path)?;
    let header = reader.header()?;
    while let Some(entry) = reader.next_entry()? {
        sink.record(&entry)?;
    }
    Ok((header, reader.status()))
}
