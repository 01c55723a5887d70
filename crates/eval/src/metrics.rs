//! The run summary, with the words of the algorithm note, section 8, computed from
//! the record as it streams: memory stays bounded however long the run.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};
use tracker_core::estimation::crb_rms;
use tracker_core::geometry::{Point2, Pose, wrap_angle};
use tracker_core::planning::Slot;
use tracker_core::time::{Span, Time};

pub use run_record::Expectation;
use run_record::{
    Bearing, CameraView, Entry, EventKind, Fix, LinkCounts, RecordError, Rejection, Sink, Truth,
};

/// A robot that refused this many frames or more within one second, frames too old
/// to use aside (a backlog after a stall is the link's, not another radio's), saw a
/// flood: more than a teammate at a 50 ms period sends, so that corrupted frames
/// and duplicates (replays) of a team's own traffic stay below it.
pub const FLOOD_REFUSED_PER_S: usize = 30;

const ONE_SECOND: Span = Span::from_secs(1);

/// Tolerances of "converged".
pub const CONVERGED_DISTANCE_M: f64 = 0.01;
pub const CONVERGED_BEARING_RAD: f64 = 2.0 * std::f64::consts::PI / 180.0;

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FormationErrors {
    /// RMS and largest |separation - p| after convergence.
    pub separation_rms_m: f64,
    pub separation_max_m: f64,
    /// RMS and largest |d_m - desired| (midpoint to target).
    pub distance_rms_m: f64,
    pub distance_max_m: f64,
    /// RMS and largest bearing error over all robots.
    pub bearing_rms_rad: f64,
    pub bearing_max_rad: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RobotSummary {
    pub id: u8,
    pub in_view_share: f64,
    pub losses: usize,
    pub recoveries: usize,
    pub rejected_frames: usize,
    /// Of those, frames that failed the team key's check (forged, another team's, or
    /// a robot without the key).
    #[serde(default)]
    pub unauthenticated_frames: usize,
    /// The most frames refused within one second, those too old to use aside: a
    /// flood of forgeries shows here, see [`FLOOD_REFUSED_PER_S`].
    #[serde(default)]
    pub refused_peak_per_s: usize,
    /// The team had no radio key: any radio could send frames this robot accepted.
    #[serde(default)]
    pub radio_unauthenticated: bool,
    /// Frames a simulated attacker sent this robot, and how many it accepted.
    #[serde(default)]
    pub forged_frames: usize,
    #[serde(default)]
    pub forged_accepted: usize,
    /// Teammate frames accepted, and how old they were when this robot took them
    /// (its cycle's time less the frame's stamp), s: the median and the 90th
    /// percentile. A frame older than `tracker.max_frame_age_s` is rejected instead.
    #[serde(default)]
    pub accepted_frames: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame_age_median_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame_age_p90_s: Option<f64>,
    /// Bearings the filter refused (outside its gate, or older than its window).
    #[serde(default)]
    pub refused_bearings: usize,
    /// Fixes refused for lying beyond the camera's range from a robot that made them.
    #[serde(default)]
    pub refused_fixes: usize,
    /// The longest time between two of this robot's cycles, s: how long a command
    /// stood, whether or not the link was counted as down meanwhile.
    #[serde(default)]
    pub longest_cycle_gap_s: f64,
    /// What the serial link went through (hardware runs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link: Option<LinkCounts>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Summary {
    /// How the run ended, when known (a run's own summary, or its record's end).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outcome: Option<crate::outcome::Outcome>,
    /// Whether the record is whole, or what is wrong with it, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub record: Option<crate::outcome::RecordCheck>,
    pub duration_s: f64,
    /// A hardware run's start on the shared robot clock (seconds since its epoch); the
    /// summary's other times count from it. None in simulation, whose clock starts at
    /// the run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clock_at_start_s: Option<f64>,
    pub ticks: usize,
    /// Ticks that had their ground truth: none in a hardware run's own record, which
    /// then scores nothing (`tracker-app score --truth` merges in the emulator's).
    #[serde(default)]
    pub truth_ticks: usize,
    /// Time the formation first converged and stayed so for an event period.
    pub converged_at_s: Option<f64>,
    /// Planner events (re-plans, not holds) before that.
    pub events_to_converge: Option<u64>,
    /// Share of ticks with the target in every robot's view.
    pub all_in_view_share: f64,
    /// When every robot first had the target in view at once (seconds on the run's
    /// clock); None if that never happened: the team never acquired the target.
    pub first_all_in_view_s: Option<f64>,
    /// Every time the target came back into every view after being out of one
    /// (the first acquisition included), for reacquisition times (not in the JSON).
    #[serde(skip)]
    pub all_in_view_from_s: Vec<f64>,
    /// The same, counted from convergence on ("tracks" needs 95%).
    pub all_in_view_after_convergence: Option<f64>,
    /// The same, counted from the first tick with the target in every view on (the
    /// placement suite's "tracks after acquisition"); None if that never came.
    #[serde(default)]
    pub all_in_view_after_acquisition: Option<f64>,
    /// Share of the ticks with truth at which the target lay inside every camera's
    /// view and range by the true poses, whether or not a cycle ran then: the
    /// measure for a link that stalls, where a robot whose loop waits takes no
    /// picture (and the share above counts it as not seeing).
    #[serde(default)]
    pub truth_all_in_view_share: Option<f64>,
    pub tracks: bool,
    /// Fixes every robot made.
    pub fixes: usize,
    /// Fixes scored against the truth (simulation): the snapshot RMSE's sample.
    pub scored_fixes: usize,
    /// RMS error of the triangulated fixes against the true target at the fix time.
    pub snapshot_rmse_m: Option<f64>,
    /// RMS of the Cramer-Rao bound along the same fixes (true poses, true noise).
    pub snapshot_bound_m: Option<f64>,
    pub snapshot_rmse_over_bound: Option<f64>,
    /// RMS error of every robot's (filtered, predicted) estimate at each tick.
    pub estimate_rmse_m: Option<f64>,
    /// Mean over the ticks of the first robot's position NEES, e^T P^-1 e (2 degrees
    /// of freedom: 2 for a consistent filter), where the estimator gives a covariance.
    pub mean_nees: Option<f64>,
    /// Per tick index, the first robot's NEES and 1, or (0, 0) without one: what a
    /// Monte Carlo evaluation averages over runs (not in the JSON). The robots' filters
    /// fuse the same bearings, so only one robot's errors are independent samples.
    #[serde(skip)]
    pub nees_by_tick: Vec<(f64, u32)>,
    pub formation_after_convergence: Option<FormationErrors>,
    pub robots: Vec<RobotSummary>,
    /// A simulated world in which no radio but the team's sent a frame: frames without
    /// a key could not have come from anyone else, so the text does not warn of them
    /// (not in the JSON; the robots' `radio_unauthenticated` still says what was).
    #[serde(skip)]
    pub closed_channel: bool,
}

/// True formation errors at one tick: separation, distance, and per-robot bearing.
fn formation_errors(
    expect: &Expectation,
    target: &Point2<f64>,
    robots: &[Pose],
) -> (f64, f64, Vec<f64>) {
    let count = robots.len() as f64;
    let midpoint = robots
        .iter()
        .fold(Point2::origin(), |m, r| m + r.position.coords / count);
    // The worst pair: every two robots should be as far apart as their slots say.
    let mut separation: f64 = 0.0;
    for i in 0..robots.len() {
        for j in i + 1..robots.len() {
            let (Some(si), Some(sj)) = (expect.slot(i), expect.slot(j)) else {
                continue;
            };
            let apart = (si.offset_m - sj.offset_m).hypot(si.forward_m - sj.forward_m);
            let error = (robots[i].position - robots[j].position).norm() - apart;
            if error.abs() > separation.abs() {
                separation = error;
            }
        }
    }
    let bearings = robots
        .iter()
        .zip(&expect.desired_bearings)
        .map(|(pose, desired)| wrap_angle(pose.relative_bearing_to(target) - desired))
        .collect();
    // The robots' centroid stands at their mean slot, this far from the target.
    let slots: Vec<Slot> = (0..robots.len()).filter_map(|i| expect.slot(i)).collect();
    let known = slots.len().max(1) as f64;
    let mean_offset = slots.iter().map(|s| s.offset_m).sum::<f64>() / known;
    let mean_forward = slots.iter().map(|s| s.forward_m).sum::<f64>() / known;
    let wanted = (expect.formation.target_distance_m - mean_forward).hypot(mean_offset);
    (separation, (target - midpoint).norm() - wanted, bearings)
}

/// Sum of squares and largest magnitude of a stream of values.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Moments {
    count: u64,
    sum_squares: f64,
    max_abs: f64,
}

impl Moments {
    fn add(&mut self, value: f64) {
        self.count += 1;
        self.sum_squares += value * value;
        self.max_abs = self.max_abs.max(value.abs());
    }

    fn rms(&self) -> Option<f64> {
        (self.count > 0).then(|| (self.sum_squares / self.count as f64).sqrt())
    }
}

/// What is counted from the start of a spell within the tolerances on, to learn the
/// share in view and the formation errors after convergence without keeping the run.
#[derive(Debug, Clone, Default)]
struct SinceStart {
    ticks: u64,
    all_seen: u64,
    separation: Moments,
    distance: Moments,
    bearing: Moments,
}

#[derive(Debug, Clone, Default)]
struct RobotCounts {
    cycles: u64,
    seen: u64,
    losses: usize,
    recoveries: usize,
    rejected: usize,
    /// The times of the frames refused within the last second (too old ones aside),
    /// and the most ever.
    recent_rejections: VecDeque<Time>,
    rejected_peak: usize,
    unauthenticated: usize,
    radio_unauthenticated: bool,
    /// The attacker's frames sent to this robot: (sender, sequence, stamp).
    forged: std::collections::HashSet<(u8, u8, Time)>,
    forged_sent: usize,
    forged_accepted: usize,
    accepted_ages_s: Vec<f64>,
    refused_bearings: usize,
    refused_fixes: usize,
    link: Option<LinkCounts>,
    last_cycle: Option<Time>,
    longest_gap: Span,
}

/// The tick being gathered: its time, its truth and which robots saw the target.
#[derive(Debug, Clone)]
struct OpenTick {
    time: Time,
    truth: Option<Truth>,
    seen: Vec<bool>,
    planned_by_first: u64,
}

/// How far back fixes look for the truth at their time: past the tracker's pairing
/// history (2 s), so every fix finds its tick.
const TRUTH_HISTORY: Span = Span::from_millis(3000);

/// Computes the [`Summary`] from entries as they come. A tick is the entries of one
/// time; in simulation each starts with its truth.
pub struct SummaryBuilder {
    expect: Expectation,
    robot_ids: Vec<u8>,
    first_time: Option<Time>,
    last_time: Option<Time>,
    ticks: u64,
    truth_ticks: u64,
    all_seen: u64,
    /// The cameras' view, from the record's header: for the truth's in-view share.
    camera: Option<CameraView>,
    truth_all_seen: u64,
    open: Option<OpenTick>,
    planned_by_first: u64,
    /// A spell within the tolerances: its start, and the planned events before it.
    spell: Option<(Time, u64)>,
    converged: bool,
    since: SinceStart,
    truths: VecDeque<Truth>,
    fixes: usize,
    fix_errors: Moments,
    fix_bounds: Moments,
    estimate_errors: Moments,
    nees_by_tick: Vec<(f64, u32)>,
    all_in_view_from_s: Vec<f64>,
    all_seen_before: bool,
    /// Ticks from the first with the target in every view on, and those with it so.
    after_acquisition: (u64, u64),
    robots: Vec<RobotCounts>,
    /// The header says the record is a simulated world's.
    simulated: bool,
    /// The header says the record is one robot's on hardware, and it holds no truth:
    /// its times are the shared robot clock's, and the summary counts from its first
    /// tick.
    hardware: bool,
}

/// The position NEES e^T P^-1 e of an error against a covariance (xx, xy, yy); None
/// when the covariance is not positive definite.
pub fn position_nees(error: [f64; 2], covariance: [f64; 3]) -> Option<f64> {
    let [xx, xy, yy] = covariance;
    let det = xx * yy - xy * xy;
    if !(det.is_finite() && det > 0.0 && xx > 0.0) {
        return None;
    }
    let [ex, ey] = error;
    Some((yy * ex * ex - 2.0 * xy * ex * ey + xx * ey * ey) / det)
}

/// Whether `target` lies inside the camera's view and range from `robot` (the
/// lens ahead of the axis; an ideal lens, so the edge is the view's half-angle).
fn in_view(camera: &CameraView, robot: &Pose, target: &Point2<f64>) -> bool {
    let lens = Pose {
        position: robot.position + camera.mount_offset_m * robot.forward(),
        heading: robot.heading,
    };
    (target - lens.position).norm() <= camera.max_range_m
        && lens.relative_bearing_to(target).abs() <= 0.5 * camera.field_of_view_rad
}

fn point(xy: [f64; 2]) -> Point2<f64> {
    Point2::new(xy[0], xy[1])
}

fn pose(xyh: [f64; 3]) -> Pose {
    Pose::new(xyh[0], xyh[1], xyh[2])
}

impl SummaryBuilder {
    pub fn new(expect: Expectation, robot_ids: Vec<u8>) -> Self {
        Self {
            robots: vec![RobotCounts::default(); robot_ids.len()],
            expect,
            robot_ids,
            first_time: None,
            last_time: None,
            ticks: 0,
            truth_ticks: 0,
            all_seen: 0,
            camera: None,
            truth_all_seen: 0,
            open: None,
            planned_by_first: 0,
            spell: None,
            converged: false,
            since: SinceStart::default(),
            truths: VecDeque::new(),
            fixes: 0,
            fix_errors: Moments::default(),
            fix_bounds: Moments::default(),
            estimate_errors: Moments::default(),
            nees_by_tick: Vec::new(),
            simulated: false,
            hardware: false,
            all_in_view_from_s: Vec::new(),
            all_seen_before: false,
            after_acquisition: (0, 0),
        }
    }

    fn index_of(&self, robot: u8) -> Option<usize> {
        self.robot_ids.iter().position(|&id| id == robot)
    }

    /// The tick at `time`, closing the one before when time moved on.
    fn tick_at(&mut self, time: Time) -> &mut OpenTick {
        if self.open.as_ref().is_some_and(|t| t.time != time) {
            self.close_tick();
        }
        let robots = self.robot_ids.len();
        self.open.get_or_insert_with(|| OpenTick {
            time,
            truth: None,
            seen: vec![false; robots],
            planned_by_first: 0,
        })
    }

    /// Seconds of `time` from the run's start: a hardware run's first tick, or the
    /// simulated clock's zero.
    fn since_start(&self, time: Time) -> f64 {
        match self.first_time.filter(|_| self.hardware) {
            Some(first) => (time - first).as_secs_f64(),
            None => time.as_secs_f64(),
        }
    }

    fn close_tick(&mut self) {
        let Some(tick) = self.open.take() else {
            return;
        };
        self.ticks += 1;
        self.truth_ticks += u64::from(tick.truth.is_some());
        self.first_time.get_or_insert(tick.time);
        self.last_time = Some(tick.time);
        let all_seen = !tick.seen.is_empty() && tick.seen.iter().all(|&s| s);
        self.all_seen += u64::from(all_seen);
        if all_seen && !self.all_seen_before {
            let since_start = self.since_start(tick.time);
            self.all_in_view_from_s.push(since_start);
        }
        if !self.all_in_view_from_s.is_empty() {
            self.after_acquisition.0 += 1;
            self.after_acquisition.1 += u64::from(all_seen);
        }
        self.all_seen_before = all_seen;
        if let (Some(truth), Some(camera)) = (&tick.truth, &self.camera) {
            let target = point(truth.target);
            let all = truth
                .robots
                .iter()
                .all(|&robot| in_view(camera, &pose(robot), &target));
            self.truth_all_seen += u64::from(all && !truth.robots.is_empty());
        }
        let errors = tick.truth.as_ref().map(|truth| {
            let robots: Vec<Pose> = truth.robots.iter().copied().map(pose).collect();
            formation_errors(&self.expect, &point(truth.target), &robots)
        });
        let within = errors.as_ref().is_some_and(|(sep, dist, bearings)| {
            sep.abs() <= CONVERGED_DISTANCE_M
                && dist.abs() <= CONVERGED_DISTANCE_M
                && bearings.iter().all(|b| b.abs() <= CONVERGED_BEARING_RAD)
        });
        if !self.converged {
            match (within, self.spell) {
                (true, None) => {
                    self.spell = Some((tick.time, self.planned_by_first));
                    self.since = SinceStart::default();
                }
                (false, Some(_)) => self.spell = None,
                _ => {}
            }
        }
        if self.spell.is_some() {
            self.since.ticks += 1;
            self.since.all_seen += u64::from(all_seen);
            if let Some((sep, dist, bearings)) = &errors {
                self.since.separation.add(*sep);
                self.since.distance.add(*dist);
                for b in bearings {
                    self.since.bearing.add(*b);
                }
            }
        }
        if let Some((start, _)) = self.spell
            && tick.time - start >= self.expect.event_period
        {
            self.converged = true;
        }
        self.planned_by_first += tick.planned_by_first;
        if let Some(truth) = tick.truth {
            self.truths.push_back(truth);
            while self
                .truths
                .front()
                .is_some_and(|t| tick.time - t.time > TRUTH_HISTORY)
            {
                self.truths.pop_front();
            }
        }
    }

    fn truth_at(&self, time: Time) -> Option<&Truth> {
        let open = self
            .open
            .as_ref()
            .and_then(|t| t.truth.as_ref())
            .filter(|t| t.time == time);
        open.or_else(|| self.truths.iter().rev().find(|t| t.time == time))
    }

    fn score_fix(&mut self, fix: &Fix) {
        self.fixes += 1;
        let Some(truth) = self.truth_at(fix.fix_time) else {
            return;
        };
        let observers: Vec<(Point2<f64>, f64)> = fix
            .robots
            .iter()
            .filter_map(|id| self.index_of(*id))
            .filter_map(|index| truth.robots.get(index))
            .map(|&xyh| {
                let pose = pose(xyh);
                let lens = pose.position + self.expect.lens_offset_m * pose.forward();
                (lens, self.expect.bearing_sigma_rad)
            })
            .collect();
        let target = point(truth.target);
        // Errors and bounds over the same fixes, or their ratio means nothing.
        if let Some(bound) = crb_rms(&observers, &target) {
            let error = (point(fix.position) - target).norm();
            self.fix_errors.add(error);
            self.fix_bounds.add(bound);
        }
    }

    /// The summary of everything recorded so far.
    pub fn finish(mut self) -> Summary {
        self.close_tick();
        let share = |part: u64, whole: u64| {
            if whole == 0 {
                0.0
            } else {
                part as f64 / whole as f64
            }
        };
        let converged = self.spell.filter(|_| self.converged);
        let all_in_view_after_convergence =
            converged.map(|_| share(self.since.all_seen, self.since.ticks));
        let snapshot_rmse_m = self.fix_errors.rms();
        let snapshot_bound_m = self.fix_bounds.rms();
        let since = &self.since;
        Summary {
            outcome: None,
            record: None,
            duration_s: match (self.first_time, self.last_time) {
                (Some(first), Some(last)) => (last - first).as_secs_f64(),
                _ => 0.0,
            },
            clock_at_start_s: self
                .first_time
                .filter(|_| self.hardware)
                .map(Time::as_secs_f64),
            ticks: self.ticks as usize,
            truth_ticks: self.truth_ticks as usize,
            converged_at_s: converged.map(|(start, _)| self.since_start(start)),
            events_to_converge: converged.map(|(_, planned)| planned),
            all_in_view_share: share(self.all_seen, self.ticks),
            first_all_in_view_s: self.all_in_view_from_s.first().copied(),
            all_in_view_from_s: std::mem::take(&mut self.all_in_view_from_s),
            all_in_view_after_convergence,
            all_in_view_after_acquisition: (self.after_acquisition.0 > 0)
                .then(|| share(self.after_acquisition.1, self.after_acquisition.0)),
            truth_all_in_view_share: self
                .camera
                .filter(|_| self.truth_ticks > 0)
                .map(|_| share(self.truth_all_seen, self.truth_ticks)),
            tracks: all_in_view_after_convergence.is_some_and(|s| s >= 0.95),
            fixes: self.fixes,
            scored_fixes: self.fix_errors.count as usize,
            snapshot_rmse_m,
            snapshot_bound_m,
            snapshot_rmse_over_bound: match (snapshot_rmse_m, snapshot_bound_m) {
                (Some(e), Some(b)) if b > 0.0 => Some(e / b),
                _ => None,
            },
            estimate_rmse_m: self.estimate_errors.rms(),
            mean_nees: {
                let (sum, count) = self
                    .nees_by_tick
                    .iter()
                    .fold((0.0, 0u64), |(s, n), &(v, c)| (s + v, n + u64::from(c)));
                (count > 0).then(|| sum / count as f64)
            },
            nees_by_tick: std::mem::take(&mut self.nees_by_tick),
            closed_channel: self.simulated && self.robots.iter().all(|r| r.forged_sent == 0),
            formation_after_convergence: converged.map(|_| FormationErrors {
                separation_rms_m: since.separation.rms().unwrap_or(0.0),
                separation_max_m: since.separation.max_abs,
                distance_rms_m: since.distance.rms().unwrap_or(0.0),
                distance_max_m: since.distance.max_abs,
                bearing_rms_rad: since.bearing.rms().unwrap_or(0.0),
                bearing_max_rad: since.bearing.max_abs,
            }),
            robots: self
                .robot_ids
                .iter()
                .zip(self.robots.iter_mut())
                .map(|(&id, counts)| RobotSummary {
                    id,
                    in_view_share: share(counts.seen, counts.cycles),
                    losses: counts.losses,
                    recoveries: counts.recoveries,
                    rejected_frames: counts.rejected,
                    refused_peak_per_s: counts.rejected_peak,
                    unauthenticated_frames: counts.unauthenticated,
                    radio_unauthenticated: counts.radio_unauthenticated,
                    forged_frames: counts.forged_sent,
                    forged_accepted: counts.forged_accepted,
                    accepted_frames: counts.accepted_ages_s.len(),
                    frame_age_median_s: quantile(&mut counts.accepted_ages_s, 0.5),
                    frame_age_p90_s: quantile(&mut counts.accepted_ages_s, 0.9),
                    refused_bearings: counts.refused_bearings,
                    refused_fixes: counts.refused_fixes,
                    longest_cycle_gap_s: counts.longest_gap.as_secs_f64(),
                    link: counts.link,
                })
                .collect(),
        }
    }
}

impl Sink for SummaryBuilder {
    fn record(&mut self, entry: &Entry) -> Result<(), RecordError> {
        if let Entry::Header(header) = entry {
            self.camera = Some(header.camera);
            self.simulated = matches!(header.source, run_record::Source::Simulation { .. });
            self.hardware = matches!(header.source, run_record::Source::Hardware { .. });
        }
        let Some(time) = entry.time() else {
            return Ok(());
        };
        let first_robot = self.robot_ids.first().copied();
        match entry {
            Entry::Header(_) => {}
            Entry::Truth(truth) => {
                // Truth puts the record on the world's time (a scored merge of
                // hardware runs): its times are already run times.
                self.hardware = false;
                self.tick_at(time).truth = Some(truth.clone());
            }
            Entry::Cycle(cycle) => {
                let seen = matches!(cycle.bearing, Bearing::Seen { .. });
                let scored = cycle.estimate.as_ref().and_then(|estimate| {
                    let tick = self.open.as_ref().filter(|t| t.time == time)?;
                    let truth = tick.truth.as_ref()?;
                    let error = point(estimate.position) - point(truth.target);
                    let nees = estimate
                        .covariance
                        .and_then(|c| position_nees([error.x, error.y], c));
                    Some((error.norm(), nees))
                });
                let estimate_error = scored.map(|(error, _)| error);
                // The robots' filters fuse the same bearings, so their errors are not
                // independent samples: only the first robot's estimate is counted.
                let nees = scored
                    .and_then(|(_, nees)| nees)
                    .filter(|_| first_robot == Some(cycle.robot));
                if let Some(nees) = nees {
                    // The tick being filled is the next to close: its index is the
                    // count of ticks closed so far.
                    let index = self.ticks as usize;
                    if self.nees_by_tick.len() <= index {
                        self.nees_by_tick.resize(index + 1, (0.0, 0));
                    }
                    let slot = &mut self.nees_by_tick[index];
                    slot.0 += nees;
                    slot.1 += 1;
                }
                if let Some(index) = self.index_of(cycle.robot) {
                    self.tick_at(time).seen[index] = seen;
                    let counts = &mut self.robots[index];
                    counts.cycles += 1;
                    counts.seen += u64::from(seen);
                    if let Some(last) = counts.last_cycle.replace(time) {
                        counts.longest_gap = counts.longest_gap.max(time - last);
                    }
                }
                if let Some(error) = estimate_error {
                    self.estimate_errors.add(error);
                }
            }
            Entry::Fix(fix) => {
                self.tick_at(time);
                self.score_fix(fix);
            }
            Entry::Plan(_) => {
                self.tick_at(time);
            }
            Entry::Forged(forged) => {
                if let Some(index) = self.index_of(forged.to) {
                    let counts = &mut self.robots[index];
                    counts.forged_sent += 1;
                    counts
                        .forged
                        .insert((forged.sender, forged.sequence, forged.stamp));
                }
            }
            Entry::Event(event) => {
                let tick = self.tick_at(time);
                let kind = event.what.kind();
                if first_robot == Some(event.robot) && kind == EventKind::Planned {
                    tick.planned_by_first += 1;
                }
                if let Some(index) = self.index_of(event.robot) {
                    let counts = &mut self.robots[index];
                    match kind {
                        EventKind::TargetLost => counts.losses += 1,
                        EventKind::TargetReacquired => counts.recoveries += 1,
                        EventKind::FrameRejected(why) => {
                            counts.rejected += 1;
                            if !matches!(why, Rejection::TooOld | Rejection::Stale) {
                                let window = &mut counts.recent_rejections;
                                window.push_back(time);
                                while window.front().is_some_and(|&t| time - t >= ONE_SECOND) {
                                    window.pop_front();
                                }
                                counts.rejected_peak = counts.rejected_peak.max(window.len());
                            }
                            if why == Rejection::Unauthenticated {
                                counts.unauthenticated += 1;
                            }
                        }
                        EventKind::FramesUnauthenticated => counts.radio_unauthenticated = true,
                        EventKind::FrameAccepted => {
                            if let Some((sender, sequence, stamp)) = event.what.accepted_frame() {
                                counts.accepted_ages_s.push((time - stamp).as_secs_f64());
                                if counts.forged.contains(&(sender, sequence, stamp)) {
                                    counts.forged_accepted += 1;
                                }
                            }
                        }
                        EventKind::BearingRefused => counts.refused_bearings += 1,
                        EventKind::FixRefused => counts.refused_fixes += 1,
                        EventKind::LinkReport => counts.link = event.what.link_report().copied(),
                        _ => {}
                    }
                }
            }
        }
        Ok(())
    }
}

/// The `q` quantile (0 to 1) of `values` by the nearest rank, sorting them; None
/// when there are none.
fn quantile(values: &mut [f64], q: f64) -> Option<f64> {
    values.sort_by(f64::total_cmp);
    let last = values.len().checked_sub(1)?;
    let rank = ((q * values.len() as f64).ceil() as usize).clamp(1, last + 1) - 1;
    values.get(rank).copied()
}

impl Summary {
    /// Whether the run had steps but the target was never in every robot's view at
    /// once: the team never acquired it (a result, not an error).
    pub fn never_acquired(&self) -> bool {
        self.ticks > 0 && self.first_all_in_view_s.is_none()
    }

    /// The summary of a record held whole (tests, short runs).
    pub fn of_entries(expect: &Expectation, robot_ids: &[u8], entries: &[Entry]) -> Summary {
        let mut builder = SummaryBuilder::new(expect.clone(), robot_ids.to_vec());
        for entry in entries {
            // Recording into the builder cannot fail.
            let _ = builder.record(entry);
        }
        builder.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use run_record::{Cycle, Estimate, Event, Happening, legacy};
    use tracker_core::bearing::NoTarget;
    use tracker_core::estimation::{BearingOutcome, NoFix};
    use tracker_core::tracker::{FrameRejection, TrackerEvent};

    const PERIOD_MS: i64 = 50;

    fn at(tick: i64) -> Time {
        Time::from_millis(tick * PERIOD_MS)
    }

    /// Where the test formation's midpoint sits: off the origin, so that a wrong
    /// midpoint shows.
    const MIDPOINT: [f64; 2] = [0.3, -0.1];

    /// Truth with both robots in the default formation around [`MIDPOINT`], heading
    /// along +y, the target `distance_error_m` too far, the robots `separation_error_m`
    /// too far apart and each turned `bearing_error_rad` off its desired bearing.
    fn truth_off(
        tick: i64,
        distance_error_m: f64,
        separation_error_m: f64,
        bearing_error_rad: f64,
    ) -> Entry {
        let expect = Expectation::paper_pair();
        let target = [
            MIDPOINT[0],
            MIDPOINT[1] + expect.formation.target_distance_m + distance_error_m,
        ];
        let robots = expect
            .lateral_offsets
            .iter()
            .zip(&expect.desired_bearings)
            .map(|(&offset, &desired)| {
                let spread = offset.signum() * separation_error_m / 2.0;
                let position = Point2::new(MIDPOINT[0] - offset - spread, MIDPOINT[1]);
                let to_target = (target[1] - position.y).atan2(target[0] - position.x);
                [
                    position.x,
                    position.y,
                    to_target - desired - bearing_error_rad,
                ]
            })
            .collect();
        Entry::Truth(Truth {
            time: at(tick),
            target,
            robots,
        })
    }

    fn truth(tick: i64, distance_error_m: f64) -> Entry {
        truth_off(tick, distance_error_m, 0.0, 0.0)
    }

    fn cycle(tick: i64, robot: u8, seen: bool, estimate: Option<[f64; 2]>) -> Entry {
        Entry::Cycle(Cycle {
            robot,
            time: at(tick),
            encoders: [0, 0],
            odometry: [0.0, 0.0, 0.0],
            bearing: if seen {
                Bearing::Seen {
                    alpha_rad: 0.2,
                    sigma_rad: 0.01,
                }
            } else {
                Bearing::NotSeen {
                    reason: Some(NoTarget::Saturated),
                }
            },
            estimate: estimate.map(|position| Estimate {
                time: at(tick),
                position,
                velocity: [0.0, 0.0],
                covariance: None,
            }),
            reference: None,
            wheels: [0, 0],
        })
    }

    fn planned(index: i64) -> Happening {
        Happening::Tracker(TrackerEvent::Planned { index })
    }

    fn accepted(sender: u8, sequence: u8, stamp: Time) -> Happening {
        Happening::Tracker(TrackerEvent::FrameAccepted {
            sender,
            sequence,
            stamp,
        })
    }

    fn event(tick: i64, robot: u8, what: Happening) -> Entry {
        Entry::Event(Event {
            robot,
            time: at(tick),
            what,
        })
    }

    fn summarise(entries: &[Entry]) -> Summary {
        Summary::of_entries(&Expectation::paper_pair(), &[1, 2], entries)
    }

    /// `ticks` ticks in formation (or off it by `error_m` on the ticks it says), both
    /// robots seeing the target unless told otherwise.
    fn ticks(range: std::ops::Range<i64>, error_m: impl Fn(i64) -> f64) -> Vec<Entry> {
        range
            .flat_map(|k| {
                [
                    truth(k, error_m(k)),
                    cycle(k, 1, true, None),
                    cycle(k, 2, true, None),
                ]
            })
            .collect()
    }

    fn header_with(camera: CameraView) -> Entry {
        Entry::Header(run_record::Header {
            format: run_record::FORMAT_VERSION,
            scenario: "test".into(),
            source: run_record::Source::Simulation { seed: 1 },
            robot_ids: vec![1, 2],
            control_period: Span::from_millis(PERIOD_MS),
            expectation: Expectation::paper_pair(),
            camera,
        })
    }

    const K213: CameraView = CameraView {
        field_of_view_rad: 0.6283,
        max_range_m: 0.25,
        mount_offset_m: 0.0,
    };

    #[test]
    fn the_share_after_acquisition_counts_from_the_first_tick_in_every_view() {
        // Ten ticks with robot 2 blind, then 30 with both seeing, then 10 with robot 2
        // blind again: 30 of the 40 ticks from the acquisition on.
        let mut entries = Vec::new();
        for k in 0..50 {
            let seen = (10..40).contains(&k);
            entries.extend([
                truth(k, 0.0),
                cycle(k, 1, true, None),
                cycle(k, 2, seen, None),
            ]);
        }
        let summary = summarise(&entries);
        let share = summary.all_in_view_after_acquisition.expect("acquired");
        assert!((share - 0.75).abs() < 1e-12, "{share}");
        assert!((summary.all_in_view_share - 0.6).abs() < 1e-12);
        // Never every robot at once: no acquisition, no share.
        let blind: Vec<Entry> = (0..20)
            .flat_map(|k| {
                [
                    truth(k, 0.0),
                    cycle(k, 1, true, None),
                    cycle(k, 2, false, None),
                ]
            })
            .collect();
        assert_eq!(summarise(&blind).all_in_view_after_acquisition, None);
    }

    #[test]
    fn a_hardware_run_counts_its_times_from_its_first_tick_and_keeps_the_clock() {
        // Ticks 20 000 on: 1000 s into the clock.
        let mut entries = vec![header_with(K213)];
        entries.extend(ticks(20_000..20_040, |_| 0.0));
        let simulated = summarise(&entries);
        assert_eq!(simulated.first_all_in_view_s, Some(1000.0));
        assert_eq!(simulated.clock_at_start_s, None);
        if let Entry::Header(header) = &mut entries[0] {
            header.source = run_record::Source::Hardware {
                robot_id: 1,
                port: "/dev/ttyS0".into(),
            };
        }
        // A robot's own record has no truth.
        let own: Vec<Entry> = entries
            .iter()
            .filter(|e| !matches!(e, Entry::Truth(_)))
            .cloned()
            .collect();
        let hardware = summarise(&own);
        assert_eq!(hardware.first_all_in_view_s, Some(0.0));
        assert_eq!(hardware.all_in_view_from_s, vec![0.0]);
        assert_eq!(hardware.clock_at_start_s, Some(1000.0));
        let json = serde_json::to_string(&hardware).expect("serialises");
        assert!(json.contains("\"clock_at_start_s\":1000.0"), "{json}");
        let json = serde_json::to_string(&simulated).expect("serialises");
        assert!(
            !json.contains("clock_at_start_s"),
            "a simulated run's JSON is as it was"
        );
        // Runs merged with the truth (a score) are on the world's time already.
        let merged = summarise(&entries);
        assert_eq!(merged.first_all_in_view_s, Some(1000.0));
        assert_eq!(merged.clock_at_start_s, None);
    }

    #[test]
    fn only_a_simulated_world_without_forged_frames_is_a_closed_channel() {
        let mut entries = vec![header_with(K213)];
        entries.extend(ticks(0..3, |_| 0.0));
        assert!(summarise(&entries).closed_channel);
        let mut attacked = entries.clone();
        attacked.push(Entry::Forged(run_record::Forged {
            time: Time::from_millis(2 * PERIOD_MS),
            to: 2,
            sender: 1,
            sequence: 9,
            stamp: Time::from_millis(2 * PERIOD_MS),
        }));
        assert!(
            !summarise(&attacked).closed_channel,
            "an attacker sent a frame"
        );
        if let Entry::Header(header) = &mut entries[0] {
            header.source = run_record::Source::Hardware {
                robot_id: 1,
                port: "/dev/ttyS0".into(),
            };
        }
        assert!(
            !summarise(&entries).closed_channel,
            "a real radio has neighbours"
        );
        assert!(
            !summarise(&entries[1..]).closed_channel,
            "no header, no promise"
        );
    }

    #[test]
    fn the_truth_s_in_view_share_counts_the_poses_not_the_pictures() {
        // Ticks 0 to 3 in formation, one of them without robot 2's cycle (a stalled
        // loop); tick 4 too far (range 0.26 m); tick 5 turned 0.2 rad off, which puts
        // the target past the view's edge (0.22 + 0.2 > 0.314 rad).
        let mut entries = vec![header_with(K213)];
        entries.extend(ticks(0..3, |_| 0.0));
        entries.extend([truth(3, 0.0), cycle(3, 1, true, None)]);
        entries.extend([
            truth(4, 0.06),
            cycle(4, 1, true, None),
            cycle(4, 2, true, None),
        ]);
        entries.extend([
            truth_off(5, 0.0, 0.0, 0.2),
            cycle(5, 1, true, None),
            cycle(5, 2, true, None),
        ]);
        let summary = summarise(&entries);
        assert_eq!(summary.truth_all_in_view_share, Some(4.0 / 6.0));
        assert!((summary.all_in_view_share - 5.0 / 6.0).abs() < 1e-12);
        // A lens 3 cm ahead of the axis is 2.9 cm nearer: tick 4 is in range then.
        let mut entries = vec![header_with(CameraView {
            mount_offset_m: 0.03,
            ..K213
        })];
        entries.extend([
            truth(4, 0.06),
            cycle(4, 1, true, None),
            cycle(4, 2, true, None),
        ]);
        assert_eq!(summarise(&entries).truth_all_in_view_share, Some(1.0));
        // Without a header (no camera), or without truth, there is no such share.
        assert_eq!(
            summarise(&ticks(0..2, |_| 0.0)).truth_all_in_view_share,
            None
        );
        let no_truth = [header_with(K213), cycle(0, 1, true, None)];
        assert_eq!(summarise(&no_truth).truth_all_in_view_share, None);
    }

    #[test]
    fn in_view_counts_ticks_where_every_robot_saw_the_target() {
        let mut entries = ticks(0..4, |_| 0.0);
        // Tick 4: robot 2 blind; tick 5: robot 2 did not run at all.
        entries.extend([
            truth(4, 0.0),
            cycle(4, 1, true, None),
            cycle(4, 2, false, None),
        ]);
        entries.extend([truth(5, 0.0), cycle(5, 1, true, None)]);
        let summary = summarise(&entries);
        assert_eq!(summary.ticks, 6);
        assert!((summary.all_in_view_share - 4.0 / 6.0).abs() < 1e-12);
        assert_eq!(summary.robots[0].in_view_share, 1.0);
        assert!((summary.robots[1].in_view_share - 4.0 / 5.0).abs() < 1e-12);
        assert!((summary.duration_s - 0.25).abs() < 1e-12);
    }

    #[test]
    fn the_longest_gap_between_a_robot_s_cycles_is_reported() {
        // Robot 2 stands from tick 4 to tick 8 (a stalled link): its commands stood
        // four ticks, robot 1's one.
        let mut entries = ticks(0..5, |_| 0.0);
        for tick in 5..8 {
            entries.extend([truth(tick, 0.0), cycle(tick, 1, true, None)]);
        }
        entries.extend(ticks(8..9, |_| 0.0));
        let summary = summarise(&entries);
        let tick_s = (at(1) - at(0)).as_secs_f64();
        assert!((summary.robots[0].longest_cycle_gap_s - tick_s).abs() < 1e-12);
        assert!((summary.robots[1].longest_cycle_gap_s - 4.0 * tick_s).abs() < 1e-12);
    }

    #[test]
    fn converged_is_the_start_of_the_first_spell_that_lasts_an_event_period() {
        // Off by 2 cm until tick 3, within from tick 4 but broken at tick 10 (before a
        // whole 0.5 s spell), within again from tick 11 on.
        let error = |k: i64| if k < 4 || k == 10 { 0.02 } else { 0.005 };
        let mut entries = ticks(0..30, error);
        // Robot 1 plans at ticks 0, 10, 20; robot 2's plans (at other ticks) do not
        // count.
        for k in [0, 10, 20] {
            entries.push(event(k, 1, planned(k / 10)));
        }
        for k in [1, 2, 3, 5, 25] {
            entries.push(event(k, 2, planned(k)));
        }
        entries.sort_by_key(|e| e.time());
        let summary = summarise(&entries);
        assert_eq!(summary.converged_at_s, Some(11.0 * 0.05));
        // Planned strictly before t = 0.55 s: the events at ticks 0 and 10.
        assert_eq!(summary.events_to_converge, Some(2));
        let formation = summary.formation_after_convergence.expect("converged");
        assert!(
            (formation.distance_rms_m - 0.005).abs() < 1e-9,
            "{formation:?}"
        );
        assert!((formation.distance_max_m - 0.005).abs() < 1e-9);
        assert!(formation.separation_max_m < 1e-9);
        assert!(formation.bearing_max_rad < CONVERGED_BEARING_RAD);
    }

    #[test]
    fn a_spell_shorter_than_an_event_period_is_not_convergence() {
        // Within for ticks 0..=9 only: 0.45 s, just short of the 0.5 s period.
        let summary = summarise(&ticks(0..20, |k| if k < 10 { 0.0 } else { 0.03 }));
        assert_eq!(summary.converged_at_s, None);
        assert_eq!(summary.all_in_view_after_convergence, None);
        assert!(!summary.tracks);
        // One tick more and it is.
        let summary = summarise(&ticks(0..20, |k| if k < 11 { 0.0 } else { 0.03 }));
        assert_eq!(summary.converged_at_s, Some(0.0));
    }

    #[test]
    fn converged_needs_the_separation_and_every_bearing_within_tolerance() {
        let converges = |separation_m: f64, bearing_deg: f64| {
            let entries: Vec<Entry> = (0..20)
                .flat_map(|k| {
                    [
                        truth_off(k, 0.0, separation_m, bearing_deg.to_radians()),
                        cycle(k, 1, true, None),
                        cycle(k, 2, true, None),
                    ]
                })
                .collect();
            summarise(&entries)
        };
        let within = converges(0.009, 1.9);
        let formation = within
            .formation_after_convergence
            .expect("within tolerance");
        assert!(
            (formation.separation_max_m - 0.009).abs() < 1e-9,
            "{formation:?}"
        );
        assert!((formation.bearing_max_rad - 1.9f64.to_radians()).abs() < 1e-9);
        assert!(
            formation.distance_max_m < 1e-9,
            "the midpoint is where it should be"
        );
        assert_eq!(converges(0.011, 0.0).converged_at_s, None, "too far apart");
        assert_eq!(converges(-0.011, 0.0).converged_at_s, None, "too close");
        assert_eq!(
            converges(0.0, 2.1).converged_at_s,
            None,
            "looking 2.1 degrees off"
        );
    }

    #[test]
    fn tracks_needs_95_percent_in_view_after_convergence() {
        // Converged from tick 0; robot 1 blind on 2 of 40 ticks (95 %) or 3 (92.5 %).
        for (blind, tracks) in [(2, true), (3, false)] {
            let entries: Vec<Entry> = (0..40)
                .flat_map(|k| {
                    [
                        truth(k, 0.0),
                        cycle(k, 1, k >= blind, None),
                        cycle(k, 2, true, None),
                    ]
                })
                .collect();
            let summary = summarise(&entries);
            let share = summary.all_in_view_after_convergence.expect("converged");
            assert!((share - (40 - blind) as f64 / 40.0).abs() < 1e-12);
            assert_eq!(summary.tracks, tracks, "{blind} blind ticks");
        }
    }

    #[test]
    fn snapshot_errors_are_against_the_truth_at_the_bearings_time() {
        let mut entries = ticks(0..3, |k| 0.01 * k as f64);
        // Made at tick 2 from the bearings of tick 1: the truth then was at 0.21.
        entries.push(Entry::Fix(Fix {
            robot: 1,
            time: at(2),
            fix_time: at(1),
            position: [MIDPOINT[0] + 0.003, MIDPOINT[1] + 0.214],
            robots: vec![1, 2],
        }));
        // A fix whose bearings' tick has no truth is counted but not scored.
        entries.push(Entry::Fix(Fix {
            robot: 2,
            time: at(2),
            fix_time: at(2) + Span::from_millis(7),
            position: [0.0, 0.0],
            robots: vec![2, 1],
        }));
        let summary = summarise(&entries);
        assert_eq!(summary.fixes, 2);
        assert_eq!(summary.scored_fixes, 1);
        let rmse = summary.snapshot_rmse_m.expect("scored");
        assert!((rmse - 0.005).abs() < 1e-12, "{rmse}");
        // The bound from the true poses of tick 1 and the expected sigma.
        let Entry::Truth(then) = truth(1, 0.01) else {
            unreachable!()
        };
        let observers: Vec<_> = then
            .robots
            .iter()
            .map(|r| {
                (
                    Point2::new(r[0], r[1]),
                    Expectation::paper_pair().bearing_sigma_rad,
                )
            })
            .collect();
        let bound = crb_rms(&observers, &point(then.target)).expect("bound");
        assert!((summary.snapshot_bound_m.expect("bound") - bound).abs() < 1e-15);
        assert!((summary.snapshot_rmse_over_bound.expect("ratio") - rmse / bound).abs() < 1e-12);
    }

    #[test]
    fn fixes_find_the_truth_of_their_bearings_up_to_three_seconds_back() {
        let mut entries = ticks(0..70, |_| 0.0);
        entries.push(truth(70, 0.0));
        // Made at tick 70 from the bearings of tick 9 (3.0 s before the last closed
        // tick, 69: kept) and of tick 8 (3.05 s before it: gone).
        for fix_tick in [9, 8] {
            entries.push(Entry::Fix(Fix {
                robot: 1,
                time: at(70),
                fix_time: at(fix_tick),
                position: [MIDPOINT[0], MIDPOINT[1] + 0.2],
                robots: vec![1, 2],
            }));
        }
        let summary = summarise(&entries);
        assert_eq!(summary.fixes, 2);
        assert_eq!(
            summary.scored_fixes, 1,
            "tick 9 is kept, tick 8 is past the history"
        );
    }

    #[test]
    fn the_bound_is_for_bearings_taken_at_the_lens() {
        let mut entries = ticks(0..2, |_| 0.0);
        entries.push(Entry::Fix(Fix {
            robot: 1,
            time: at(1),
            fix_time: at(1),
            position: [MIDPOINT[0], MIDPOINT[1] + 0.2],
            robots: vec![1, 2],
        }));
        let expect = Expectation {
            lens_offset_m: 0.03,
            ..Expectation::paper_pair()
        };
        let summary = Summary::of_entries(&expect, &[1, 2], &entries);
        let Entry::Truth(then) = truth(1, 0.0) else {
            unreachable!()
        };
        let lens = |r: &[f64; 3]| {
            (
                Point2::new(r[0] + 0.03 * r[2].cos(), r[1] + 0.03 * r[2].sin()),
                expect.bearing_sigma_rad,
            )
        };
        let observers: Vec<_> = then.robots.iter().map(lens).collect();
        let bound = crb_rms(&observers, &point(then.target)).expect("bound");
        assert!((summary.snapshot_bound_m.expect("scored") - bound).abs() < 1e-15);
    }

    #[test]
    fn the_most_frames_refused_within_a_second_is_the_floods_peak() {
        let tracker = |what| Happening::Tracker(what);
        let forged = || {
            tracker(TrackerEvent::FrameRejected(FrameRejection::Undecodable {
                from: 2,
                error: tracker_core::radio::DecodeError::BadMac,
            }))
        };
        let too_old = || {
            tracker(TrackerEvent::FrameRejected(FrameRejection::TooOld {
                sender: 1,
                age: Span::from_millis(5000),
            }))
        };
        let mut entries = ticks(0..60, |_| 0.0);
        // Robot 1: five forgeries a 50 ms tick from 0.5 s to 1.5 s (100 a second),
        // then one a tick.
        for k in 10..30 {
            entries.extend((0..5).map(|_| event(k, 1, forged())));
        }
        for k in 30..60 {
            entries.push(event(k, 1, forged()));
        }
        // Robot 2: a backlog of 80 frames too old, after a stall, and 29 others.
        entries.extend((0..80).map(|_| event(40, 2, too_old())));
        entries.extend((0..29).map(|_| event(41, 2, forged())));
        entries.sort_by_key(|e| e.time());
        let summary = summarise(&entries);
        let [one, two] = &summary.robots[..] else {
            panic!("two robots")
        };
        assert_eq!((one.rejected_frames, one.refused_peak_per_s), (130, 100));
        assert_eq!((two.rejected_frames, two.refused_peak_per_s), (109, 29));
        let text = crate::report::summary_text("seed 1", &summary, 0.0).to_string();
        assert!(
            text.contains("    radio flood: 130 frames refused, up to 100 within one second\n"),
            "{text}"
        );
        assert_eq!(text.matches("radio flood").count(), 1, "{text}");
    }

    #[test]
    fn estimate_errors_are_against_the_truth_of_their_tick_and_events_are_counted() {
        let mut entries = vec![
            truth(0, 0.0),
            cycle(0, 1, true, Some([MIDPOINT[0], MIDPOINT[1] + 0.23])),
            cycle(0, 2, true, Some([MIDPOINT[0] + 0.04, MIDPOINT[1] + 0.2])),
        ];
        let tracker = |what| Happening::Tracker(what);
        let events = [
            event(
                0,
                2,
                tracker(TrackerEvent::TargetLost {
                    reason: NoTarget::Saturated,
                }),
            ),
            event(
                0,
                2,
                tracker(TrackerEvent::TargetReacquired {
                    after: Span::from_millis(100),
                }),
            ),
            event(
                0,
                1,
                tracker(TrackerEvent::FrameRejected(FrameRejection::Replay {
                    sender: 2,
                    sequence: 4,
                    time: at(0),
                    ago: Span::from_millis(50),
                })),
            ),
            event(0, 1, accepted(2, 0, at(0))),
            event(
                0,
                2,
                tracker(TrackerEvent::BearingRefused {
                    robot: 1,
                    time: at(0),
                    outcome: BearingOutcome::Gated,
                }),
            ),
            event(
                0,
                2,
                tracker(TrackerEvent::NoFix {
                    time: at(0),
                    reason: NoFix::BeyondRange {
                        range_m: 1.0,
                        limit_m: 0.3,
                    },
                }),
            ),
            event(
                0,
                2,
                tracker(TrackerEvent::NoFix {
                    time: at(0),
                    reason: NoFix::NotFinite,
                }),
            ),
        ];
        // The same events as a record of format 4 holds them, their reasons text.
        let earlier = |what| Happening::Earlier(what);
        let earlier_events = [
            event(
                0,
                2,
                earlier(legacy::Happening::TargetLost { reason: "x".into() }),
            ),
            event(
                0,
                2,
                earlier(legacy::Happening::TargetReacquired {
                    after: Span::from_millis(100),
                }),
            ),
            event(
                0,
                1,
                earlier(legacy::Happening::FrameRejected {
                    why: Rejection::Replay,
                    reason: "replay".into(),
                }),
            ),
            event(
                0,
                1,
                earlier(legacy::Happening::FrameAccepted {
                    sender: 2,
                    sequence: 0,
                    stamp: at(0),
                }),
            ),
            event(
                0,
                2,
                earlier(legacy::Happening::BearingRefused {
                    from: 1,
                    bearing_time: at(0),
                    reason: "gate".into(),
                }),
            ),
            event(
                0,
                2,
                earlier(legacy::Happening::FixRefused {
                    fix_time: at(0),
                    reason: "1 m away".into(),
                }),
            ),
            event(
                0,
                2,
                earlier(legacy::Happening::NoFix {
                    fix_time: at(0),
                    reason: "parallel".into(),
                }),
            ),
        ];
        let mut earlier_entries = entries.clone();
        earlier_entries.extend(earlier_events);
        entries.extend(events);
        assert_eq!(summarise(&earlier_entries), summarise(&entries));
        let summary = summarise(&entries);
        assert_eq!(
            (
                summary.robots[1].refused_bearings,
                summary.robots[1].refused_fixes
            ),
            (1, 1),
            "an ordinary no-fix is not a refusal"
        );
        assert_eq!(
            (
                summary.robots[0].refused_bearings,
                summary.robots[0].refused_fixes
            ),
            (0, 0)
        );
        let expected = ((0.03f64.powi(2) + 0.04f64.powi(2)) / 2.0).sqrt();
        assert!((summary.estimate_rmse_m.expect("estimates") - expected).abs() < 1e-12);
        assert_eq!(summary.robots[1].losses, 1);
        assert_eq!(summary.robots[1].recoveries, 1);
        assert_eq!(summary.robots[0].rejected_frames, 1);
        assert_eq!(summary.robots[0].losses, 0);
        assert_eq!(summary.robots[0].accepted_frames, 1);
        assert_eq!(summary.robots[1].accepted_frames, 0);
        assert_eq!(summary.robots[1].frame_age_median_s, None);
    }

    #[test]
    fn frame_ages_are_the_cycle_s_time_less_the_stamp() {
        // Ten frames taken at tick 10, stamped at ticks 10, 9, ... 1.
        let entries: Vec<Entry> = (1..=10)
            .map(|stamp| event(10, 1, accepted(2, stamp as u8, at(stamp))))
            .collect();
        let summary = summarise(&entries);
        let robot = &summary.robots[0];
        assert_eq!(robot.accepted_frames, 10);
        let tick_s = (at(1) - at(0)).as_secs_f64();
        // Ages 0 to 9 ticks: the fifth is the median, the ninth the 90th percentile.
        assert!((robot.frame_age_median_s.expect("ages") - 4.0 * tick_s).abs() < 1e-9);
        assert!((robot.frame_age_p90_s.expect("ages") - 8.0 * tick_s).abs() < 1e-9);
    }

    #[test]
    fn quantiles_take_the_nearest_rank() {
        assert_eq!(quantile(&mut [], 0.5), None);
        assert_eq!(quantile(&mut [3.0], 0.9), Some(3.0));
        assert_eq!(quantile(&mut [4.0, 1.0, 3.0, 2.0], 0.5), Some(2.0));
        assert_eq!(quantile(&mut [4.0, 1.0, 3.0, 2.0], 0.9), Some(4.0));
        assert_eq!(quantile(&mut [4.0, 1.0, 3.0, 2.0], 0.0), Some(1.0));
    }

    #[test]
    fn a_hardware_record_without_truth_still_counts_its_fixes_and_views() {
        let entries: Vec<Entry> = (0..10)
            .flat_map(|k| {
                [
                    cycle(k, 1, k % 2 == 0, Some([0.0, 0.2])),
                    Entry::Fix(Fix {
                        robot: 1,
                        time: at(k),
                        fix_time: at(k),
                        position: [0.0, 0.2],
                        robots: vec![1, 2],
                    }),
                ]
            })
            .collect();
        let summary = Summary::of_entries(&Expectation::paper_pair(), &[1], &entries);
        assert_eq!(summary.ticks, 10);
        assert_eq!(summary.fixes, 10);
        assert_eq!(summary.scored_fixes, 0);
        assert_eq!(summary.snapshot_rmse_m, None);
        assert_eq!(summary.estimate_rmse_m, None);
        assert!((summary.all_in_view_share - 0.5).abs() < 1e-12);
        assert_eq!(summary.converged_at_s, None);
    }
}
