//! The zenoh radio's error. Compiled without the `zenoh` feature too, so the key rules
//! that return it build and test fast; zenoh's own errors are carried as the boxed
//! error type `zenoh::Error` is.

use tracker_core::robot::{self, ErrorKind};

/// A boxed error from zenoh (the same type as `zenoh::Error`).
pub type BoxedError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Why the zenoh radio could not be configured, opened or used.
#[derive(Debug, thiserror::Error)]
pub enum ZenohRadioError {
    #[error("team name {team:?} is not usable as a key-expression chunk: {reason}")]
    BadTeam { team: String, reason: String },
    #[error("robot id {0} is outside 1..=15")]
    BadRobotId(u8),
    #[error("the receive queue must hold at least one frame")]
    EmptyQueue,
    #[error("endpoint {endpoint:?} was rejected: {source}")]
    EndpointRejected {
        endpoint: String,
        #[source]
        source: BoxedError,
    },
    // The value is left out: settings can hold private keys (`..._base64`).
    #[error("zenoh refused the setting {key:?}: {source}")]
    Config {
        key: String,
        #[source]
        source: BoxedError,
    },
    #[error("could not open the zenoh session: {0}")]
    Open(#[source] BoxedError),
    #[error("could not declare the {what} on {key:?}: {source}")]
    Declare {
        what: &'static str,
        key: String,
        #[source]
        source: BoxedError,
    },
    #[error("could not publish a frame: {0}")]
    Put(#[source] BoxedError),
    #[error("the subscriber's queue is gone: {0}")]
    Receive(#[source] BoxedError),
}

impl robot::Error for ZenohRadioError {
    fn kind(&self) -> ErrorKind {
        match self {
            ZenohRadioError::BadTeam { .. }
            | ZenohRadioError::BadRobotId(_)
            | ZenohRadioError::EmptyQueue
            | ZenohRadioError::EndpointRejected { .. }
            | ZenohRadioError::Config { .. } => ErrorKind::InvalidArgument,
            // Opening fails when a listen endpoint cannot be bound or the runtime is
            // gone: either way there is no link to send on.
            ZenohRadioError::Open(_) | ZenohRadioError::Put(_) | ZenohRadioError::Receive(_) => {
                ErrorKind::Disconnected
            }
            ZenohRadioError::Declare { .. } => ErrorKind::Other,
        }
    }
}
