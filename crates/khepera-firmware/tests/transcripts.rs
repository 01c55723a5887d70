//! Every request of the public-source corpus (crates/khepera-protocol/tests/
//! transcripts, sources in docs/protocol.md) gets from the emulator a reply of the
//! shape the source shows: same letter, sub-letter and field count, the same error
//! text, or text lines that start the same way. Exchanges marked `@ differs:` are the
//! documented places where a simulator or one client disagrees with the rest.

use hal_sim::TeamWorld as _;
use khepera_firmware::faults::FaultConfig;
use khepera_firmware::session::{Output, Session};
use khepera_protocol::transcript::{self, reply_shape, text_shape};
use team_file::Team;

fn corpus() -> Vec<(&'static str, transcript::Exchange)> {
    transcript::corpus().unwrap_or_else(|(name, e)| panic!("{name}: {e}"))
}

/// The bytes a session asks its port to send.
fn bytes_of(outputs: Vec<Output>) -> Vec<u8> {
    outputs
        .into_iter()
        .flat_map(|output| match output {
            Output::Bytes(bytes) => bytes,
            _ => Vec::new(),
        })
        .collect()
}

/// What a freshly powered robot sends back to one line, as lines without CR LF.
fn emulated(request: &str) -> Vec<String> {
    let scenario = Team::built_in("paper-simulation").expect("built in");
    let mut world = scenario.build_world(1).expect("a world");
    let mut session = Session::new(FaultConfig::default(), 0);
    let bytes = bytes_of(session.receive(format!("{request}\n").as_bytes(), &mut world, 0));
    let text = String::from_utf8(bytes).expect("the emulator sends ASCII");
    assert!(
        text.ends_with("\r\n"),
        "{request}: {text:?} does not end in CR LF"
    );
    text.split("\r\n")
        .filter(|line| !line.is_empty())
        .map(str::to_string)
        .collect()
}

#[test]
fn every_request_gets_a_reply_of_the_shape_its_source_shows() {
    let mut checked = 0;
    let mut differ = 0;
    for (name, exchange) in corpus() {
        let at = format!("{name}:{}", exchange.line);
        let Some(request) = &exchange.request else {
            continue;
        };
        if exchange.differs.is_some() {
            differ += 1;
            continue;
        }
        let lines = emulated(request);
        match &exchange.reply {
            Some(reply) => {
                assert_eq!(lines.len(), 1, "{at}: {request:?} answered by {lines:?}");
                assert_eq!(
                    reply_shape(&lines[0]),
                    reply_shape(reply),
                    "{at}: {request:?} answered {:?}, the source shows {reply:?}",
                    lines[0]
                );
            }
            None => {
                let shapes: Vec<&str> = lines.iter().map(|l| text_shape(l)).collect();
                let expected: Vec<&str> = exchange.text.iter().map(|l| text_shape(l)).collect();
                assert_eq!(shapes, expected, "{at}: {request:?}");
            }
        }
        checked += 1;
    }
    assert!(checked >= 90, "{checked} requests checked");
    assert!(differ <= 10, "{differ} exchanges marked as differing");
}

#[test]
fn the_power_up_banner_is_the_one_the_faq_shows() {
    let faq = corpus()
        .into_iter()
        .find(|(name, x)| *name == "khepera-faq.txt" && x.request.is_none())
        .expect("the FAQ's banner");
    let scenario = Team::built_in("paper-simulation").expect("built in");
    let mut world = scenario.build_world(1).expect("a world");
    let mut session = Session::new(FaultConfig::default(), 0);
    let bytes = bytes_of(session.power_up(&mut world, 0));
    let text = String::from_utf8(bytes).expect("ASCII");
    let lines: Vec<&str> = text.split("\r\n").filter(|l| !l.is_empty()).collect();
    assert_eq!(lines, faq.1.text);
}
