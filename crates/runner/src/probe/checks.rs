//! What the probe's camera checks conclude, and the summary that tells a first session
//! on real robots what to do about each assumption that did not hold.

use std::fmt::Write as _;

/// How an assumption about the robot fared against what it answered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// What the robot answered fits the assumption, and not the alternative.
    Holds,
    /// What the robot answered contradicts the assumption.
    Failed,
    /// What the robot answered cannot tell (an even image, a slow link).
    Undecided,
}

impl Verdict {
    pub fn word(self) -> &'static str {
        match self {
            Verdict::Holds => "holds",
            Verdict::Failed => "FAILED",
            Verdict::Undecided => "undecided",
        }
    }
}

/// One check's outcome: its line in the report, and what to do when it did not hold.
#[derive(Debug, Clone, PartialEq)]
pub struct Check {
    /// Short name, the line's label.
    pub name: &'static str,
    pub verdict: Verdict,
    /// What was measured and what the code assumes.
    pub detail: String,
    /// What a first session on real robots should do; empty when it held.
    pub advice: String,
}

impl Check {
    /// The report's line: `name: verdict: detail`.
    pub fn line(&self) -> String {
        format!(
            "{:<12}{}: {}",
            format!("{}:", self.name),
            self.verdict.word(),
            self.detail
        )
    }
}

/// The checks' summary: how many held and, for each that did not, what to do.
pub fn summary(checks: &[Check]) -> String {
    let held = checks
        .iter()
        .filter(|c| c.verdict == Verdict::Holds)
        .count();
    let mut out = format!("checks:     {held} of {} held", checks.len());
    let open: Vec<&Check> = checks
        .iter()
        .filter(|c| c.verdict != Verdict::Holds)
        .collect();
    if open.is_empty() {
        out.push('\n');
        return out;
    }
    out.push_str("; before a run on this robot:\n");
    for check in open {
        let _ = writeln!(
            out,
            "  - {} {}: {}",
            check.name,
            check.verdict.word(),
            check.advice
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(name: &'static str, verdict: Verdict) -> Check {
        Check {
            name,
            verdict,
            detail: "measured".into(),
            advice: format!("do something about {name}"),
        }
    }

    #[test]
    fn the_summary_names_what_to_do_about_each_open_check() {
        let all_held = summary(&[check("a", Verdict::Holds), check("b", Verdict::Holds)]);
        assert_eq!(all_held, "checks:     2 of 2 held\n");
        let text = summary(&[
            check("a", Verdict::Holds),
            check("b", Verdict::Failed),
            check("c", Verdict::Undecided),
        ]);
        assert!(text.starts_with("checks:     1 of 3 held;"), "{text}");
        assert!(
            text.contains("  - b FAILED: do something about b\n"),
            "{text}"
        );
        assert!(
            text.contains("  - c undecided: do something about c\n"),
            "{text}"
        );
        assert!(!text.contains("about a"), "{text}");
    }
}
