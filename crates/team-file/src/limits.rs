//! Limits that several sections share, below all of them.

/// Longest simulated run accepted: 11.6 days of robot time, a few minutes of wall time.
/// Fault times (a stall, a radio's jitter) are bounded by it too.
pub const MAX_DURATION_S: f64 = 1e6;
