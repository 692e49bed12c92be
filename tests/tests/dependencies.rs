//! The dependency rules of docs/ARCHITECTURE.md hold (as rust-analyzer's tidy test): every
//! workspace crate's `Cargo.toml` depends only on the workspace crates its line allows.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `crate -> (allowed normal deps, extra dev deps)`, `None` for `*`.
type Rules = BTreeMap<String, (Option<BTreeSet<String>>, BTreeSet<String>)>;

/// Parses the "Allowed dependencies" list of docs/ARCHITECTURE.md.
fn rules() -> Rules {
    let text = std::fs::read_to_string(root().join("docs/ARCHITECTURE.md")).unwrap();
    let section = text
        .split("## Allowed dependencies")
        .nth(1)
        .expect("docs/ARCHITECTURE.md has an 'Allowed dependencies' section");
    let section = section.split("\n## ").next().unwrap();
    let mut out = Rules::new();
    for line in section.lines() {
        let Some(rest) = line.strip_prefix("- `") else {
            continue;
        };
        let (name, rest) = rest.split_once("`:").expect("- `crate`: deps");
        let (normal, dev) = match rest.split_once("; dev:") {
            Some((n, d)) => (n, d),
            None => (rest, ""),
        };
        let list = |s: &str| -> BTreeSet<String> {
            s.split(',')
                .map(|x| x.trim().to_string())
                .filter(|x| !x.is_empty())
                .collect()
        };
        let normal = if normal.trim() == "*" {
            None
        } else {
            Some(list(normal))
        };
        out.insert(name.to_string(), (normal, list(dev)));
    }
    out
}

/// The package name and the `[dependencies]` / `[dev-dependencies]` names of a manifest.
fn manifest(path: &Path) -> (String, BTreeSet<String>, BTreeSet<String>) {
    let text = std::fs::read_to_string(path).unwrap();
    let (mut name, mut normal, mut dev) = (String::new(), BTreeSet::new(), BTreeSet::new());
    let mut section = String::new();
    for line in text.lines() {
        let line = line.trim();
        if line.starts_with('[') {
            section = line.to_string();
            continue;
        }
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let Some((key, value)) = line.split_once('=') else {
            continue;
        };
        let key = key.trim().split('.').next().unwrap().to_string();
        match section.as_str() {
            "[package]" if key == "name" => name = value.trim().trim_matches('"').to_string(),
            "[dependencies]" => {
                normal.insert(key);
            }
            "[dev-dependencies]" => {
                dev.insert(key);
            }
            _ => {}
        }
    }
    (name, normal, dev)
}

/// The rule of a crate without a line of its own under `problems/`, and the name that stands
/// for every crate there in a list.
const PROBLEMS: &str = "problems/*";

fn workspace_manifests() -> Vec<PathBuf> {
    let mut out = Vec::new();
    for dir in ["crates", "problems"] {
        for e in std::fs::read_dir(root().join(dir)).unwrap() {
            let p = e.unwrap().path().join("Cargo.toml");
            if p.exists() {
                out.push(p);
            }
        }
    }
    out.push(root().join("xtask/Cargo.toml"));
    out.push(root().join("tests/Cargo.toml"));
    out.push(root().join("tests/outside-problem/Cargo.toml"));
    out
}

#[test]
fn every_crate_depends_only_on_what_the_architecture_allows() {
    let rules = rules();
    let manifests = workspace_manifests();
    let crates: BTreeSet<String> = manifests.iter().map(|m| manifest(m).0).collect();
    let problem_dir = root().join("problems");
    let problem_crates: BTreeSet<String> = manifests
        .iter()
        .filter(|m| m.starts_with(&problem_dir))
        .map(|m| manifest(m).0)
        .collect();
    // `problems/*` in a list stands for every problem crate.
    let expand = |set: &BTreeSet<String>| -> BTreeSet<String> {
        set.iter()
            .flat_map(|d| {
                if d == PROBLEMS {
                    problem_crates.iter().cloned().collect::<Vec<_>>()
                } else {
                    vec![d.clone()]
                }
            })
            .collect()
    };
    let mut problems = Vec::new();
    for m in &manifests {
        let (name, normal, dev) = manifest(m);
        let rule = rules.get(&name).or_else(|| {
            m.starts_with(&problem_dir)
                .then(|| rules.get(PROBLEMS))
                .flatten()
        });
        let Some((allowed, dev_extra)) = rule else {
            problems.push(format!(
                "{name} ({}) has no line in docs/ARCHITECTURE.md: add `- `{name}`: <the \
                 workspace crates it may depend on>` to its \"Allowed dependencies\"",
                m.display()
            ));
            continue;
        };
        let Some(allowed) = allowed else { continue };
        let (allowed, dev_extra) = (expand(allowed), expand(dev_extra));
        for d in normal.iter().filter(|d| crates.contains(*d)) {
            if !allowed.contains(d) {
                problems.push(format!("{name} depends on {d}, which it must not"));
            }
        }
        for d in dev.iter().filter(|d| crates.contains(*d)) {
            if !allowed.contains(d) && !dev_extra.contains(d) {
                problems.push(format!(
                    "{name} has a dev-dependency on {d}, which it must not"
                ));
            }
        }
    }
    // Every line names a real crate (a renamed crate must be renamed in the docs too).
    for name in rules.keys() {
        if name != PROBLEMS && !crates.contains(name) {
            problems.push(format!(
                "docs/ARCHITECTURE.md names {name}, which is not a crate"
            ));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn the_orchestrator_writes_no_json_and_knows_no_problem() {
    let (_, normal, _) = manifest(&root().join("crates/mdh-sim/Cargo.toml"));
    for banned in ["serde_json", "vdptrack", "sda", "mdh-toy", "mdh-benchmarks"] {
        assert!(!normal.contains(banned), "mdh-sim depends on {banned}");
    }
    // Its serde derives (the metrics' field names) are behind a feature.
    let text = std::fs::read_to_string(root().join("crates/mdh-sim/Cargo.toml")).unwrap();
    let serde = text
        .lines()
        .find(|l| l.trim_start().starts_with("serde") && l.contains("workspace"))
        .unwrap_or("");
    assert!(
        serde.is_empty() || serde.contains("optional = true"),
        "mdh-sim's serde dependency is not optional: {serde}"
    );
}

/// The rule parser itself: a crate missing from the map, or a forbidden edge, is reported.
#[test]
fn the_rules_are_read_as_written() {
    let r = rules();
    assert_eq!(r["mdh-core"].0.as_ref().unwrap().len(), 1);
    assert!(r["mdh-core"].0.as_ref().unwrap().contains("mdh-reward"));
    assert!(r["mdh-reward"].0.as_ref().unwrap().is_empty());
    assert!(r["xtask"].0.is_none());
    assert!(r["mdh-sim"].1.contains("mdh-toy"));
}

#[test]
fn the_guide_shows_the_outside_crate_s_own_cargo_toml() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let guide = std::fs::read_to_string(root.join("docs/guide.md")).unwrap();
    let toml = std::fs::read_to_string(root.join("tests/outside-problem/Cargo.toml")).unwrap();
    let block = guide
        .split("```toml\n")
        .nth(1)
        .and_then(|rest| rest.split("```").next())
        .expect("docs/guide.md has a ```toml block");
    assert_eq!(
        block, toml,
        "docs/guide.md's Cargo.toml differs from the crate's"
    );
}
