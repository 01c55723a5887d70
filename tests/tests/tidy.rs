//! The workspace's dependency rules (ARCHITECTURE.md, "Crates"), read from the
//! manifests: which workspace crate each library crate may depend on, and that no
//! crate depends on an app. A rule broken here is a layer crossed in the code.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Per library crate, the workspace crates it may depend on (normal, dev or build).
/// Everything else the workspace holds is off limits to it.
const MAY_DEPEND_ON: &[(&str, &[&str])] = &[
    ("tracker-core", &[]),
    // Project chores: it runs the programs, it does not link them.
    ("xtask", &[]),
    ("khepera-protocol", &[]),
    ("team-file", &["tracker-core", "khepera-protocol"]),
    ("run-record", &["tracker-core"]),
    ("hal-sim", &["tracker-core", "team-file"]),
    ("hal-khepera", &["tracker-core", "khepera-protocol"]),
    ("hal-net", &["tracker-core"]),
    (
        "khepera-firmware",
        &[
            "tracker-core",
            "khepera-protocol",
            "hal-sim",
            // It writes its ground truth as a record.
            "run-record",
            // Its tests drive it with the real driver, from a scenario file.
            "hal-khepera",
            "team-file",
        ],
    ),
    (
        "runner",
        &[
            "tracker-core",
            "khepera-protocol",
            "team-file",
            "run-record",
            "hal-sim",
            "hal-khepera",
            "hal-net",
            "khepera-firmware",
        ],
    ),
    (
        "eval",
        &[
            "tracker-core",
            "team-file",
            "run-record",
            "hal-sim",
            "runner",
            // Its tests score runs of the emulated firmware.
            "khepera-firmware",
        ],
    ),
    (
        "integration-tests",
        &[
            "tracker-core",
            "khepera-protocol",
            "team-file",
            "run-record",
            "hal-sim",
            "runner",
            "eval",
        ],
    ),
];

/// A workspace member as its manifest says: its name, whether it is an app (under
/// `apps/`), and the workspace crates it depends on, of any kind.
#[derive(Debug, Clone)]
struct Member {
    name: String,
    app: bool,
    depends_on: Vec<String>,
}

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn read_toml(path: &Path) -> toml::Table {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.parse()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Every member of the workspace at `root`.
fn members(root: &Path) -> Vec<Member> {
    let workspace = read_toml(&root.join("Cargo.toml"));
    let paths = workspace["workspace"]["members"]
        .as_array()
        .expect("workspace.members is a list");
    let manifests: Vec<(String, toml::Table)> = paths
        .iter()
        .map(|path| {
            let path = path.as_str().expect("a member's path");
            (
                path.to_string(),
                read_toml(&root.join(path).join("Cargo.toml")),
            )
        })
        .collect();
    let names: Vec<String> = manifests
        .iter()
        .map(|(_, manifest)| package_name(manifest))
        .collect();
    manifests
        .iter()
        .map(|(path, manifest)| Member {
            name: package_name(manifest),
            app: path.starts_with("apps/"),
            depends_on: ["dependencies", "dev-dependencies", "build-dependencies"]
                .iter()
                .filter_map(|kind| manifest.get(*kind).and_then(toml::Value::as_table))
                .flat_map(|table| table.keys().cloned())
                .filter(|dependency| names.contains(dependency))
                .collect(),
        })
        .collect()
}

fn package_name(manifest: &toml::Table) -> String {
    manifest["package"]["name"]
        .as_str()
        .expect("package.name")
        .to_string()
}

/// Every broken rule, one line each.
fn broken_rules(members: &[Member]) -> Vec<String> {
    let rules: BTreeMap<&str, &[&str]> = MAY_DEPEND_ON.iter().copied().collect();
    let apps: Vec<&str> = members
        .iter()
        .filter(|m| m.app)
        .map(|m| m.name.as_str())
        .collect();
    let mut broken = Vec::new();
    for member in members {
        for dependency in &member.depends_on {
            if apps.contains(&dependency.as_str()) {
                broken.push(format!(
                    "{} depends on the app {dependency}: no app is a dependency",
                    member.name
                ));
            } else if let Some(allowed) = rules.get(member.name.as_str())
                && !allowed.contains(&dependency.as_str())
            {
                broken.push(format!(
                    "{} depends on {dependency}, which it may not (it may depend on {allowed:?})",
                    member.name
                ));
            }
        }
        if !member.app && !rules.contains_key(member.name.as_str()) {
            broken.push(format!(
                "{} is a library crate without a rule: say what it may depend on",
                member.name
            ));
        }
    }
    broken
}

#[test]
fn every_crate_depends_only_on_the_crates_below_it() {
    let members = members(&workspace_root());
    assert!(members.len() >= 12, "{members:?}");
    let broken = broken_rules(&members);
    assert!(broken.is_empty(), "{}", broken.join("\n"));
}

#[test]
fn a_planted_wrong_dependency_is_found() {
    let mut members = members(&workspace_root());
    let broken = |members: &[Member]| broken_rules(members);
    let core = members
        .iter_mut()
        .find(|m| m.name == "tracker-core")
        .expect("tracker-core is a member");
    core.depends_on.push("hal-sim".into());
    let found = broken(&members);
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(
        found[0].starts_with("tracker-core depends on hal-sim"),
        "{found:?}"
    );
    let file = members
        .iter_mut()
        .find(|m| m.name == "team-file")
        .expect("team-file is a member");
    file.depends_on.push("hal-khepera".into());
    let eval = members
        .iter_mut()
        .find(|m| m.name == "eval")
        .expect("eval is a member");
    eval.depends_on.push("tracker-app".into());
    let found = broken(&members);
    assert_eq!(found.len(), 3, "{found:?}");
    assert!(
        found.iter().any(|f| f.contains("the app tracker-app")),
        "{found:?}"
    );
}
