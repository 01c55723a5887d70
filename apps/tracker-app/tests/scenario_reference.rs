//! Keeps `docs/scenario.md` in step with the scenario and team-file types.
//!
//! Every key the types serialise must have a row in the doc's tables; every key path
//! the doc's tables name must be one the types know (or, for keys of other variants,
//! one a documented example produces); every TOML example in the tables must load; the
//! documented defaults must be the types' defaults.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use hal_sim::camera::BearingNoise;
use hal_sim::faults::{Occlusion, Silence};
use hal_sim::target::TargetMotion;
use team_file::{DEFAULT_SCENARIO, Team, TeamFile};
use toml::Value;
use tracker_core::estimation::EstimatorConfig;
use tracker_core::planning::Role;

const DOC: &str = include_str!("../../../docs/scenario.md");

/// The top-level keys of a scenario or team file: a backticked token starting with one
/// of these is a key path.
const TOP_LEVEL: &[&str] = &[
    "name",
    "description",
    "duration_s",
    "seed",
    "start",
    "tracker",
    "world",
    "target",
    "robots",
    "link",
    "radio",
];

/// Keys the types read but never write back (a secret), so no serialised file has them.
const NEVER_WRITTEN: &[&str] = &["radio.key"];

/// Keys that only other variants have (other target kinds, the formation start), so
/// neither the default scenario nor the full one below serialises them. Each must be
/// produced by one of the doc's own examples, so this list cannot go stale either.
const OTHER_VARIANTS: &[&str] = &[
    "start",
    "start.formation",
    "start.formation.offset",
    "start.formation.offset.x_m",
    "start.formation.offset.y_m",
    "start.formation.offset.heading_rad",
    "target.start",
    "target.heading_rad",
    "target.half_width_m",
    "target.turn_rate_std_rad_s",
    "target.correlation_time_s",
    "target.seed",
    "tracker.estimator.window_s",
];

/// The values each enum must have documented (as `key = value` examples in tables).
fn documented_values() -> BTreeMap<&'static str, Vec<&'static str>> {
    BTreeMap::from([
        ("start", vec!["given", "formation"]),
        (
            "robots[].role",
            vec!["left", "right", "offset_m", "distance_m"],
        ),
        (
            "target",
            vec![
                "circle",
                "line",
                "figure_eight",
                "random_curve",
                "waypoints",
            ],
        ),
        (
            "tracker.estimator",
            vec!["bearing_filter", "line_fit", "two_fix", "quadratic_fit"],
        ),
        (
            "tracker.planner.reanchoring",
            vec!["towards_target", "behind_target"],
        ),
        (
            "tracker.planner.reading",
            vec!["feed_forward", "waypoint_arc"],
        ),
        (
            "tracker.controller.reference_heading",
            vec!["plan", "target"],
        ),
        (
            "world.camera.bearing_noise",
            vec!["none", "uniform", "gaussian"],
        ),
        (
            "link.camera_read",
            vec![
                "full",
                "four_bit",
                "subsampled2",
                "subsampled4",
                "brightest",
            ],
        ),
    ])
}

/// The paths of a serialised file: `nodes` holds every key (tables included), `leaves`
/// the keys that hold values. Array-of-tables elements are `name[]`.
#[derive(Default)]
struct Paths {
    nodes: BTreeSet<String>,
    leaves: BTreeSet<String>,
}

impl Paths {
    fn of(value: &Value) -> Self {
        let mut paths = Paths::default();
        paths.add("", value);
        paths
    }

    fn add(&mut self, path: &str, value: &Value) {
        let join = |key: &str| {
            if path.is_empty() {
                key.to_string()
            } else {
                format!("{path}.{key}")
            }
        };
        match value {
            Value::Table(table) => {
                if !path.is_empty() {
                    self.nodes.insert(path.to_string());
                }
                for (key, value) in table {
                    self.add(&join(key), value);
                }
            }
            Value::Array(items) => {
                self.nodes.insert(path.to_string());
                if !items.is_empty() && items.iter().all(Value::is_table) {
                    for item in items {
                        self.add(&format!("{path}[]"), item);
                    }
                } else if !items.is_empty() {
                    self.leaves.insert(path.to_string());
                }
            }
            _ => {
                self.nodes.insert(path.to_string());
                self.leaves.insert(path.to_string());
            }
        }
    }

    fn extend(&mut self, other: Paths) {
        self.nodes.extend(other.nodes);
        self.leaves.extend(other.leaves);
    }
}

/// What the doc's tables say: key rows (first cell a key path) with their default
/// cell, every key path named anywhere in a table, and every `key = value` example.
struct Doc {
    rows: BTreeMap<String, String>,
    key_tokens: BTreeSet<String>,
    assignments: Vec<(String, String)>,
}

fn is_key_path(token: &str) -> bool {
    let chars_ok = !token.is_empty()
        && token
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || "_.[]".contains(c));
    let first = token.split(['.', '[']).next().unwrap_or("");
    chars_ok && TOP_LEVEL.contains(&first)
}

/// The backticked spans of a line.
fn code_spans(line: &str) -> impl Iterator<Item = &str> {
    line.split('`').skip(1).step_by(2)
}

fn parse_doc(doc: &str) -> Doc {
    let mut parsed = Doc {
        rows: BTreeMap::new(),
        key_tokens: BTreeSet::new(),
        assignments: Vec::new(),
    };
    for line in doc.lines().filter(|l| l.trim_start().starts_with('|')) {
        for token in code_spans(line) {
            if is_key_path(token) {
                parsed.key_tokens.insert(token.to_string());
            } else if let Some((lhs, rhs)) = token.split_once(" = ")
                && lhs
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || "_.[]".contains(c))
            {
                parsed.assignments.push((lhs.to_string(), rhs.to_string()));
            }
        }
        let line = line.replace("\\|", "/");
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        // "| key | unit | default | allowed |": cells[0] is before the first bar.
        if cells.len() >= 5 && code_spans(cells[1]).count() == 1 {
            let key = cells[1].trim_matches('`');
            if cells[1].len() == key.len() + 2 && is_key_path(key) {
                // A key in several tables (the target kinds) has one default.
                if let Some(before) = parsed.rows.insert(key.to_string(), cells[3].to_string()) {
                    assert_eq!(before, cells[3], "rows of {key} disagree on its default");
                }
            }
        }
    }
    parsed
}

/// The default scenario with every optional part filled in and every fault on.
fn full_scenario() -> TeamFile {
    let mut s = Team::built_in(DEFAULT_SCENARIO)
        .expect("the default scenario loads")
        .file()
        .clone();
    s.description = "every optional key set".into();
    s.tracker.camera.calibration_table = Some(vec![[0.0, 0.3142], [32.0, 0.0], [64.0, -0.3142]]);
    s.tracker.estimator = EstimatorConfig::TwoFix {
        min_baseline_s: 0.5,
    };
    s.world.camera.bearing_noise = BearingNoise::Gaussian { std_rad: 0.01 };
    s.world.slip.std_fraction = 0.01;
    s.world.radio.loss_probability = 0.05;
    s.world.encoder_start = i32::MAX - 1000;
    let radio = &mut s.world.faults.radio;
    radio.duplicate_probability = 0.2;
    radio.reorder_jitter_s = 0.1;
    radio.corrupt_probability = 0.1;
    radio.silences = vec![Silence {
        robot_id: 2,
        from_s: 20.0,
        to_s: 23.0,
    }];
    radio.attack = Some(hal_sim::attack::Attack {
        key: Some("00112233445566778899aabbccddeeff".into()),
        team: Some("another-team".into()),
        ..hal_sim::attack::Attack::new(hal_sim::attack::AttackKind::Forge, 2)
    });
    // A key file that exists, for the full scenario to load.
    let key_file = std::env::temp_dir().join("khepera-tracker-scenario-reference.key");
    std::fs::write(&key_file, "5f3c2a9e0b7d4168a1e6c3f2d9b08e47\n").expect("a key file");
    // Owner-only, as a key file must be (an existing file keeps its mode on write).
    {
        use std::os::unix::fs::PermissionsExt as _;
        std::fs::set_permissions(&key_file, std::fs::Permissions::from_mode(0o600))
            .expect("chmod 600");
    }
    s.radio.key_file = Some(key_file);
    let camera = &mut s.world.faults.camera;
    camera.occlusions = vec![Occlusion {
        robot_id: Some(1),
        from_s: 20.0,
        to_s: 22.0,
    }];
    camera.outlier_probability = 0.05;
    camera.outlier_max_rad = 0.1;
    camera.flat_probability = 0.05;
    camera.saturated_probability = 0.05;
    s.target = Some(TargetMotion::Waypoints {
        points: vec![[0.4, 0.0], [0.4, 0.5], [0.0, 0.5]],
        speed_mps: 0.03,
        pause_s: 1.0,
        looped: true,
    });
    s.link.radio_reads_per_cycle = Some(4);
    s.robots[0].role = Role::Offset(0.045);
    // The right robot's place written as a slot with its own distance: the same place.
    s.robots[1].role = Role::Slot {
        offset_m: -0.045,
        distance_m: s.tracker.formation.target_distance_m,
    };
    s.robots[0].wheel_base_m = Some(0.0545);
    s.robots[0].calibration_table = Some(vec![[0.0, 0.33], [64.0, -0.3]]);
    s.robots[0].placement_error = Some(team_file::PoseConfig {
        x_m: 0.01,
        y_m: -0.01,
        heading_rad: 0.05,
    });
    Team::new(s.clone(), "the full scenario").expect("the full scenario is valid");
    s
}

fn team_file() -> Team {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/khepera-pair.toml");
    Team::load(&path).expect("the example team file loads")
}

fn value_of<T: serde::Serialize>(item: &T) -> Value {
    Value::try_from(item).expect("serialises to TOML")
}

/// Sets `path` (with `name[]` meaning every element) to `new` in `root`.
fn set(root: &mut Value, path: &str, new: &Value) {
    let (head, rest) = match path.split_once('.') {
        Some((head, rest)) => (head, Some(rest)),
        None => (path, None),
    };
    let table = root.as_table_mut().expect("a table on the path");
    if let Some(name) = head.strip_suffix("[]") {
        let items = table
            .get_mut(name)
            .and_then(Value::as_array_mut)
            .unwrap_or_else(|| panic!("no array {name}"));
        for item in items {
            match rest {
                Some(rest) => set(item, rest, new),
                None => panic!("{path}: cannot replace an array element"),
            }
        }
    } else {
        match rest {
            Some(rest) => set(
                table
                    .entry(head)
                    .or_insert_with(|| Value::Table(Default::default())),
                rest,
                new,
            ),
            None => {
                table.insert(head.to_string(), new.clone());
            }
        }
    }
}

/// The variant an example selects: a string value, a table's `kind`, or a table's one key.
fn variant_name(value: &Value) -> String {
    match value {
        Value::String(s) => s.clone(),
        Value::Table(t) => match t.get("kind") {
            Some(Value::String(kind)) => kind.clone(),
            _ => t.keys().next().cloned().unwrap_or_default(),
        },
        other => other.to_string(),
    }
}

fn approx_equal(a: &Value, b: &Value) -> bool {
    let number = |v: &Value| match v {
        Value::Float(f) => Some(*f),
        Value::Integer(i) => Some(*i as f64),
        _ => None,
    };
    match (number(a), number(b)) {
        (Some(x), Some(y)) => (x - y).abs() <= 1e-4 * x.abs().max(y.abs()).max(1e-12),
        _ => a == b,
    }
}

/// Every default-valued key, from minimal files (each key's value as the types fill it in).
fn defaults() -> BTreeMap<String, Value> {
    let robots = r#"
        [[robots]]
        id = 1
        role = "left"
        start = { x_m = 0.0, y_m = 0.0, heading_rad = 0.0 }
        [[robots]]
        id = 2
        role = "right"
        start = { x_m = 0.09, y_m = 0.0, heading_rad = 0.0 }
    "#;
    let scenarios = [
        r#"name = "minimal"
           target = { kind = "circle", centre = [0.0, 0.0], radius_m = 0.4, speed_mps = 0.03, start_angle_rad = 0.0 }"#,
        r#"name = "minimal"
           target = { kind = "waypoints", points = [[0.0, 0.0], [0.5, 0.0]], speed_mps = 0.03 }"#,
    ];
    let mut values = BTreeMap::new();
    let mut collect = |value: &Value| {
        let paths = Paths::of(value);
        for path in paths.leaves {
            let mut at = value;
            for key in path.split('.') {
                at = match key.strip_suffix("[]") {
                    Some(name) => &at[name][0],
                    None => &at[key],
                };
            }
            values.insert(path, at.clone());
        }
    };
    for head in scenarios {
        let scenario: TeamFile = toml::from_str(&format!("{head}\n{robots}")).expect("minimal");
        collect(&value_of(&scenario));
    }
    let team: TeamFile =
        toml::from_str(&format!("name = \"minimal\"\n{robots}")).expect("minimal team");
    collect(&value_of(&team));
    values
}

#[test]
fn every_key_is_documented_and_every_documented_key_exists() {
    let doc = parse_doc(DOC);

    let mut known = Paths::of(&value_of(
        &Team::built_in(DEFAULT_SCENARIO).expect("the default scenario loads"),
    ));
    known.extend(Paths::of(&value_of(&full_scenario())));
    known.extend(Paths::of(&value_of(&team_file())));

    // Every key the types write has its own row.
    let undocumented: Vec<&String> = known
        .leaves
        .iter()
        .filter(|path| !doc.rows.contains_key(*path))
        .collect();
    assert!(
        undocumented.is_empty(),
        "keys with no row in docs/scenario.md: {undocumented:?}"
    );

    // Every example loads, and the keys of other variants come from them.
    let scenario_base = value_of(&Team::built_in(DEFAULT_SCENARIO).expect("loads"));
    let team_base = value_of(&team_file());
    let mut variants = Paths::default();
    let mut values: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (lhs, rhs) in &doc.assignments {
        let path = if is_key_path(lhs) {
            lhs.clone()
        } else {
            let found: Vec<&String> = known
                .nodes
                .iter()
                .filter(|p| p.ends_with(&format!(".{lhs}")))
                .collect();
            assert_eq!(
                found.len(),
                1,
                "`{lhs} = {rhs}`: `{lhs}` must name exactly one key, write it in full"
            );
            found[0].clone()
        };
        let new = toml::from_str::<toml::Table>(&format!("v = {rhs}"))
            .unwrap_or_else(|e| panic!("`{lhs} = {rhs}` is not TOML: {e}"))["v"]
            .clone();
        values
            .entry(path.clone())
            .or_default()
            .insert(variant_name(&new));
        if path.starts_with("link.") {
            let mut team = team_base.clone();
            set(&mut team, &path, &new);
            let file: TeamFile = team
                .try_into()
                .unwrap_or_else(|e| panic!("`{lhs} = {rhs}`: {e}"));
            let config = Team::new(file, lhs).unwrap_or_else(|e| panic!("`{lhs} = {rhs}`: {e}"));
            variants.extend(Paths::of(&value_of(&config)));
        } else {
            let mut scenario = scenario_base.clone();
            set(&mut scenario, &path, &new);
            let text = toml::to_string(&scenario).expect("TOML");
            let parsed: TeamFile = toml::from_str(&text)
                .unwrap_or_else(|e| panic!("`{lhs} = {rhs}` does not parse: {e}"));
            variants.extend(Paths::of(&value_of(&parsed)));
            // A role is set on every robot here, so only its syntax can be checked.
            if !path.starts_with("robots[]") {
                Team::from_toml(&text, lhs)
                    .unwrap_or_else(|e| panic!("`{lhs} = {rhs}` does not load: {e}"));
            }
        }
    }
    for (path, expected) in documented_values() {
        let found = values.get(path).cloned().unwrap_or_default();
        let expected: BTreeSet<String> = expected.iter().map(|s| s.to_string()).collect();
        assert_eq!(
            found, expected,
            "the values documented for `{path}` (as `key = value` examples)"
        );
    }
    let stale: Vec<&&str> = OTHER_VARIANTS
        .iter()
        .filter(|p| !variants.nodes.contains(**p) || known.nodes.contains(**p))
        .collect();
    assert!(
        stale.is_empty(),
        "OTHER_VARIANTS entries that no documented example produces, or that need no entry: {stale:?}"
    );

    // Every key the doc names is one the types know.
    let unknown: Vec<&String> = doc
        .key_tokens
        .iter()
        .filter(|t| {
            !known.nodes.contains(*t)
                && !OTHER_VARIANTS.contains(&t.as_str())
                && !NEVER_WRITTEN.contains(&t.as_str())
        })
        .collect();
    assert!(
        unknown.is_empty(),
        "docs/scenario.md names keys the scenario and team-file types do not have: {unknown:?}"
    );

    // A documented default is the types' default.
    let defaults = defaults();
    let mut wrong = Vec::new();
    for (key, cell) in &doc.rows {
        let Some(token) = cell.strip_prefix('`').and_then(|c| c.split('`').next()) else {
            continue;
        };
        let Ok(table) = toml::from_str::<toml::Table>(&format!("v = {token}")) else {
            continue;
        };
        if let Some(actual) = defaults.get(key)
            && !approx_equal(&table["v"], actual)
        {
            wrong.push(format!("{key}: doc {token}, code {actual}"));
        }
    }
    assert!(
        wrong.is_empty(),
        "wrong defaults in docs/scenario.md: {wrong:?}"
    );
}
