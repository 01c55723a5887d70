//! `tracker-app probe`: checks a robot's link and shows what its sensors see, for
//! setting a robot up.

use std::fmt::Write as _;

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use hal_khepera::{HostClock, KheperaConfig, KheperaRobot, LinkConfig, Transport};
use khepera_protocol::CameraCommand;
use tracker_core::bearing::BearingExtractor;
use tracker_core::robot::{LinearCamera, Scan, Wheels};

use crate::hardware::HardwareError;

/// Rows of the scan plot.
const PLOT_ROWS: u8 = 8;

/// Connects to the robot over `transport` (the supervisor's relay to its port, at
/// `baud`), with a K213 acquisition period id to set if given. The robot's own radio
/// id is not known here, so it never sends.
///
/// Every wait ends soon after `cancel` is set (Ctrl-C).
pub fn connect<T: Transport>(
    transport: T,
    baud: u32,
    acquisition_period_id: Option<u8>,
    cancel: Arc<AtomicBool>,
) -> Result<KheperaRobot<T>, HardwareError> {
    let config = KheperaConfig {
        link: LinkConfig {
            baud,
            ..LinkConfig::default()
        },
        acquisition_period_id,
        ..KheperaConfig::default()
    };
    KheperaRobot::connect_cancellable(transport, HostClock, config, Some(cancel))
        .map_err(|source| HardwareError::Robot { id: 0, source })
}

/// Reads everything the probe shows and formats it.
pub fn probe<T: Transport>(
    robot: &mut KheperaRobot<T>,
) -> Result<String, hal_khepera::KheperaError> {
    let mut out = String::new();
    let versions = robot.versions()?;
    let _ = writeln!(
        out,
        "robot:      BIOS {} protocol {}",
        versions.bios, versions.protocol
    );
    // A turret that is missing or answers oddly is reported, not the end of the probe:
    // setting a robot up is when that is found out.
    let camera = match robot.camera(CameraCommand::Version) {
        Ok(khepera_protocol::CameraReply::Version { version, revision }) => {
            let _ = writeln!(out, "K213:       version {version} revision {revision}");
            true
        }
        Ok(other) => {
            let _ = writeln!(out, "K213:       unexpected version reply {other:?}");
            true
        }
        Err(error) => {
            let _ = writeln!(out, "K213:       no answer ({error})");
            false
        }
    };
    if camera
        && let khepera_protocol::CameraReply::LightLevel(level) =
            robot.camera(CameraCommand::LightLevel)?
    {
        let _ = writeln!(out, "light:      {level} (higher is darker)");
    }
    // KiKS answers T,4,B without its t,4, prefix.
    match robot.radio_version() {
        Ok((version, revision)) => {
            let _ = writeln!(out, "radio:      version {version} revision {revision}");
        }
        Err(error) => {
            let _ = writeln!(out, "radio:      no version ({error})");
        }
    }
    match robot.radio_status() {
        Ok(status) => {
            let _ = writeln!(
                out,
                "radio:      ready {} / message waiting {} / last send failed {}",
                status.ready_to_send, status.message_waiting, status.last_send_failed
            );
        }
        Err(error) => {
            let _ = writeln!(out, "radio:      no status ({error})");
        }
    }
    let counts = robot.read_encoders()?;
    let _ = writeln!(
        out,
        "encoders:   left {} right {} pulses",
        counts.left, counts.right
    );
    let (left, right) = robot.measured_speeds()?;
    let _ = writeln!(
        out,
        "speeds:     left {left} right {right} (pulses per 10 ms)"
    );
    let _ = writeln!(
        out,
        "proximity:  {:?} (0 left .. 5 right, 6-7 rear)",
        robot.proximity()?
    );
    let _ = writeln!(out, "ambient:    {:?}", robot.ambient()?);
    if !camera {
        return Ok(finish(out, robot));
    }
    let scan = robot.read_scan()?;
    out.push_str(&plot_scan(&scan));
    match BearingExtractor::default().extract(&scan) {
        Ok(bearing) => {
            let _ = writeln!(
                out,
                "bearing:    {:.2} deg at pixel {:.2} (contrast {}, {} px wide)",
                bearing.alpha_rad.to_degrees(),
                bearing.centre_px,
                bearing.contrast,
                bearing.width_px
            );
        }
        Err(reason) => {
            let _ = writeln!(out, "bearing:    none: {reason}");
        }
    }
    Ok(finish(out, robot))
}

/// The report with the link's counters at its end.
fn finish<T: Transport>(mut out: String, robot: &KheperaRobot<T>) -> String {
    let stats = robot.link_stats();
    let _ = write!(
        out,
        "link:       {} transactions, {} retries, {} bytes sent, {} received, {} resets",
        stats.transactions, stats.retries, stats.bytes_sent, stats.bytes_received, stats.resets
    );
    out
}

/// The scan as a small bar plot, pixel 0 (the left of the view) first.
pub fn plot_scan(scan: &Scan) -> String {
    let mut out = String::from("K213 scan (pixel 0 = left of view):\n");
    for row in (0..PLOT_ROWS).rev() {
        let threshold = u16::from(row) * 256 / u16::from(PLOT_ROWS);
        out.push_str("  |");
        for &value in &scan.0 {
            out.push(if u16::from(value) > threshold {
                '#'
            } else {
                ' '
            });
        }
        out.push_str("|\n");
    }
    out.push_str("   0");
    out.push_str(&" ".repeat(26));
    out.push_str("32");
    out.push_str(&" ".repeat(28));
    out.push_str("63\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let report = probe(&mut robot).expect("a report");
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
}
