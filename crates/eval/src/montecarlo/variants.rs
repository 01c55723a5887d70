//! The variants of a scenario the evaluation compares: the scenario as written, then
//! one change at a time to the re-anchoring strategy, the event-step reading, the event
//! period and the target estimator.

use team_file::{Team, TeamFile};
use tracker_core::estimation::EstimatorConfig;
use tracker_core::planning::{Reanchoring, StepReading};

/// One scenario to run `runs` times.
#[derive(Debug, Clone)]
pub struct Variant {
    /// Row name in the table ("baseline", "strategy 2 (behind target)", ...).
    pub name: String,
    /// What was changed, as the scenario file would spell it.
    pub setting: String,
    /// The change leaves the tracker configuration as the scenario already has it.
    pub same_as_baseline: bool,
    /// The scenario its runs use.
    pub scenario: Scenario,
}

/// Where a variant's runs get their scenario.
#[derive(Debug, Clone)]
pub enum Scenario {
    /// One scenario for every seed, checked; or why the checks refuse it (then every
    /// run of the variant fails with that reason).
    Fixed(Box<Result<Team, String>>),
    /// A scenario generated from each run's seed (the robustness suite's cases).
    Generated(fn(u64) -> Result<Team, String>),
}

impl Variant {
    /// The scenario of the run with this seed.
    pub fn team_for(&self, seed: u64) -> Result<std::borrow::Cow<'_, Team>, String> {
        match &self.scenario {
            Scenario::Fixed(team) => match team.as_ref() {
                Ok(team) => Ok(std::borrow::Cow::Borrowed(team)),
                Err(reason) => Err(reason.clone()),
            },
            Scenario::Generated(generate) => generate(seed).map(std::borrow::Cow::Owned),
        }
    }
}

/// The scenario as written, and with `variants` every single-change variant after it.
pub fn build(base: &Team, variants: bool) -> Vec<Variant> {
    let mut list = vec![Variant {
        name: "baseline".into(),
        setting: "scenario as written".into(),
        same_as_baseline: true,
        scenario: Scenario::Fixed(Box::new(Ok(base.clone()))),
    }];
    if !variants {
        return list;
    }
    let mut push = |name: String, setting: String, change: &dyn Fn(&mut TeamFile)| {
        let mut file = base.file().clone();
        change(&mut file);
        list.push(Variant {
            same_as_baseline: file.tracker == base.tracker,
            scenario: Scenario::Fixed(Box::new(Team::new(file, &name).map_err(|e| e.to_string()))),
            name,
            setting,
        });
    };

    for (reanchoring, name, key) in [
        (
            Reanchoring::TowardsTarget,
            "strategy 1 (towards target)",
            "towards_target",
        ),
        (
            Reanchoring::BehindTarget,
            "strategy 2 (behind target)",
            "behind_target",
        ),
    ] {
        push(
            name.into(),
            format!("tracker.planner.reanchoring = \"{key}\""),
            &|s| s.tracker.planner.reanchoring = reanchoring,
        );
    }
    for (reading, name, key) in [
        (
            StepReading::FeedForward,
            "feed-forward (reading a)",
            "feed_forward",
        ),
        (
            StepReading::WaypointArc,
            "waypoint arc (reading b)",
            "waypoint_arc",
        ),
    ] {
        push(
            name.into(),
            format!("tracker.planner.reading = \"{key}\""),
            &|s| s.tracker.planner.reading = reading,
        );
    }
    for period in [0.25, 0.5, 1.0] {
        push(
            format!("event period {period:?} s"),
            format!("tracker.event_period_s = {period:?}"),
            &|s| s.tracker.event_period_s = period,
        );
    }
    for estimator in [
        EstimatorConfig::TwoFix {
            min_baseline_s: 0.5,
        },
        EstimatorConfig::LineFit { window_s: 1.0 },
        EstimatorConfig::QuadraticFit { window_s: 2.0 },
        EstimatorConfig::BearingFilter(Default::default()),
    ] {
        let (name, setting) = describe_estimator(&estimator);
        push(name, setting, &|s| s.tracker.estimator = estimator.clone());
    }
    list
}

fn describe_estimator(estimator: &EstimatorConfig) -> (String, String) {
    match estimator {
        EstimatorConfig::TwoFix { min_baseline_s } => (
            "two-fix estimator (paper)".into(),
            format!(
                "tracker.estimator = {{ kind = \"two_fix\", min_baseline_s = {min_baseline_s:?} }}"
            ),
        ),
        EstimatorConfig::LineFit { window_s } => (
            format!("line-fit estimator ({window_s:?} s)"),
            format!("tracker.estimator = {{ kind = \"line_fit\", window_s = {window_s:?} }}"),
        ),
        EstimatorConfig::QuadraticFit { window_s } => (
            format!("quadratic-fit estimator ({window_s:?} s)"),
            format!("tracker.estimator = {{ kind = \"quadratic_fit\", window_s = {window_s:?} }}"),
        ),
        EstimatorConfig::BearingFilter(_) => (
            "bearing filter (EKF)".into(),
            "tracker.estimator = { kind = \"bearing_filter\" }".into(),
        ),
    }
}
