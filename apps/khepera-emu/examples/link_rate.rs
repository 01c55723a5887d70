//! Control cycles per second over the emulated serial link, against the bound that the
//! bytes per cycle and the baud rate allow.
//!
//!     cargo run --release -p khepera-emu --example link_rate [-- SECONDS [SCENARIO...]]
//!
//! One driver per emulated robot runs the full tracker cycle (encoders, camera, radio
//! status and reads, wheels, one radio message to each teammate) back to back with no
//! sleep, for each baud rate and camera read. By default the pair of the paper's
//! simulation; name `team-3`, `team-4` (or any built-in scenario) for larger teams.

use hal_sim::TeamWorld as _;
use std::time::{Duration, Instant};

use hal_khepera::{CameraRead, KheperaConfig, KheperaRobot, LinkConfig, SerialTransport};
use khepera_firmware::{Emulator, EmulatorConfig};
use runner::robot_loop::RobotLoop;
use team_file::Team;
use tracker_core::time::Time;

const BITS_PER_CHAR: f64 = khepera_protocol::BITS_PER_CHAR as f64;

struct Measured {
    cycles: u64,
    chars: u64,
    elapsed_s: f64,
}

fn drive(
    scenario: &Team,
    index: usize,
    port: &std::path::Path,
    baud: u32,
    camera: CameraRead,
    seconds: f64,
) -> Measured {
    let identity = scenario.identity(index);
    let config = KheperaConfig {
        link: LinkConfig {
            baud,
            ..LinkConfig::default()
        },
        camera_read: camera,
        radio_destinations: identity.teammates.iter().map(|(id, _)| *id).collect(),
        acquisition_period_id: None,
        ..KheperaConfig::default()
    };
    let transport =
        SerialTransport::open(&port.display().to_string(), baud).expect("open the emulated port");
    let mut robot = KheperaRobot::connect(transport, config).expect("connect");
    let tracker = scenario.tracker(index);
    // The tracker's own loop body, unpaced and recording nothing.
    let mut robot_loop = RobotLoop::new(tracker);
    let before = robot.link_stats();
    let start = Instant::now();
    let mut cycles = 0;
    while start.elapsed().as_secs_f64() < seconds {
        let now = Time::from_micros(start.elapsed().as_micros() as i64);
        robot_loop.cycle(&mut robot, now, &mut ()).expect("cycle");
        cycles += 1;
    }
    let after = robot.link_stats();
    Measured {
        cycles,
        chars: (after.bytes_sent - before.bytes_sent)
            + (after.bytes_received - before.bytes_received),
        elapsed_s: start.elapsed().as_secs_f64(),
    }
}

fn main() {
    let seconds: f64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(8.0);
    let mut names: Vec<String> = std::env::args().skip(2).collect();
    if names.is_empty() {
        names.push("paper-simulation".into());
    }
    println!(
        "| robots | baud | camera read | chars per cycle | cycles/s measured | bound baud/(11 chars) | share of bound |"
    );
    println!("|---|---|---|---|---|---|---|");
    for name in &names {
        let scenario = Team::built_in(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        let robots = scenario.robots.len();
        for baud in [9600u32, 38400, 115200] {
            for camera in [CameraRead::Full, CameraRead::FourBit, CameraRead::Brightest] {
                let world = scenario.build_world(1).expect("world");
                let emulator = Emulator::start(
                    world,
                    EmulatorConfig {
                        baud,
                        ..EmulatorConfig::default()
                    },
                )
                .expect("emulator");
                let ports = emulator.device_paths();
                let results: Vec<Measured> = std::thread::scope(|scope| {
                    let handles: Vec<_> = ports
                        .iter()
                        .enumerate()
                        .map(|(index, port)| {
                            let scenario = &scenario;
                            scope.spawn(move || drive(scenario, index, port, baud, camera, seconds))
                        })
                        .collect();
                    handles
                        .into_iter()
                        .map(|h| h.join().expect("driver thread"))
                        .collect()
                });
                emulator.shutdown();
                let m = &results[0];
                let rate = m.cycles as f64 / m.elapsed_s;
                let chars_per_cycle = m.chars as f64 / m.cycles.max(1) as f64;
                let bound = f64::from(baud) / (BITS_PER_CHAR * chars_per_cycle);
                println!(
                    "| {robots} | {baud} | {camera:?} | {chars_per_cycle:.0} | {rate:.2} | {bound:.2} | {:.0} % |",
                    100.0 * rate / bound
                );
                std::thread::sleep(Duration::from_millis(100));
            }
        }
    }
}
