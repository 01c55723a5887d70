//! A conformance client: what the public Khepera II clients send, and what they expect
//! back, checked against the emulator over its pseudo-terminals, the way a user's own
//! client meets it. The client drives robot 1 alone, as kMatlab, KiKS's demos and every
//! single-robot client do, in the world the emulator runs by default (waiting for every
//! tracker before the target moves): a robot acts on its own commands at once.
//!
//! Each check names the client whose usage it follows (see docs/protocol.md for the
//! sources). The client is deliberately not the project's driver: raw lines, its own
//! parsing, no retries.

use hal_sim::TeamWorld as _;
use std::time::{Duration, Instant};

use hal_khepera::{SerialTransport, Transport};
use khepera_firmware::{Emulator, EmulatorConfig, FaultConfig};
use team_file::Team;
use tracker_core::time::Span;

const BAUD: u32 = 115_200;

/// A raw line client on one robot's port.
struct Client {
    port: SerialTransport,
    pending: Vec<u8>,
}

impl Client {
    fn open(emulator: &Emulator, index: usize) -> Client {
        let path = emulator.device_paths()[index].display().to_string();
        let port = SerialTransport::open(&path, BAUD).expect("the robot's pty opens");
        let mut client = Client {
            port,
            pending: Vec::new(),
        };
        // A robot just switched on prints its banner: kFlush (kMatlab) and iqr read
        // what is there before the first command.
        client.lines_until_quiet(Duration::from_millis(200));
        client
    }

    /// Sends `command` + LF (what every client sends) and reads one reply line.
    fn ask(&mut self, command: &str) -> Result<String, String> {
        self.send(command)?;
        self.line(Duration::from_secs(2))
            .ok_or_else(|| format!("no reply to {command:?} within 2 s"))
    }

    fn send(&mut self, command: &str) -> Result<(), String> {
        self.port
            .write_all(format!("{command}\n").as_bytes())
            .map_err(|e| format!("cannot write {command:?}: {e}"))
    }

    /// The next line (without its CR LF), or None after `wait`.
    fn line(&mut self, wait: Duration) -> Option<String> {
        let deadline = Instant::now() + wait;
        loop {
            if let Some(end) = self.pending.iter().position(|&b| b == b'\n') {
                let line: Vec<u8> = self.pending.drain(..=end).collect();
                let text = String::from_utf8_lossy(&line);
                return Some(text.trim_end_matches(['\r', '\n']).to_string());
            }
            let now = Instant::now();
            if now >= deadline {
                return None;
            }
            let mut buf = [0u8; 256];
            let slice = Span::from_micros((deadline - now).as_micros().min(20_000) as i64);
            match self.port.read_timeout(&mut buf, slice) {
                Ok(n) => self.pending.extend_from_slice(&buf[..n]),
                Err(_) => return None,
            }
        }
    }

    /// Every line that comes within `quiet` of the last (a multi-line text answer:
    /// kMatlab reads them until a time-out).
    fn lines_until_quiet(&mut self, quiet: Duration) -> Vec<String> {
        let mut lines = Vec::new();
        while let Some(line) = self.line(quiet) {
            lines.push(line);
        }
        lines
    }

    fn numbers(&mut self, command: &str, letter: &str) -> Result<Vec<i64>, String> {
        let reply = self.ask(command)?;
        let mut fields = reply.split(',');
        if fields.next() != Some(letter) {
            return Err(format!(
                "{command}: {reply:?} does not start with {letter:?}"
            ));
        }
        fields
            .map(|f| {
                f.trim()
                    .parse::<i64>()
                    .map_err(|_| format!("{command}: field {f:?} of {reply:?} is no integer"))
            })
            .collect()
    }

    fn counters(&mut self) -> Result<(i64, i64), String> {
        match self.numbers("H", "h")?.as_slice() {
            [left, right] => Ok((*left, *right)),
            other => Err(format!("H: {} fields, 2 expected", other.len())),
        }
    }

    fn expect(&mut self, command: &str, reply: &str) -> Result<(), String> {
        let got = self.ask(command)?;
        if got == reply {
            Ok(())
        } else {
            Err(format!("{command}: {got:?}, expected {reply:?}"))
        }
    }

    /// `count` integers in 0..=max after `prefix`.
    fn values(
        &mut self,
        command: &str,
        prefix: &str,
        count: usize,
        max: i64,
    ) -> Result<(), String> {
        let reply = self.ask(command)?;
        let Some(rest) = reply.strip_prefix(prefix) else {
            return Err(format!(
                "{command}: {reply:?} does not start with {prefix:?}"
            ));
        };
        let values: Vec<i64> = rest
            .split(',')
            .map(|f| {
                f.trim()
                    .parse::<i64>()
                    .map_err(|_| format!("{command}: {f:?}"))
            })
            .collect::<Result<_, _>>()?;
        if values.len() != count {
            return Err(format!(
                "{command}: {} values, {count} expected",
                values.len()
            ));
        }
        if let Some(bad) = values.iter().find(|v| !(0..=max).contains(*v)) {
            return Err(format!("{command}: {bad} outside 0..={max}"));
        }
        Ok(())
    }
}

fn pause(d: Duration) {
    // The emulator's world runs on the wall clock in its own thread: only waiting on
    // that clock shows what the robot does meanwhile.
    std::thread::sleep(d);
}

type Check = fn(&mut Client, &mut Client) -> Result<(), String>;

/// (what, whose usage, the check). `robot` is the driven one, `other` its teammate,
/// whose port is only read (no `D` ever reaches it).
const CHECKS: &[(&str, &str, Check)] = &[
    ("B versions", "kMatlab kBios", |r, _| {
        let reply = r.ask("B")?;
        let fields: Vec<&str> = reply.split(',').collect();
        (fields.len() == 3 && fields[0] == "b")
            .then_some(())
            .ok_or(format!("B: {reply:?}"))
    }),
    (
        "G,0,0 zeroes the counters",
        "kMatlab kSetEncoders; IAR",
        |r, _| {
            r.expect("G,0,0", "g")?;
            match r.counters()? {
                (0, 0) => Ok(()),
                other => Err(format!("H after G,0,0: {other:?}")),
            }
        },
    ),
    ("D sets speeds", "every client", |r, _| {
        r.expect("D,10,10", "d")
    }),
    (
        "E reads the commanded speed",
        "kMatlab kGetSpeed; Player",
        |r, _| {
            pause(Duration::from_millis(200));
            match r.numbers("E", "e")?.as_slice() {
                [10, 10] => Ok(()),
                other => Err(format!("E: {other:?} while D,10,10")),
            }
        },
    ),
    (
        "H counts while the wheels turn",
        "kMatlab kGetEncoders",
        |r, _| {
            let (left, right) = r.counters()?;
            pause(Duration::from_millis(300));
            let (left2, right2) = r.counters()?;
            // 10 pulses per 10 ms: about 300 pulses in 0.3 s.
            (left2 - left > 150 && right2 - right > 150)
                .then_some(())
                .ok_or(format!(
                    "H did not follow D,10,10: {left},{right} -> {left2},{right2}"
                ))
        },
    ),
    ("D,0,0 stops", "every client", |r, _| {
        r.expect("D,0,0", "d")?;
        pause(Duration::from_millis(200));
        let first = r.counters()?;
        pause(Duration::from_millis(200));
        let second = r.counters()?;
        (first == second)
            .then_some(())
            .ok_or(format!("H moved after D,0,0: {first:?} -> {second:?}"))
    }),
    (
        "J sets the move profile (4 values)",
        "kMatlab kSetProfile",
        |r, _| r.expect("J,40,64,40,64", "j"),
    ),
    (
        "C moves to absolute targets",
        "kMatlab kMoveTo; IAR",
        |r, _| {
            r.expect("G,0,0", "g")?;
            r.expect("C,600,-600", "c")
        },
    ),
    (
        "K reports moving during a C move",
        "kMatlab kStatus; KiKS",
        |r, _| match r.numbers("K", "k")?.as_slice() {
            [0, _, _, 0, _, _] => Ok(()),
            [a, _, _, b, _, _] if *a == 1 && *b == 1 => Err("K: on target straight after C".into()),
            other => Err(format!("K: {other:?}")),
        },
    ),
    (
        "K reports on target after a C move",
        "kMatlab kStatus",
        |r, _| {
            let deadline = Instant::now() + Duration::from_secs(5);
            loop {
                if let [1, _, _, 1, _, _] = r.numbers("K", "k")?.as_slice() {
                    return Ok(());
                }
                if Instant::now() > deadline {
                    return Err("K never on target within 5 s".into());
                }
                pause(Duration::from_millis(50));
            }
        },
    ),
    (
        "H at the C targets",
        "kMatlab readme session",
        |r, _| match r.counters()? {
            (600, -600) => Ok(()),
            other => Err(format!("H after C,600,-600: {other:?}")),
        },
    ),
    ("D after C goes back to speed mode", "KiKS", |r, _| {
        r.expect("D,0,0", "d")?;
        match r.numbers("K", "k")?.as_slice() {
            [0, 0, _, 0, 0, _] => Ok(()),
            other => Err(format!("K after D: {other:?}")),
        }
    }),
    ("A speed PID", "kMatlab kSetSpeedPID", |r, _| {
        r.expect("A,3800,800,100", "a")
    }),
    ("F position PID", "kMatlab kSetPositionPID", |r, _| {
        r.expect("F,3000,20,4000", "f")
    }),
    ("P PWM", "kMatlab kSetPWM", |r, _| {
        r.expect("P,0,0", "p")?;
        r.expect("D,0,0", "d")
    }),
    ("N proximity, 8 values", "every client", |r, _| {
        r.values("N", "n,", 8, 1023)
    }),
    ("O ambient, 8 values", "every client", |r, _| {
        r.values("O", "o,", 8, 1023)
    }),
    (
        "I analogue channels 0..5",
        "kMatlab kGetAnalog; RoadNarrows",
        |r, _| {
            for channel in 0..=5 {
                r.values(&format!("I,{channel}"), "i,", 1, 1023)?;
            }
            Ok(())
        },
    ),
    ("L LED on, toggle", "kMatlab kLED", |r, _| {
        r.expect("L,0,1", "l")?;
        r.expect("L,1,2", "l")
    }),
    ("R reads the extension bus", "kMatlab kReadByte", |r, _| {
        r.values("R,32", "r,", 1, 255)
    }),
    (
        "W writes the extension bus",
        "kMatlab kWriteByte",
        |r, _| r.expect("W,5,32", "w"),
    ),
    (
        "T,2,B camera version",
        "kMatlab kTurretBios; KiKS",
        |r, _| {
            let reply = r.ask("T,2,B")?;
            reply
                .starts_with("t,2,b,")
                .then_some(())
                .ok_or(format!("T,2,B: {reply:?}"))
        },
    ),
    (
        "T,2,U sets the acquisition period",
        "NIC; pyrorobotics",
        |r, _| r.expect("T,2,U,4", "t,2,u"),
    ),
    (
        "T,2,N full image, 64 values",
        "kMatlab kLinVis; NIC",
        |r, _| r.values("T,2,N", "t,2,n,", 64, 255),
    ),
    (
        "T,2,M 4-bit image, 32 values",
        "pyrorobotics; NIC",
        |r, _| r.values("T,2,M", "t,2,m,", 32, 255),
    ),
    (
        "T,2,S and T,2,T sub-sampled images",
        "pyrorobotics; NIC",
        |r, _| {
            r.values("T,2,S", "t,2,s,", 32, 255)?;
            r.values("T,2,T", "t,2,t,", 16, 255)
        },
    ),
    ("T,2,Q and T,2,R windows", "NIC; pyrorobotics", |r, _| {
        r.values("T,2,Q,0", "t,2,q,", 8, 255)?;
        r.values("T,2,R,48", "t,2,r,", 16, 255)
    }),
    (
        "T,2,O and T,2,P brightest and darkest pixel",
        "NIC; pyrorobotics",
        |r, _| {
            r.values("T,2,O", "t,2,o,", 1, 63)?;
            r.values("T,2,P", "t,2,p,", 1, 63)
        },
    ),
    ("T,2,L light level", "pyrorobotics; NIC", |r, _| {
        r.values("T,2,L", "t,2,l,", 2, 255)
    }),
    (
        "T,2,N refreshes while the robot turns",
        "kMatlab kLinVis",
        |r, _| {
            let first = r.ask("T,2,N")?;
            r.expect("D,-5,5", "d")?;
            pause(Duration::from_millis(600));
            let second = r.ask("T,2,N")?;
            r.expect("D,0,0", "d")?;
            (first != second)
                .then_some(())
                .ok_or("the image did not change in 0.6 s of turning".into())
        },
    ),
    ("T,4,B radio version", "KiKS", |r, _| {
        let reply = r.ask("T,4,B")?;
        reply
            .contains("b,")
            .then_some(())
            .ok_or(format!("T,4,B: {reply:?}"))
    }),
    ("T,4,F radio status", "kMatlab kRadio_status", |r, _| {
        r.values("T,4,F", "t,4,f,", 1, 7)
    }),
    (
        "T,4,R empty buffer, 18 zeros",
        "kMatlab kRadio_read; KiKS",
        |r, _| {
            let reply = r.ask("T,4,R")?;
            (reply == format!("t,4,r{}", ",0".repeat(18)))
                .then_some(())
                .ok_or(format!("T,4,R: {reply:?}"))
        },
    ),
    (
        "T,4,S sends to the teammate, delivered",
        "kMatlab kRadio_send; KiKS battle.m",
        |r, other| {
            let data = "1,2,3,4,5";
            let pad = ",0".repeat(11);
            r.expect(&format!("T,4,S,2,5,{data}{pad}"), "t,4,s")?;
            // The teammate's port is read, never driven: delivery must not wait for it.
            let deadline = Instant::now() + Duration::from_secs(3);
            loop {
                let reply = other.ask("T,4,R")?;
                let fields: Vec<&str> = reply.split(',').collect();
                if fields.len() == 21 && fields[3] == "1" {
                    // Sender, the length sent (KiKS battle.m slices by it), the data.
                    return (fields[4] == "5" && fields[5..10] == ["1", "2", "3", "4", "5"])
                        .then_some(())
                        .ok_or(format!("T,4,R on robot 2: {reply:?}"));
                }
                if Instant::now() > deadline {
                    return Err(format!(
                        "nothing reached robot 2 within 3 s (last {reply:?})"
                    ));
                }
                pause(Duration::from_millis(50));
            }
        },
    ),
    (
        "an unknown command answers Command not found",
        "kMatlab readme (kFlush)",
        |r, _| {
            r.send("X")?;
            let lines = r.lines_until_quiet(Duration::from_millis(300));
            lines
                .iter()
                .any(|l| l.contains("Command not found"))
                .then_some(())
                .ok_or(format!("X: {lines:?}"))
        },
    ),
    ("k-team answers a list", "kMatlab kTeam", |r, _| {
        r.send("k-team")?;
        let lines = r.lines_until_quiet(Duration::from_millis(300));
        (lines.len() > 1 && !lines.iter().any(|l| l.contains("Command not found")))
            .then_some(())
            .ok_or(format!("k-team: {lines:?}"))
    }),
    (
        "process and memory text commands",
        "kMatlab readme",
        |r, _| {
            r.send("process")?;
            let process = r.lines_until_quiet(Duration::from_millis(300));
            r.send("memory")?;
            let memory = r.lines_until_quiet(Duration::from_millis(300));
            (process.iter().any(|l| l.starts_with("Process"))
                && memory.iter().any(|l| l.starts_with("First free")))
            .then_some(())
            .ok_or(format!("process {process:?}, memory {memory:?}"))
        },
    ),
];

#[test]
fn a_client_driving_one_robot_finds_it_behaving_as_a_robot_does() {
    let world = Team::built_in("paper-simulation")
        .expect("built-in scenario")
        .build_world(1)
        .expect("its world");
    let config = EmulatorConfig {
        baud: BAUD,
        faults: FaultConfig::default(),
        // As `khepera-emu` runs without --start-now: the target waits for every port.
        wait_for_ports: true,
        ..EmulatorConfig::default()
    };
    let emulator = Emulator::start(world, config).expect("the emulator starts");
    let mut robot = Client::open(&emulator, 0);
    let mut other = Client::open(&emulator, 1);
    let failed: Vec<String> = CHECKS
        .iter()
        .filter_map(|(what, source, check)| {
            check(&mut robot, &mut other)
                .err()
                .map(|why| format!("{what} ({source}): {why}"))
        })
        .collect();
    assert!(
        failed.is_empty(),
        "{} of {} checks failed:\n{}",
        failed.len(),
        CHECKS.len(),
        failed.join("\n")
    );
    // The target still waits: robot 2 never had a D.
    assert!(
        emulator.started().is_none(),
        "the target started without robot 2"
    );
    assert_eq!(emulator.silent_robots(), [2]);
}
