//! The error of a fault parameter out of range, shared by the faults and the attack
//! they may carry.

/// A fault parameter out of its valid range; `field` is the path below `world.`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("faults.{field} = {value}: {reason}")]
pub struct FaultConfigError {
    pub field: String,
    pub value: f64,
    pub reason: &'static str,
}
