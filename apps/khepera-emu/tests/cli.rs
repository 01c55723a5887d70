//! The emulator's command line: the ports it announces, what it serves, the truth it
//! writes.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use hal_khepera::{KheperaConfig, KheperaRobot, LinkConfig, SerialTransport};
use run_record::{Entry, Header, RecordReader, Source, Truth};
use tracker_core::robot::{LinearCamera, WheelCommand, Wheels};
use tracker_core::time::{Span, Time};

const BIN: &str = env!("CARGO_BIN_EXE_khepera-emu");

/// Starts the binary at 115 200 baud with `args` and `--truth truth`, and reads the
/// two robots' port paths it announces (robot 1 first).
fn spawn_emulator(args: &[&str], truth: &std::path::Path) -> (Child, Vec<String>) {
    let mut child = Command::new(BIN)
        .args(["--baud", "115200", "--log-level", "warn"])
        .args(args)
        .arg("--truth")
        .arg(truth)
        .stdout(Stdio::piped())
        .stdin(Stdio::null())
        .spawn()
        .expect("the binary starts");
    let stdout = child.stdout.take().expect("piped stdout");
    let lines: Vec<String> = BufReader::new(stdout)
        .lines()
        .take(2)
        .map(|l| l.expect("a line"))
        .collect();
    assert!(lines[0].starts_with("robot 1: /"), "{lines:?}");
    assert!(lines[1].starts_with("robot 2: /"), "{lines:?}");
    let paths = lines
        .iter()
        .map(|l| l.split_once(": ").expect("robot N: PATH").1.to_string())
        .collect();
    (child, paths)
}

/// The driver connected to an announced port.
fn connect(path: &str) -> KheperaRobot<SerialTransport> {
    let transport = SerialTransport::open(path, 115_200).expect("the pty opens");
    let config = KheperaConfig {
        link: LinkConfig {
            baud: 115_200,
            ..LinkConfig::default()
        },
        ..KheperaConfig::default()
    };
    KheperaRobot::connect(transport, config).expect("the robot answers")
}

/// The truth record as the file holds it now: its header once the world started, its
/// samples, and whether it was ended.
fn truth_now(path: &std::path::Path) -> (Option<Header>, Vec<Truth>, bool) {
    let Ok(mut reader) = RecordReader::open(path) else {
        return (None, Vec::new(), false);
    };
    let Ok(header) = reader.header() else {
        return (None, Vec::new(), false);
    };
    let mut samples = Vec::new();
    while let Ok(Some(entry)) = reader.next_entry() {
        if let Entry::Truth(truth) = entry {
            samples.push(truth);
        }
    }
    let ended = reader.end().is_some();
    (Some(header), samples, ended)
}

#[test]
fn cli_announces_the_ports_serves_them_and_writes_the_truth() {
    let truth = std::env::temp_dir().join(format!("khepera-emu-truth-{}.bin", std::process::id()));
    let (mut child, paths) =
        spawn_emulator(&["--duration", "1.5", "--seed", "3", "--start-now"], &truth);
    let mut robot = connect(&paths[1]);
    robot.read_scan().expect("a scan");
    drop(robot);
    let status = child.wait().expect("the binary ends");
    assert!(status.success(), "{status:?}");
    let (header, samples, ended) = truth_now(&truth);
    let _ = std::fs::remove_file(&truth);
    let header = header.expect("the truth's header");
    assert!(
        matches!(header.source, Source::EmulatorTruth { .. }),
        "{header:?}"
    );
    assert_eq!(header.robot_ids, [1, 2]);
    assert!(samples.len() >= 10, "about 15 samples in 1.5 s");
    assert!(ended, "a run to its duration ends its record");
}

#[test]
fn cli_world_waits_for_every_port_and_a_killed_emulator_keeps_its_truth() {
    let truth = std::env::temp_dir().join(format!(
        "khepera-emu-paused-truth-{}.bin",
        std::process::id()
    ));
    let (mut child, paths) = spawn_emulator(&[], &truth);
    // One robot driving is not enough: the world stays at time 0 (a margin of
    // several truth periods). Connecting alone does not start it.
    let mut first = connect(&paths[0]);
    let mut second = connect(&paths[1]);
    // The binary's world thread runs on the wall clock, in another process: only
    // waiting on that clock shows that it does not start (three truth periods).
    first.pause(Span::from_millis(300)).expect("a pause");
    assert!(truth_now(&truth).1.is_empty(), "started by a connection");
    // The first robot obeys its own command at once, as a robot does: only the
    // target (and the truth, which starts with it) waits for the second.
    let before = first.read_encoders().expect("H");
    first
        .set_wheel_speeds(WheelCommand { left: 5, right: 5 })
        .expect("D");
    first.pause(Span::from_millis(500)).expect("a pause");
    let after = first.read_encoders().expect("H");
    assert!(
        after.left - before.left > 100 && after.right - before.right > 100,
        "the wheels turned: {before:?} -> {after:?}"
    );
    first.stop().expect("D");
    assert!(
        truth_now(&truth).0.is_none(),
        "no header, no sample while the target waits"
    );
    assert!(
        child.try_wait().expect("status").is_none(),
        "stdin closed, and it runs on"
    );
    second.stop().expect("D");
    let deadline = Instant::now() + Duration::from_secs(10);
    while truth_now(&truth).1.len() < 4 && Instant::now() < deadline {
        // Polling another process's file: the wall clock is the only one it shares.
        std::thread::sleep(Duration::from_millis(50));
    }
    // Killed without a chance to clean up: the samples written so far are there.
    child.kill().expect("killed");
    let _ = child.wait();
    drop((first, second));
    let (header, samples, ended) = truth_now(&truth);
    let _ = std::fs::remove_file(&truth);
    assert!(samples.len() >= 4, "{samples:?}");
    assert!(!ended, "killed, it could not end its record");
    let Some(Source::EmulatorTruth { world_start }) = header.map(|h| h.source) else {
        panic!("the truth's header")
    };
    assert_eq!(samples[0].time, world_start);
    assert!(
        samples
            .windows(2)
            .all(|w| w[1].time - w[0].time == Span::from_millis(100)),
        "a sample per 0.1 s of world time from 0"
    );
    // The trackers' clock: the world started within the last ten seconds.
    let now_s = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .expect("after 1970")
        .as_secs_f64()
        - tracker_core::time::ROBOT_CLOCK_EPOCH_UNIX_S as f64;
    let age = now_s - (world_start - Time::ZERO).as_secs_f64();
    assert!(age > 0.0 && age < 10.0, "started {age} s ago");
}

#[test]
fn cli_bad_arguments_exit_2_naming_the_problem() {
    let run = |args: &[&str]| {
        let out = Command::new(BIN)
            .args(args)
            .stdin(Stdio::null())
            .output()
            .expect("the binary runs");
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    for (args, names) in [
        (&["--scenario", "nope"][..], "nope"),
        (
            &["--config", "/nonexistent/scenario.toml"][..],
            "nonexistent",
        ),
        (&["--baud", "1234"][..], "1234"),
        (&["--garble", "1.5"][..], "garble"),
        (&["--duration=-1"][..], "duration"),
        (&["--log-level", "=bad=["][..], "log level"),
        (&["--bogus"][..], "bogus"),
    ] {
        let (code, stderr) = run(args);
        assert_eq!(code, Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(names), "{args:?}: {stderr}");
    }
}
