//! `tracker-app montecarlo`: seeded runs in parallel, summarised per variant.
//!
//! Every variant (the scenario as written, and with `variants` one change at a time to
//! the re-anchoring strategy, the event-step reading, the event period and the
//! estimator) runs with seeds `first_seed .. first_seed + runs`. A pool of worker
//! threads takes (variant, seed) jobs from a shared counter; results are put back in
//! job order, so the tables do not depend on the scheduling. A run that fails is
//! counted as a failure and the evaluation goes on.
//!
//! Writes `montecarlo.md` (a title and one table, one row per variant) and
//! `montecarlo.json` (the options, and per variant the aggregate and every run's
//! summary with its seed) to the output directory.

mod aggregate;
mod generate;
mod placement;
pub mod suite;
mod variants;

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use team_file::Team;

pub use aggregate::{Aggregate, RunResult};

use crate::metrics::SummaryBuilder;
use runner::sim_run::{RunOptions, run_simulation};

#[derive(Debug, Clone)]
pub struct MonteCarloOptions {
    /// Runs per variant, seeds first_seed .. first_seed + runs.
    pub runs: usize,
    pub first_seed: u64,
    /// Simulated seconds per run (default: the scenario's).
    pub duration_s: Option<f64>,
    /// Worker threads (default: all cores).
    pub threads: Option<usize>,
    /// Also run every variant the core offers, not only the scenario as written.
    pub variants: bool,
    /// Run the cases of this suite (see [`suite`]) instead of the scenario.
    pub suite: Option<String>,
    /// Directory for montecarlo.md and montecarlo.json.
    pub output: PathBuf,
}

#[derive(Debug, thiserror::Error)]
pub enum MonteCarloError {
    #[error("Monte Carlo evaluation needs at least one run per variant")]
    NoRuns,
    #[error("no suite is called '{0}' (there is: robustness)")]
    UnknownSuite(String),
    #[error("duration {0}")]
    BadDuration(String),
    #[error("seeds {first} + {runs} runs go past the largest seed, {}", u64::MAX)]
    SeedsWrap { first: u64, runs: usize },
    #[error("cannot create output directory {path}: {source}")]
    CreateOutput {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot encode {path} as JSON: {source}")]
    Json {
        path: PathBuf,
        source: serde_json::Error,
    },
}

/// The options as they took effect, for the JSON file.
#[derive(Debug, Serialize)]
struct EffectiveOptions<'a> {
    scenario: &'a str,
    runs: usize,
    first_seed: u64,
    last_seed: u64,
    duration_s: f64,
    threads: usize,
    variants: bool,
    output: &'a Path,
}

#[derive(Debug, Serialize)]
struct VariantReport<'a> {
    name: &'a str,
    setting: &'a str,
    same_as_baseline: bool,
    aggregate: &'a Aggregate,
    runs: &'a [RunResult],
}

#[derive(Debug, Serialize)]
struct Report<'a> {
    options: EffectiveOptions<'a>,
    variants: Vec<VariantReport<'a>>,
}

/// Runs the evaluation and writes its tables; returns the Markdown (title and table)
/// that went into `montecarlo.md`.
pub fn run(scenario: &Team, options: &MonteCarloOptions) -> Result<String, MonteCarloError> {
    if options.runs == 0 {
        return Err(MonteCarloError::NoRuns);
    }
    // Run k's seed is first_seed + k: the last must not wrap (in debug it panicked).
    let last_seed = u64::try_from(options.runs - 1)
        .ok()
        .and_then(|k| options.first_seed.checked_add(k))
        .ok_or(MonteCarloError::SeedsWrap {
            first: options.first_seed,
            runs: options.runs,
        })?;
    let mut scenario = scenario.clone();
    if let Some(duration_s) = options.duration_s {
        scenario
            .set_duration(duration_s)
            .map_err(MonteCarloError::BadDuration)?;
    }
    let (variants, title, duration_s) = match &options.suite {
        Some(name) => (
            suite::cases(name).ok_or_else(|| MonteCarloError::UnknownSuite(name.clone()))?,
            format!("{name} suite"),
            options.duration_s.unwrap_or(suite::DURATION_S),
        ),
        None => (
            variants::build(&scenario, options.variants),
            scenario.name.clone(),
            scenario.duration_s,
        ),
    };
    // Fail on an unwritable directory before spending minutes on the runs.
    std::fs::create_dir_all(&options.output).map_err(|source| MonteCarloError::CreateOutput {
        path: options.output.clone(),
        source,
    })?;

    let jobs = variants.len() * options.runs;
    let threads = options
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .clamp(1, jobs);
    tracing::info!(
        scenario = %title,
        variants = variants.len(),
        runs = options.runs,
        first_seed = options.first_seed,
        last_seed,
        duration_s,
        threads,
        "Monte Carlo evaluation"
    );

    let started = std::time::Instant::now();
    let (results, aggregates) = evaluate(&variants, options, duration_s, threads);
    tracing::info!(
        wall_s = started.elapsed().as_secs_f64(),
        "Monte Carlo evaluation done: {jobs} runs"
    );

    let mut markdown = format!(
        "# Monte Carlo evaluation: {}\n\n{} runs per variant, seeds {}..={}, {} s simulated per run.\n\n",
        title, options.runs, options.first_seed, last_seed, duration_s
    );
    markdown.push_str(&aggregate::table_header());
    for (variant, aggregate) in variants.iter().zip(&aggregates) {
        let setting = if variant.same_as_baseline && variant.name != "baseline" {
            format!("`{}` (as baseline)", variant.setting)
        } else {
            format!("`{}`", variant.setting)
        };
        markdown.push_str(&aggregate::table_row(&variant.name, &setting, aggregate));
    }

    let report = Report {
        options: EffectiveOptions {
            scenario: &title,
            runs: options.runs,
            first_seed: options.first_seed,
            last_seed,
            duration_s,
            threads,
            variants: options.variants,
            output: &options.output,
        },
        variants: variants
            .iter()
            .zip(&aggregates)
            .zip(&results)
            .map(|((variant, aggregate), runs)| VariantReport {
                name: &variant.name,
                setting: &variant.setting,
                same_as_baseline: variant.same_as_baseline,
                aggregate,
                runs,
            })
            .collect(),
    };
    let json_path = options.output.join("montecarlo.json");
    let json = serde_json::to_string_pretty(&report).map_err(|source| MonteCarloError::Json {
        path: json_path.clone(),
        source,
    })?;
    write(&options.output.join("montecarlo.md"), &markdown)?;
    write(&json_path, &(json + "\n"))?;
    write_missed_cases(&variants, &results, &options.output)?;
    Ok(markdown)
}

/// A generated case that did not track, or did not reacquire in time, is written out
/// as a scenario file (`cases/<case>-seed<N>.toml`) that `tracker-app --config` runs
/// again on its own.
fn write_missed_cases(
    variants: &[variants::Variant],
    results: &[Vec<RunResult>],
    output: &Path,
) -> Result<(), MonteCarloError> {
    for (variant, runs) in variants.iter().zip(results) {
        if !matches!(variant.scenario, variants::Scenario::Generated(_)) {
            continue;
        }
        for run in runs.iter().filter(|run| run.missed()) {
            let Ok(team) = variant.team_for(run.seed) else {
                continue;
            };
            let text = toml::to_string(&*team).map_err(|e| MonteCarloError::Write {
                path: output.join("cases"),
                source: std::io::Error::other(e),
            })?;
            let dir = output.join("cases");
            std::fs::create_dir_all(&dir).map_err(|source| MonteCarloError::CreateOutput {
                path: dir.clone(),
                source,
            })?;
            let name = format!("{}-seed{}.toml", variant.name, run.seed);
            write(&dir.join(name), &text)?;
        }
    }
    Ok(())
}

fn write(path: &Path, text: &str) -> Result<(), MonteCarloError> {
    std::fs::write(path, text).map_err(|source| MonteCarloError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// Runs every (variant, seed) job on `threads` workers; returns per variant the runs in
/// seed order and their aggregate.
fn evaluate(
    variants: &[variants::Variant],
    options: &MonteCarloOptions,
    duration_s: f64,
    threads: usize,
) -> (Vec<Vec<RunResult>>, Vec<Aggregate>) {
    let runs = options.runs;
    let jobs = variants.len() * runs;
    let new_bar = ProgressBar::new(jobs as u64);
    if let Ok(style) = ProgressStyle::with_template(
        "{elapsed_precise} [{bar:40}] {pos}/{len} runs, eta {eta}: {msg}",
    ) {
        new_bar.set_style(style.progress_chars("=> "));
    }
    // The runs' log lines print above the bar, not through it.
    let shown = crate::progress::show(new_bar);
    let bar = shown.bar();

    let mut slots: Vec<Option<RunResult>> = vec![None; jobs];
    let mut remaining = vec![runs; variants.len()];
    let mut aggregates: Vec<Option<Aggregate>> = vec![None; variants.len()];
    let next = AtomicUsize::new(0);
    let (tx, rx) = crossbeam_channel::unbounded::<(usize, RunResult)>();

    std::thread::scope(|scope| {
        for worker in 0..threads {
            let tx = tx.clone();
            let (next, bar) = (&next, bar);
            let spawned = std::thread::Builder::new()
                .name(format!("montecarlo-{worker}"))
                .spawn_scoped(scope, move || {
                    loop {
                        let job = next.fetch_add(1, Ordering::Relaxed);
                        if job >= jobs {
                            break;
                        }
                        let variant = &variants[job / runs];
                        let seed = options.first_seed + (job % runs) as u64;
                        bar.set_message(variant.name.clone());
                        let result = match variant.team_for(seed) {
                            Err(reason) => RunResult::failed(seed, reason),
                            Ok(scenario) => one_run(&scenario, seed, duration_s),
                        };
                        if tx.send((job, result)).is_err() {
                            break;
                        }
                    }
                });
            if let Err(error) = spawned {
                tracing::warn!("cannot start Monte Carlo worker {worker}: {error}");
            }
        }
        drop(tx);

        for (job, result) in rx.iter() {
            bar.inc(1);
            slots[job] = Some(result);
            let index = job / runs;
            remaining[index] -= 1;
            if remaining[index] == 0 {
                let results: Vec<RunResult> = slots[index * runs..(index + 1) * runs]
                    .iter()
                    .flatten()
                    .cloned()
                    .collect();
                let aggregate = Aggregate::compute(&results);
                bar.suspend(|| log_variant(&variants[index].name, &aggregate));
                aggregates[index] = Some(aggregate);
            }
        }
    });
    drop(shown);

    // Jobs no worker ran (only if no worker could be started) are failures too.
    let mut results: Vec<Vec<RunResult>> = Vec::with_capacity(variants.len());
    let mut slots = slots.into_iter();
    for _ in variants {
        let runs: Vec<RunResult> = (0..runs)
            .map(|k| {
                slots.next().flatten().unwrap_or_else(|| {
                    RunResult::failed(
                        options.first_seed + k as u64,
                        "not run: no worker thread could be started".into(),
                    )
                })
            })
            .collect();
        results.push(runs);
    }
    let aggregates = aggregates
        .into_iter()
        .zip(&results)
        .map(|(a, r)| a.unwrap_or_else(|| Aggregate::compute(r)))
        .collect();
    (results, aggregates)
}

/// One seeded run and its summary; an error or a panic becomes a failed run.
fn one_run(scenario: &Team, seed: u64, duration_s: f64) -> RunResult {
    let outcome = catch_unwind(AssertUnwindSafe(|| {
        let header = runner::sim_run::header(scenario, seed);
        let mut summary = SummaryBuilder::new(header.expectation, header.robot_ids);
        run_simulation(scenario, RunOptions { seed, duration_s }, &mut summary)
            .map(|_| summary.finish())
    }));
    let (summary, error) = match outcome {
        Ok(Ok(summary)) => (Some(summary), None),
        Ok(Err(error)) => (None, Some(error.to_string())),
        Err(panic) => {
            let message = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            (None, Some(format!("panicked: {message}")))
        }
    };
    if let Some(error) = &error {
        tracing::warn!(scenario = %scenario.name, seed, "run failed: {error}");
    }
    // A scenario with an occlusion of every robot: how long after its end the whole
    // team had the target in view again.
    let occlusion_end_s = scenario
        .world
        .faults
        .camera
        .occlusions
        .iter()
        .filter(|o| o.robot_id.is_none())
        .map(|o| o.to_s)
        .reduce(f64::max);
    let reacquired_after_s = occlusion_end_s.and_then(|end| {
        let spells = &summary.as_ref()?.all_in_view_from_s;
        spells.iter().find(|&&t| t >= end).map(|t| t - end)
    });
    RunResult {
        seed,
        acquired_after_s: summary.as_ref().and_then(|s| s.first_all_in_view_s),
        occlusion_end_s,
        reacquired_after_s,
        summary,
        error,
    }
}

fn log_variant(name: &str, a: &Aggregate) {
    let percent = |v: f64| v * 100.0;
    tracing::info!(
        "variant {name}: {} runs, {} failed, converged {:.1} %, tracks {:.1} %, snapshot RMSE {}, both in view min {}",
        a.runs,
        a.failures,
        percent(a.converged_share),
        percent(a.tracks_share),
        a.snapshot_rmse_mean_m
            .map_or_else(|| "-".into(), |v| format!("{:.2} mm", v * 1000.0)),
        a.all_in_view_min
            .map_or_else(|| "-".into(), |v| format!("{:.2} %", percent(v))),
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use team_file::DEFAULT_SCENARIO;

    fn options(dir: &Path, runs: usize, duration_s: f64, threads: usize) -> MonteCarloOptions {
        MonteCarloOptions {
            runs,
            first_seed: 1,
            duration_s: Some(duration_s),
            threads: Some(threads),
            variants: false,
            suite: None,
            output: dir.to_path_buf(),
        }
    }

    fn scenario() -> Team {
        Team::built_in(DEFAULT_SCENARIO).expect("the default scenario loads")
    }

    fn read_json(dir: &Path) -> serde_json::Value {
        let text = std::fs::read_to_string(dir.join("montecarlo.json")).expect("json written");
        serde_json::from_str::<serde_json::Value>(&text).expect("json parses")
    }

    #[test]
    fn montecarlo_tiny_evaluation_writes_both_files() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("nested/out");
        let table = run(&scenario(), &options(&out, 2, 10.0, 2)).unwrap();
        assert!(table.contains("| baseline |"), "{table}");
        let markdown = std::fs::read_to_string(out.join("montecarlo.md")).unwrap();
        assert_eq!(markdown, table);
        let json = read_json(&out);
        let variants = json["variants"].as_array().unwrap();
        assert_eq!(variants.len(), 1);
        let runs = variants[0]["runs"].as_array().unwrap();
        assert_eq!(runs.len(), 2);
        assert_eq!(runs[0]["seed"], 1);
        assert_eq!(runs[1]["seed"], 2);
        assert_eq!(variants[0]["aggregate"]["runs"], 2);
        assert_eq!(json["options"]["threads"], 2);
    }

    #[test]
    fn montecarlo_is_deterministic_across_thread_counts() {
        let one = tempfile::tempdir().unwrap();
        let two = tempfile::tempdir().unwrap();
        let table_one = run(&scenario(), &options(one.path(), 3, 5.0, 1)).unwrap();
        let table_two = run(&scenario(), &options(two.path(), 3, 5.0, 2)).unwrap();
        assert_eq!(table_one, table_two);
        assert_eq!(
            read_json(one.path())["variants"],
            read_json(two.path())["variants"]
        );
    }

    #[test]
    fn montecarlo_variants_have_one_row_each() {
        let dir = tempfile::tempdir().unwrap();
        let mut opts = options(dir.path(), 1, 5.0, 2);
        opts.variants = true;
        let table = run(&scenario(), &opts).unwrap();
        let names: Vec<String> = variants::build(&scenario(), true)
            .into_iter()
            .map(|v| v.name)
            .collect();
        assert_eq!(names.len(), 12);
        for name in [
            "baseline",
            "strategy 2 (behind target)",
            "waypoint arc (reading b)",
            "event period 0.25 s",
            "event period 1.0 s",
            "two-fix estimator (paper)",
            "quadratic-fit estimator (2.0 s)",
            "line-fit estimator (1.0 s)",
            "bearing filter (EKF)",
        ] {
            assert!(
                names.iter().any(|n| n == name),
                "{name} missing in {names:?}"
            );
        }
        let rows: Vec<&str> = table.lines().filter(|l| l.starts_with("| ")).collect();
        assert_eq!(rows.len(), names.len() + 1, "{table}");
        for name in &names {
            assert!(
                rows.iter()
                    .any(|row| row.starts_with(&format!("| {name} |"))),
                "no row for {name}:\n{table}"
            );
        }
        assert_eq!(
            read_json(dir.path())["variants"].as_array().unwrap().len(),
            12
        );
    }

    #[test]
    fn montecarlo_unwritable_output_names_the_path() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("a-file");
        std::fs::write(&file, "").unwrap();
        let error = run(&scenario(), &options(&file.join("sub"), 1, 1.0, 1)).unwrap_err();
        assert!(matches!(error, MonteCarloError::CreateOutput { .. }));
        assert!(error.to_string().contains("a-file"), "{error}");
    }
}
