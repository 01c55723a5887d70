//! Radio frame codec (in progress).
pub const RADIO_PAYLOAD_LEN: usize = 16;
