//! mdh-experiment's modules import downward only, in the layer order that docs/ARCHITECTURE.md
//! lists ("Layers of mdh-experiment"): every `crate::` path in a module names a module listed
//! before it. A strict order has no circle, so an upward import or a circle fails here, naming
//! the file, the line and the module it reaches.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The documented layer order, lowest first: the numbered list of the section "Layers of
/// mdh-experiment" (lines `1. `module`: ...`).
fn documented_order() -> Vec<String> {
    let text = std::fs::read_to_string(root().join("docs/ARCHITECTURE.md")).unwrap();
    let section = text
        .split("## Layers of mdh-experiment")
        .nth(1)
        .expect("docs/ARCHITECTURE.md has a 'Layers of mdh-experiment' section");
    let section = section.split("\n## ").next().unwrap();
    section
        .lines()
        .filter_map(|line| {
            let (number, rest) = line.split_once(". `")?;
            number.trim().parse::<usize>().ok()?;
            Some(rest.split_once('`')?.0.to_string())
        })
        .collect()
}

/// Every module file of the crate (`src/a.rs` is `a`, `src/g/b.rs` is `g::b`) with its text;
/// `lib.rs` (the root's declarations and re-exports) and `mod.rs` files (declarations) aside.
fn module_files(src: &Path) -> Vec<(String, String)> {
    fn walk(dir: &Path, prefix: &str, out: &mut Vec<(String, String)>) {
        let mut entries: Vec<_> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        entries.sort();
        for p in entries {
            let name = p.file_stem().unwrap().to_str().unwrap().to_string();
            if p.is_dir() {
                walk(&p, &format!("{prefix}{name}::"), out);
            } else if p.extension().is_some_and(|e| e == "rs")
                && !(prefix.is_empty() && name == "lib")
                && name != "mod"
            {
                out.push((
                    format!("{prefix}{name}"),
                    std::fs::read_to_string(&p).unwrap(),
                ));
            }
        }
    }
    let mut out = Vec::new();
    walk(src, "", &mut out);
    out
}

/// The paths a line's code names after `crate::` (a `{..}` group gives one path per item,
/// nested groups flattened), and after `super::` when the module is in a group (`super::x` is
/// then the sibling `group::x`; marked `true`, as a `super::` in a test module names the file's
/// own items instead).
fn paths_in(line: &str, group: Option<&str>) -> Vec<(String, bool)> {
    let code = line.split("//").next().unwrap_or("");
    let mut out = Vec::new();
    for (marker, prefix) in [("crate::", String::new()), ("super::", String::new())] {
        let prefix = if marker == "super::" {
            match group {
                Some(g) => format!("{g}::"),
                None => continue,
            }
        } else {
            prefix
        };
        let mut rest = code;
        while let Some(i) = rest.find(marker) {
            let before = rest[..i].chars().last();
            rest = &rest[i + marker.len()..];
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
                continue;
            }
            let from_super = marker == "super::";
            out.extend(
                expand(rest)
                    .into_iter()
                    .map(|p| (format!("{prefix}{p}"), from_super)),
            );
        }
    }
    out
}

/// The paths of the start of `s`: `a::b::C` or `a::{b, c::D}`.
fn expand(s: &str) -> Vec<String> {
    let ident: String = s
        .chars()
        .take_while(|c| c.is_alphanumeric() || *c == '_')
        .collect();
    let after = &s[ident.len()..];
    if ident.is_empty() {
        let Some(inner) = s.strip_prefix('{') else {
            return Vec::new();
        };
        // Split the group's items at depth 0.
        let (mut depth, mut start, mut items) = (0usize, 0usize, Vec::new());
        for (i, c) in inner.char_indices() {
            match c {
                '{' => depth += 1,
                '}' if depth == 0 => {
                    items.push(&inner[start..i]);
                    break;
                }
                '}' => depth -= 1,
                ',' if depth == 0 => {
                    items.push(&inner[start..i]);
                    start = i + 1;
                }
                _ => {}
            }
        }
        return items
            .into_iter()
            .flat_map(|item| expand(item.trim()))
            .collect();
    }
    match after.strip_prefix("::") {
        Some(more) => {
            let tails = expand(more);
            if tails.is_empty() {
                vec![ident]
            } else {
                tails.into_iter().map(|t| format!("{ident}::{t}")).collect()
            }
        }
        None => vec![ident],
    }
}

/// The module a path reaches: its longest prefix that is a module of `order`.
fn target<'a>(path: &str, order: &'a [String]) -> Option<&'a String> {
    order
        .iter()
        .filter(|m| path == m.as_str() || path.starts_with(&format!("{m}::")))
        .max_by_key(|m| m.len())
}

/// What breaks the order: an import of a module listed after (or not listed), a path through the
/// crate root's re-exports (which would hide what it reaches), a module the list does not have,
/// a listed module with no file.
fn violations(order: &[String], files: &[(String, String)]) -> Vec<String> {
    let rank: BTreeMap<&str, usize> = order
        .iter()
        .enumerate()
        .map(|(i, m)| (m.as_str(), i))
        .collect();
    let mut out = Vec::new();
    for m in order {
        if !files.iter().any(|(f, _)| f == m) {
            out.push(format!("`{m}` is listed but has no file"));
        }
    }
    for (module, text) in files {
        let Some(&mine) = rank.get(module.as_str()) else {
            out.push(format!(
                "module `{module}` is not in the layer list of docs/ARCHITECTURE.md: add it \
                 where it belongs"
            ));
            continue;
        };
        let group = module.rsplit_once("::").map(|(g, _)| g);
        for (n, line) in text.lines().enumerate() {
            for (path, from_super) in paths_in(line, group) {
                match target(&path, order) {
                    None if from_super => {}
                    None => out.push(format!(
                        "{module}, line {}: `crate::{path}` does not name a module of the list \
                         (import from the module, not from the crate root's re-exports)",
                        n + 1
                    )),
                    Some(t) if t == module => {}
                    Some(t) if rank[t.as_str()] > mine => out.push(format!(
                        "{module} (layer {}), line {}: imports `{path}` from `{t}` (layer {}), \
                         which is above it",
                        mine + 1,
                        n + 1,
                        rank[t.as_str()] + 1
                    )),
                    Some(_) => {}
                }
            }
        }
    }
    out
}

#[test]
fn experiment_modules_import_downward_only() {
    let order = documented_order();
    assert!(
        order.len() >= 10,
        "the layer list of docs/ARCHITECTURE.md reads as {order:?}"
    );
    let files = module_files(&root().join("crates/mdh-experiment/src"));
    let bad = violations(&order, &files);
    assert!(bad.is_empty(), "upward imports:\n{}", bad.join("\n"));
}

#[test]
fn the_check_finds_an_upward_import_a_circle_and_a_root_path() {
    let order: Vec<String> = ["a", "b", "g::c", "g::d"].map(String::from).to_vec();
    let file = |m: &str, t: &str| (m.to_string(), t.to_string());
    // Downward only: clean.
    let fine = [
        file("a", "use std::fmt;\n"),
        file("b", "use crate::a::X;\nfn f() -> crate::a::Y { todo!() }\n"),
        file("g::c", "use crate::{a, b::{Z, W}};\n"),
        file("g::d", "use super::c::V; // crate::g::d::x is a comment\n"),
    ];
    assert_eq!(violations(&order, &fine), Vec::<String>::new());
    // A circle a -> b -> a: the upward half is named.
    let circle = [
        file("a", "    let x = crate::b::f();\n"),
        file("b", "use crate::a::X;\n"),
        file("g::c", ""),
        file("g::d", ""),
    ];
    let v = violations(&order, &circle);
    assert_eq!(v.len(), 1, "{v:?}");
    assert!(v[0].starts_with("a (layer 1), line 1: imports `b::f` from `b`"));
    // An upward import inside a group, in a nested use group.
    let nested = [
        file("a", ""),
        file("b", ""),
        file("g::c", "use crate::{a::{self, X}, g::{d::Y}};\n"),
        file("g::d", ""),
    ];
    assert_eq!(violations(&order, &nested).len(), 1);
    let sibling = [
        file("a", ""),
        file("b", ""),
        file("g::c", "use super::d;\n"),
        file("g::d", ""),
    ];
    assert_eq!(violations(&order, &sibling).len(), 1);
    // A root re-export and an unlisted module.
    let root_path = [
        file("a", ""),
        file("b", "use crate::Thing;\n"),
        file("g::c", ""),
        file("g::d", ""),
        file("e", ""),
    ];
    assert_eq!(violations(&order, &root_path).len(), 2);
}
