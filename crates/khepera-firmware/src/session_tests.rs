use super::*;
use hal_sim::TeamWorld as _;
use team_file::Team;

fn world() -> World {
    let scenario = Team::built_in("paper-simulation").expect("built-in scenario");
    scenario.build_world(scenario.seed).expect("valid world")
}

fn bytes(outputs: &[Output]) -> Vec<u8> {
    outputs
        .iter()
        .flat_map(|o| match o {
            Output::Bytes(b) => b.clone(),
            _ => Vec::new(),
        })
        .collect()
}

fn versions() -> Vec<u8> {
    b"b,5.02,5.01\r\n".to_vec()
}

/// A session with one scripted fault on reply 1 (reply 0 is a clean `B`).
fn faulted(fault: Fault) -> (Session, World, Vec<Output>) {
    let mut world = world();
    let mut session = Session::new(FaultConfig::scripted(vec![(1, fault)]), 0);
    let clean = session.receive(b"B\n", &mut world, 0);
    assert_eq!(clean, [Output::Bytes(versions())]);
    let outputs = session.receive(b"H\n", &mut world, 0);
    (session, world, outputs)
}

fn position() -> Vec<u8> {
    Reply::Position { left: 0, right: 0 }.encode()
}

#[test]
fn lines_split_across_calls_are_joined() {
    let mut world = world();
    let mut session = Session::new(FaultConfig::default(), 0);
    assert!(session.receive(b"", &mut world, 0).is_empty());
    assert!(session.receive(b"D,1", &mut world, 0).is_empty());
    assert!(session.receive(b"0,-", &mut world, 0).is_empty());
    let out = session.receive(b"10\nH", &mut world, 0);
    assert_eq!(bytes(&out), b"d\r\n");
    assert_eq!(world.command(0).left, 10);
    assert_eq!(world.command(0).right, -10);
    assert_eq!(bytes(&session.receive(b"\n", &mut world, 0)), position());
}

#[test]
fn cr_lf_lf_and_cr_each_end_one_line() {
    let mut world = world();
    let mut session = Session::new(FaultConfig::default(), 0);
    let out = session.receive(b"B\r\nB\nB\r\r\n\nB\r", &mut world, 0);
    assert_eq!(out.len(), 4, "empty lines get no reply");
    assert!(out.iter().all(|o| *o == Output::Bytes(versions())));
    assert_eq!(session.replies(), 4);
}

#[test]
fn overlong_lines_are_discarded_with_one_error() {
    let mut world = world();
    let mut session = Session::new(FaultConfig::default(), 0);
    let long = vec![b'D'; MAX_LINE_LEN + 100];
    assert!(session.receive(&long, &mut world, 0).is_empty());
    let out = session.receive(b"\nB\n", &mut world, 0);
    let mut expected = Reply::Error(PROTOCOL_ERROR_TEXT.into()).encode();
    expected.extend(versions());
    assert_eq!(bytes(&out), expected);
}

#[test]
fn garble_flips_bytes_but_keeps_the_line_end() {
    let (_, _, out) = faulted(Fault::Garble);
    let [Output::Bytes(line)] = out.as_slice() else {
        panic!("one line expected: {out:?}");
    };
    let clean = position();
    assert_eq!(line.len(), clean.len());
    assert!(line.ends_with(b"\r\n"));
    assert_eq!(line[0], clean[0] ^ 0x80);
    assert!(Reply::parse(line).is_err());
}

#[test]
fn drop_sends_nothing_but_the_command_runs() {
    let mut world = world();
    let mut session = Session::new(FaultConfig::scripted(vec![(0, Fault::Drop)]), 0);
    assert!(session.receive(b"D,5,5\n", &mut world, 0).is_empty());
    assert_eq!(world.command(0).left, 5);
    assert_eq!(bytes(&session.receive(b"H\n", &mut world, 0)), position());
}

#[test]
fn stall_waits_then_replies() {
    let pause = Duration::from_millis(300);
    let (_, _, out) = faulted(Fault::Stall(pause));
    assert_eq!(out, [Output::Stall(pause), Output::Bytes(position())]);
}

#[test]
fn partial_sends_the_first_half_without_the_line_end() {
    let (_, _, out) = faulted(Fault::Partial);
    let clean = position();
    assert_eq!(out, [Output::Bytes(clean[..clean.len() / 2].to_vec())]);
}

#[test]
fn interleave_sends_a_stale_line_first() {
    let (_, _, out) = faulted(Fault::Interleave);
    assert_eq!(
        out,
        [Output::Bytes(versions()), Output::Bytes(position())],
        "the previous reply, then the real one"
    );
    // When the previous reply would answer the command, another stale line is used.
    let mut world = world();
    let mut session = Session::new(FaultConfig::scripted(vec![(1, Fault::Interleave)]), 0);
    session.receive(b"H\n", &mut world, 0);
    let out = session.receive(b"H\n", &mut world, 0);
    let [Output::Bytes(stale), Output::Bytes(real)] = out.as_slice() else {
        panic!("two lines expected: {out:?}");
    };
    let stale = Reply::parse(stale).expect("a well-formed stale line");
    assert!(!stale.answers(&Command::ReadPosition), "{stale:?}");
    assert_eq!(*real, position());
}

#[test]
fn command_not_found_replaces_the_reply_and_skips_the_command() {
    let mut world = world();
    let mut session = Session::new(FaultConfig::scripted(vec![(0, Fault::CommandNotFound)]), 0);
    let out = session.receive(b"D,5,5\n", &mut world, 0);
    assert_eq!(bytes(&out), b"Command not found\r\n");
    assert_eq!(world.command(0).left, 0);
}

#[test]
fn close_ends_the_session() {
    let (mut session, mut world, out) = faulted(Fault::Close);
    assert_eq!(out, [Output::Close]);
    assert!(session.is_closed());
    assert!(session.receive(b"B\n", &mut world, 0).is_empty());
}

#[test]
fn close_after_replies_counts_from_zero() {
    let mut world = world();
    let config = FaultConfig {
        close_after_replies: Some(2),
        ..FaultConfig::default()
    };
    let mut session = Session::new(config, 0);
    let out = session.receive(b"B\nB\nB\nB\n", &mut world, 0);
    assert_eq!(
        out,
        [
            Output::Bytes(versions()),
            Output::Bytes(versions()),
            Output::Close
        ]
    );
}

#[test]
fn random_faults_repeat_with_the_seed() {
    let config = FaultConfig {
        garble_probability: 0.2,
        drop_probability: 0.2,
        stall_probability: 0.2,
        stall_ms: 5,
        seed: 3,
        ..FaultConfig::default()
    };
    let run = || {
        let mut world = world();
        let mut session = Session::new(config.clone(), 1);
        session.receive(&b"B\n".repeat(200), &mut world, 1)
    };
    let first = run();
    assert_eq!(first, run());
    let clean = first
        .iter()
        .filter(|o| **o == Output::Bytes(versions()))
        .count();
    // About two thirds come through intact: neither dropped (0.2) nor garbled (0.8 * 0.8 * 0.2).
    assert!((60..160).contains(&clean), "{clean} clean replies");
    assert!(first.iter().any(|o| matches!(o, Output::Stall(_))));
}
