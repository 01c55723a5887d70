//! The team radio over zenoh: each robot publishes its frames on its own key and
//! subscribes to its team's, through zenoh's synchronous API.

use std::str::FromStr;

use ::zenoh::Wait;
use ::zenoh::config::EndPoint;
use ::zenoh::handlers::{RingChannel, RingChannelHandler};
use ::zenoh::pubsub::{Publisher, Subscriber};
use ::zenoh::sample::Sample;
use ::zenoh::{Config, Session};
use tracker_core::radio::RADIO_PAYLOAD_LEN;
use tracker_core::robot::{ErrorType, RadioPacket, TeamRadio};

use crate::error::ZenohRadioError;
use crate::keys;

/// Frames the subscriber keeps for a slow reader by default: at 10 frames a second from
/// each of 14 teammates, about half a second's worth.
pub const DEFAULT_QUEUE: usize = 64;

/// Where a robot's zenoh peer listens and connects, and for which team.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ZenohRadioConfig {
    /// The team's name: one key-expression chunk (see [`keys::check_team`]).
    pub team: String,
    /// This robot's radio id, 1..=15; its own frames are not received back.
    pub robot_id: u8,
    /// Endpoints to connect to, e.g. `tcp/192.0.2.10:7447`.
    pub connect: Vec<String>,
    /// Endpoints to listen on, e.g. `tcp/0.0.0.0:7447`; none means the peer only
    /// connects out.
    pub listen: Vec<String>,
    /// Find peers by UDP multicast on the local network as well.
    pub multicast_scouting: bool,
    /// Received frames kept until read; when full the oldest is dropped.
    pub queue: usize,
}

impl ZenohRadioConfig {
    /// A peer of `team` with no endpoints yet, multicast scouting off and the default
    /// queue.
    pub fn new(team: impl Into<String>, robot_id: u8) -> Self {
        ZenohRadioConfig {
            team: team.into(),
            robot_id,
            connect: Vec::new(),
            listen: Vec::new(),
            multicast_scouting: false,
            queue: DEFAULT_QUEUE,
        }
    }

    /// The zenoh configuration this radio opens with: peer mode, exactly the given
    /// endpoints, multicast scouting as asked, then `settings` (zenoh config keys and
    /// JSON5 values, e.g. `("transport/link/tls/root_ca_certificate", "\"ca.pem\"")`).
    pub fn zenoh_config(&self, settings: &[(&str, &str)]) -> Result<Config, ZenohRadioError> {
        keys::check_team(&self.team)?;
        keys::check_robot_id(self.robot_id)?;
        if self.queue == 0 {
            return Err(ZenohRadioError::EmptyQueue);
        }
        // Parse each endpoint on its own first, so the error names the one at fault
        // rather than the whole list.
        for endpoint in self.connect.iter().chain(&self.listen) {
            EndPoint::from_str(endpoint).map_err(|source| ZenohRadioError::EndpointRejected {
                endpoint: endpoint.clone(),
                source,
            })?;
        }
        let mut config = Config::default();
        insert(&mut config, "mode", "\"peer\"")?;
        insert(&mut config, "connect/endpoints", &json_list(&self.connect))?;
        // Set even when empty: zenoh's default would listen on every interface.
        insert(&mut config, "listen/endpoints", &json_list(&self.listen))?;
        let multicast = if self.multicast_scouting {
            "true"
        } else {
            "false"
        };
        insert(&mut config, "scouting/multicast/enabled", multicast)?;
        for (key, value) in settings {
            insert(&mut config, key, value)?;
        }
        Ok(config)
    }
}

fn insert(config: &mut Config, key: &str, value: &str) -> Result<(), ZenohRadioError> {
    config
        .insert_json5(key, value)
        .map_err(|source| ZenohRadioError::Config {
            key: key.to_owned(),
            source,
        })
}

/// A JSON array of strings, quoted and escaped as JSON requires.
fn json_list(items: &[String]) -> String {
    serde_json::Value::from(items.to_vec()).to_string()
}

/// What a [`ZenohRadio`] has carried.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ZenohRadioStats {
    /// Frames published.
    pub sent: u64,
    /// Teammates' frames handed to the caller.
    pub received: u64,
    /// Samples on the team's keys skipped for a key that names no robot or a payload
    /// that is not 16 bytes.
    pub malformed: u64,
}

/// A robot's team radio over a zenoh peer session.
pub struct ZenohRadio {
    team: String,
    robot_id: u8,
    key: String,
    // Declared once: a put on a declared publisher skips the per-call key resolution.
    publisher: Publisher<'static>,
    subscriber: Subscriber<RingChannelHandler<Sample>>,
    // Kept last so the publisher and subscriber are undeclared before the session
    // closes (fields drop in order).
    session: Session,
    stats: ZenohRadioStats,
    warned_malformed: bool,
}

impl ZenohRadio {
    /// Opens a peer session as `config` says and declares the robot's publisher and
    /// its team's subscriber. A connect endpoint nobody answers on yet does not fail:
    /// zenoh keeps retrying it in the background, so the robots can start in any order.
    /// A listen endpoint that cannot be bound, or a protocol this build lacks, does.
    pub fn open(config: &ZenohRadioConfig) -> Result<Self, ZenohRadioError> {
        Self::open_with_settings(config, &[])
    }

    /// [`ZenohRadio::open`] with extra zenoh settings (TLS certificates, access
    /// control), applied after the radio's own: see [`ZenohRadioConfig::zenoh_config`].
    pub fn open_with_settings(
        config: &ZenohRadioConfig,
        settings: &[(&str, &str)],
    ) -> Result<Self, ZenohRadioError> {
        let zenoh_config = config.zenoh_config(settings)?;
        let key = keys::key_expression(&config.team, config.robot_id)?;
        let team_key = keys::subscription_key(&config.team)?;
        let session = ::zenoh::open(zenoh_config)
            .wait()
            .map_err(ZenohRadioError::Open)?;
        let publisher = session
            .declare_publisher(key.clone())
            .wait()
            .map_err(|source| ZenohRadioError::Declare {
                what: "publisher",
                key: key.clone(),
                source,
            })?;
        // A ring rather than a FIFO: a control loop that falls behind loses the oldest
        // frames, as a radio turret's buffer does, and never blocks zenoh's threads.
        let subscriber = session
            .declare_subscriber(team_key.clone())
            .with(RingChannel::new(config.queue))
            .wait()
            .map_err(|source| ZenohRadioError::Declare {
                what: "subscriber",
                key: team_key,
                source,
            })?;
        tracing::info!(
            team = %config.team,
            robot = config.robot_id,
            zid = %session.zid(),
            "zenoh radio open"
        );
        Ok(ZenohRadio {
            team: config.team.clone(),
            robot_id: config.robot_id,
            key,
            publisher,
            subscriber,
            session,
            stats: ZenohRadioStats::default(),
            warned_malformed: false,
        })
    }

    pub fn stats(&self) -> ZenohRadioStats {
        self.stats
    }

    /// The key this robot publishes on.
    pub fn key(&self) -> &str {
        &self.key
    }

    pub fn robot_id(&self) -> u8 {
        self.robot_id
    }

    pub fn team(&self) -> &str {
        &self.team
    }

    /// The frame in `sample`, or None for one to skip (own frame, malformed).
    fn frame(&mut self, sample: &Sample) -> Option<RadioPacket> {
        let key = sample.key_expr().as_str();
        let bytes = sample.payload().to_bytes();
        let from = keys::parse_sender(&self.team, key);
        let payload = <[u8; RADIO_PAYLOAD_LEN]>::try_from(bytes.as_ref()).ok();
        match (from, payload) {
            (Some(from), _) if from == self.robot_id => None,
            (Some(from), Some(payload)) => Some(RadioPacket { from, payload }),
            _ => {
                self.stats.malformed += 1;
                // Once at WARN: a misconfigured sender repeats at its frame rate, and
                // the count in stats() tells the rest.
                if self.warned_malformed {
                    tracing::debug!(key, len = bytes.len(), "malformed radio sample skipped");
                } else {
                    self.warned_malformed = true;
                    tracing::warn!(
                        key,
                        len = bytes.len(),
                        "malformed radio sample skipped (expected khepera-tracker/<team>/robot/<1..=15>/frame \
                         and 16 bytes); further ones are only counted"
                    );
                }
                None
            }
        }
    }
}

impl std::fmt::Debug for ZenohRadio {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ZenohRadio")
            .field("key", &self.key)
            .field("zid", &self.session.zid().to_string())
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl ErrorType for ZenohRadio {
    type Error = ZenohRadioError;
}

impl TeamRadio for ZenohRadio {
    fn send_radio(&mut self, payload: &[u8; RADIO_PAYLOAD_LEN]) -> Result<(), Self::Error> {
        self.publisher
            .put(payload.to_vec())
            .wait()
            .map_err(ZenohRadioError::Put)?;
        self.stats.sent += 1;
        Ok(())
    }

    fn receive_radio(&mut self) -> Result<Option<RadioPacket>, Self::Error> {
        while let Some(sample) = self
            .subscriber
            .handler()
            .try_recv()
            .map_err(ZenohRadioError::Receive)?
        {
            if let Some(packet) = self.frame(&sample) {
                self.stats.received += 1;
                return Ok(Some(packet));
            }
        }
        Ok(None)
    }
}
