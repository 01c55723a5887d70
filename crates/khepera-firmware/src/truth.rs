//! The emulator's ground truth: the world read off as the record's [`Truth`], stamped
//! on the robots' clock so that it lines up with their records, and written as a record
//! (`tracker-app score` reads it with the same reader as the runs).

use std::path::Path;

use hal_sim::World;
use run_record::{Header, RecordError, RecordWriter, RunOutcome, Sink, Source, Truth};
use tracker_core::geometry::{Point2, Pose};
use tracker_core::time::Time;

/// The world now, stamped `clock`: the same instant on the robots' clock.
pub fn truth_of(world: &World, clock: Time) -> Truth {
    let target = world.target_position();
    Truth {
        time: clock,
        target: [target.x, target.y],
        robots: (0..world.robot_count())
            .map(|i| {
                let pose = world.true_pose(i);
                [pose.x(), pose.y(), pose.heading]
            })
            .collect(),
    }
}

/// Per robot of `truth`: whether the target is geometrically in its camera's view in
/// `world`'s camera (no noise: what the camera should see).
pub fn in_view(world: &World, truth: &Truth) -> Vec<bool> {
    let target = Point2::new(truth.target[0], truth.target[1]);
    truth
        .robots
        .iter()
        .map(|&[x, y, heading]| {
            world
                .config()
                .camera
                .in_view(&Pose::new(x, y, heading), &target)
        })
        .collect()
}

/// A truth record as it is written: its header (the team's; its source becomes
/// [`Source::EmulatorTruth`] when the world starts), then each sample, each in a block
/// of its own, so a killed emulator leaves the truth up to its last sample.
pub struct TruthRecording {
    writer: RecordWriter,
    header: Header,
}

impl TruthRecording {
    /// `writer` freshly created; `header` the team's (see `runner::truth_header`).
    pub fn new(writer: RecordWriter, header: Header) -> Self {
        Self { writer, header }
    }

    pub fn path(&self) -> &Path {
        self.writer.path()
    }

    /// Writes the header: world time 0 was `world_start` on the robots' clock.
    pub fn start(&mut self, world_start: Time) -> Result<(), RecordError> {
        let mut header = self.header.clone();
        header.source = Source::EmulatorTruth { world_start };
        self.writer.record(&run_record::Entry::Header(header))?;
        self.writer.flush()
    }

    pub fn sample(&mut self, truth: &Truth) -> Result<(), RecordError> {
        self.writer
            .record(&run_record::Entry::Truth(truth.clone()))?;
        self.writer.flush()
    }

    /// Ends the record: the emulator stopped when its owner said.
    pub fn end(mut self) -> Result<(), RecordError> {
        self.writer.end(RunOutcome::Completed)
    }
}

/// Writes a whole truth record at `path`: the rehearsal's, as the emulator writes its
/// own.
pub fn write_truth(
    path: &Path,
    header: Header,
    world_start: Time,
    samples: &[Truth],
) -> Result<(), RecordError> {
    let mut recording = TruthRecording::new(RecordWriter::create(path)?, header);
    recording.start(world_start)?;
    for sample in samples {
        recording.sample(sample)?;
    }
    recording.end()
}

#[cfg(test)]
mod tests {
    use super::*;
    use run_record::{Entry, read_record};

    #[test]
    fn a_truth_record_reads_back_with_its_world_start() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("truth.bin");
        let header = Header {
            format: run_record::FORMAT_VERSION,
            scenario: "pair".into(),
            source: Source::Simulation { seed: 1 },
            robot_ids: vec![1, 2],
            control_period: tracker_core::time::Span::from_millis(50),
            expectation: run_record::Expectation::paper_pair(),
            camera: run_record::CameraView {
                field_of_view_rad: 0.6,
                max_range_m: 0.25,
                mount_offset_m: 0.0,
            },
        };
        let start = Time::from_millis(97_000_000);
        let samples: Vec<Truth> = (0..3)
            .map(|k| Truth {
                time: Time::from_millis(97_000_000 + 100 * k),
                target: [0.4, 0.01 * k as f64],
                robots: vec![[0.1, 0.2, 1.5], [0.3, -0.2, -1.0]],
            })
            .collect();
        write_truth(&path, header.clone(), start, &samples).expect("written");
        let mut back = Vec::new();
        let (read_header, cut_short) = read_record(&path, &mut back).expect("read");
        assert!(!cut_short);
        assert_eq!(
            read_header.source,
            Source::EmulatorTruth { world_start: start }
        );
        assert_eq!(read_header.robot_ids, header.robot_ids);
        let read: Vec<Truth> = back
            .into_iter()
            .filter_map(|e| match e {
                Entry::Truth(t) => Some(t),
                _ => None,
            })
            .collect();
        assert_eq!(read, samples);
    }
}
