//! Ground truth recorded while the emulator runs, and its CSV form.

use std::io::{self, Write};

use hal_sim::World;

/// The world at one instant: for evaluating a tracker run against the emulator.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthSample {
    /// World time: 0 when the world started.
    pub time_s: f64,
    /// The same instant on the trackers' shared robot clock (seconds since
    /// `ROBOT_CLOCK_EPOCH_UNIX_S`), once the world has started.
    pub clock_s: Option<f64>,
    /// Target position (x, y) in metres.
    pub target: [f64; 2],
    /// Per robot in world order: x and y in metres, heading in radians.
    pub robots: Vec<[f64; 3]>,
    /// Per robot: whether the target is geometrically in its camera's view.
    pub in_view: Vec<bool>,
}

impl TruthSample {
    /// Reads the truth off the world now.
    pub fn of(world: &World) -> Self {
        let target = world.target_position();
        let poses: Vec<_> = (0..world.robot_count())
            .map(|i| world.true_pose(i))
            .collect();
        Self {
            time_s: world.time_s(),
            clock_s: None,
            target: [target.x, target.y],
            robots: poses.iter().map(|p| [p.x(), p.y(), p.heading]).collect(),
            in_view: poses
                .iter()
                .map(|p| world.config().camera.in_view(p, &target))
                .collect(),
        }
    }
}

/// Writes `time_s,clock_s,target_x_m,target_y_m,r<id>_x_m,r<id>_y_m,r<id>_heading_rad,
/// r<id>_in_view,...` then one row per sample; in-view is 0 or 1, and `clock_s` (the
/// trackers' clock, to line the truth up with their records) is empty until the world
/// starts.
pub fn write_csv(mut out: impl Write, radio_ids: &[u8], samples: &[TruthSample]) -> io::Result<()> {
    write_header(&mut out, radio_ids)?;
    for sample in samples {
        write_row(&mut out, sample)?;
    }
    Ok(())
}

/// The CSV's header line, flushed.
pub fn write_header(out: &mut impl Write, radio_ids: &[u8]) -> io::Result<()> {
    let mut header = String::from("time_s,clock_s,target_x_m,target_y_m");
    for id in radio_ids {
        header.push_str(&format!(
            ",r{id}_x_m,r{id}_y_m,r{id}_heading_rad,r{id}_in_view"
        ));
    }
    writeln!(out, "{header}")?;
    out.flush()
}

/// One sample's CSV row, flushed.
pub fn write_row(out: &mut impl Write, sample: &TruthSample) -> io::Result<()> {
    // Fixed precision: micrometres and microradians are below any effect.
    let clock = sample.clock_s.map_or(String::new(), |c| format!("{c:.6}"));
    let mut row = format!(
        "{:.3},{clock},{:.6},{:.6}",
        sample.time_s, sample.target[0], sample.target[1]
    );
    for (pose, in_view) in sample.robots.iter().zip(&sample.in_view) {
        row.push_str(&format!(
            ",{:.6},{:.6},{:.6},{}",
            pose[0],
            pose[1],
            pose[2],
            u8::from(*in_view)
        ));
    }
    writeln!(out, "{row}")?;
    out.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_has_a_column_group_per_robot() {
        let sample = TruthSample {
            time_s: 0.1,
            clock_s: Some(97_000_000.25),
            target: [0.4, 0.0],
            robots: vec![[0.1, 0.2, 1.5], [0.3, -0.2, -1.0]],
            in_view: vec![true, false],
        };
        let mut out = Vec::new();
        write_csv(&mut out, &[1, 2], &[sample]).expect("written to memory");
        let text = String::from_utf8(out).expect("ASCII");
        let lines: Vec<_> = text.lines().collect();
        assert_eq!(
            lines[0],
            "time_s,clock_s,target_x_m,target_y_m,r1_x_m,r1_y_m,r1_heading_rad,r1_in_view,\
             r2_x_m,r2_y_m,r2_heading_rad,r2_in_view"
        );
        assert_eq!(
            lines[1],
            "0.100,97000000.250000,0.400000,0.000000,0.100000,0.200000,1.500000,1,0.300000,-0.200000,-1.000000,0"
        );
    }
}
