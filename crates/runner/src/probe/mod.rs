//! `tracker-app probe`: checks a robot's link and shows what its sensors see, for
//! setting a robot up, and checks what the code assumes of its camera where the
//! sources are thin: how often the image refreshes ([`refresh`]), and how the 4-bit
//! image and the brightest pixel's index lay the image out ([`layout`]).

pub mod checks;
pub mod layout;
pub mod refresh;

use std::fmt::Write as _;

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use hal_khepera::{HostClock, KheperaConfig, KheperaRobot, LinkConfig, Transport};
use khepera_protocol::camera::acquisition_period_ms;
use khepera_protocol::{CameraCommand, CameraReply};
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

/// Reads everything the probe shows and formats it; the camera checks run with the
/// K213's acquisition period set to `acquisition_period_id`.
pub fn probe<T: Transport>(
    robot: &mut KheperaRobot<T>,
    acquisition_period_id: u8,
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
        Ok(CameraReply::Version { version, revision }) => {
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
    if camera && let CameraReply::LightLevel(level) = robot.camera(CameraCommand::LightLevel)? {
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
    out.push_str(&camera_checks(robot, acquisition_period_id)?);
    Ok(finish(out, robot))
}

/// Sets the acquisition period, runs the camera checks, and formats their lines and
/// summary. Only a port gone or a cancel is an error: a check that cannot tell says so.
fn camera_checks<T: Transport>(
    robot: &mut KheperaRobot<T>,
    id: u8,
) -> Result<String, hal_khepera::KheperaError> {
    let mut out = String::new();
    let expected_ms = acquisition_period_ms(id);
    let period = expected_ms.map_or("not in KiKS's table".into(), |ms| {
        format!("{ms} ms by KiKS's table")
    });
    // Whatever the reply, the period is measured: a reply of another shape may still
    // have set it.
    match robot.camera(CameraCommand::AcquisitionPeriod { id }) {
        Ok(CameraReply::AcquisitionPeriodSet) => {
            let _ = writeln!(out, "period:     T,2,U,{id} answered t,2,u ({period})");
        }
        Ok(other) => {
            let _ = writeln!(out, "period:     T,2,U,{id} answered {other:?} ({period})");
        }
        Err(error) => {
            let _ = writeln!(
                out,
                "period:     T,2,U,{id} not taken ({error}); the camera's own period is measured"
            );
        }
    }
    // The layout first: the scene is the one the scan above just showed.
    let rounds = layout::read_rounds(robot, id)?;
    let reads = refresh::read_images(robot, refresh::window(expected_ms))?;
    let checks = [
        refresh::judge(&reads, id, expected_ms),
        layout::judge_nibbles(&rounds),
        layout::judge_index_base(&rounds),
    ];
    for check in &checks {
        let _ = writeln!(out, "{}", check.line());
    }
    out.push_str(&checks::summary(&checks));
    Ok(out)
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
mod tests;
