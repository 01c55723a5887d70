//! The driver's one error type, mapped onto the core's small error kinds.

use khepera_protocol::ParseError;
use thiserror::Error;
use tracker_core::robot::{self, ErrorKind};

#[derive(Debug, Error)]
pub enum KheperaError {
    #[error("cannot open serial port {path}: {source}")]
    Open {
        path: String,
        source: serialport::Error,
    },
    #[error("serial I/O failed: {0}")]
    Io(#[from] std::io::Error),
    #[error("the serial port closed")]
    Disconnected,
    #[error("no reply to {command} after {attempts} attempts of {timeout_ms} ms each")]
    Timeout {
        command: String,
        attempts: u32,
        timeout_ms: u64,
    },
    #[error("the robot does not know {command} ('Command not found', {attempts} attempts)")]
    CommandNotFound { command: String, attempts: u32 },
    #[error("the robot rejected {command}: z,{message}")]
    Rejected { command: String, message: String },
    #[error("garbled reply to {command} ({attempts} attempts): {error}; last line {line:?}")]
    Garbled {
        command: String,
        line: String,
        error: ParseError,
        attempts: u32,
    },
    #[error("a reply line passed {max} bytes without an end")]
    LineTooLong { max: usize },
    #[error("unexpected reply to {command}: {reply}")]
    Unexpected { command: String, reply: String },
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    #[error("{command} cannot be sent: {error}")]
    InvalidCommand {
        command: String,
        error: khepera_protocol::EncodeError,
    },
    #[error(
        "the robot reset while {command} was waiting for its reply (boot banner seen): its counters are zero and its settings lost"
    )]
    RobotReset { command: String },
    #[error("{command}: the wheels did not reach their targets within {timeout_ms} ms")]
    MoveTimeout { command: String, timeout_ms: u64 },
    /// Connecting: not one byte came back.
    #[error(
        "the control loop found the supervisor frozen and took the port over: the supervisor left the port alone"
    )]
    Superseded,
    #[error("stopped (Ctrl-C or a signal) while waiting for the robot")]
    Cancelled,
    #[error("the wait's budget ran out before the robot answered")]
    OutOfTime,
    #[error("nothing came back at {baud} baud in {waited_ms} ms")]
    NoAnswer { baud: u32, waited_ms: u64 },
    /// Connecting: bytes came back, but not one line of a reply: a robot at another
    /// rate (or another device) on the port.
    #[error(
        "{bytes} bytes came back at {baud} baud but not one reply: is the robot set to this rate (its mode switch)?"
    )]
    NoReply { baud: u32, bytes: u64 },
}

impl robot::Error for KheperaError {
    fn kind(&self) -> ErrorKind {
        match self {
            KheperaError::Open { .. } | KheperaError::Disconnected | KheperaError::Superseded => {
                ErrorKind::Disconnected
            }
            KheperaError::Io(_) => ErrorKind::Other,
            KheperaError::Timeout { .. } => ErrorKind::Timeout,
            KheperaError::CommandNotFound { .. }
            | KheperaError::Rejected { .. }
            | KheperaError::Garbled { .. }
            | KheperaError::LineTooLong { .. }
            | KheperaError::Unexpected { .. } => ErrorKind::Protocol,
            KheperaError::InvalidArgument(_) | KheperaError::InvalidCommand { .. } => {
                ErrorKind::InvalidArgument
            }
            KheperaError::RobotReset { .. } => ErrorKind::Protocol,
            KheperaError::MoveTimeout { .. }
            | KheperaError::NoAnswer { .. }
            | KheperaError::OutOfTime => ErrorKind::Timeout,
            KheperaError::Cancelled => ErrorKind::Other,
            KheperaError::NoReply { .. } => ErrorKind::Protocol,
        }
    }
}

/// I/O errors that mean the port is gone rather than a passing fault.
pub(crate) fn is_disconnect(error: &std::io::Error) -> bool {
    use std::io::ErrorKind as K;
    matches!(
        error.kind(),
        K::BrokenPipe | K::NotConnected | K::ConnectionReset | K::UnexpectedEof
    ) || error.raw_os_error() == Some(5) // EIO: the other end of a pseudo-terminal closed
}
