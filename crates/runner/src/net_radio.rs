//! `--radio zenoh`: a hardware robot whose wheels and camera are on its serial cable
//! and whose team radio is the network (hal-net), optionally degraded (`--radio-loss`,
//! `--radio-latency-ms`) to try the team on a worse link than the one at hand.

use hal_net::Degradation;
#[cfg(feature = "zenoh")]
use hal_net::Degraded;
use tracker_core::radio::RADIO_PAYLOAD_LEN;
use tracker_core::robot::{ErrorKind, ErrorType, RadioPacket, TeamRadio};
use tracker_core::time::ReadClock;

/// A network radio's failure, whatever its kind of radio.
#[derive(Debug, thiserror::Error)]
#[error("{message}")]
pub struct NetRadioError {
    message: String,
    kind: ErrorKind,
}

impl tracker_core::robot::Error for NetRadioError {
    fn kind(&self) -> ErrorKind {
        self.kind
    }
}

/// A team radio with its errors made one type, so that the hardware loop takes any.
pub trait NetworkRadio: TeamRadio<Error = NetRadioError> {
    /// What it has carried, for the run's log.
    fn describe(&self) -> String;
}

// Without the zenoh feature no network radio is built (yet): kept compiling anyway.
#[cfg_attr(not(feature = "zenoh"), allow(dead_code))]
struct Erased<R>(R);

impl<R: TeamRadio> ErrorType for Erased<R> {
    type Error = NetRadioError;
}

#[cfg_attr(not(feature = "zenoh"), allow(dead_code))]
fn erase<E: tracker_core::robot::Error>(error: E) -> NetRadioError {
    NetRadioError {
        kind: error.kind(),
        message: error.to_string(),
    }
}

impl<R: TeamRadio> TeamRadio for Erased<R> {
    fn send_radio(&mut self, payload: &[u8; RADIO_PAYLOAD_LEN]) -> Result<(), NetRadioError> {
        self.0.send_radio(payload).map_err(erase)
    }
    fn receive_radio(&mut self) -> Result<Option<RadioPacket>, NetRadioError> {
        self.0.receive_radio().map_err(erase)
    }
}

#[cfg(feature = "zenoh")]
impl<C: ReadClock> NetworkRadio for Erased<Degraded<hal_net::ZenohRadio, C>> {
    fn describe(&self) -> String {
        let stats = self.0.inner().stats();
        let counters = self.0.counters();
        format!(
            "zenoh radio: {} frames sent, {} received, {} malformed; degradation lost {} and delivered {}",
            stats.sent, stats.received, stats.malformed, counters.lost, counters.delivered
        )
    }
}

/// How a robot reaches its team besides its serial cable.
#[derive(Debug, Clone, PartialEq)]
pub struct NetRadioOptions {
    /// Endpoints to connect to and to listen on, e.g. `tcp/192.0.2.10:7447`.
    pub connect: Vec<String>,
    pub listen: Vec<String>,
    pub multicast_scouting: bool,
    pub degradation: Degradation,
}

/// Why no network radio could be opened: always the user's to fix (exit 2).
#[derive(Debug, thiserror::Error)]
pub enum NetOpenError {
    #[error(
        "--radio zenoh: this tracker-app was built without the zenoh feature (cargo build --release --features zenoh)"
    )]
    NotBuilt,
    #[error(
        "--radio zenoh needs at least one --connect or --listen endpoint (multicast scouting is off unless --multicast-scouting)"
    )]
    NoEndpoint,
    #[error("--radio zenoh: {0}")]
    Zenoh(String),
    #[error("--radio-loss / --radio-latency-ms: {0}")]
    Degradation(#[from] hal_net::DegradationError),
}

/// Opens robot `robot_id`'s zenoh radio for `team`, degraded as asked, on `clock`.
pub fn open_zenoh<C: ReadClock + 'static>(
    options: &NetRadioOptions,
    team: &str,
    robot_id: u8,
    clock: C,
) -> Result<Box<dyn NetworkRadio>, NetOpenError> {
    options.degradation.check()?;
    if options.connect.is_empty() && options.listen.is_empty() && !options.multicast_scouting {
        return Err(NetOpenError::NoEndpoint);
    }
    open_built(options, team, robot_id, clock)
}

#[cfg(feature = "zenoh")]
fn open_built<C: ReadClock + 'static>(
    options: &NetRadioOptions,
    team: &str,
    robot_id: u8,
    clock: C,
) -> Result<Box<dyn NetworkRadio>, NetOpenError> {
    let mut config = hal_net::ZenohRadioConfig::new(team, robot_id);
    config.connect = options.connect.clone();
    config.listen = options.listen.clone();
    config.multicast_scouting = options.multicast_scouting;
    let radio =
        hal_net::ZenohRadio::open(&config).map_err(|e| NetOpenError::Zenoh(e.to_string()))?;
    let degraded = Degraded::new(radio, clock, options.degradation)?;
    Ok(Box::new(Erased(degraded)))
}

#[cfg(not(feature = "zenoh"))]
fn open_built<C: ReadClock + 'static>(
    _: &NetRadioOptions,
    _: &str,
    _: u8,
    _: C,
) -> Result<Box<dyn NetworkRadio>, NetOpenError> {
    Err(NetOpenError::NotBuilt)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_radio_needs_an_endpoint_and_a_sane_degradation() {
        let clock = crate::clock::ManualClock::starting_at(tracker_core::time::Time::ZERO);
        let none = NetRadioOptions {
            connect: Vec::new(),
            listen: Vec::new(),
            multicast_scouting: false,
            degradation: Degradation::NONE,
        };
        assert!(matches!(
            open_zenoh(&none, "pair", 1, clock.clone()),
            Err(NetOpenError::NoEndpoint)
        ));
        let lossy = NetRadioOptions {
            connect: vec!["tcp/127.0.0.1:7447".into()],
            degradation: Degradation {
                loss: 1.5,
                ..Degradation::NONE
            },
            ..none
        };
        assert!(matches!(
            open_zenoh(&lossy, "pair", 1, clock),
            Err(NetOpenError::Degradation(_))
        ));
    }
}
