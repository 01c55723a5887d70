//! The team radio over the network.
//!
//! The Khepera II robots share 16-byte frames over their radio turrets; this crate
//! carries the same frames between robots (or their emulators and simulators) on
//! different machines, behind the same [`TeamRadio`](tracker_core::robot::TeamRadio)
//! trait, so the tracker does not know which link it runs on:
//!
//! - [`Degraded`] (always built) wraps any team radio and loses and delays the frames
//!   it receives, seeded and deterministic, to try the team on a worse link than the
//!   one at hand.
//! - `ZenohRadio` (feature `zenoh`) is a team radio over a [zenoh](https://zenoh.io)
//!   peer session.
//!
//! # Keys
//!
//! Robot `<id>` (1..=15, the ids the frames can carry) of team `<team>` publishes on
//! `khepera-tracker/<team>/robot/<id>/frame` and subscribes to
//! `khepera-tracker/<team>/robot/*/frame`, skipping its own frames. The team name is
//! one key chunk of ASCII letters, digits, `-`, `_` and `.` ([`keys::check_team`]), so
//! teams cannot read or write each other's keys by wildcard or by an extra `/`. A
//! sample on the team's keys that names no robot or does not carry exactly 16 bytes is
//! skipped and counted as malformed.
//!
//! # Defaults
//!
//! A `ZenohRadio` is a zenoh *peer* that listens and connects on exactly the endpoints
//! it is given (none by default, not zenoh's listen-on-every-interface) with multicast
//! scouting *off*: which machines form the team is written down, not discovered, and a
//! robot on a shared network does not announce itself. Gossip scouting is left as
//! zenoh has it, so peers that connect to one listener learn of each other's listen
//! endpoints and connect directly. A peer does not forward frames between two others:
//! in a team of more than two, every robot should listen on an endpoint the others can
//! reach (or all connect to a zenoh router), else two robots that only connect out to
//! the same listener never hear each other. The
//! subscriber keeps the newest `queue` frames and drops the oldest, as a radio turret's
//! buffer would, and publishing drops rather than blocks under congestion (zenoh's
//! default), so a slow control loop never stalls the network and vice versa.
//!
//! # Deploying across a network
//!
//! Plain `tcp/` endpoints are unauthenticated and unencrypted: fine on a lab's own
//! switch, not across a shared network. Zenoh has two tools for that, both set in its
//! configuration, shown below as zenoh configuration files (the keys are zenoh
//! 1.10's). `ZenohRadio::open_with_settings` takes the same settings as (key path,
//! JSON5 value) pairs, e.g. `("transport/link/tls/enable_mtls", "true")`; mode,
//! endpoints and scouting come from `ZenohRadioConfig`.
//!
//! **TLS.** Endpoints written `tls/host:port` run over TLS (this crate's `zenoh` feature
//! builds zenoh's TLS transport, rustls on ring). Under `transport/link/tls`, a
//! listening peer names its certificate and key with `listen_certificate` and
//! `listen_private_key` (file paths); a connecting peer trusts the CA in
//! `root_ca_certificate` (without it, the Mozilla roots) and checks that the
//! certificate names the host it dialled (`verify_name_on_connect`, on by default).
//! For mutual TLS, where each side checks the other's certificate, set `enable_mtls:
//! true` and give the connecting side its own `connect_certificate` and
//! `connect_private_key`; a peer without one is refused. The crate's
//! `tests/zenoh_loopback.rs` runs exactly this configuration.
//!
//! ```json5
//! {
//!   listen: { endpoints: ["tls/0.0.0.0:7447"] },
//!   transport: { link: { tls: {
//!     root_ca_certificate: "/etc/khepera/ca.pem",
//!     listen_certificate: "/etc/khepera/robot-3.pem",
//!     listen_private_key: "/etc/khepera/robot-3-key.pem",
//!     connect_certificate: "/etc/khepera/robot-3.pem",
//!     connect_private_key: "/etc/khepera/robot-3-key.pem",
//!     enable_mtls: true,
//!   } } },
//! }
//! ```
//!
//! **Access control.** The `access_control` section filters messages by where they come
//! from or go to: `subjects` describe remote peers by network `interfaces`, TLS
//! `cert_common_names` (with mutual TLS), `usernames` or `zids`; `rules` allow or deny
//! `messages` (`put`, `declare_subscriber`, ...) on `key_exprs`, per `flows`
//! (`ingress`, `egress`); `policies` tie rules to subjects; and `default_permission`
//! decides the rest. The rules apply on the peer that has them, so each robot (or the
//! router they meet at) carries its own. To confine a team's robots to the team's keys
//! (this example is not run by the tests):
//!
//! ```json5
//! {
//!   access_control: {
//!     enabled: true,
//!     default_permission: "deny",
//!     rules: [{
//!       id: "red team frames",
//!       permission: "allow",
//!       flows: ["ingress", "egress"],
//!       messages: ["put", "declare_subscriber"],
//!       key_exprs: ["khepera-tracker/red/**"],
//!     }],
//!     subjects: [{
//!       id: "red robots",
//!       interfaces: ["eth0"],
//!       cert_common_names: ["robot-1.red", "robot-2.red", "robot-3.red"],
//!     }],
//!     policies: [{ rules: ["red team frames"], subjects: ["red robots"] }],
//!   },
//! }
//! ```

pub mod degraded;
pub mod error;
pub mod keys;
#[cfg(feature = "zenoh")]
pub mod zenoh;

#[cfg(feature = "zenoh")]
pub use self::zenoh::{ZenohRadio, ZenohRadioConfig, ZenohRadioStats};
pub use degraded::{Degradation, DegradationError, Degraded, DegradedCounters};
pub use error::ZenohRadioError;
pub use keys::key_expression;
