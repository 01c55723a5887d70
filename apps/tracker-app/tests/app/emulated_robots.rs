//! End to end over the serial protocol: the firmware emulator presents two simulated
//! Khepera II robots on pseudo-terminals, and two `tracker-app --backend khepera`
//! processes, one per robot, track the target through them on the wall clock. The
//! emulator's ground truth judges the tracking; being on the real clock, the bounds
//! have margins.

use hal_sim::TeamWorld as _;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use khepera_firmware::{Emulator, EmulatorConfig};
use team_file::Team;

const BAUD: u32 = 38400;
const RUN_S: f64 = 30.0;
const PERIOD_S: f64 = 0.2;

/// The team configuration the two processes read: the scenario's robots, roles and
/// start poses, the scenario's tuning at a period the 38400 baud link allows: a cycle
/// with a full K213 image is about 470 characters, 135 ms at 38400 baud.
fn team_config(scenario: &Team) -> String {
    let mut text = String::from("name = \"emulated-pair\"\n\n");
    for robot in &scenario.robots {
        let role = match robot.role {
            tracker_core::planning::Role::Left => "left",
            tracker_core::planning::Role::Right => "right",
            tracker_core::planning::Role::Offset(_) | tracker_core::planning::Role::Slot { .. } => {
                unreachable!("pair scenario")
            }
        };
        text += &format!(
            "[[robots]]\nid = {}\nrole = \"{role}\"\nstart = {{ x_m = {}, y_m = {}, heading_rad = {} }}\n\n",
            robot.id,
            robot.start_pose().x(),
            robot.start_pose().y(),
            robot.start_pose().heading
        );
    }
    text +=
        "[tracker]\ncontrol_period_s = 0.2\nevent_period_s = 0.5\npairing_tolerance_s = 0.03\n\n";
    text += "[tracker.estimator]\nkind = \"line_fit\"\nwindow_s = 2.0\n\n";
    text += "[link]\ncamera_read = \"full\"\n";
    text
}

/// A tracker for `run_s` seconds, its journal beside its output.
fn spawn_tracker_for(config: &Path, id: u8, port: &Path, output: &Path, run_s: f64) -> Child {
    spawn_tracker_with(config, id, port, output, run_s, &[])
}

/// [`spawn_tracker_for`] with `extra` arguments.
fn spawn_tracker_with(
    config: &Path,
    id: u8,
    port: &Path,
    output: &Path,
    run_s: f64,
    extra: &[String],
) -> Child {
    let journal = output.with_extension("journal");
    Command::new(env!("CARGO_BIN_EXE_tracker-app"))
        .args(extra)
        .args(["--backend", "khepera", "--config"])
        .arg(config)
        .args(["--robot-id", &id.to_string(), "--port"])
        .arg(port)
        .args([
            "--baud",
            &BAUD.to_string(),
            "--duration",
            &run_s.to_string(),
        ])
        .arg("--output")
        .arg(output)
        .arg("--journal")
        .arg(journal)
        .args(["--log-level", "warn"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("tracker-app starts")
}

/// Runs one tracker per emulated robot for [`RUN_S`], robot `id` with the arguments
/// `extra(id)`, checks that each exited 0, and returns the ids and the emulator's truth.
fn run_trackers(
    emulator: Emulator,
    config: &Path,
    dir: &Path,
    extra: impl Fn(u8) -> Vec<String>,
) -> (Vec<u8>, Vec<Sample>) {
    let ids = emulator.radio_ids();
    let mut children: Vec<(u8, Child)> = ids
        .iter()
        .zip(emulator.device_paths())
        .map(|(&id, port)| {
            let output = dir.join(format!("robot{id}"));
            let child = spawn_tracker_with(config, id, &port, &output, RUN_S, &extra(id));
            (id, child)
        })
        .collect();
    for (id, child) in &mut children {
        let status = wait_with_timeout(child, Duration::from_secs_f64(RUN_S + 30.0));
        let mut stderr = String::new();
        if let Some(mut pipe) = child.stderr.take() {
            use std::io::Read;
            let _ = pipe.read_to_string(&mut stderr);
        }
        assert!(
            status.success(),
            "robot {id} exited with {status}: {stderr}"
        );
    }
    let truth = samples(&emulator);
    emulator.shutdown();
    (ids, truth)
}

/// A truth sample as these tests judge it: on the world's time line and the robots'
/// clock, in seconds, with each camera's view.
#[derive(Debug)]
struct Sample {
    time_s: f64,
    clock_s: f64,
    target: [f64; 2],
    robots: Vec<[f64; 3]>,
    in_view: Vec<bool>,
}

/// The emulator's truth so far (none before its world starts).
fn samples(emulator: &Emulator) -> Vec<Sample> {
    let Some(start) = emulator.world_start() else {
        return Vec::new();
    };
    emulator
        .truth()
        .into_iter()
        .map(|truth| Sample {
            time_s: (truth.time - start).as_secs_f64(),
            clock_s: (truth.time - tracker_core::time::Time::ZERO).as_secs_f64(),
            in_view: emulator.in_view(&truth),
            target: truth.target,
            robots: truth.robots,
        })
        .collect()
}

/// The last two thirds of a run's truth: both processes are connected by then.
fn last_two_thirds(truth: &[Sample]) -> Vec<&Sample> {
    let end = truth.last().expect("truth samples").time_s;
    truth
        .iter()
        .filter(|s| s.time_s > end - RUN_S * 2.0 / 3.0)
        .collect()
}

/// The share of `judged` with the target in every robot's view.
fn share_in_both_views(judged: &[&Sample]) -> f64 {
    judged
        .iter()
        .filter(|s| s.in_view.iter().all(|&v| v))
        .count() as f64
        / judged.len() as f64
}

fn wait_with_timeout(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("wait") {
            return status;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("tracker-app did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn two_processes_track_the_target_through_the_emulated_serial_link() {
    let _one_at_a_time = crate::serial_test_lock();
    let scenario = Team::built_in("paper-simulation").expect("scenario");
    let world = scenario.build_world(11).expect("world");
    let emulator = emulator_on(world);
    let (dir, config) = team_dir(&scenario);
    let (ids, truth) = run_trackers(emulator, &config, dir.path(), |_| Vec::new());
    let judged = last_two_thirds(&truth);
    assert!(judged.len() > 100, "{} truth samples", judged.len());
    let both_in_view = share_in_both_views(&judged);
    assert!(
        both_in_view >= 0.9,
        "target in both views in {:.1} % of the samples",
        both_in_view * 100.0
    );
    let distance_errors: Vec<f64> = judged
        .iter()
        .map(|s| {
            let mx = 0.5 * (s.robots[0][0] + s.robots[1][0]);
            let my = 0.5 * (s.robots[0][1] + s.robots[1][1]);
            ((s.target[0] - mx).hypot(s.target[1] - my) - 0.20).abs()
        })
        .collect();
    let mean_error = distance_errors.iter().sum::<f64>() / distance_errors.len() as f64;
    eprintln!(
        "emulated pair at {BAUD} baud: target in both views {:.1} % of truth samples, mean distance error {:.1} mm",
        both_in_view * 100.0,
        mean_error * 1e3
    );
    assert!(
        mean_error < 0.03,
        "mean formation distance error {mean_error} m"
    );

    // Each process saw the target and triangulated with its teammate's bearings.
    for id in ids {
        let summary_path = dir.path().join(format!("robot{id}/summary.json"));
        let summary = std::fs::read_to_string(&summary_path).expect("summary.json");
        let summary: serde_json::Value = serde_json::from_str(&summary).expect("JSON");
        let rows = summary["ticks"].as_u64().expect("ticks") as f64;
        assert!(
            rows >= 0.8 * RUN_S / PERIOD_S,
            "robot {id}: only {rows} cycles"
        );
        let fixes = summary["fixes"].as_u64().expect("fixes") as f64;
        assert!(
            fixes >= 0.7 * rows,
            "robot {id}: {fixes} fixes in {rows} cycles"
        );
        assert!(
            summary["robots"][0]["in_view_share"].is_number(),
            "{summary}"
        );
    }
}

fn start_emulator(scenario: &Team) -> Emulator {
    emulator_on(scenario.build_world(3).expect("world"))
}

/// The emulator at [`BAUD`] on `world`.
fn emulator_on(world: hal_sim::World) -> Emulator {
    Emulator::start(
        world,
        EmulatorConfig {
            baud: BAUD,
            ..EmulatorConfig::default()
        },
    )
    .expect("emulator starts")
}

/// A temporary directory holding the team file of `scenario` (`team.toml`).
fn team_dir(scenario: &Team) -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().expect("temp dir");
    let config = dir.path().join("team.toml");
    std::fs::write(&config, team_config(scenario)).expect("write config");
    (dir, config)
}

#[test]
fn ctrl_c_stops_the_wheels_and_writes_the_run() {
    let scenario = Team::built_in("paper-simulation").expect("scenario");
    let emulator = start_emulator(&scenario);
    let dir = tempfile::tempdir().expect("temp dir");
    let config = dir.path().join("team.toml");
    std::fs::write(&config, team_config(&scenario)).expect("write config");
    let ports = emulator.device_paths();
    // Both robots, without --duration: they run, following the target, until interrupted.
    let mut children: Vec<(u8, Child, std::path::PathBuf)> = emulator
        .radio_ids()
        .into_iter()
        .zip(&ports)
        .map(|(id, port)| {
            let output = dir.path().join(format!("robot{id}"));
            let child = Command::new(env!("CARGO_BIN_EXE_tracker-app"))
                .args(["--backend", "khepera", "--config"])
                .arg(&config)
                .args(["--robot-id", &id.to_string(), "--port"])
                .arg(port)
                .args(["--baud", &BAUD.to_string(), "--output"])
                .arg(&output)
                .arg("--journal")
                .arg(output.with_extension("journal"))
                .args(["--log-level", "warn"])
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .expect("tracker-app starts");
            (id, child, output)
        })
        .collect();
    std::thread::sleep(Duration::from_secs(6));
    let moving = emulator.with_world(|world| world.command(0));
    assert_ne!(
        moving,
        tracker_core::robot::WheelCommand::STOP,
        "robot 1 should be driving"
    );
    for (_, child, _) in &children {
        let interrupted = Command::new("kill")
            .args(["-INT", &child.id().to_string()])
            .status()
            .expect("kill runs");
        assert!(interrupted.success());
    }
    for (index, (id, child, output)) in children.iter_mut().enumerate() {
        let status = wait_with_timeout(child, Duration::from_secs(10));
        let mut stderr = String::new();
        if let Some(mut pipe) = child.stderr.take() {
            use std::io::Read;
            let _ = pipe.read_to_string(&mut stderr);
        }
        assert!(
            status.success(),
            "robot {id} after Ctrl-C: {status}: {stderr}"
        );
        let command = emulator.with_world(|world| world.command(index));
        assert_eq!(
            command,
            tracker_core::robot::WheelCommand::STOP,
            "robot {id} left turning"
        );
        let summary = std::fs::read_to_string(output.join("summary.json")).expect("summary");
        let summary: serde_json::Value = serde_json::from_str(&summary).expect("JSON");
        assert!(
            summary["ticks"].as_u64().is_some_and(|t| t > 10),
            "robot {id}: the run so far is recorded: {summary}"
        );
        assert!(output.join("record.bin").exists(), "robot {id}: no record");
    }
    emulator.shutdown();
}

#[test]
fn a_killed_calibration_has_its_wheels_stopped_by_its_supervisor() {
    let _one_at_a_time = crate::serial_test_lock();
    let scenario = Team::built_in("paper-simulation").expect("scenario");
    let emulator = start_emulator(&scenario);
    let port = emulator.device_paths()[0].display().to_string();
    let mut supervisor = Command::new(env!("CARGO_BIN_EXE_tracker-app"))
        .args([
            "calibrate",
            "wheel-base",
            "--port",
            &port,
            "--baud",
            &BAUD.to_string(),
        ])
        .args(["--log-level", "warn"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("calibrate starts");
    // Calibration runs under a supervisor too: its one child is the control loop.
    let calibrating = control_loop_of(&supervisor);
    // Its turns are position moves (C): the wheels' measured speeds show them.
    let turning = || {
        emulator
            .with_world(|world| world.wheel_speeds(0))
            .iter()
            .any(|speed| speed.abs() > 1e-6)
    };
    let deadline = Instant::now() + Duration::from_secs(20);
    while !turning() {
        assert!(Instant::now() < deadline, "the calibration never turned");
        std::thread::sleep(Duration::from_millis(10));
    }
    signal(calibrating, "-KILL");
    let killed = Instant::now();
    while turning() {
        assert!(
            killed.elapsed() < Duration::from_secs(2),
            "the wheels still turn {:?} after the calibration was killed",
            killed.elapsed()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let stopped_after = killed.elapsed().as_secs_f64();
    let (status, stderr) = finish(&mut supervisor, Duration::from_secs(15));
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("killed by signal 9")
            && stderr.contains("stopped the wheels (the robot confirmed)"),
        "{stderr}"
    );
    eprintln!(
        "the supervisor stopped a killed calibration's wheels {stopped_after:.3} s after the kill"
    );
    emulator.shutdown();
}

#[test]
fn probe_reports_versions_sensors_the_scan_and_the_camera_checks() {
    let scenario = Team::built_in("paper-simulation").expect("scenario");
    let emulator = start_emulator(&scenario);
    let port = emulator.device_paths()[0].display().to_string();
    let output = Command::new(env!("CARGO_BIN_EXE_tracker-app"))
        .args(["probe", "--port", &port, "--baud", &BAUD.to_string()])
        .output()
        .expect("probe runs");
    emulator.shutdown();
    let text = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    for needle in [
        "BIOS",
        "K213",
        "encoders",
        "proximity",
        "K213 scan",
        "bearing:",
        "period:     T,2,U,1 answered t,2,u",
        "image rate: ",
        "four-bit:   ",
        "index base: ",
        "checks:     ",
    ] {
        assert!(text.contains(needle), "probe output lacks {needle}: {text}");
    }
    // The robot starts with the target in view: the plot has a blob and a bearing.
    assert!(text.contains('#'), "{text}");
    assert!(text.contains(" deg at pixel "), "{text}");
}

/// The control loop's process id: the supervisor's one child.
fn control_loop_of(supervisor: &Child) -> u32 {
    let pid = supervisor.id();
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let children =
            std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children")).unwrap_or_default();
        if let Some(child) = children.split_whitespace().next() {
            return child.parse().expect("a pid");
        }
        assert!(Instant::now() < deadline, "no control loop under {pid}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Both robots' supervisors for `run_s`, on the emulator's ports.
fn spawn_pair(emulator: &Emulator, config: &Path, dir: &Path, run_s: f64) -> Vec<Child> {
    let ports = emulator.device_paths();
    emulator
        .radio_ids()
        .iter()
        .zip(&ports)
        .map(|(&id, port)| {
            let output = dir.join(format!("robot{id}"));
            spawn_tracker_for(config, id, port, &output, run_s)
        })
        .collect()
}

/// Waits until robot `index` drives and the world has run `after_s` seconds.
fn wait_until_driving(emulator: &Emulator, index: usize, after_s: f64) {
    let deadline = Instant::now() + Duration::from_secs(20);
    while emulator.with_world(|world| world.command(index))
        == tracker_core::robot::WheelCommand::STOP
        || samples(emulator).last().is_none_or(|s| s.time_s < after_s)
    {
        assert!(Instant::now() < deadline, "robot {} never drove", index + 1);
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The process's exit status and what it wrote on stderr.
fn finish(child: &mut Child, limit: Duration) -> (std::process::ExitStatus, String) {
    let status = wait_with_timeout(child, limit);
    let mut stderr = String::new();
    if let Some(mut pipe) = child.stderr.take() {
        use std::io::Read;
        let _ = pipe.read_to_string(&mut stderr);
    }
    (status, stderr)
}

#[test]
fn a_killed_control_loop_has_its_wheels_stopped_and_a_restart_resumes_from_the_journal() {
    let _one_at_a_time = crate::serial_test_lock();
    // The shipped team file for the emulator, its target slowed from 3 to 1 cm/s so
    // that robot 2, standing still while it is down, keeps it in view: the test is of
    // the stop and the resume, not of a search.
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/emulator-pair.toml");
    let text = std::fs::read_to_string(&shipped).expect("config/emulator-pair.toml");
    let slow = text.replacen("speed_mps = 0.03", "speed_mps = 0.01", 1);
    assert_ne!(slow, text, "the target's speed is no longer written so");
    let dir = tempfile::tempdir().expect("temp dir");
    let config = dir.path().join("slow-target.toml");
    std::fs::write(&config, slow).expect("write config");
    let scenario = Team::load(&config).expect("the slowed team file");
    let emulator = start_emulator(&scenario);
    let ports = emulator.device_paths();
    let mut supervisors = spawn_pair(&emulator, &config, dir.path(), RUN_S);
    // Robot 2's loop, once both robots have driven for a while.
    let victim = control_loop_of(&supervisors[1]);
    wait_until_driving(&emulator, 1, 4.0);
    let killed = Command::new("kill")
        .args(["-KILL", &victim.to_string()])
        .status()
        .expect("kill runs");
    assert!(killed.success());
    let killed_at = samples(&emulator).last().expect("truth").time_s;

    let (status, stderr) = finish(&mut supervisors[1], Duration::from_secs(15));
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("killed by signal 9")
            && stderr.contains("stopped the wheels (the robot confirmed)"),
        "{stderr}"
    );
    assert_eq!(
        emulator.with_world(|world| world.command(1)),
        tracker_core::robot::WheelCommand::STOP
    );
    // Restarted, robot 2 resumes from its journal where it stands, not from its
    // configured start, and the pair triangulates again within seconds.
    const RESTART_S: f64 = 6.0;
    // Down for a second first: the truth shows it standing still meanwhile.
    let deadline = Instant::now() + Duration::from_secs(10);
    while samples(&emulator)
        .last()
        .is_none_or(|s| s.time_s < killed_at + 1.0)
    {
        assert!(Instant::now() < deadline, "the emulator's world stopped");
        std::thread::sleep(Duration::from_millis(10));
    }
    let output = dir.path().join("robot2-restarted");
    let mut restarted = Command::new(env!("CARGO_BIN_EXE_tracker-app"))
        .args(["--backend", "khepera", "--config"])
        .arg(&config)
        .args(["--robot-id", "2", "--port"])
        .arg(&ports[1])
        .args([
            "--baud",
            &BAUD.to_string(),
            "--duration",
            &RESTART_S.to_string(),
        ])
        .arg("--output")
        .arg(&output)
        .arg("--journal")
        .arg(dir.path().join("robot2.journal"))
        .arg("--csv")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("tracker-app starts");
    let restarted_at = samples(&emulator).last().expect("truth").time_s;
    let (status, stderr) = finish(&mut restarted, Duration::from_secs_f64(RESTART_S + 20.0));
    assert!(status.success(), "{stderr}");
    assert!(stderr.contains("resuming from the journal"), "{stderr}");
    // Its first believed pose is where the truth has it, within odometry's slip.
    let csv = std::fs::read_to_string(output.join("run.csv")).expect("run.csv");
    let mut rows = csv.lines();
    let columns: Vec<&str> = rows.next().expect("header").split(',').collect();
    let column = |name: &str| columns.iter().position(|c| *c == name).expect(name);
    let first: Vec<&str> = rows.next().expect("a row").split(',').collect();
    let believed = [
        first[column("r2_odo_x_m")].parse::<f64>().expect("x"),
        first[column("r2_odo_y_m")].parse::<f64>().expect("y"),
    ];
    let truth = samples(&emulator);
    // By the truth: robot 2 stood still from shortly after the kill (the supervisor
    // sees the end of file at once; one watchdog period is the bound) until its
    // restarted loop's first cycle.
    let watchdog_s = team_file::LinkSection::default().watchdog_s;
    let first_cycle_clock: f64 = first[0].parse().expect("time");
    let still: Vec<_> = truth
        .iter()
        .filter(|s| s.time_s >= killed_at + 0.15 && s.clock_s <= first_cycle_clock)
        .collect();
    assert!(
        still.len() >= 6 && 0.15 < watchdog_s,
        "{} truth samples between the kill and the restart",
        still.len()
    );
    for pair in still.windows(2) {
        let moved = (pair[1].robots[1][0] - pair[0].robots[1][0])
            .hypot(pair[1].robots[1][1] - pair[0].robots[1][1]);
        assert!(
            moved < 1e-6,
            "robot 2 moved {moved} m at {} s, its loop was killed at {killed_at} s",
            pair[1].time_s
        );
    }
    let standing = truth
        .iter()
        .find(|s| s.time_s >= restarted_at)
        .expect("truth after the restart")
        .robots[1];
    let error = (believed[0] - standing[0]).hypot(believed[1] - standing[1]);
    assert!(
        error < 0.02,
        "resumed at {believed:?}, the robot stands at {standing:?}"
    );
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(output.join("summary.json")).expect("summary"),
    )
    .expect("JSON");
    let fixes = summary["fixes"].as_u64().expect("fixes");
    let cycles = summary["ticks"].as_u64().expect("ticks");
    assert!(
        fixes * 2 >= cycles,
        "{fixes} fixes in {cycles} cycles after the restart: {stderr}\n{}",
        csv.lines().take(8).collect::<Vec<_>>().join("\n")
    );
    let end = truth.last().expect("truth").time_s;
    let in_view_after: Vec<_> = truth
        .iter()
        .filter(|s| s.time_s > restarted_at + 1.0 && s.time_s < end - 0.5)
        .collect();
    assert!(
        in_view_after.iter().all(|s| s.in_view[1]),
        "robot 2 lost the target after its restart"
    );
    eprintln!(
        "robot 2 still over {} truth samples after the kill; resumed {:.1} mm from where it stood; {fixes} fixes in {cycles} cycles",
        still.len(),
        error * 1e3
    );
    let _ = supervisors[0].kill();
    let _ = supervisors[0].wait();
    emulator.shutdown();
}

#[test]
fn a_stalled_control_loop_has_its_wheels_stopped_after_the_watchdog_period() {
    let _one_at_a_time = crate::serial_test_lock();
    let ShippedPair {
        emulator,
        dir: _outputs,
        mut supervisors,
        watchdog_s,
    } = shipped_pair(12.0);
    let looping = control_loop_of(&supervisors[0]);
    wait_until_driving(&emulator, 0, 2.0);
    // Frozen, as a loop stuck in a computation or a swapped-out process would be: it
    // holds its socket open but sends nothing.
    signal(looping, "-STOP");
    let frozen = Instant::now();
    while emulator.with_world(|world| world.command(0)) != tracker_core::robot::WheelCommand::STOP {
        assert!(
            frozen.elapsed().as_secs_f64() < watchdog_s + 2.0,
            "the wheels still turn {:?} after the loop froze",
            frozen.elapsed()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let stopped_after = frozen.elapsed().as_secs_f64();
    signal(looping, "-CONT");
    // Not before the watchdog period: a loop merely slow for a moment is left alone.
    assert!(
        stopped_after > watchdog_s - 0.3,
        "stopped {stopped_after} s after the freeze, before the {watchdog_s} s watchdog"
    );
    eprintln!("the supervisor stopped a frozen loop's wheels {stopped_after:.2} s after it froze");
    for (index, supervisor) in supervisors.iter_mut().enumerate() {
        let (status, stderr) = finish(supervisor, Duration::from_secs(30));
        assert!(status.success(), "robot {}: {status}: {stderr}", index + 1);
        if index == 0 {
            assert!(
                stderr.contains("stalled past link.watchdog_s"),
                "the stall is reported: {stderr}"
            );
        }
    }
    emulator.shutdown();
}

/// The shipped emulator pair's world on the emulator, both robots' supervisors
/// started for `run_s` with their outputs in `dir`.
struct ShippedPair {
    emulator: Emulator,
    dir: tempfile::TempDir,
    supervisors: Vec<Child>,
    watchdog_s: f64,
}

fn shipped_pair(run_s: f64) -> ShippedPair {
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/emulator-pair.toml");
    let scenario = Team::load(&config).expect("config/emulator-pair.toml");
    let emulator = start_emulator(&scenario);
    let dir = tempfile::tempdir().expect("temp dir");
    let supervisors = spawn_pair(&emulator, &config, dir.path(), run_s);
    ShippedPair {
        emulator,
        dir,
        supervisors,
        watchdog_s: scenario.link.watchdog_s,
    }
}

/// Sends `signal` (as `kill` names it, "-STOP") to process `pid`.
fn signal(pid: u32, signal: &str) {
    let sent = Command::new("kill")
        .args([signal, &pid.to_string()])
        .status()
        .expect("kill runs");
    assert!(sent.success(), "kill {signal} {pid}");
}

/// How the record at `path` says its run ended (its end frame, as debug text).
fn record_outcome(path: &Path) -> String {
    let mut reader = run_record::RecordReader::open(path).expect("the record opens");
    while reader.next_entry().expect("a whole entry").is_some() {}
    format!("{:?}", reader.end().map(|end| &end.outcome))
}

/// Seconds until robot `index`'s wheels are commanded to stop, polled on the emulator;
/// fails past `limit_s`.
fn seconds_until_stopped(emulator: &Emulator, index: usize, limit_s: f64) -> f64 {
    let since = Instant::now();
    while emulator.with_world(|world| world.command(index))
        != tracker_core::robot::WheelCommand::STOP
    {
        assert!(
            since.elapsed().as_secs_f64() < limit_s,
            "robot {}'s wheels still turn {:?} on",
            index + 1,
            since.elapsed()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    since.elapsed().as_secs_f64()
}

#[test]
fn a_killed_supervisor_has_its_wheels_stopped_by_the_control_loop() {
    let _one_at_a_time = crate::serial_test_lock();
    let ShippedPair {
        emulator,
        dir,
        mut supervisors,
        watchdog_s,
    } = shipped_pair(12.0);
    wait_until_driving(&emulator, 0, 2.0);
    signal(supervisors[0].id(), "-KILL");
    // The loop's beat line closes with the supervisor: it stops the wheels at once.
    let stopped_after = seconds_until_stopped(&emulator, 0, watchdog_s);
    // Its stderr (the supervisor's, inherited) ends when the orphaned loop does.
    let (status, stderr) = finish(&mut supervisors[0], Duration::from_secs(30));
    assert!(!status.success());
    assert!(
        stderr.contains(
            "the supervisor died (its beat line closed): the control loop stopped the wheels itself"
        ),
        "{stderr}"
    );
    assert!(
        !stderr.contains("could not stop the wheels on shutdown"),
        "the loop does not blame the dead link: {stderr}"
    );
    // The record says how the run ended.
    let outcome = record_outcome(&dir.path().join("robot1").join("record.bin"));
    assert!(
        outcome.contains("Failed") && outcome.contains("the supervisor died"),
        "the record ends with the supervisor's death: {outcome}"
    );
    eprintln!("the loop stopped the wheels {stopped_after:.3} s after its supervisor was killed");
    assert!(
        emulator.with_world(|world| world.command(0)) == tracker_core::robot::WheelCommand::STOP
    );
    let (status, stderr) = finish(&mut supervisors[1], Duration::from_secs(30));
    assert!(status.success(), "robot 2: {status}: {stderr}");
    emulator.shutdown();
}

#[test]
fn a_frozen_supervisor_is_superseded_by_the_control_loop_and_leaves_the_port_alone() {
    let _one_at_a_time = crate::serial_test_lock();
    let ShippedPair {
        emulator,
        dir: _outputs,
        mut supervisors,
        watchdog_s,
    } = shipped_pair(12.0);
    wait_until_driving(&emulator, 0, 2.0);
    let frozen = supervisors[0].id();
    signal(frozen, "-STOP");
    let stopped_after = seconds_until_stopped(&emulator, 0, watchdog_s + 1.0);
    // Not before the watchdog period: a supervisor slow for a moment is left alone.
    assert!(
        stopped_after > watchdog_s - 0.3,
        "stopped {stopped_after} s after the freeze, before the {watchdog_s} s watchdog"
    );
    // Resumed, the supervisor finds the loop's notice and writes nothing more: the
    // commands the loop queued in its socket are not replayed.
    signal(frozen, "-CONT");
    let (status, stderr) = finish(&mut supervisors[0], Duration::from_secs(30));
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("the supervisor froze (no heartbeat for")
            && stderr.contains("exits without touching the port"),
        "{stderr}"
    );
    assert_eq!(
        emulator.with_world(|world| world.command(0)),
        tracker_core::robot::WheelCommand::STOP,
        "robot 1 drives again after its supervisor resumed"
    );
    eprintln!("the loop stopped the wheels {stopped_after:.2} s after its supervisor froze");
    let (status, stderr) = finish(&mut supervisors[1], Duration::from_secs(30));
    assert!(status.success(), "robot 2: {status}: {stderr}");
    emulator.shutdown();
}

/// Over zenoh instead of the radio turrets: the emulator's radio loses every frame, so
/// whatever the pair triangulates came over the network. Robot 1's radio is degraded
/// (30 % of the frames lost, 100 ms added) and its frames show it.
#[cfg(feature = "zenoh")]
#[test]
fn two_processes_track_over_zenoh_with_the_turrets_silent() {
    let _one_at_a_time = crate::serial_test_lock();
    let scenario = Team::built_in("paper-simulation").expect("scenario");
    let mut world_file = scenario.file().clone();
    world_file.world.radio.loss_probability = 1.0;
    let silent = Team::new(world_file, "the test's world").expect("valid");
    let emulator = emulator_on(silent.build_world(11).expect("world"));
    let (dir, config) = team_dir(&scenario);
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let radio = |id: u8| -> Vec<String> {
        let mut args = vec!["--radio".to_string(), "zenoh".to_string()];
        if id == 1 {
            args.extend(["--listen".into(), endpoint.clone()]);
            args.extend(["--radio-loss".into(), "0.3".into()]);
            args.extend(["--radio-latency-ms".into(), "100".into()]);
        } else {
            args.extend(["--connect".into(), endpoint.clone()]);
        }
        args
    };
    let (_, truth) = run_trackers(emulator, &config, dir.path(), radio);
    let both_in_view = share_in_both_views(&last_two_thirds(&truth));
    let summary = |id: u8| -> serde_json::Value {
        let text = std::fs::read_to_string(dir.path().join(format!("robot{id}/summary.json")))
            .expect("summary.json");
        serde_json::from_str(&text).expect("JSON")
    };
    let (one, two) = (summary(1), summary(2));
    let accepted =
        |s: &serde_json::Value| s["robots"][0]["accepted_frames"].as_f64().unwrap_or(0.0);
    let age = |s: &serde_json::Value| {
        s["robots"][0]["frame_age_median_s"]
            .as_f64()
            .unwrap_or(f64::NAN)
    };
    eprintln!(
        "over zenoh: target in both views {:.1} %; robot 1 (degraded) took {} frames, median {:.3} s old; robot 2 {} frames, {:.3} s old",
        both_in_view * 100.0,
        accepted(&one),
        age(&one),
        accepted(&two),
        age(&two)
    );
    assert!(
        both_in_view >= 0.8,
        "target in both views in {:.1} % of the samples",
        both_in_view * 100.0
    );
    // Robot 2 hears every frame; robot 1 about 70 % of them, each 0.1 s later.
    assert!(accepted(&two) >= 0.8 * RUN_S / PERIOD_S, "{two}");
    let share = accepted(&one) / accepted(&two);
    assert!(
        (0.55..0.85).contains(&share),
        "robot 1 took {share:.2} as many"
    );
    assert!(
        age(&one) >= age(&two) + 0.08,
        "{} against {}",
        age(&one),
        age(&two)
    );
}
