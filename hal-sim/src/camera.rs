//! K213 camera rendering (in progress).
