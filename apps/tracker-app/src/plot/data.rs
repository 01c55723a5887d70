//! Reading a run directory back: `run.csv` (parsed by hand) and `config.toml`.

use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};

use hal_sim::scenario::{RobotConfig, Scenario};
use tracker_core::planning::{FormationConfig, Role};
use tracker_core::tracker::TrackerConfig;

use super::PlotError;
use crate::hardware::HardwareConfig;

/// A point in the plane, metres.
pub type P = (f64, f64);

/// One robot's columns, one entry per row of the CSV.
#[derive(Debug, Clone)]
pub struct RobotSeries {
    pub id: u8,
    /// Ground truth position (simulation only).
    pub truth: Vec<Option<P>>,
    pub true_heading: Vec<Option<f64>>,
    pub odometry: Vec<Option<P>>,
    pub estimate: Vec<Option<P>>,
    pub reference: Vec<Option<P>>,
    /// The row is an event tick t_k (planned or held, or a plan start recorded).
    pub event_tick: Vec<bool>,
}

impl RobotSeries {
    /// The robot's position: ground truth when the run has it, else odometry.
    pub fn position(&self, row: usize) -> Option<P> {
        if self.has_truth() {
            self.truth[row]
        } else {
            self.odometry[row]
        }
    }

    pub fn has_truth(&self) -> bool {
        self.truth.iter().any(Option::is_some)
    }
}

/// The whole CSV, column by column.
#[derive(Debug, Clone)]
pub struct Run {
    pub time: Vec<f64>,
    pub target: Vec<Option<P>>,
    pub robots: Vec<RobotSeries>,
}

impl Run {
    pub fn has_target_truth(&self) -> bool {
        self.target.iter().any(Option::is_some)
    }

    pub fn duration_s(&self) -> f64 {
        match (self.time.first(), self.time.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        }
    }

    pub fn robot(&self, id: u8) -> Option<&RobotSeries> {
        self.robots.iter().find(|r| r.id == id)
    }

    /// Number of rows whose time is at most `t_s`.
    pub fn rows_until(&self, t_s: f64) -> usize {
        self.time.partition_point(|&t| t <= t_s + 1e-9)
    }
}

/// What the figures need from the configuration.
#[derive(Debug, Clone)]
pub struct Setup {
    pub formation: FormationConfig,
    pub roles: HashMap<u8, Role>,
}

impl Setup {
    /// The robot's role: from the configuration, else left for id 1 and right otherwise.
    pub fn role(&self, id: u8) -> Role {
        self.roles
            .get(&id)
            .copied()
            .unwrap_or(if id == 1 { Role::Left } else { Role::Right })
    }

    fn from_parts(tracker: &TrackerConfig, robots: &[RobotConfig]) -> Self {
        Self {
            formation: tracker.formation,
            roles: robots.iter().map(|r| (r.id, r.role)).collect(),
        }
    }
}

/// Reads `config.toml`: a simulation scenario, or else a hardware team configuration.
/// A missing file falls back to the tracker's defaults.
pub fn load_setup(path: &Path) -> Result<Setup, PlotError> {
    if !path.exists() {
        tracing::warn!("{} not found: using the default formation", path.display());
        return Ok(Setup::from_parts(&TrackerConfig::default(), &[]));
    }
    match Scenario::load(path) {
        Ok(scenario) => Ok(Setup::from_parts(&scenario.tracker, &scenario.robots)),
        Err(scenario_error) => match HardwareConfig::load(path) {
            Ok(config) => Ok(Setup::from_parts(&config.tracker, &config.robots)),
            Err(hardware_error) => Err(PlotError::Config {
                path: path.to_path_buf(),
                scenario: scenario_error.to_string(),
                hardware: hardware_error.to_string(),
            }),
        },
    }
}

/// Splits one CSV line on the commas outside double quotes; `""` inside quotes is a
/// quote. None when a quoted field is not closed.
pub fn split_fields(line: &str) -> Option<Vec<String>> {
    let mut fields = Vec::new();
    let mut current = String::new();
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        if quoted {
            if c == '"' {
                if chars.peek() == Some(&'"') {
                    current.push('"');
                    chars.next();
                } else {
                    quoted = false;
                }
            } else {
                current.push(c);
            }
        } else if c == '"' {
            quoted = true;
        } else if c == ',' {
            fields.push(std::mem::take(&mut current));
        } else {
            current.push(c);
        }
    }
    if quoted {
        return None;
    }
    fields.push(current);
    Some(fields)
}

/// The CSV as parsed text: every non-text column already checked to be numeric.
struct Table {
    path: PathBuf,
    header: Vec<String>,
    numbers: HashMap<String, Vec<Option<f64>>>,
    texts: HashMap<String, Vec<String>>,
    /// 1-based file line of each data row.
    lines: Vec<usize>,
}

fn is_text_column(name: &str) -> bool {
    name.ends_with("_events")
}

impl Table {
    fn parse(path: &Path, text: &str) -> Result<Self, PlotError> {
        let mut rows = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim_end_matches('\r')))
            .filter(|(_, l)| !l.trim().is_empty());
        let (_, header_line) = rows.next().ok_or_else(|| PlotError::Empty {
            path: path.to_path_buf(),
        })?;
        let header: Vec<String> = split_fields(header_line)
            .ok_or_else(|| PlotError::Unterminated {
                path: path.to_path_buf(),
                line: 1,
            })?
            .into_iter()
            .map(|h| h.trim().to_string())
            .collect();
        let mut numbers: Vec<Vec<Option<f64>>> = vec![Vec::new(); header.len()];
        let mut texts: Vec<Vec<String>> = vec![Vec::new(); header.len()];
        let mut lines = Vec::new();
        for (line, content) in rows {
            let fields = split_fields(content).ok_or_else(|| PlotError::Unterminated {
                path: path.to_path_buf(),
                line,
            })?;
            if fields.len() != header.len() {
                return Err(PlotError::RowLength {
                    path: path.to_path_buf(),
                    line,
                    expected: header.len(),
                    found: fields.len(),
                });
            }
            for (index, field) in fields.into_iter().enumerate() {
                let name = &header[index];
                if is_text_column(name) {
                    texts[index].push(field);
                    continue;
                }
                let trimmed = field.trim();
                let value = if trimmed.is_empty() {
                    None
                } else {
                    let v: f64 = trimmed.parse().map_err(|_| PlotError::BadNumber {
                        path: path.to_path_buf(),
                        line,
                        column: name.clone(),
                        value: trimmed.to_string(),
                    })?;
                    // A NaN or infinity cannot be drawn: treat it as "none".
                    v.is_finite().then_some(v)
                };
                numbers[index].push(value);
            }
            lines.push(line);
        }
        let mut number_map = HashMap::new();
        let mut text_map = HashMap::new();
        for ((name, n), t) in header.iter().zip(numbers).zip(texts) {
            if is_text_column(name) {
                text_map.insert(name.clone(), t);
            } else {
                number_map.insert(name.clone(), n);
            }
        }
        Ok(Self {
            path: path.to_path_buf(),
            header,
            numbers: number_map,
            texts: text_map,
            lines,
        })
    }

    fn missing(&self, column: &str) -> PlotError {
        PlotError::MissingColumn {
            path: self.path.clone(),
            column: column.to_string(),
        }
    }

    fn numbers(&self, column: &str) -> Result<&[Option<f64>], PlotError> {
        self.numbers
            .get(column)
            .map(Vec::as_slice)
            .ok_or_else(|| self.missing(column))
    }

    fn point(&self, x: &str, y: &str) -> Result<Vec<Option<P>>, PlotError> {
        let xs = self.numbers(x)?;
        let ys = self.numbers(y)?;
        Ok(xs
            .iter()
            .zip(ys)
            .map(|(x, y)| x.zip(*y))
            .collect::<Vec<_>>())
    }

    fn texts(&self, column: &str) -> Result<&[String], PlotError> {
        self.texts
            .get(column)
            .map(Vec::as_slice)
            .ok_or_else(|| self.missing(column))
    }

    /// Robot ids named by `r<id>_` column prefixes, in header order of first mention.
    fn robot_ids(&self) -> Vec<u8> {
        let mut seen = BTreeSet::new();
        let mut ids = Vec::new();
        for name in &self.header {
            let Some(rest) = name.strip_prefix('r') else {
                continue;
            };
            let Some((digits, _)) = rest.split_once('_') else {
                continue;
            };
            if let Ok(id) = digits.parse::<u8>()
                && seen.insert(id)
            {
                ids.push(id);
            }
        }
        ids
    }
}

/// An event tick: the tracker logged "event N planned" or "event N held: ...".
fn is_event_text(events: &str) -> bool {
    events.split("; ").any(|e| {
        e.strip_prefix("event ").is_some_and(|rest| {
            let mut words = rest.split_whitespace();
            words.next().is_some_and(|n| n.parse::<u64>().is_ok())
                && words
                    .next()
                    .is_some_and(|w| w == "planned" || w.starts_with("held"))
        })
    })
}

/// Reads and checks `run.csv`.
pub fn load_run(path: &Path) -> Result<Run, PlotError> {
    let text = std::fs::read_to_string(path).map_err(|source| PlotError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let table = Table::parse(path, &text)?;
    if table.lines.is_empty() {
        return Err(PlotError::NoRows {
            path: path.to_path_buf(),
        });
    }
    let time = table
        .numbers("time_s")?
        .iter()
        .zip(&table.lines)
        .map(|(t, &line)| {
            t.ok_or_else(|| PlotError::BadNumber {
                path: path.to_path_buf(),
                line,
                column: "time_s".to_string(),
                value: String::new(),
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let target = table.point("target_x_m", "target_y_m")?;
    let ids = table.robot_ids();
    if ids.is_empty() {
        return Err(PlotError::NoRobots {
            path: path.to_path_buf(),
        });
    }
    let mut robots = Vec::new();
    for id in ids {
        let c = |name: &str| format!("r{id}_{name}");
        let plan_start = table.point(&c("plan_start_x_m"), &c("plan_start_y_m"))?;
        let events = table.texts(&c("events"))?;
        let event_tick = events
            .iter()
            .zip(&plan_start)
            .map(|(e, p)| p.is_some() || is_event_text(e))
            .collect();
        robots.push(RobotSeries {
            id,
            truth: table.point(&c("true_x_m"), &c("true_y_m"))?,
            true_heading: table.numbers(&c("true_heading_rad"))?.to_vec(),
            odometry: table.point(&c("odo_x_m"), &c("odo_y_m"))?,
            estimate: table.point(&c("estimate_x_m"), &c("estimate_y_m"))?,
            reference: table.point(&c("reference_x_m"), &c("reference_y_m"))?,
            event_tick,
        });
    }
    Ok(Run {
        time,
        target,
        robots,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plot_splits_fields_outside_quotes() {
        assert_eq!(
            split_fields(r#"1,,"a, ""b""; c",2"#).unwrap(),
            vec!["1", "", r#"a, "b"; c"#, "2"]
        );
        assert!(split_fields(r#"1,"open"#).is_none());
    }

    #[test]
    fn plot_recognises_event_ticks() {
        assert!(is_event_text("event 3 planned"));
        assert!(is_event_text(
            "target lost: x; event 0 held: no usable estimate"
        ));
        assert!(!is_event_text("no fix at 1.000 s: parallel"));
        assert!(!is_event_text(""));
    }
}
