//! Per-variant statistics over the runs' summaries, and the Markdown table row.
//!
//! Shares of runs (converged, tracks) count a failed run as one that did neither; every
//! other figure is over the runs that finished (and, for events to converge and the
//! formation errors, over the runs that converged). A figure with no run to average
//! over is `None` in the JSON and "-" in the table.

use serde::Serialize;

use crate::metrics::Summary;

/// One run of one variant.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunResult {
    pub seed: u64,
    /// When the whole team first had the target in view (None: never).
    pub acquired_after_s: Option<f64>,
    /// The end of an occlusion of every robot, where the scenario has one...
    pub occlusion_end_s: Option<f64>,
    /// ...and how long after it the whole team had the target in view again.
    pub reacquired_after_s: Option<f64>,
    /// The run's summary, if it finished.
    pub summary: Option<Summary>,
    /// Why it did not.
    pub error: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Aggregate {
    pub runs: usize,
    pub failures: usize,
    /// Share of all runs that converged.
    pub converged_share: f64,
    /// Planner events to convergence over the converged runs: median and 95th
    /// percentile (nearest rank).
    pub events_to_converge_median: Option<f64>,
    pub events_to_converge_p95: Option<u64>,
    /// Share of steps with the target in every view: mean and minimum over runs.
    pub all_in_view_mean: Option<f64>,
    pub all_in_view_min: Option<f64>,
    /// Share of all runs that track (target in all views in >= 95 % of the steps
    /// after convergence).
    pub tracks_share: f64,
    /// Share of all runs in which the whole team had the target in view within
    /// [`ACQUIRE_WITHIN_S`] and then tracked it.
    pub acquired_and_tracks_share: f64,
    /// Of the runs with an occlusion of every robot, the share in which the whole team
    /// had the target in view again within [`ACQUIRE_WITHIN_S`] of its end.
    pub reacquired_share: Option<f64>,
    /// Share of all runs in which the whole team had the target in view within
    /// [`PLACEMENT_ACQUIRE_WITHIN_S`] (the placement suite's deadline)...
    pub acquired_in_15_share: f64,
    /// ...and of all runs, those that did and then had it in every view in at least
    /// 95 % of the steps from then on ("tracks after acquisition").
    pub acquired_then_tracks_share: f64,
    pub snapshot_rmse_mean_m: Option<f64>,
    pub snapshot_rmse_over_bound_mean: Option<f64>,
    pub snapshot_rmse_over_bound_max: Option<f64>,
    pub estimate_rmse_mean_m: Option<f64>,
    /// Filter consistency (estimators with a covariance only): the ANEES, the position
    /// NEES averaged over the runs and robots at each step, then over the steps...
    pub anees_mean: Option<f64>,
    /// ...and the share of steps whose ANEES lies inside its two-sided 95 % band.
    pub anees_in_band_share: Option<f64>,
    /// Target losses and recoveries, summed over the robots, mean per run.
    pub losses_per_run: Option<f64>,
    pub recoveries_per_run: Option<f64>,
    /// Formation errors after convergence, mean over the converged runs.
    pub separation_rms_mean_m: Option<f64>,
    pub distance_rms_mean_m: Option<f64>,
    pub bearing_rms_mean_rad: Option<f64>,
}

impl RunResult {
    /// The run missed the suite's goal: it did not acquire within
    /// [`ACQUIRE_WITHIN_S`] and track, or after its occlusion it did not reacquire
    /// within that long.
    pub fn missed(&self) -> bool {
        let tracked = self.acquired_after_s.is_some_and(|t| t <= ACQUIRE_WITHIN_S)
            && self.summary.as_ref().is_some_and(|s| s.tracks);
        match self.occlusion_end_s {
            Some(_) => !self
                .reacquired_after_s
                .is_some_and(|t| t <= ACQUIRE_WITHIN_S),
            None => !tracked,
        }
    }

    /// A run that did not finish.
    pub fn failed(seed: u64, error: String) -> Self {
        Self {
            seed,
            acquired_after_s: None,
            occlusion_end_s: None,
            reacquired_after_s: None,
            summary: None,
            error: Some(error),
        }
    }
}

/// The suite's deadline for acquiring, and for reacquiring after an occlusion.
pub const ACQUIRE_WITHIN_S: f64 = 10.0;

/// The placement suite's deadline for acquiring: robots set down anywhere near the
/// target may first have to find it.
pub const PLACEMENT_ACQUIRE_WITHIN_S: f64 = 15.0;

fn mean(values: impl IntoIterator<Item = f64>) -> Option<f64> {
    let (sum, count) = values
        .into_iter()
        .fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    (count > 0).then(|| sum / count as f64)
}

fn max(values: impl IntoIterator<Item = f64>) -> Option<f64> {
    values.into_iter().reduce(f64::max)
}

fn min(values: impl IntoIterator<Item = f64>) -> Option<f64> {
    values.into_iter().reduce(f64::min)
}

/// Median of sorted values: the middle one, or the mean of the two middle ones.
fn median(sorted: &[u64]) -> Option<f64> {
    let n = sorted.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(sorted[n / 2] as f64),
        _ => Some((sorted[n / 2 - 1] + sorted[n / 2]) as f64 / 2.0),
    }
}

/// Nearest-rank percentile of sorted values: the smallest value with at least `p` of
/// the values at or below it.
fn percentile(sorted: &[u64], p: f64) -> Option<u64> {
    if sorted.is_empty() {
        return None;
    }
    let rank = (p * sorted.len() as f64).ceil() as usize;
    Some(sorted[rank.clamp(1, sorted.len()) - 1])
}

/// Two-sided 95 % band of the ANEES of `samples` NEES values with 2 degrees of freedom
/// each: chi-square(2n) quantiles over n. Consistent Gaussian errors fall inside it at
/// 95 % of the steps. The bearing noise here is uniform, not Gaussian: the band is
/// then what a filter whose covariance matches its errors (the sum of many small
/// bearing errors is close to Gaussian) should meet, not an exact test.
pub fn anees_band(samples: u32) -> (f64, f64) {
    let dof = 2.0 * f64::from(samples.max(1));
    let n = f64::from(samples.max(1));
    (
        chi_square_quantile(dof, -1.959_964) / n,
        chi_square_quantile(dof, 1.959_964) / n,
    )
}

/// Wilson-Hilferty: the chi-square quantile with `dof` degrees of freedom at the normal
/// quantile `z` (within 1 % from 2 degrees of freedom on, closer beyond).
fn chi_square_quantile(dof: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * dof);
    dof * (1.0 - a + z * a.sqrt()).max(0.0).powi(3)
}

#[derive(Debug, Clone, Copy)]
struct Anees {
    mean: f64,
    in_band_share: f64,
}

impl Anees {
    /// Over the steps where at least one run had a covariance.
    fn over(summaries: &[&Summary]) -> Option<Anees> {
        let steps = summaries.iter().map(|s| s.nees_by_tick.len()).max()?;
        let (mut total, mut counted, mut inside) = (0.0, 0usize, 0usize);
        for step in 0..steps {
            let (sum, count) = summaries
                .iter()
                .filter_map(|s| s.nees_by_tick.get(step))
                .fold((0.0, 0u32), |(s, n), &(v, c)| (s + v, n + c));
            if count == 0 {
                continue;
            }
            let anees = sum / f64::from(count);
            let (low, high) = anees_band(count);
            total += anees;
            counted += 1;
            inside += usize::from((low..=high).contains(&anees));
        }
        (counted > 0).then(|| Anees {
            mean: total / counted as f64,
            in_band_share: inside as f64 / counted as f64,
        })
    }
}

impl Aggregate {
    pub fn compute(results: &[RunResult]) -> Aggregate {
        let finished: Vec<&Summary> = results.iter().filter_map(|r| r.summary.as_ref()).collect();
        let runs = results.len();
        let share_of_runs = |count: usize| {
            if runs == 0 {
                0.0
            } else {
                count as f64 / runs as f64
            }
        };
        let mut events: Vec<u64> = finished
            .iter()
            .filter_map(|s| s.events_to_converge)
            .collect();
        events.sort_unstable();
        let converged = finished.iter().filter(|s| s.converged_at_s.is_some());
        let formation: Vec<_> = finished
            .iter()
            .filter_map(|s| s.formation_after_convergence.as_ref())
            .collect();
        let anees = Anees::over(&finished);
        let ratios = || finished.iter().filter_map(|s| s.snapshot_rmse_over_bound);
        let per_run = |f: fn(&crate::metrics::RobotSummary) -> usize| {
            mean(
                finished
                    .iter()
                    .map(|s| s.robots.iter().map(f).sum::<usize>() as f64),
            )
        };
        Aggregate {
            runs,
            failures: runs - finished.len(),
            converged_share: share_of_runs(converged.count()),
            events_to_converge_median: median(&events),
            events_to_converge_p95: percentile(&events, 0.95),
            all_in_view_mean: mean(finished.iter().map(|s| s.all_in_view_share)),
            all_in_view_min: min(finished.iter().map(|s| s.all_in_view_share)),
            tracks_share: share_of_runs(finished.iter().filter(|s| s.tracks).count()),
            acquired_and_tracks_share: share_of_runs(
                results
                    .iter()
                    .filter(|r| {
                        r.acquired_after_s.is_some_and(|t| t <= ACQUIRE_WITHIN_S)
                            && r.summary.as_ref().is_some_and(|s| s.tracks)
                    })
                    .count(),
            ),
            reacquired_share: {
                let occluded: Vec<_> = results
                    .iter()
                    .filter(|r| r.occlusion_end_s.is_some())
                    .collect();
                let back = occluded
                    .iter()
                    .filter(|r| r.reacquired_after_s.is_some_and(|t| t <= ACQUIRE_WITHIN_S))
                    .count();
                (!occluded.is_empty()).then(|| back as f64 / occluded.len() as f64)
            },
            acquired_in_15_share: share_of_runs(
                results
                    .iter()
                    .filter(|r| {
                        r.acquired_after_s
                            .is_some_and(|t| t <= PLACEMENT_ACQUIRE_WITHIN_S)
                    })
                    .count(),
            ),
            acquired_then_tracks_share: share_of_runs(
                results
                    .iter()
                    .filter(|r| {
                        r.acquired_after_s
                            .is_some_and(|t| t <= PLACEMENT_ACQUIRE_WITHIN_S)
                            && r.summary.as_ref().is_some_and(|s| {
                                s.all_in_view_after_acquisition.is_some_and(|v| v >= 0.95)
                            })
                    })
                    .count(),
            ),
            snapshot_rmse_mean_m: mean(finished.iter().filter_map(|s| s.snapshot_rmse_m)),
            snapshot_rmse_over_bound_mean: mean(ratios()),
            snapshot_rmse_over_bound_max: max(ratios()),
            estimate_rmse_mean_m: mean(finished.iter().filter_map(|s| s.estimate_rmse_m)),
            anees_mean: anees.map(|a| a.mean),
            anees_in_band_share: anees.map(|a| a.in_band_share),
            losses_per_run: per_run(|r| r.losses),
            recoveries_per_run: per_run(|r| r.recoveries),
            separation_rms_mean_m: mean(formation.iter().map(|f| f.separation_rms_m)),
            distance_rms_mean_m: mean(formation.iter().map(|f| f.distance_rms_m)),
            bearing_rms_mean_rad: mean(formation.iter().map(|f| f.bearing_rms_rad)),
        }
    }
}

/// The table's header and alignment rows.
pub fn table_header() -> String {
    let columns = [
        "variant",
        "setting",
        "runs",
        "failures",
        "converged (%)",
        "events to converge (median / p95)",
        "both in view (% of steps, mean / min)",
        "tracks (%)",
        "acquired in 10 s and tracks (%)",
        "reacquired in 10 s after the occlusion (%)",
        "acquired in 15 s (%)",
        "acquired in 15 s and tracks after (%)",
        "snapshot RMSE (mm)",
        "RMSE / bound (mean / max)",
        "estimate RMSE (mm)",
        "ANEES (mean / % of steps in 95 % band)",
        "losses per run",
        "recoveries per run",
        "separation rms (mm)",
        "distance rms (mm)",
        "bearing rms (deg)",
    ];
    let align: Vec<&str> = columns
        .iter()
        .enumerate()
        .map(|(i, _)| if i < 2 { "---" } else { "---:" })
        .collect();
    format!("| {} |\n|{}|\n", columns.join(" | "), align.join("|"))
}

fn cell(value: Option<f64>, scale: f64, decimals: usize) -> String {
    match value {
        Some(v) if v.is_finite() => format!("{:.*}", decimals, v * scale),
        _ => "-".into(),
    }
}

/// One row of the table; `setting` goes in as it is (Markdown).
pub fn table_row(name: &str, setting: &str, a: &Aggregate) -> String {
    let pair = |x: String, y: String| format!("{x} / {y}");
    let cells = [
        name.to_string(),
        setting.to_string(),
        a.runs.to_string(),
        a.failures.to_string(),
        cell(Some(a.converged_share), 100.0, 1),
        pair(
            cell(a.events_to_converge_median, 1.0, 1),
            a.events_to_converge_p95
                .map_or_else(|| "-".into(), |v| v.to_string()),
        ),
        pair(
            cell(a.all_in_view_mean, 100.0, 2),
            cell(a.all_in_view_min, 100.0, 2),
        ),
        cell(Some(a.tracks_share), 100.0, 1),
        cell(Some(a.acquired_and_tracks_share), 100.0, 1),
        cell(a.reacquired_share, 100.0, 1),
        cell(Some(a.acquired_in_15_share), 100.0, 1),
        cell(Some(a.acquired_then_tracks_share), 100.0, 1),
        cell(a.snapshot_rmse_mean_m, 1000.0, 2),
        pair(
            cell(a.snapshot_rmse_over_bound_mean, 1.0, 3),
            cell(a.snapshot_rmse_over_bound_max, 1.0, 3),
        ),
        cell(a.estimate_rmse_mean_m, 1000.0, 2),
        pair(
            cell(a.anees_mean, 1.0, 2),
            cell(a.anees_in_band_share, 100.0, 1),
        ),
        cell(a.losses_per_run, 1.0, 2),
        cell(a.recoveries_per_run, 1.0, 2),
        cell(a.separation_rms_mean_m, 1000.0, 2),
        cell(a.distance_rms_mean_m, 1000.0, 2),
        cell(a.bearing_rms_mean_rad, 180.0 / std::f64::consts::PI, 2),
    ];
    format!("| {} |\n", cells.join(" | "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_and_percentile_follow_their_definitions() {
        assert_eq!(median(&[]), None);
        assert_eq!(median(&[3]), Some(3.0));
        assert_eq!(median(&[1, 2, 4, 9]), Some(3.0));
        let twenty: Vec<u64> = (1..=20).collect();
        assert_eq!(percentile(&twenty, 0.95), Some(19));
        assert_eq!(percentile(&[5], 0.95), Some(5));
        assert_eq!(percentile(&[], 0.95), None);
    }

    #[test]
    fn a_failed_run_counts_against_the_shares_only() {
        let failed = RunResult::failed(1, "boom".into());
        let a = Aggregate::compute(&[failed]);
        assert_eq!((a.runs, a.failures), (1, 1));
        assert_eq!(a.converged_share, 0.0);
        assert_eq!(a.snapshot_rmse_mean_m, None);
        assert!(table_row("x", "y", &a).contains("| - |"));
    }
}
