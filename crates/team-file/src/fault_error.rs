//! The error of a fault parameter out of range, shared by the faults and the attack
//! they may carry.

/// A fault parameter out of its valid range; `field` is the path below `world.`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("faults.{field} = {}: {reason}", shown(*.value))]
pub struct FaultConfigError {
    pub field: String,
    pub value: f64,
    pub reason: &'static str,
}

/// A value as the error shows it: as written for everyday numbers, in exponent form for
/// the huge ones (1e300, not 301 digits).
fn shown(value: f64) -> String {
    if value.is_finite() && value.abs() >= 1e15 {
        format!("{value:e}")
    } else {
        value.to_string()
    }
}
