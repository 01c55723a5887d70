//! The emulator's command line: the ports it announces, what it serves, the truth it
//! writes.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use hal_khepera::{KheperaConfig, KheperaRobot, LinkConfig, SerialTransport};
use tracker_core::robot::{LinearCamera, Wheels};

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

/// Truth rows (after the header) in the file now.
fn truth_rows(path: &std::path::Path) -> Vec<String> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .skip(1)
        .map(str::to_string)
        .collect()
}

#[test]
fn cli_announces_the_ports_serves_them_and_writes_the_truth() {
    let truth = std::env::temp_dir().join(format!("khepera-emu-truth-{}.csv", std::process::id()));
    let (mut child, paths) =
        spawn_emulator(&["--duration", "1.5", "--seed", "3", "--start-now"], &truth);
    let mut robot = connect(&paths[1]);
    robot.read_scan().expect("a scan");
    drop(robot);
    let status = child.wait().expect("the binary ends");
    assert!(status.success(), "{status:?}");
    let csv = std::fs::read_to_string(&truth).expect("the truth file");
    let _ = std::fs::remove_file(&truth);
    let mut rows = csv.lines();
    assert_eq!(
        rows.next(),
        Some(
            "time_s,clock_s,target_x_m,target_y_m,r1_x_m,r1_y_m,r1_heading_rad,r1_in_view,\
             r2_x_m,r2_y_m,r2_heading_rad,r2_in_view"
        )
    );
    assert!(rows.count() >= 10, "about 15 samples in 1.5 s");
}

#[test]
fn cli_world_waits_for_every_port_and_a_killed_emulator_keeps_its_truth() {
    let truth = std::env::temp_dir().join(format!(
        "khepera-emu-paused-truth-{}.csv",
        std::process::id()
    ));
    let (mut child, paths) = spawn_emulator(&[], &truth);
    // One robot driving is not enough: the world stays at time 0 (a margin of
    // several truth periods). Connecting alone does not start it.
    let mut first = connect(&paths[0]);
    let mut second = connect(&paths[1]);
    std::thread::sleep(Duration::from_millis(300));
    assert!(truth_rows(&truth).is_empty(), "started by a connection");
    first.stop().expect("D");
    std::thread::sleep(Duration::from_millis(500));
    assert!(
        truth_rows(&truth).is_empty(),
        "no sample while the world waits"
    );
    assert!(
        child.try_wait().expect("status").is_none(),
        "stdin closed, and it runs on"
    );
    second.stop().expect("D");
    let deadline = Instant::now() + Duration::from_secs(10);
    while truth_rows(&truth).len() < 4 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    // Killed without a chance to clean up: the rows written so far are there.
    child.kill().expect("killed");
    let _ = child.wait();
    drop((first, second));
    let rows = truth_rows(&truth);
    let _ = std::fs::remove_file(&truth);
    assert!(rows.len() >= 4, "{rows:?}");
    let column = |k: usize| -> Vec<f64> {
        rows.iter()
            .map(|r| {
                r.split(',')
                    .nth(k)
                    .and_then(|t| t.parse().ok())
                    .expect("a number")
            })
            .collect()
    };
    let (times, clocks) = (column(0), column(1));
    assert_eq!(times[0], 0.0);
    assert!(
        times.windows(2).all(|w| (w[1] - w[0] - 0.1).abs() < 1e-9),
        "a row per 0.1 s of world time from 0: {times:?}"
    );
    // The trackers' clock: world time plus when the world started, which was
    // within the last ten seconds.
    let now_s = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .expect("after 1970")
        .as_secs_f64()
        - tracker_core::time::ROBOT_CLOCK_EPOCH_UNIX_S as f64;
    let age = now_s - clocks[0];
    assert!(age > 0.0 && age < 10.0, "started {age} s ago: {clocks:?}");
    for (time, clock) in times.iter().zip(&clocks) {
        assert!((clock - clocks[0] - time).abs() < 1e-5, "{time} {clock}");
    }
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
