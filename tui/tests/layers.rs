//! The console's modules depend on each other in one direction only: the State (what the
//! station said) reads no other part of the console; the View reads the State; the
//! Connection reads the State; the app joins them; drawing reads the app; the runner wires
//! everything. The test reads every `crate::…` path in `tui/src` (outside comments) and
//! fails on a dependency outside that table, and on any cycle, naming file:line.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// What each top-level module may use of the others.
const ALLOWED: &[(&str, &[&str])] = &[
    ("request", &[]),
    ("state", &["request"]),
    ("view", &["state"]),
    ("conn", &["state", "request"]),
    ("fake", &[]),
    ("frames", &[]),
    ("prefs", &[]),
    ("gamepad", &["view"]),
    ("app", &["state", "view", "request", "gamepad", "prefs"]),
    ("ui", &["app", "state", "view"]),
    (
        "runner",
        &[
            "app", "conn", "fake", "frames", "gamepad", "prefs", "request", "state", "ui", "view",
        ],
    ),
];

/// A use of another module: (from, to, file:line).
type Edge = (String, String, String);

fn rs_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir)
        .expect("tui/src is readable")
        .flatten()
    {
        let p = e.path();
        if p.is_dir() {
            rs_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The top-level module a file of `src` belongs to (`None` for lib.rs).
fn module_of(src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src).ok()?;
    let first = rel.components().next()?.as_os_str().to_str()?;
    let m = first.strip_suffix(".rs").unwrap_or(first);
    (m != "lib").then(|| m.to_string())
}

/// The modules named by `crate::` paths in one line of code (`crate::a::…`, `crate::{a, b}`).
fn targets(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = line;
    while let Some(i) = rest.find("crate::") {
        rest = &rest[i + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let end = group.find('}').unwrap_or(group.len());
            for part in group[..end].split(',') {
                let name: String = part
                    .trim()
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                if !name.is_empty() {
                    out.push(name);
                }
            }
        } else {
            let name: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            if !name.is_empty() {
                out.push(name);
            }
        }
    }
    out
}

fn edges(src: &Path) -> Vec<Edge> {
    let mut files = Vec::new();
    rs_files(src, &mut files);
    files.sort();
    let mut out = Vec::new();
    for f in files {
        let Some(from) = module_of(src, &f) else {
            continue;
        };
        let text = std::fs::read_to_string(&f).expect("a source file");
        for (n, line) in text.lines().enumerate() {
            if line.trim_start().starts_with("//") {
                continue;
            }
            for to in targets(line) {
                if to != from {
                    let at = format!("{}:{}", f.display(), n + 1);
                    out.push((from.clone(), to, at));
                }
            }
        }
    }
    out
}

/// A cycle in the graph, as the modules along it.
fn cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(i) = path.iter().position(|p| p == n) {
            let mut c = path[i..].to_vec();
            c.push(n.to_string());
            return Some(c);
        }
        if done.contains(n) {
            return None;
        }
        path.push(n.to_string());
        for m in graph.get(n).into_iter().flatten() {
            if let Some(c) = visit(m, graph, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(n.to_string());
        None
    }
    let mut done = BTreeSet::new();
    for n in graph.keys() {
        if let Some(c) = visit(n, graph, &mut Vec::new(), &mut done) {
            return Some(c);
        }
    }
    None
}

fn graph_of(edges: &[Edge]) -> BTreeMap<String, BTreeSet<String>> {
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (a, b, _) in edges {
        g.entry(a.clone()).or_default().insert(b.clone());
    }
    g
}

#[test]
fn the_console_modules_depend_one_way_and_form_no_cycle() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let found = edges(&src);
    // The reader sees the dependencies that exist (else this test could not fail).
    for (a, b) in [("app", "state"), ("view", "state"), ("conn", "state")] {
        assert!(
            found.iter().any(|(x, y, _)| x == a && y == b),
            "{a} → {b} not found: the parser misses `crate::` paths"
        );
    }
    let allowed: BTreeMap<&str, &[&str]> = ALLOWED.iter().copied().collect();
    let bad: Vec<String> = found
        .iter()
        .filter(|(a, b, _)| match allowed.get(a.as_str()) {
            Some(ok) => !ok.contains(&b.as_str()),
            None => true,
        })
        .map(|(a, b, at)| format!("{at}: {a} uses {b}"))
        .collect();
    assert!(
        bad.is_empty(),
        "dependencies outside the table (state ← view/conn ← app ← ui ← runner):\n{}",
        bad.join("\n")
    );
    assert_eq!(cycle(&graph_of(&found)), None, "a cycle between modules");
}

#[test]
fn a_cycle_and_grouped_paths_are_found() {
    assert_eq!(
        targets("use crate::{conn, ui};  let x = crate::view::Action::Quit;"),
        ["conn", "ui", "view"]
    );
    let e = |a: &str, b: &str| (a.to_string(), b.to_string(), String::new());
    let g = graph_of(&[e("app", "view"), e("view", "state"), e("state", "app")]);
    assert_eq!(
        cycle(&g),
        Some(vec![
            "app".to_string(),
            "view".into(),
            "state".into(),
            "app".into()
        ])
    );
    assert_eq!(
        cycle(&graph_of(&[e("app", "view"), e("view", "state")])),
        None
    );
}
