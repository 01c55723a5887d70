//! The probe against robots that answer as the sources differ, and against the
//! emulated firmware.

use super::*;
use hal_khepera::SharedClock;
use tracker_core::robot::SCAN_PIXELS;
use tracker_core::time::{ReadClock as _, Span};

/// A robot with no turrets fitted, answering as KiKS does for an absent turret.
#[derive(Default)]
struct BareRobot {
    ready: Vec<u8>,
}

impl Transport for BareRobot {
    fn write_all(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        let reply: &[u8] = match bytes.first() {
            Some(b'B') => b"b,5.02,5.01\r\n",
            Some(b'T') => b"z,Turret order not supported\r\n",
            Some(b'H') => b"h,12,-3\r\n",
            Some(b'E') => b"e,0,0\r\n",
            Some(b'N') => b"n,1,2,3,4,5,6,7,8\r\n",
            Some(b'O') => b"o,450,450,450,450,450,450,450,450\r\n",
            _ => b"Command not found\r\n",
        };
        self.ready.extend_from_slice(reply);
        Ok(())
    }

    fn read_timeout(
        &mut self,
        buf: &mut [u8],
        _: tracker_core::time::Span,
    ) -> std::io::Result<usize> {
        let n = buf.len().min(self.ready.len());
        buf[..n].copy_from_slice(&self.ready[..n]);
        self.ready.drain(..n);
        Ok(n)
    }

    fn discard_input(&mut self) -> std::io::Result<()> {
        self.ready.clear();
        Ok(())
    }
}

#[test]
fn a_robot_without_turrets_is_probed_and_says_so() {
    let config = KheperaConfig {
        link: LinkConfig {
            retries: 0,
            drain_quiet_ms: 1,
            boot_drain_ms: 1,
            ..LinkConfig::default()
        },
        ..KheperaConfig::default()
    };
    let mut robot = KheperaRobot::connect(BareRobot::default(), config).expect("connects");
    let report = probe(&mut robot, 1).expect("a report");
    assert!(report.contains("BIOS 5.02 protocol 5.01"), "{report}");
    assert!(report.contains("K213:       no answer"), "{report}");
    assert!(report.contains("Turret order not supported"), "{report}");
    assert!(report.contains("radio:      no status"), "{report}");
    assert!(report.contains("encoders:   left 12 right -3"), "{report}");
    assert!(!report.contains("K213 scan"), "{report}");
}

#[test]
fn plot_shows_a_blob_where_it_is() {
    let mut pixels = [30u8; 64];
    pixels[10] = 250;
    let plot = plot_scan(&Scan(pixels));
    let top = plot.lines().nth(1).expect("top row");
    assert_eq!(top.find('#'), Some(3 + 10));
    assert_eq!(top.matches('#').count(), 1);
}

/// How a scripted K213 answers.
#[derive(Debug, Clone, Copy)]
struct Camera {
    /// A new image (its noise drawn again) every this long; None: never.
    period: Option<Span>,
    /// `M` sends the first pixel of each pair in the low nibble.
    low_nibble_first: bool,
    /// What `O` adds to the 0-based index.
    index_base: u8,
    /// The bright stripe ends at the last pixel, brightest there (else it is at 30 to
    /// 33, brightest at 31).
    stripe_at_the_end: bool,
}

impl Camera {
    /// As the code assumes the K213 answers, with id 1's period.
    const ASSUMED: Camera = Camera {
        period: Some(Span::from_millis(50)),
        low_nibble_first: false,
        index_base: 0,
        stripe_at_the_end: false,
    };
}

/// A robot with a scripted K213 and no radio, on a clock that only its line moves: the
/// wire takes 10 bits a character at 115200 baud, a wait for silence its whole time.
struct CameraRobot {
    camera: Camera,
    clock: SharedClock,
    ready: Vec<u8>,
}

/// One character's time at 115200 baud.
const CHAR_TIME: Span = Span::from_micros(87);

impl CameraRobot {
    fn connect(camera: Camera) -> KheperaRobot<CameraRobot> {
        let clock = SharedClock::new();
        let robot = CameraRobot {
            camera,
            clock: clock.clone(),
            ready: Vec::new(),
        };
        let config = KheperaConfig {
            link: LinkConfig {
                baud: 115_200,
                drain_quiet_ms: 5,
                boot_drain_ms: 5,
                ..LinkConfig::default()
            },
            ..KheperaConfig::default()
        };
        KheperaRobot::connect_on(robot, clock, config).expect("connects")
    }

    /// The image of the acquisition in force: a dark view with an uneven bright stripe
    /// at pixels 30 to 33, and a little noise drawn per acquisition.
    fn image(&self) -> [u8; SCAN_PIXELS] {
        let acquisition = self.camera.period.map_or(0, |period| {
            (self.clock.now() - tracker_core::time::Time::ZERO).as_micros() / period.as_micros()
        });
        let mut pixels = [0u8; SCAN_PIXELS];
        for (i, pixel) in pixels.iter_mut().enumerate() {
            *pixel = 40 + ((acquisition * 7 + i as i64 * 3) % 5) as u8;
        }
        if self.camera.stripe_at_the_end {
            pixels[60..64].copy_from_slice(&[90, 180, 120, 230]);
        } else {
            pixels[30..34].copy_from_slice(&[120, 230, 180, 90]);
        }
        pixels
    }

    fn camera_reply(&self, command: &[u8]) -> String {
        let image = self.image();
        let list = |values: &[u8]| {
            values
                .iter()
                .map(u8::to_string)
                .collect::<Vec<_>>()
                .join(",")
        };
        match command.get(4) {
            Some(b'B') => "t,2,b,1,0".into(),
            Some(b'L') => "t,2,l,1,44".into(),
            Some(b'U') => "t,2,u".into(),
            Some(b'N') => format!("t,2,n,{}", list(&image)),
            Some(b'M') => {
                let mut order = image;
                if self.camera.low_nibble_first {
                    for pair in order.chunks_exact_mut(2) {
                        pair.swap(0, 1);
                    }
                }
                format!(
                    "t,2,m,{}",
                    list(&khepera_protocol::camera::pack_4bit(&order))
                )
            }
            Some(b'O') => {
                let brightest = (0..SCAN_PIXELS)
                    .max_by_key(|&i| (image[i], std::cmp::Reverse(i)))
                    .unwrap_or(0);
                format!("t,2,o,{}", brightest + usize::from(self.camera.index_base))
            }
            _ => "z,Protocol error".into(),
        }
    }
}

impl Transport for CameraRobot {
    fn write_all(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        // The robot answers once the command's last byte is in.
        self.clock.advance(CHAR_TIME.times(bytes.len() as i64));
        let reply = match bytes.first() {
            Some(b'B') => "b,5.02,5.01".to_string(),
            Some(b'T') if bytes.starts_with(b"T,2,") => self.camera_reply(bytes),
            Some(b'T') => "z,Turret order not supported".into(),
            Some(b'H') => "h,0,0".into(),
            Some(b'E') => "e,0,0".into(),
            Some(b'D') => "d".into(),
            Some(b'N') => "n,1,2,3,4,5,6,7,8".into(),
            Some(b'O') => "o,450,450,450,450,450,450,450,450".into(),
            _ => "Command not found".into(),
        };
        self.ready.extend_from_slice(reply.as_bytes());
        self.ready.extend_from_slice(b"\r\n");
        Ok(())
    }

    fn read_timeout(&mut self, buf: &mut [u8], timeout: Span) -> std::io::Result<usize> {
        if self.ready.is_empty() {
            self.clock.advance(timeout);
            return Ok(0);
        }
        let n = buf.len().min(self.ready.len());
        buf[..n].copy_from_slice(&self.ready[..n]);
        self.ready.drain(..n);
        self.clock.advance(CHAR_TIME.times(n as i64));
        Ok(n)
    }

    fn discard_input(&mut self) -> std::io::Result<()> {
        self.ready.clear();
        Ok(())
    }
}

/// The report's line that starts with `label`.
fn line<'a>(report: &'a str, label: &str) -> &'a str {
    report
        .lines()
        .find(|line| line.starts_with(label))
        .unwrap_or_else(|| panic!("no {label} line in\n{report}"))
}

/// The period the image-rate line measured, in milliseconds.
fn measured_ms(report: &str) -> f64 {
    let rate = line(report, "image rate:");
    rate.split("changes every ")
        .nth(1)
        .and_then(|rest| rest.split(" ms").next())
        .and_then(|ms| ms.parse().ok())
        .unwrap_or_else(|| panic!("no period in {rate:?}"))
}

#[test]
fn a_camera_as_assumed_passes_every_check() {
    let mut robot = CameraRobot::connect(Camera::ASSUMED);
    let report = probe(&mut robot, 1).expect("a report");
    assert_eq!(
        line(&report, "period:"),
        "period:     T,2,U,1 answered t,2,u (50 ms by KiKS's table)"
    );
    assert!(
        line(&report, "image rate:").contains("holds: changes every"),
        "{report}"
    );
    assert!((measured_ms(&report) - 50.0).abs() < 2.0, "{report}");
    assert!(line(&report, "four-bit:").contains("holds:"), "{report}");
    assert!(line(&report, "index base:").contains("holds:"), "{report}");
    assert!(report.contains("checks:     3 of 3 held\n"), "{report}");
}

#[test]
fn a_frozen_camera_with_swapped_nibbles_and_one_based_index_fails_each_check() {
    let mut robot = CameraRobot::connect(Camera {
        period: None,
        low_nibble_first: true,
        index_base: 1,
        stripe_at_the_end: false,
    });
    let report = probe(&mut robot, 1).expect("a report");
    assert!(
        line(&report, "image rate:").contains(
            "FAILED: the image did not change in 1.5 s: point the camera at something moving"
        ),
        "{report}"
    );
    assert!(
        line(&report, "four-bit:").contains("FAILED: the first pixel is in the LOW nibble"),
        "{report}"
    );
    assert!(
        line(&report, "index base:").contains("FAILED: O counts from 1"),
        "{report}"
    );
    assert!(
        report.contains("checks:     0 of 3 held; before a run on this robot:"),
        "{report}"
    );
    for advice in [
        "the camera does not refresh",
        "camera_read = \"full\" (not \"four_bit\")",
        "camera_read = \"brightest\"",
    ] {
        assert!(report.contains(advice), "{advice}: {report}");
    }
}

#[test]
fn a_camera_at_another_period_fails_the_image_rate_only() {
    let mut robot = CameraRobot::connect(Camera {
        period: Some(Span::from_millis(200)),
        ..Camera::ASSUMED
    });
    let report = probe(&mut robot, 1).expect("a report");
    assert!(
        line(&report, "image rate:").contains("FAILED: changes every"),
        "{report}"
    );
    assert!((measured_ms(&report) - 200.0).abs() < 5.0, "{report}");
    assert!(report.contains("checks:     2 of 3 held;"), "{report}");
    assert!(report.contains("link.acquisition_period_id"), "{report}");
}

/// One robot at the origin facing +x, and the target 0.15 m ahead crossing the view
/// slowly: the world's own camera, pixel noise and all.
fn one_robot_world() -> hal_sim::World {
    use hal_sim::target::TargetMotion;
    use hal_sim::world::{RobotSpec, World, WorldConfig};
    let motion = TargetMotion::Line {
        start: [0.15, 0.01],
        heading_rad: -std::f64::consts::FRAC_PI_2,
        speed_mps: 0.01,
    };
    let robot = RobotSpec {
        radio_id: 1,
        start: tracker_core::geometry::Pose::new(0.0, 0.0, 0.0),
    };
    World::new(WorldConfig::default(), &motion, &[robot], 5).expect("a valid world")
}

#[test]
fn a_one_based_index_past_the_assumed_range_is_still_judged() {
    // The brightest pixel is the last: a 1-based camera answers `t,2,o,64`, which the
    // assumed range does not parse.
    let mut robot = CameraRobot::connect(Camera {
        index_base: 1,
        stripe_at_the_end: true,
        ..Camera::ASSUMED
    });
    let report = probe(&mut robot, 1).expect("a report");
    assert!(
        line(&report, "index base:").contains("FAILED: O counts from 1"),
        "{report}"
    );
}

#[test]
fn the_emulated_firmware_passes_every_check() {
    let world = one_robot_world();
    let (port, clock) =
        crate::rehearsal::simulated_line(world, khepera_firmware::FaultConfig::default(), 115_200);
    let config = KheperaConfig {
        link: LinkConfig {
            baud: 115_200,
            ..LinkConfig::default()
        },
        ..KheperaConfig::default()
    };
    let mut robot = KheperaRobot::connect_on(port, clock, config).expect("connects");
    let report = probe(&mut robot, 1).expect("a report");
    println!("{report}");
    assert!(
        line(&report, "image rate:").contains("holds: changes every"),
        "{report}"
    );
    assert!((measured_ms(&report) - 50.0).abs() < 2.0, "{report}");
    assert!(line(&report, "four-bit:").contains("holds:"), "{report}");
    assert!(line(&report, "index base:").contains("holds:"), "{report}");
    assert!(report.contains("checks:     3 of 3 held\n"), "{report}");
}
