//! The binary as a user meets it: exit codes, messages, and the files a run writes.

use std::path::Path;
use std::process::{Command, Output};

fn tracker_app(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tracker-app"))
        .args(args)
        .env_remove("RUST_LOG")
        .output()
        .expect("tracker-app starts")
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

const DEFAULT: &str = include_str!("../../../../scenarios/paper-simulation.toml");

fn write(dir: &Path, name: &str, text: &str) -> String {
    let path = dir.join(name);
    std::fs::write(&path, text).expect("write scenario");
    path.display().to_string()
}

#[test]
fn a_short_run_writes_its_outputs_and_the_config_reloads() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("run");
    let out_str = out.display().to_string();
    let output = tracker_app(&[
        "--backend",
        "sim",
        "--duration",
        "5",
        "--seed",
        "4",
        "--output",
        &out_str,
        "--csv",
        "--log-level",
        "warn",
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(stdout.contains("snapshot RMSE"), "{stdout}");
    // A simulated radio has no third party: nothing to warn about at warn level or in
    // the summary, and a log that is not a terminal gets no colour codes.
    assert!(!stdout.contains("WARNING"), "{stdout}");
    let log = stderr(&output);
    assert!(!log.contains("WARN"), "{log}");
    assert!(!log.contains('\u{1b}'), "{log}");
    let csv = std::fs::read_to_string(out.join("run.csv")).expect("run.csv");
    assert_eq!(csv.lines().count(), 5 * 20 + 2);
    let long = std::fs::read_to_string(out.join("run_long.csv")).expect("run_long.csv");
    assert_eq!(
        long.lines().count(),
        2 * (5 * 20 + 1) + 1,
        "a row per robot and tick"
    );
    let record = std::fs::read(out.join("record.bin")).expect("record.bin");
    let summary = std::fs::read_to_string(out.join("summary.json")).expect("summary.json");
    assert!(summary.contains("\"snapshot_rmse_over_bound\""));
    // Scoring the record again says what the run said (after the title line).
    let rescored = tracker_app(&["score", &out_str]);
    assert!(rescored.status.success(), "{}", stderr(&rescored));
    let rescored = String::from_utf8_lossy(&rescored.stdout);
    let said: Vec<&str> = stdout
        .lines()
        .skip(1)
        .filter(|l| !l.contains("outputs in"))
        .collect();
    assert_eq!(rescored.lines().skip(1).collect::<Vec<_>>(), said);
    // The same directory again is refused: a run is not overwritten silently.
    let refused = tracker_app(&["--duration", "1", "--output", &out_str]);
    assert_eq!(refused.status.code(), Some(2), "{}", stderr(&refused));
    assert!(
        stderr(&refused).contains("--overwrite"),
        "{}",
        stderr(&refused)
    );
    // The effective configuration is a scenario file in its own right, with the seed
    // and duration that were used.
    let config = out.join("config.toml").display().to_string();
    let again = tracker_app(&[
        "--config",
        &config,
        "--output",
        &out_str,
        "--overwrite",
        "--log-level",
        "warn",
    ]);
    assert!(again.status.success(), "{}", stderr(&again));
    let record_again = std::fs::read(out.join("record.bin")).expect("record.bin");
    assert!(
        record == record_again,
        "re-running the written config reproduces the run byte for byte"
    );
    // --overwrite removed the first run's CSV; the record exports to the CSV it wrote.
    assert!(!out.join("run.csv").exists(), "the old run's CSV left");
    let export = tracker_app(&["export", &out_str]);
    assert!(export.status.success(), "{}", stderr(&export));
    let exported = std::fs::read_to_string(out.join("run.csv")).expect("exported run.csv");
    assert_eq!(csv, exported);
    let score = tracker_app(&["score", &out_str]);
    assert!(score.status.success(), "{}", stderr(&score));
    assert!(
        String::from_utf8_lossy(&score.stdout).contains("snapshot RMSE"),
        "{}",
        String::from_utf8_lossy(&score.stdout)
    );
}

#[test]
fn bad_input_exits_2_and_names_what_was_wrong() {
    let dir = tempfile::tempdir().expect("temp dir");
    let cases = [
        (
            DEFAULT.replace("[target]", "colour = \"red\"\n[target]"),
            "colour",
        ),
        (
            DEFAULT.replace("radius_m = 0.4", "radius_m = -0.4"),
            "radius_m",
        ),
        (
            DEFAULT.replace("target_distance_m = 0.20", "target_distance_m = 0.12"),
            "formation",
        ),
        (DEFAULT.replace("id = 2", "id = 1"), "used twice"),
        ("this is not toml".to_string(), "scenario"),
    ];
    for (index, (text, needle)) in cases.iter().enumerate() {
        let path = write(dir.path(), &format!("bad{index}.toml"), text);
        let output = tracker_app(&["--config", &path, "--output", "unused"]);
        assert_eq!(
            output.status.code(),
            Some(2),
            "case {index}: {}",
            stderr(&output)
        );
        assert!(
            stderr(&output).contains(needle),
            "case {index}: expected '{needle}' in: {}",
            stderr(&output)
        );
    }
    let missing = tracker_app(&["--config", "no/such/file.toml"]);
    assert_eq!(missing.status.code(), Some(2));
    let said = stderr(&missing);
    assert!(said.contains("no/such/file.toml"), "{said}");
    // Each cause once: the I/O error is not repeated after the message that has it.
    let cause = "No such file or directory";
    assert_eq!(said.matches(cause).count(), 1, "{said}");
    // A file that nests 100 000 arrays deep: a short error, not the line echoed.
    let deep = write(
        dir.path(),
        "deep.toml",
        &format!("x = {}", "[".repeat(100_000)),
    );
    let nested = tracker_app(&["--config", &deep]);
    assert_eq!(nested.status.code(), Some(2), "{}", stderr(&nested));
    assert!(
        stderr(&nested).len() < 2_000,
        "{} bytes of error",
        stderr(&nested).len()
    );
    let negative = tracker_app(&["--duration", "-3"]);
    assert_eq!(negative.status.code(), Some(2), "{}", stderr(&negative));
    let unknown = tracker_app(&["--scenario", "nope"]);
    assert_eq!(unknown.status.code(), Some(2));
    assert!(stderr(&unknown).contains("paper-simulation"));
}

#[test]
fn the_network_radio_is_refused_where_it_cannot_run() {
    let sim = tracker_app(&["--radio", "zenoh", "--duration", "1"]);
    assert_eq!(sim.status.code(), Some(2), "{}", stderr(&sim));
    assert!(
        stderr(&sim).contains("--backend khepera"),
        "{}",
        stderr(&sim)
    );
    let key = tracker_app(&["--radio-key-file", "/nonexistent.key", "--duration", "1"]);
    assert_eq!(key.status.code(), Some(2), "{}", stderr(&key));
    assert!(
        stderr(&key).contains("cannot read the radio key file"),
        "{}",
        stderr(&key)
    );
}

#[test]
fn help_explains_the_options() {
    let output = tracker_app(&["--help"]);
    assert!(output.status.success());
    let text = String::from_utf8_lossy(&output.stdout);
    for option in [
        "--backend",
        "--config",
        "--seed",
        "--duration",
        "--output",
        "--log-level",
    ] {
        assert!(text.contains(option), "--help lacks {option}");
    }
}

#[test]
fn hardware_bad_input_exits_2_before_anything_moves() {
    let dir = tempfile::tempdir().expect("temp dir");
    let team = include_str!("../../../../config/khepera-pair.toml");
    let out = dir.path().join("out").display().to_string();
    let hardware = |config: &str, port: &str| {
        tracker_app(&[
            "--backend",
            "khepera",
            "--config",
            config,
            "--robot-id",
            "1",
            "--port",
            port,
            "--baud",
            "38400",
            "--duration",
            "3",
            "--output",
            &out,
            "--overwrite",
            "--log-level",
            "warn",
        ])
    };
    // Values the team file cannot have: refused by name at load, before the port.
    for (from, to, needle) in [
        (
            "retries = 3",
            "retries = 3\nwatchdog_s = 1e300",
            "watchdog_s = 1e300",
        ),
        (
            "acquisition_period_id = 1",
            "acquisition_period_id = 250",
            "acquisition_period_id = 250",
        ),
        (
            "control_period_s = 0.1",
            "control_period_s = 1000",
            "control_period_s = 1000",
        ),
    ] {
        let text = team.replacen(from, to, 1);
        assert_ne!(text, team, "the team file has {from}");
        let path = write(dir.path(), "team.toml", &text);
        let output = hardware(&path, "/dev/null");
        assert_eq!(
            output.status.code(),
            Some(2),
            "{needle}: {}",
            stderr(&output)
        );
        assert!(stderr(&output).contains(needle), "{}", stderr(&output));
    }
    // A port that is not there, or not a serial port: the user's error, and nothing ran.
    let config = write(dir.path(), "team.toml", team);
    for port in ["/dev/no-such-port", "/dev/null"] {
        let output = hardware(&config, port);
        let said = stderr(&output);
        assert_eq!(output.status.code(), Some(2), "{port}: {said}");
        assert!(said.contains("check --port"), "{said}");
        assert!(!said.contains("recorded"), "nothing ran: {said}");
    }
    // A serial port where no robot answers (a pseudo-terminal nobody serves).
    let (_master, slave) = khepera_firmware::emulator::pty_pair().expect("a pseudo-terminal");
    let port = serialport::SerialPort::name(&slave).expect("the pty has a name");
    let output = hardware(&config, &port);
    let said = stderr(&output);
    assert_eq!(output.status.code(), Some(2), "{said}");
    assert!(said.contains("no Khepera II answers on"), "{said}");
    assert!(said.contains("nothing came back at 38400 baud"), "{said}");
    // Nothing was there to stop: no warning about wheels that were never driven.
    assert!(
        !said.contains("WARN") && !said.contains("could not confirm"),
        "{said}"
    );
    // The team file's 0.125 s period at the default 9600 baud: refused with the
    // numbers, before the port is opened.
    let slow = tracker_app(&[
        "--backend",
        "khepera",
        "--config",
        &config,
        "--robot-id",
        "1",
        "--port",
        &port,
    ]);
    let said = stderr(&slow);
    assert_eq!(slow.status.code(), Some(2), "{said}");
    assert!(
        said.contains("at 9600 baud a control cycle takes"),
        "{said}"
    );
    assert!(
        !said.contains("no Khepera II answers"),
        "the port was not opened: {said}"
    );
}

#[test]
fn score_explains_its_files_and_refuses_what_it_cannot_score() {
    let help = tracker_app(&["score", "--help"]);
    assert!(help.status.success());
    let text = String::from_utf8_lossy(&help.stdout);
    for needle in [
        "--truth",
        "ground truth record",
        "robot clock",
        "khepera-emu",
        "record.bin",
        "not scored",
    ] {
        assert!(text.contains(needle), "score --help lacks {needle}: {text}");
    }
    let dir = tempfile::tempdir().expect("temp dir");
    let run = dir.path().join("sim");
    let run_str = run.display().to_string();
    let ran = tracker_app(&[
        "--duration",
        "1",
        "--output",
        &run_str,
        "--log-level",
        "warn",
    ]);
    assert!(ran.status.success(), "{}", stderr(&ran));
    let truth = dir.path().join("truth.bin");
    let team = team_file::Team::built_in("paper-simulation").expect("built in");
    let sample = run_record::Truth {
        time: tracker_core::time::Time::from_millis(1000),
        target: [0.4, 0.0],
        robots: vec![[0.36, -0.2, 1.5], [0.45, -0.2, 1.6]],
    };
    khepera_firmware::truth::write_truth(
        &truth,
        runner::sim_run::truth_header(&team),
        sample.time,
        &[sample],
    )
    .expect("truth written");
    let truth = truth.display().to_string();
    let old_csv = write(
        dir.path(),
        "old.csv",
        "time_s,clock_s,target_x_m,target_y_m,r1_x_m,r1_y_m,r1_heading_rad,r1_in_view\n",
    );
    let run_record = run.join("record.bin").display().to_string();
    for (args, needle) in [
        (vec!["score", &run_str, &run_str], "needs --truth"),
        (
            vec!["score", &run_str, "--truth", "no/such.csv"],
            "no/such.csv",
        ),
        (
            vec!["score", &run_str, "--truth", &old_csv],
            "record the run again",
        ),
        (
            vec!["score", &run_str, "--truth", &run_record],
            "is the record of a simulated run, not a ground truth",
        ),
        (
            vec!["score", &run_str, "--truth", &truth],
            "is a simulated run",
        ),
        (
            vec!["score", &run_str, "--output", &run_str],
            "holds a run's record",
        ),
    ] {
        let output = tracker_app(&args);
        assert_eq!(
            output.status.code(),
            Some(2),
            "{args:?}: {}",
            stderr(&output)
        );
        assert!(
            stderr(&output).contains(needle),
            "{args:?}: {}",
            stderr(&output)
        );
    }
}

#[test]
fn a_run_that_never_acquires_says_so_and_exits_3() {
    let dir = tempfile::tempdir().expect("temp dir");
    // Both robots turned 34 degrees to the left, the target out of both views, and
    // not searching.
    let text = DEFAULT
        .replace("heading_rad = 1.5184", "heading_rad = 2.1184")
        .replace("heading_rad = 1.6232", "heading_rad = 2.2232")
        .replace(
            "[tracker.estimator]",
            "[tracker.search]\nenabled = false\n\n[tracker.estimator]",
        );
    assert_ne!(text, DEFAULT);
    let config = write(dir.path(), "blind.toml", &text);
    let out = dir.path().join("run").display().to_string();
    let blind = tracker_app(&["--config", &config, "--duration", "5", "--output", &out]);
    assert_eq!(blind.status.code(), Some(3), "{}", stderr(&blind));
    let stdout = String::from_utf8_lossy(&blind.stdout);
    assert!(stdout.contains("acquired:             NEVER"), "{stdout}");
    // With the search on, the same start finds the target: exit 0.
    let searching = write(
        dir.path(),
        "search.toml",
        &text.replace("enabled = false", "enabled = true"),
    );
    let out = dir.path().join("run2").display().to_string();
    let found = tracker_app(&["--config", &searching, "--duration", "20", "--output", &out]);
    assert_eq!(found.status.code(), Some(0), "{}", stderr(&found));
}

#[test]
fn a_rehearsal_s_runs_are_written_and_scored_against_its_truth() {
    let config = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/emulator-pair.toml"
    );
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("rehearsal");
    let out_dir = out.display().to_string();
    let rehearsed = tracker_app(&[
        "rehearse",
        "--config",
        config,
        "--seed",
        "3",
        "--duration",
        "6",
        "--output",
        &out_dir,
    ]);
    assert!(rehearsed.status.success(), "{}", stderr(&rehearsed));
    let seed = out.join("seed3");
    for file in [
        "truth.bin",
        "robot1/record.bin",
        "robot2/run.csv",
        "robot2/summary.json",
    ] {
        assert!(seed.join(file).is_file(), "{file} missing");
    }
    let path = |p: &str| seed.join(p).display().to_string();
    let scored = tracker_app(&[
        "score",
        &path("robot1"),
        &path("robot2"),
        "--truth",
        &path("truth.bin"),
    ]);
    assert!(scored.status.success(), "{}", stderr(&scored));
    let text = String::from_utf8_lossy(&scored.stdout);
    // The truth is on the robots' clock: every cycle after the world
    // started lines up with it, and a clean line keeps the target in both views.
    assert!(text.contains("truth:                61 samples"), "{text}");
    let share: f64 = text
        .lines()
        .find_map(|l| l.trim().strip_prefix("in all views (truth):"))
        .and_then(|rest| rest.trim().split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no truth share in {text}"));
    assert!(share > 95.0, "{text}");
    assert!(text.contains("0 after it ends"), "{text}");
}

#[test]
fn rehearse_runs_the_seeds_and_refuses_bad_faults() {
    let config = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/emulator-pair.toml"
    );
    let dir = tempfile::tempdir().expect("temp dir");
    let truth = dir.path().join("truth");
    let truth_dir = truth.display().to_string();
    let output = tracker_app(&[
        "rehearse",
        "--config",
        config,
        "--seed",
        "5",
        "--runs",
        "2",
        "--duration",
        "4",
        "--truth",
        &truth_dir,
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let seed6 = truth.join("truth-seed6.bin");
    let mut samples = Vec::new();
    let (header, cut_short) =
        run_record::read_record(&seed6, &mut samples).expect("seed 6's truth");
    assert!(!cut_short);
    assert!(
        matches!(header.source, run_record::Source::EmulatorTruth { .. }),
        "{header:?}"
    );
    assert_eq!(samples.len(), 41, "a sample per 0.1 s");
    // Its CSV export has a row per sample.
    let seed6_str = seed6.display().to_string();
    let exported = tracker_app(&["export", &seed6_str]);
    assert!(exported.status.success(), "{}", stderr(&exported));
    let csv = std::fs::read_to_string(truth.join("truth-seed6.csv")).expect("exported");
    assert!(csv.starts_with("time_s,"), "{csv}");
    assert!(csv.contains("r1_true_x_m"), "{csv}");
    assert_eq!(csv.lines().count(), 1 + 41, "a header and a row per sample");
    let text = String::from_utf8_lossy(&output.stdout);
    assert!(
        text.contains("seed 5: target in every view 100.0 % of 41 truth samples"),
        "{text}"
    );
    assert!(text.contains("seed 6: "), "{text}");
    assert!(
        text.contains("2 runs: mean 100.0 % in every view"),
        "{text}"
    );
    // Stalls on every reply: every robot's run fails, the numbers say so, and the
    // exit status too (1), not a success.
    let stalled = tracker_app(&[
        "rehearse",
        "--config",
        config,
        "--duration",
        "4",
        "--stall",
        "1",
    ]);
    let text = String::from_utf8_lossy(&stalled.stdout);
    assert_eq!(stalled.status.code(), Some(1), "{}", stderr(&stalled));
    assert!(
        stderr(&stalled).contains("no robot ran to the end"),
        "{}",
        stderr(&stalled)
    );
    assert!(!text.contains("mean 100.0 %"), "{text}");
    let bad = tracker_app(&["rehearse", "--config", config, "--drop", "1.5"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(
        stderr(&bad).contains("for '--drop <P>': must be from 0 to 1"),
        "{}",
        stderr(&bad)
    );
}

#[test]
fn ctrl_c_ends_the_longest_waits_a_team_file_allows_within_a_second() {
    // Every wait at its ceiling: 5 s of reply slack, 10 s of stall wait, 10 retries.
    // Connecting to a robot that never answers then waits about 15 s once the short
    // first attempts fail.
    let team = r#"name = "longest-waits"

[[robots]]
id = 1
role = "left"
start = { x_m = 0.0, y_m = 0.0, heading_rad = 0.0 }

[[robots]]
id = 2
role = "right"
start = { x_m = 0.3, y_m = 0.0, heading_rad = 0.0 }

[tracker]
control_period_s = 0.5

[link]
reply_slack_ms = 5000
min_reply_slack_ms = 5000
stall_wait_ms = 10000
retries = 10
camera_read = "brightest"
"#;
    let dir = tempfile::tempdir().expect("temp dir");
    let config = write(dir.path(), "team.toml", team);
    let (_master, slave) = khepera_firmware::emulator::pty_pair().expect("a pseudo-terminal");
    let port = serialport::SerialPort::name(&slave).expect("the pty has a name");
    let mut supervisor = Command::new(env!("CARGO_BIN_EXE_tracker-app"))
        .args([
            "--backend",
            "khepera",
            "--config",
            &config,
            "--robot-id",
            "1",
        ])
        .args(["--port", &port, "--baud", "38400", "--output"])
        .arg(dir.path().join("out"))
        .arg("--journal")
        .arg(dir.path().join("journal"))
        .env_remove("RUST_LOG")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("tracker-app starts");
    // Into the long wait (the short attempts take about 2.5 s).
    std::thread::sleep(std::time::Duration::from_secs(4));
    assert!(
        supervisor.try_wait().expect("waits").is_none(),
        "still connecting"
    );
    // SIGINT to the supervisor alone, as `kill -INT` would: it passes it on.
    let signalled = std::time::Instant::now();
    let sent = Command::new("kill")
        .args(["-INT", &supervisor.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(sent.success());
    let status = loop {
        if let Some(status) = supervisor.try_wait().expect("waits") {
            break status;
        }
        assert!(
            signalled.elapsed() < std::time::Duration::from_secs(10),
            "still running 10 s after SIGINT"
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    };
    let ended_after = signalled.elapsed().as_secs_f64();
    let mut said = String::new();
    if let Some(mut pipe) = supervisor.stderr.take() {
        use std::io::Read as _;
        let _ = pipe.read_to_string(&mut said);
    }
    assert_eq!(status.code(), Some(1), "{said}");
    assert!(
        said.contains("stopped (Ctrl-C or a signal) before the run on"),
        "{said}"
    );
    // Within a second, with a margin for a loaded machine.
    assert!(
        ended_after < 1.5,
        "ended {ended_after:.2} s after SIGINT: {said}"
    );
    eprintln!("ended {ended_after:.2} s after SIGINT");
}
