//! Target motions (in progress).
