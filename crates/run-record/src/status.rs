//! What a record says of itself once read: whether it is whole, where it ended, and
//! what the reader skipped. Every reader of a record (`score`, `export`, `plot`) shows
//! it, so a damaged record is never taken for a good run.

use std::fmt;

use serde::{Deserialize, Serialize};
use tracker_core::time::Time;

use crate::file::{End, RunOutcome};

/// Something the reader found wrong and skipped, at a byte of the file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Damage {
    /// Where it starts in the file.
    pub offset: u64,
    /// How many bytes were skipped (0 for an entry skipped inside a good block).
    pub bytes: u64,
    pub kind: DamageKind,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum DamageKind {
    /// Bytes that are no whole block of this record: a block that fails its checksum
    /// (changed after it was written), or whatever lay between two good blocks.
    Corrupt,
    /// A good block of this record read before (a copy).
    Repeated { index: u64 },
    /// A good block of another record (spliced in).
    Foreign,
    /// Blocks of this record that are not in the file (found by the next block's index
    /// when no corrupt bytes stood in their place).
    Missing { from: u64, to: u64 },
    /// An entry of a good block that does not decode (the rest of the block is
    /// skipped).
    BadEntry,
    /// Bytes after the record's end (a copy of it, or another run's).
    AfterEnd,
    /// An entry earlier than one before it of the same stream (the truth, or one
    /// robot's cycles): a record appended to itself, or spliced.
    OutOfOrder { at: Time, after: Time },
}

/// How the record's reading ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum Ending {
    /// Its end frame was read.
    Ended(End),
    /// The file ended without the end frame: at a block's boundary, or (`cut_at`)
    /// inside a block, whose bytes from there are lost.
    NoEnd { cut_at: Option<u64> },
    /// Formats 1 to 4 have no end frame; `cut_at` when the file ended inside an entry.
    Unframed { cut_at: Option<u64> },
}

/// The record's state once read to its end.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RecordStatus {
    pub ending: Ending,
    /// The time of the last entry read (none before the first timed entry).
    pub last_time: Option<Time>,
    /// The time of the first timed entry, to say how far into the run it ended.
    pub first_time: Option<Time>,
    pub damage: Vec<Damage>,
}

impl RecordStatus {
    /// Read whole, with its end and nothing skipped.
    pub fn is_complete(&self) -> bool {
        self.damage.is_empty()
            && match &self.ending {
                Ending::Ended(_) => true,
                Ending::Unframed { cut_at } => cut_at.is_none(),
                Ending::NoEnd { .. } => false,
            }
    }

    /// Whether the record lacks its end (or, unframed, ends inside an entry).
    pub fn cut_short(&self) -> bool {
        match &self.ending {
            Ending::Ended(_) => false,
            Ending::NoEnd { .. } => true,
            Ending::Unframed { cut_at } => cut_at.is_some(),
        }
    }

    /// How the run ended, as the record's end says.
    pub fn outcome(&self) -> Option<&RunOutcome> {
        match &self.ending {
            Ending::Ended(end) => Some(&end.outcome),
            _ => None,
        }
    }

    /// Seconds from the first timed entry to the last one read.
    fn elapsed_s(&self) -> f64 {
        match (self.first_time, self.last_time) {
            (Some(first), Some(last)) => (last - first).as_secs_f64(),
            _ => 0.0,
        }
    }
}

/// At most this many offsets are listed per kind; the count says the rest.
const LISTED: usize = 5;

fn offsets(damage: &[&Damage]) -> String {
    let mut listed: Vec<String> = damage
        .iter()
        .take(LISTED)
        .map(|d| d.offset.to_string())
        .collect();
    if damage.len() > LISTED {
        listed.push("...".into());
    }
    listed.join(", ")
}

fn plural(n: usize, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

impl fmt::Display for RecordStatus {
    /// "complete", or each thing that is wrong, joined by "; ".
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts = Vec::new();
        match &self.ending {
            Ending::Ended(_) | Ending::Unframed { cut_at: None } => {}
            Ending::NoEnd { cut_at } | Ending::Unframed { cut_at } => {
                let cut = cut_at.map_or(String::new(), |at| {
                    format!(", inside a block at byte {at} whose rest is lost")
                });
                parts.push(format!(
                    "ended without its trailer at {:.2} s{cut} (the process was killed or the disk filled)",
                    self.elapsed_s()
                ));
            }
        }
        let of = |pick: fn(&DamageKind) -> bool| -> Vec<&Damage> {
            self.damage.iter().filter(|d| pick(&d.kind)).collect()
        };
        let corrupt = of(|k| matches!(k, DamageKind::Corrupt | DamageKind::BadEntry));
        if !corrupt.is_empty() {
            let bytes: u64 = corrupt.iter().map(|d| d.bytes).sum();
            parts.push(format!(
                "{} skipped ({bytes} bytes) at bytes {}",
                plural(corrupt.len(), "corrupt block", "corrupt blocks"),
                offsets(&corrupt)
            ));
        }
        let repeated = of(|k| matches!(k, DamageKind::Repeated { .. }));
        if !repeated.is_empty() {
            parts.push(format!(
                "{} read before skipped at bytes {}",
                plural(repeated.len(), "copy of a block", "copies of blocks"),
                offsets(&repeated)
            ));
        }
        let foreign = of(|k| matches!(k, DamageKind::Foreign));
        if !foreign.is_empty() {
            parts.push(format!(
                "{} of another record skipped at bytes {}",
                plural(foreign.len(), "block", "blocks"),
                offsets(&foreign)
            ));
        }
        for d in &self.damage {
            if let DamageKind::Missing { from, to } = d.kind {
                parts.push(format!(
                    "blocks {from} to {to} missing before byte {}",
                    d.offset
                ));
            }
        }
        let order = of(|k| matches!(k, DamageKind::OutOfOrder { .. }));
        if let Some(first) = order.first()
            && let DamageKind::OutOfOrder { at, after } = first.kind
        {
            parts.push(format!(
                "{} out of time order skipped at bytes {} (the first at {:.3} s after {:.3} s: a record appended to itself?)",
                plural(order.len(), "entry", "entries"),
                offsets(&order),
                at.as_secs_f64(),
                after.as_secs_f64()
            ));
        }
        for d in of(|k| matches!(k, DamageKind::AfterEnd)) {
            parts.push(format!(
                "{} bytes after the record's end at byte {} ignored (a copy, or another run's)",
                d.bytes, d.offset
            ));
        }
        if parts.is_empty() {
            return write!(f, "complete");
        }
        write!(f, "{}", parts.join("; "))
    }
}
