//! Zenoh radios talking over TCP on the loopback interface.
#![cfg(feature = "zenoh")]

use std::time::{Duration, Instant};

use hal_net::{ZenohRadio, ZenohRadioConfig, ZenohRadioError};
use tracker_core::robot::{self, ErrorKind, RadioPacket, TeamRadio};
use zenoh::Wait;

/// How long discovery and the first frames may take before the test gives up.
const DEADLINE: Duration = Duration::from_secs(10);

/// A port nothing listens on now: bound by the OS's choice, then released for zenoh.
fn free_port() -> u16 {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind a free port");
    listener.local_addr().expect("local address").port()
}

fn config(team: &str, id: u8, listen: &[String], connect: &[String]) -> ZenohRadioConfig {
    ZenohRadioConfig {
        listen: listen.to_vec(),
        connect: connect.to_vec(),
        ..ZenohRadioConfig::new(team, id)
    }
}

fn payload(marker: u8) -> [u8; 16] {
    let mut payload = [marker; 16];
    payload[0] = 0xA5;
    payload
}

fn drain(radio: &mut ZenohRadio) -> Vec<RadioPacket> {
    std::iter::from_fn(|| radio.receive_radio().expect("receive")).collect()
}

/// Polls `step` until it returns true or the deadline passes.
fn poll_until(what: &str, mut step: impl FnMut() -> bool) {
    let start = Instant::now();
    while !step() {
        assert!(start.elapsed() < DEADLINE, "timed out waiting for {what}");
        // The one place a test sleeps: zenoh delivers on its own threads over a real
        // socket, so there is no clock to step; a short pause keeps the poll from
        // spinning a core while the peers discover each other.
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn teammates_exchange_frames_and_nothing_else() {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let at = std::slice::from_ref(&endpoint);
    let mut red1 = ZenohRadio::open(&config("red", 1, at, &[])).expect("open red 1");
    let mut red2 = ZenohRadio::open(&config("red", 2, &[], at)).expect("open red 2");
    let mut other3 = ZenohRadio::open(&config("other", 3, &[], at)).expect("open other 3");
    // A zenoh peer does not forward between two others, so other 4 listens too: red 1
    // gossips its address to other 3, which then connects to it directly. Its frames
    // reaching other 4 show the other team's traffic is on the wire next to red's.
    let other4_at = format!("tcp/127.0.0.1:{}", free_port());
    let mut other4 = ZenohRadio::open(&config("other", 4, &[other4_at], at)).expect("open other 4");
    assert_eq!(red1.key(), "khepera-tracker/red/robot/1/frame");

    let (from_red1, from_red2, from_other) = (payload(1), payload(2), payload(3));
    let mut red1_got = Vec::new();
    let mut red2_got = Vec::new();
    let mut other4_got = Vec::new();
    // Keep publishing: frames sent before the peers have found each other are lost.
    poll_until("both directions and the other team's link", || {
        red1.send_radio(&from_red1).expect("send red 1");
        red2.send_radio(&from_red2).expect("send red 2");
        other3.send_radio(&from_other).expect("send other 3");
        red1_got.extend(drain(&mut red1));
        red2_got.extend(drain(&mut red2));
        other4_got.extend(drain(&mut other4));
        let heard = |got: &[RadioPacket], from: u8, payload: [u8; 16]| {
            got.contains(&RadioPacket { from, payload })
        };
        heard(&red2_got, 1, from_red1)
            && heard(&red1_got, 2, from_red2)
            && heard(&other4_got, 3, from_other)
    });
    // A few more rounds after the links are up, so a leak would have had time to show.
    for _ in 0..10 {
        red1.send_radio(&from_red1).expect("send red 1");
        red2.send_radio(&from_red2).expect("send red 2");
        other3.send_radio(&from_other).expect("send other 3");
        std::thread::sleep(Duration::from_millis(20));
        red1_got.extend(drain(&mut red1));
        red2_got.extend(drain(&mut red2));
        other4_got.extend(drain(&mut other4));
    }
    let only = |got: &[RadioPacket], from: u8, payload: [u8; 16]| {
        got.iter()
            .all(|packet| *packet == RadioPacket { from, payload })
    };
    assert!(only(&red1_got, 2, from_red2), "red 1 got {red1_got:?}");
    assert!(only(&red2_got, 1, from_red1), "red 2 got {red2_got:?}");
    assert!(
        only(&other4_got, 3, from_other),
        "other 4 got {other4_got:?}"
    );
    assert!(drain(&mut other3).is_empty(), "other 3 heard itself or red");
    for radio in [&red1, &red2, &other3, &other4] {
        assert_eq!(radio.stats().malformed, 0, "{radio:?}");
    }
    assert_eq!(red1.stats().received, red1_got.len() as u64);
    assert!(red1.stats().sent >= 11);

    // A sender that is no robot of ours: 15 bytes raw on the team's key, to red 1,
    // the one peer it connects to.
    let raw_config = config("red", 3, &[], at)
        .zenoh_config(&[])
        .expect("raw session config");
    let raw = zenoh::open(raw_config).wait().expect("open raw session");
    poll_until("the 15-byte sample to be counted", || {
        raw.put("khepera-tracker/red/robot/3/frame", vec![0u8; 15])
            .wait()
            .expect("raw put");
        let packets = drain(&mut red1);
        assert!(packets.iter().all(|p| p.from == 2), "{packets:?}");
        red1.stats().malformed > 0
    });
    raw.close().wait().expect("close raw session");
}

#[test]
fn configs_zenoh_would_reject_are_refused_before_opening() {
    let error = ZenohRadio::open(&config("red", 1, &["nonsense".into()], &[]))
        .expect_err("an endpoint without a protocol");
    assert!(
        matches!(&error, ZenohRadioError::EndpointRejected { endpoint, .. } if endpoint == "nonsense"),
        "{error:?}"
    );
    assert!(error.to_string().contains("\"nonsense\""), "{error}");
    assert_eq!(robot::Error::kind(&error), ErrorKind::InvalidArgument);

    let error = ZenohRadio::open(&config("red/blue", 1, &[], &[])).expect_err("bad team");
    assert!(
        matches!(error, ZenohRadioError::BadTeam { .. }),
        "{error:?}"
    );
    let error = ZenohRadio::open(&config("red", 0, &[], &[])).expect_err("bad id");
    assert!(matches!(error, ZenohRadioError::BadRobotId(0)), "{error:?}");
    let error = ZenohRadio::open(&ZenohRadioConfig {
        queue: 0,
        ..ZenohRadioConfig::new("red", 1)
    })
    .expect_err("empty queue");
    assert!(matches!(error, ZenohRadioError::EmptyQueue), "{error:?}");

    let error = ZenohRadio::open_with_settings(
        &ZenohRadioConfig::new("red", 1),
        &[("transport/link/tls/no_such_setting", "true")],
    )
    .expect_err("an unknown setting");
    assert!(
        matches!(&error, ZenohRadioError::Config { key, .. } if key == "transport/link/tls/no_such_setting"),
        "{error:?}"
    );
}

#[test]
fn the_zenoh_config_has_exactly_the_given_endpoints() {
    let radio = ZenohRadioConfig {
        connect: vec!["tcp/127.0.0.1:7447".into(), "tcp/[::1]:7448".into()],
        ..ZenohRadioConfig::new("red", 1)
    };
    let zenoh_config = radio.zenoh_config(&[]).expect("valid");
    let connect = zenoh_config.get_json("connect/endpoints").expect("key");
    assert!(
        connect.contains("\"tcp/127.0.0.1:7447\"") && connect.contains("\"tcp/[::1]:7448\""),
        "{connect}"
    );
    let multicast = zenoh_config
        .get_json("scouting/multicast/enabled")
        .expect("key");
    assert_eq!(multicast, "false");
    assert_eq!(
        zenoh_config.get_json("listen/endpoints").expect("key"),
        "[]"
    );
    assert_eq!(zenoh_config.get_json("mode").expect("key"), "\"peer\"");
}

#[test]
fn teammates_exchange_frames_over_mutual_tls() {
    let certs = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/certs");
    let path = |file: &str| {
        serde_json::to_string(&format!("{certs}/{file}")).expect("a path as a JSON string")
    };
    let (ca, cert, key) = (path("ca.pem"), path("robot.pem"), path("robot-key.pem"));
    // Both ends present the same test certificate: mutual TLS checks each against the CA.
    let settings = [
        ("transport/link/tls/root_ca_certificate", ca.as_str()),
        ("transport/link/tls/listen_certificate", cert.as_str()),
        ("transport/link/tls/listen_private_key", key.as_str()),
        ("transport/link/tls/connect_certificate", cert.as_str()),
        ("transport/link/tls/connect_private_key", key.as_str()),
        ("transport/link/tls/enable_mtls", "true"),
    ];
    // "localhost", the name the certificate carries, for the connecting side to verify.
    let endpoint = format!("tls/localhost:{}", free_port());
    let at = std::slice::from_ref(&endpoint);
    let mut red1 =
        ZenohRadio::open_with_settings(&config("red", 1, at, &[]), &settings).expect("open red 1");
    let mut red2 =
        ZenohRadio::open_with_settings(&config("red", 2, &[], at), &settings).expect("open red 2");
    let frame = payload(9);
    poll_until("a frame over TLS", || {
        red1.send_radio(&frame).expect("send red 1");
        drain(&mut red2).contains(&RadioPacket {
            from: 1,
            payload: frame,
        })
    });

    // A peer that trusts the CA but has no certificate of its own is turned away.
    let mut stranger = ZenohRadio::open_with_settings(
        &config("red", 3, &[], at),
        &[("transport/link/tls/root_ca_certificate", ca.as_str())],
    )
    .expect("open the stranger: zenoh retries the refused link in the background");
    let start = Instant::now();
    while start.elapsed() < Duration::from_millis(1500) {
        red1.send_radio(&frame).expect("send red 1");
        assert!(
            drain(&mut stranger).is_empty(),
            "mutual TLS let a stranger in"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(
        drain(&mut red2).contains(&RadioPacket {
            from: 1,
            payload: frame
        }),
        "red 2 still hears red 1 meanwhile"
    );
}
