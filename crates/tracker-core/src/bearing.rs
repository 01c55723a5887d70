//! Bearing extraction from a 64-pixel scan (in progress).
