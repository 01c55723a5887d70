//! A run's summary as the text a run prints: a title line with the robot time and
//! the wall time it took, then one indented line per measure and per robot.

use std::fmt;

use crate::metrics::Summary;
use crate::outcome::Outcome;

/// The text of a summary (its `Display`), each line ending in a newline.
pub struct SummaryText<'a> {
    /// What ran: "scenario NAME seed N", "robot N on PORT ...".
    pub title: &'a str,
    pub summary: &'a Summary,
    /// Wall-clock seconds the run (or the scoring) took.
    pub elapsed_s: f64,
}

/// The text of `summary` under `title`.
pub fn summary_text<'a>(title: &'a str, summary: &'a Summary, elapsed_s: f64) -> SummaryText<'a> {
    SummaryText {
        title,
        summary,
        elapsed_s,
    }
}

fn mm(v: Option<f64>) -> String {
    v.map_or("n/a".to_string(), |v| format!("{:.2} mm", v * 1e3))
}

fn pct(v: Option<f64>) -> String {
    v.map_or("n/a".to_string(), |v| format!("{:.2} %", v * 100.0))
}

impl fmt::Display for SummaryText<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (title, s, elapsed_s) = (self.title, self.summary, self.elapsed_s);
        // A hardware run's own record has no truth: say so rather than "0 fixes scored".
        let judged = s.truth_ticks > 0 || s.ticks == 0;
        // The first line says a failed run and a damaged record before any number.
        let failed = match &s.outcome {
            Some(Outcome::Failed(why)) => format!(" FAILED: {why};"),
            _ => String::new(),
        };
        let record = match &s.record {
            Some(check) => format!("; record {}", check.status),
            None => String::new(),
        };
        writeln!(
            f,
            "{title}:{failed} {:.1} s of robot time in {elapsed_s:.2} s wall{record}",
            s.duration_s
        )?;
        if s.never_acquired() {
            writeln!(
                f,
                "  acquired:             NEVER: the target was not in {} view at any step",
                if judged {
                    "every robot's"
                } else {
                    "this robot's"
                }
            )?;
        } else if let Some(at) = s.first_all_in_view_s {
            writeln!(f, "  acquired:             at {at:.2} s")?;
        }
        if !judged {
            writeln!(
                f,
                "  fixes:                {} in {} cycles; no ground truth here to score them or the formation against (see `tracker-app score --truth`)",
                s.fixes, s.ticks
            )?;
            writeln!(
                f,
                "  target in all views:  {} of steps",
                pct(Some(s.all_in_view_share))
            )?;
        } else {
            self.judged(f)?;
        }
        if let Some(e) = &s.formation_after_convergence {
            writeln!(
                f,
                "  formation errors:     separation {:.2} mm rms ({:.2} max), distance {:.2} mm rms ({:.2} max), bearing {:.2} deg rms ({:.2} max)",
                e.separation_rms_m * 1e3,
                e.separation_max_m * 1e3,
                e.distance_rms_m * 1e3,
                e.distance_max_m * 1e3,
                e.bearing_rms_rad.to_degrees(),
                e.bearing_max_rad.to_degrees()
            )?;
        }
        let unauthenticated: Vec<String> = s
            .robots
            .iter()
            .filter(|r| r.radio_unauthenticated && !s.closed_channel)
            .map(|r| r.id.to_string())
            .collect();
        if !unauthenticated.is_empty() {
            writeln!(
                f,
                "  WARNING: radio frames unauthenticated (robots {}): the team has no key, so any radio on the channel could send frames they accepted; set [radio] key_file (`tracker-app team-key` makes a key)",
                unauthenticated.join(", ")
            )?;
        }
        self.robots(f)
    }
}

impl SummaryText<'_> {
    /// The lines scored against the truth.
    fn judged(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = self.summary;
        match (s.events_to_converge, s.converged_at_s) {
            (Some(events), Some(at)) => {
                let noun = if events == 1 { "event" } else { "events" };
                writeln!(
                    f,
                    "  converged:            after {events} {noun} ({at:.2} s)"
                )?;
            }
            _ => writeln!(f, "  converged:            no")?,
        }
        writeln!(
            f,
            "  target in all views:  {} of steps ({} after convergence); tracks: {}",
            pct(Some(s.all_in_view_share)),
            pct(s.all_in_view_after_convergence),
            if s.tracks { "yes" } else { "no" }
        )?;
        if s.truth_all_in_view_share.is_some() {
            writeln!(
                f,
                "  in all views (truth): {} of steps with truth, by the true poses (counts the steps a stalled loop took no picture)",
                pct(s.truth_all_in_view_share)
            )?;
        }
        writeln!(
            f,
            "  snapshot RMSE:        {} over {} of {} fixes; Cramer-Rao bound {}; ratio {}",
            mm(s.snapshot_rmse_m),
            s.scored_fixes,
            s.fixes,
            mm(s.snapshot_bound_m),
            s.snapshot_rmse_over_bound
                .map_or("n/a".into(), |r| format!("{r:.3}"))
        )?;
        writeln!(f, "  estimate RMSE:        {}", mm(s.estimate_rmse_m))?;
        if let Some(nees) = s.mean_nees {
            writeln!(
                f,
                "  estimate NEES:        {nees:.2} (position, mean over the steps; 2 for a consistent filter)"
            )?;
        }
        Ok(())
    }

    /// Each robot's line, its radio's and its serial link's.
    fn robots(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for r in &self.summary.robots {
            writeln!(
                f,
                "  robot {}: in view {:.2} %, {} losses, {} recoveries, {} frames rejected, {} bearings and {} fixes refused",
                r.id,
                r.in_view_share * 100.0,
                r.losses,
                r.recoveries,
                r.rejected_frames,
                r.refused_bearings,
                r.refused_fixes
            )?;
            if r.forged_frames > 0 {
                writeln!(
                    f,
                    "    attacker: {} frames sent to this robot, {} accepted",
                    r.forged_frames, r.forged_accepted
                )?;
            }
            if r.refused_peak_per_s >= crate::metrics::FLOOD_REFUSED_PER_S {
                writeln!(
                    f,
                    "    radio flood: {} frames refused, up to {} within one second",
                    r.rejected_frames, r.refused_peak_per_s
                )?;
            }
            if r.unauthenticated_frames > 0 {
                writeln!(
                    f,
                    "    radio: {} frames failed the team key's check (forged, another team's, or a robot without the key)",
                    r.unauthenticated_frames
                )?;
            }
            if let (Some(median), Some(p90)) = (r.frame_age_median_s, r.frame_age_p90_s) {
                writeln!(
                    f,
                    "    radio: {} teammate frames accepted, {:.2} s old when taken (median; 90 % within {:.2} s)",
                    r.accepted_frames, median, p90
                )?;
            }
            if let Some(link) = &r.link {
                writeln!(
                    f,
                    "    serial link: {} transactions, {} retries; replies dropped {}, stalled {}, cut short {}, garbled {}, not found {}; {} stale lines skipped",
                    link.transactions,
                    link.retries,
                    link.dropped,
                    link.stalled,
                    link.partial,
                    link.garbled,
                    link.not_found,
                    link.stale_lines
                )?;
                writeln!(
                    f,
                    "    outages: {} ({} failed transactions, {} resyncs, {} robot resets), {} cycles missed, longest {:.2} s; longest gap between cycles {:.2} s",
                    link.outages,
                    link.failed_transactions,
                    link.resyncs,
                    link.robot_resets,
                    link.missed_cycles,
                    link.longest_outage.as_secs_f64(),
                    r.longest_cycle_gap_s
                )?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::Expectation;

    #[test]
    fn unauthenticated_frames_are_warned_of_only_where_a_third_radio_could_send() {
        let mut summary = Summary::of_entries(&Expectation::paper_pair(), &[1, 2], &[]);
        summary.robots[1].radio_unauthenticated = true;
        let warning = "  WARNING: radio frames unauthenticated (robots 2):";
        let open = summary_text("robot 2", &summary, 0.0).to_string();
        assert!(open.contains(warning), "{open}");
        summary.closed_channel = true;
        let closed = summary_text("seed 1", &summary, 0.0).to_string();
        assert!(!closed.contains("WARNING"), "{closed}");
    }

    #[test]
    fn an_empty_run_never_acquired_nothing_and_a_blind_one_says_never() {
        let expect = Expectation::paper_pair();
        let empty = Summary::of_entries(&expect, &[1, 2], &[]);
        let text = summary_text("scenario x seed 1", &empty, 0.5).to_string();
        assert!(
            text.starts_with("scenario x seed 1: 0.0 s of robot time in 0.50 s wall\n"),
            "{text}"
        );
        assert!(!text.contains("NEVER"), "{text}");
        assert!(text.contains("  converged:            no\n"), "{text}");
        assert!(text.ends_with('\n'), "{text}");
        let blind = Summary { ticks: 10, ..empty };
        let text = summary_text("robot 1", &blind, 0.0).to_string();
        assert!(
            text.contains("NEVER: the target was not in this robot's view at any step\n"),
            "{text}"
        );
        assert!(
            text.contains("no ground truth here to score them"),
            "{text}"
        );
    }
}
