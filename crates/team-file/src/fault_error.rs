//! The error of a fault parameter out of range, shared by the faults and the attack
//! they may carry.

/// A fault parameter out of its valid range; `field` is the path below `world.`, and
/// `value` the value as written (a number, or a quoted text such as a key).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("faults.{field} = {value}: {reason}")]
pub struct FaultConfigError {
    pub field: String,
    pub value: String,
    pub reason: &'static str,
}

impl FaultConfigError {
    /// A number out of range.
    pub fn number(field: impl Into<String>, value: f64, reason: &'static str) -> Self {
        Self {
            field: field.into(),
            value: shown(value),
            reason,
        }
    }

    /// A value that is not a number (a key, a pair of offsets), shown as given.
    pub fn text(field: impl Into<String>, value: impl Into<String>, reason: &'static str) -> Self {
        Self {
            field: field.into(),
            value: value.into(),
            reason,
        }
    }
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
