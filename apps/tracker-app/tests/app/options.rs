//! Random option values, in range and not, for each subcommand: the binary exits with
//! one of the statuses it documents (0, or 2 for bad usage, and the few results each
//! command names), never 101 (a panic) or 134 (an abort), within a 1 GiB address
//! space and 10 s. A new option is one more line in its command's list.

use std::os::unix::process::CommandExt as _;
use std::path::Path;
use std::process::{Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed, TestRunner};

/// Cases per subcommand: a few seconds of debug-build runs each.
const CASES: u32 = 24;
/// The child's address space: a runaway allocation fails inside it, not on the host.
const MEMORY_LIMIT_BYTES: libc::rlim_t = 1 << 30;
/// Guards the test from a child that never ends; it times nothing.
const TIME_LIMIT: Duration = Duration::from_secs(10);

/// An option and the values it is tried with: `cheap` ones, in range and quick to
/// run, and `hostile` ones (out of range, huge, not numbers, or any value of the
/// type). Each case gives every option a cheap value or leaves it out, then makes up
/// to [`HOSTILE_PER_CASE`] of them hostile: a case of many hostile values would only
/// ever test the first one the parser refuses.
struct Opt {
    name: &'static str,
    values: Values,
    /// Always given: its default would make a case slow (`--duration`, `--runs`).
    always: bool,
}

/// An option's values: `None` for a flag, which takes none.
struct Values {
    cheap: Option<BoxedStrategy<String>>,
    hostile: Option<BoxedStrategy<String>>,
}

/// Options given hostile values in one case, at most.
const HOSTILE_PER_CASE: usize = 2;

/// Integers at the edges of their types.
const EDGES: [&str; 5] = [
    "18446744073709551615",
    "18446744073709551616",
    "4294967295",
    "4294967296",
    "9223372036854775807",
];

/// Values no option takes, tried on every one.
const GARBAGE: [&str; 8] = ["nan", "inf", "-inf", "-1", "1e300", "", "x", "0x10"];

fn option(name: &'static str, values: Values) -> Opt {
    Opt {
        name,
        values,
        always: false,
    }
}

fn given(name: &'static str, values: Values) -> Opt {
    Opt {
        name,
        values,
        always: true,
    }
}

fn flag(name: &'static str) -> Opt {
    option(
        name,
        Values {
            cheap: None,
            hostile: None,
        },
    )
}

/// Real numbers: cheap from `cheap`; hostile any f64 or garbage.
fn real(cheap: std::ops::Range<f64>) -> Values {
    Values {
        cheap: Some(cheap.prop_map(|v| v.to_string()).boxed()),
        hostile: Some(prop_oneof![any::<f64>().prop_map(|v| v.to_string()), garbage()].boxed()),
    }
}

/// Integers: cheap from `cheap`; hostile any 64-bit integer, the types' edges, or
/// garbage.
fn integer(cheap: std::ops::RangeInclusive<i64>) -> Values {
    Values {
        cheap: Some(cheap.prop_map(|v| v.to_string()).boxed()),
        hostile: Some(
            prop_oneof![
                any::<i64>().prop_map(|v| v.to_string()),
                any::<u64>().prop_map(|v| v.to_string()),
                // The edges of the integer types: u64::MAX (a seed that wraps at
                // the next run), one past it, u32 and i64 limits.
                proptest::sample::select(&EDGES[..]).prop_map(String::from),
                garbage(),
            ]
            .boxed(),
        ),
    }
}

/// Words (names, enum values, levels): cheap ones of `words`; hostile garbage.
fn word(words: &'static [&'static str]) -> Values {
    Values {
        cheap: Some(
            proptest::sample::select(words)
                .prop_map(String::from)
                .boxed(),
        ),
        hostile: Some(garbage()),
    }
}

fn garbage() -> BoxedStrategy<String> {
    proptest::sample::select(&GARBAGE[..])
        .prop_map(String::from)
        .boxed()
}

/// The arguments of one option in a case: left out, cheap or hostile.
fn arguments(opt: &Opt) -> (BoxedStrategy<Vec<String>>, BoxedStrategy<Vec<String>>) {
    let name = opt.name.to_string();
    let with = |values: &Option<BoxedStrategy<String>>| -> BoxedStrategy<Vec<String>> {
        let name = name.clone();
        match values {
            Some(values) => values
                .clone()
                .prop_map(move |value| vec![name.clone(), value])
                .boxed(),
            None => Just(vec![name.clone()]).boxed(),
        }
    };
    let cheap = with(&opt.values.cheap);
    let cheap = if opt.always {
        cheap
    } else {
        proptest::option::of(cheap)
            .prop_map(Option::unwrap_or_default)
            .boxed()
    };
    let hostile = match &opt.values.hostile {
        Some(_) => with(&opt.values.hostile),
        // A flag has no hostile value: given twice, which clap refuses.
        None => Just(vec![name.clone(), name.clone()]).boxed(),
    };
    (cheap, hostile)
}

/// One case's command line after the fixed arguments.
fn command_lines(options: &[Opt]) -> BoxedStrategy<Vec<String>> {
    let (cheap, hostile): (Vec<_>, Vec<_>) = options.iter().map(arguments).unzip();
    let indices: Vec<usize> = (0..options.len()).collect();
    (
        cheap,
        hostile,
        proptest::sample::subsequence(indices, 0..=HOSTILE_PER_CASE.min(options.len())),
    )
        .prop_map(|(cheap, hostile, chosen)| {
            cheap
                .into_iter()
                .zip(hostile)
                .enumerate()
                .flat_map(
                    |(i, (cheap, hostile))| {
                        if chosen.contains(&i) { hostile } else { cheap }
                    },
                )
                .collect()
        })
        .boxed()
}

const BAUDS: &[&str] = &["9600", "19200", "38400", "57600", "115200"];
const LEVELS: &[&str] = &["error", "warn", "off", "warn,runner=error"];

/// Runs `tracker-app` with `fixed` then `args` in `dir`, under the memory and time
/// limits; its exit status, or why there is none.
fn run_limited(dir: &Path, args: &[String]) -> Result<ExitStatus, String> {
    let log = std::fs::File::create(dir.join("stderr.txt")).map_err(|e| e.to_string())?;
    let mut command = Command::new(env!("CARGO_BIN_EXE_tracker-app"));
    command
        .args(args)
        .current_dir(dir)
        .env_remove("RUST_LOG")
        .env("RUST_BACKTRACE", "0")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log);
    // SAFETY: setrlimit is async-signal-safe and touches nothing of the parent's; it
    // runs in the forked child before exec.
    unsafe {
        command.pre_exec(|| {
            let limit = libc::rlimit {
                rlim_cur: MEMORY_LIMIT_BYTES,
                rlim_max: MEMORY_LIMIT_BYTES,
            };
            if libc::setrlimit(libc::RLIMIT_AS, &limit) == 0 {
                Ok(())
            } else {
                Err(std::io::Error::last_os_error())
            }
        });
    }
    let mut child = command.spawn().map_err(|e| format!("cannot start: {e}"))?;
    let started = Instant::now();
    loop {
        match child.try_wait() {
            Ok(Some(status)) => return Ok(status),
            Ok(None) if started.elapsed() > TIME_LIMIT => {
                let _ = child.kill();
                let _ = child.wait();
                return Err(format!("still running after {TIME_LIMIT:?}: killed"));
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(10)),
            Err(e) => return Err(format!("cannot wait: {e}")),
        }
    }
}

/// Tries `CASES` command lines of `fixed` followed by every option's arguments, seeded
/// by `seed`; each must end with one of `allowed`.
fn never_panics(seed: u64, fixed: &[&str], options: Vec<Opt>, allowed: &[i32]) {
    let dir = tempfile::tempdir().expect("temp dir");
    let config = Config {
        cases: CASES,
        rng_seed: RngSeed::Fixed(seed),
        failure_persistence: None,
        // Each case is a process: shrink a little, not for minutes.
        max_shrink_iters: 8,
        ..Config::default()
    };
    let mut runner = TestRunner::new(config);
    let result = runner.run(&command_lines(&options), |chosen| {
        let mut args: Vec<String> = fixed.iter().map(|s| s.to_string()).collect();
        args.extend(chosen);
        let status = run_limited(dir.path(), &args).map_err(TestCaseError::fail)?;
        let said = std::fs::read_to_string(dir.path().join("stderr.txt")).unwrap_or_default();
        let tail: String = said.lines().rev().take(6).collect::<Vec<_>>().join(" | ");
        match status.code() {
            Some(code) if allowed.contains(&code) => Ok(()),
            code => Err(TestCaseError::fail(format!(
                "tracker-app {args:?} ended with {code:?} ({status}); stderr ends: {tail}"
            ))),
        }
    });
    if let Err(failure) = result {
        panic!("{failure}");
    }
}

#[test]
fn design_options_never_panic() {
    never_panics(
        71,
        &["design", "--output", "design"],
        vec![
            // Two robots on a short camera keep a case to a second or two.
            option("--robots", integer(2..=2)),
            option("--max-range-m", real(0.1..0.3)),
            option("--min-range-m", real(0.0..0.1)),
            option("--body-diameter-m", real(0.05..0.09)),
            option("--clearance-m", real(0.0..0.02)),
            option("--formation-error-m", real(0.0..0.03)),
            option("--heading-margin-deg", real(0.0..5.0)),
            option("--turn-radius-m", real(0.1..2.0)),
            option("--shape", word(&["abreast", "arc", "best"])),
            // The paper's camera (0.25 m): a wider one's search takes tens of seconds.
            option("--scenario", word(&["paper-simulation"])),
            option("--log-level", word(LEVELS)),
        ],
        &[0, 2],
    );
}

#[test]
fn montecarlo_options_never_panic() {
    never_panics(
        72,
        &["montecarlo", "--output", "montecarlo"],
        vec![
            given("--runs", integer(1..=3)),
            given("--duration", real(0.05..10.0)),
            option("--seed", integer(0..=5)),
            option("--threads", integer(1..=3)),
            flag("--variants"),
            option("--suite", word(&["robustness"])),
            option("--log-level", word(LEVELS)),
        ],
        &[0, 2],
    );
}

#[test]
fn rehearse_options_never_panic() {
    never_panics(
        74,
        &["rehearse", "--config", CONFIG],
        vec![
            option("--runs", integer(1..=2)),
            given("--duration", real(0.05..5.0)),
            option("--seed", integer(0..=5)),
            option("--baud", word(BAUDS)),
            option("--garble", real(0.0..1.0)),
            option("--drop", real(0.0..1.0)),
            option("--stall", real(0.0..1.0)),
            option("--stall-ms", integer(0..=3000)),
            option("--partial", real(0.0..1.0)),
            option("--interleave", real(0.0..1.0)),
            option("--not-found", real(0.0..1.0)),
            option("--faults-from", integer(0..=100)),
            option("--oracle", word(&["all", "position", "velocity"])),
            option("--log-level", word(&["off"])),
        ],
        // 1: every robot's run failed on a seed (all replies dropped, say), said so.
        &[0, 1, 2],
    );
}

/// The shipped team file for the emulator's pair, from the test's directory.
const CONFIG: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../config/emulator-pair.toml"
);

/// Options both calibrations take; the port does not exist, so each case ends at the
/// options or at the port, with 2.
fn link_options() -> Vec<Opt> {
    vec![
        option("--baud", word(BAUDS)),
        option("--speed", integer(1..=127)),
        option("--acceleration", integer(1..=255)),
        option("--samples", integer(1..=100)),
        option("--log-level", word(LEVELS)),
    ]
}

#[test]
fn calibrate_options_never_panic() {
    let port = "/nonexistent/khepera-port";
    let mut wheel_base = link_options();
    wheel_base.push(option("--nominal-mm", real(30.0..79.0)));
    wheel_base.push(option("--turns", integer(1..=20)));
    never_panics(
        75,
        &["calibrate", "wheel-base", "--port", port],
        wheel_base,
        &[2],
    );
    let mut camera = link_options();
    camera.push(given("--range-m", real(0.05..0.5)));
    camera.push(option("--back-off-m", real(0.01..0.3)));
    camera.push(option("--wheel-base-mm", real(30.0..79.0)));
    camera.push(option("--steps", integer(5..=60)));
    never_panics(76, &["calibrate", "camera", "--port", port], camera, &[2]);
}

#[test]
fn simulated_run_options_never_panic() {
    never_panics(
        77,
        &["--backend", "sim", "--output", "run", "--overwrite"],
        vec![
            given("--duration", real(0.05..30.0)),
            option("--seed", integer(0..=5)),
            option("--scenario", word(&["paper-simulation", "team-3"])),
            option("--log-level", word(LEVELS)),
            flag("--csv"),
        ],
        // 3: the target was never in every view (a run too short to acquire it).
        &[0, 2, 3],
    );
}

/// The named cases of issue 37 that 24 random cases may miss: each exits as said,
/// with a message that names the option.
#[test]
fn the_reported_option_values_exit_as_documented() {
    let dir = tempfile::tempdir().expect("temp dir");
    let u64_max = u64::MAX.to_string();
    for (args, code, needle) in [
        (
            vec![
                "montecarlo",
                "--seed",
                &u64_max,
                "--runs",
                "2",
                "--duration",
                "1",
            ],
            2,
            "--seed",
        ),
        (
            vec![
                "rehearse",
                "--seed",
                &u64_max,
                "--runs",
                "2",
                "--duration",
                "1",
            ],
            2,
            "--seed",
        ),
        (vec!["montecarlo", "--runs", "100000000000"], 2, "--runs"),
        (vec!["montecarlo", "--threads", "0"], 2, "--threads"),
        (
            vec!["design", "--min-range-m", "0.3", "--max-range-m", "0.1"],
            2,
            "--min-range-m",
        ),
        (
            vec!["design", "--formation-error-m", "1e9"],
            2,
            "--formation-error-m",
        ),
        (
            vec!["design", "--robots", "8", "--max-range-m", "1e300"],
            2,
            "--max-range-m",
        ),
        (vec!["design", "--clearance-m", "0"], 2, "--clearance-m"),
        (
            vec!["--duration", "1e-9", "--output", "short"],
            2,
            "shorter than one control period",
        ),
        (
            vec!["--log-level", "bogus", "--duration", "1"],
            2,
            "--log-level",
        ),
        (
            vec!["--port", "/dev/null", "--duration", "1"],
            2,
            "--port is for --backend khepera",
        ),
        (
            vec!["rehearse", "--baud", "1", "--duration", "1"],
            2,
            "not a Khepera II rate",
        ),
        (
            vec!["rehearse", "--drop", "1", "--duration", "2"],
            1,
            "no robot ran to the end",
        ),
        (
            vec!["calibrate", "wheel-base", "--port", "/nonexistent/port"],
            2,
            "/nonexistent/port",
        ),
    ] {
        let args: Vec<String> = args.iter().map(|s| s.to_string()).collect();
        let status = run_limited(dir.path(), &args).expect("ends");
        let said = std::fs::read_to_string(dir.path().join("stderr.txt")).unwrap_or_default();
        assert_eq!(status.code(), Some(code), "{args:?}: {said}");
        assert!(said.contains(needle), "{args:?}: {said}");
    }
}
