//! What the robot knows of its teammates: their newest radio frames, checked.

use std::collections::BTreeMap;

use crate::planning::Role;
use crate::radio::{DecodeError, RadioFrame, unwrap_time_ms};
use crate::robot::RadioPacket;

/// A teammate's newest message, with its time stamp unwrapped onto our clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TeammateReport {
    pub id: u8,
    pub role: Role,
    pub time_s: f64,
    pub frame: RadioFrame,
    /// Not yet paired into a fix.
    pub fresh: bool,
}

/// Why a received frame was not used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameRejection {
    #[error("undecodable frame from radio {from}: {error}")]
    Undecodable { from: u8, error: DecodeError },
    #[error("frame from robot {sender}, which is not a teammate")]
    UnknownSender { sender: u8 },
    #[error("frame from robot {sender} claims to come from radio {from}")]
    SenderMismatch { sender: u8, from: u8 },
    #[error("frame from robot {sender} at {time_s:.3} s is not newer than the last one")]
    Stale { sender: u8, time_s: f64 },
    #[error("frame from robot {sender} is stamped {ahead_s:.3} s ahead of this robot's clock")]
    FromTheFuture { sender: u8, ahead_s: f64 },
}

/// Counters of what the radio brought.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RadioCounters {
    pub accepted: u64,
    pub rejected: u64,
}

#[derive(Debug, Clone, Default)]
pub struct Teammates {
    roles: BTreeMap<u8, Role>,
    max_skew_s: f64,
    latest: BTreeMap<u8, TeammateReport>,
    pub counters: RadioCounters,
}

impl Teammates {
    /// `max_skew_s`: how far ahead of our clock a frame's stamp may be.
    pub fn new(teammates: &[(u8, Role)], max_skew_s: f64) -> Self {
        Self {
            roles: teammates.iter().copied().collect(),
            max_skew_s,
            latest: BTreeMap::new(),
            counters: RadioCounters::default(),
        }
    }

    /// Takes one packet; `now_s` unwraps its 16-bit time stamp.
    pub fn receive(&mut self, packet: &RadioPacket, now_s: f64) -> Result<(), FrameRejection> {
        let result = self.admit(packet, now_s);
        match result {
            Ok(()) => self.counters.accepted += 1,
            Err(_) => self.counters.rejected += 1,
        }
        result
    }

    fn admit(&mut self, packet: &RadioPacket, now_s: f64) -> Result<(), FrameRejection> {
        let frame =
            RadioFrame::decode(&packet.payload).map_err(|error| FrameRejection::Undecodable {
                from: packet.from,
                error,
            })?;
        let sender = frame.sender;
        let role = *self
            .roles
            .get(&sender)
            .ok_or(FrameRejection::UnknownSender { sender })?;
        if sender != packet.from {
            return Err(FrameRejection::SenderMismatch {
                sender,
                from: packet.from,
            });
        }
        let time_s = unwrap_time_ms(frame.time_ms, now_s);
        // One corrupted stamp from the future would otherwise make every genuine frame
        // look stale until our clock caught up.
        if time_s - now_s > self.max_skew_s {
            return Err(FrameRejection::FromTheFuture {
                sender,
                ahead_s: time_s - now_s,
            });
        }
        if let Some(previous) = self.latest.get(&sender)
            && time_s <= previous.time_s
        {
            return Err(FrameRejection::Stale { sender, time_s });
        }
        self.latest.insert(
            sender,
            TeammateReport {
                id: sender,
                role,
                time_s,
                frame,
                fresh: true,
            },
        );
        Ok(())
    }

    /// Newest reports, including ones already used.
    pub fn reports(&self) -> impl Iterator<Item = &TeammateReport> {
        self.latest.values()
    }

    /// Newest reports heard within `timeout_s` of `now_s`.
    pub fn recent(&self, now_s: f64, timeout_s: f64) -> impl Iterator<Item = &TeammateReport> {
        self.latest
            .values()
            .filter(move |report| now_s - report.time_s <= timeout_s)
    }

    /// Reports not yet paired into a fix; marks them used.
    pub fn take_fresh(&mut self) -> Vec<TeammateReport> {
        let mut fresh = Vec::new();
        for report in self.latest.values_mut() {
            if report.fresh {
                report.fresh = false;
                fresh.push(*report);
            }
        }
        fresh
    }
}
