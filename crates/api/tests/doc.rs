#![allow(clippy::unwrap_used)]
//! The method table against what is published about it: `docs/api.schema.json` is the table
//! as emitted now (regenerate with `MOCHI_BLESS=1 cargo test -p mochi-api`), and
//! `docs/api.md`'s method table lists exactly the table's methods, with their params fields
//! and the fields it names of their results.

use std::collections::BTreeSet;
use std::path::PathBuf;

use serde_json::Value;

fn repo_file(name: &str) -> PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(name)
}

fn read(name: &str) -> String {
    let p = repo_file(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// `v` with every object's keys in sorted order.
fn sorted(v: &Value) -> Value {
    match v {
        Value::Object(o) => {
            let keys: BTreeSet<&String> = o.keys().collect();
            let mut m = serde_json::Map::new();
            for k in keys {
                m.insert(k.clone(), sorted(&o[k]));
            }
            Value::Object(m)
        }
        Value::Array(a) => Value::Array(a.iter().map(sorted).collect()),
        x => x.clone(),
    }
}

#[test]
fn the_checked_in_schema_is_the_table() {
    let now = serde_json::to_string_pretty(&sorted(&mochi_api::methods::schema())).unwrap() + "\n";
    let path = repo_file("docs/api.schema.json");
    if std::env::var_os("MOCHI_BLESS").is_some() {
        std::fs::write(&path, &now).unwrap();
        return;
    }
    let file = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        file == now,
        "docs/api.schema.json is stale (the method table changed): regenerate it with \
         `MOCHI_BLESS=1 cargo test -p mochi-api --test doc` and commit it"
    );
}

/// `(method, params cell, result cell)` of each row of the doc's `## Methods` table.
fn documented() -> Vec<(String, String, String)> {
    let d = read("docs/api.md");
    let start = d.find("## Methods").expect("a ## Methods section");
    d[start..]
        .lines()
        .skip(1)
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .filter_map(|l| {
            let cells: Vec<&str> = l.split(" | ").collect();
            let name = cells.first()?.trim_start_matches('|').trim();
            let name = name.strip_prefix('`')?.strip_suffix('`')?;
            Some((
                name.to_string(),
                cells.get(1).unwrap_or(&"").to_string(),
                cells.get(2).unwrap_or(&"").to_string(),
            ))
        })
        .collect()
}

/// The field names of the first `` `{…}` `` of a cell: `{blimp, mode}`, `{names?}`,
/// `{to: "stored"}` give `blimp`, `mode`, `names`, `to`.
fn fields(cell: &str) -> Option<BTreeSet<String>> {
    let start = cell.find("`{")? + 2;
    let mut depth = 1;
    let mut end = start;
    for (k, c) in cell[start..].char_indices() {
        match c {
            '{' | '[' => depth += 1,
            '}' | ']' => depth -= 1,
            _ => {}
        }
        if depth == 0 {
            end = start + k;
            break;
        }
    }
    let body = &cell[start..end];
    let mut out = BTreeSet::new();
    let mut depth = 0;
    let mut item = String::new();
    for c in body.chars().chain(std::iter::once(',')) {
        match c {
            '{' | '[' => depth += 1,
            '}' | ']' => depth -= 1,
            ',' if depth == 0 => {
                let name: String = item
                    .trim()
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                if !name.is_empty() {
                    out.insert(name);
                }
                item.clear();
                continue;
            }
            _ => {}
        }
        if depth == 0 {
            item.push(c);
        }
    }
    Some(out)
}

/// The properties of an object schema (`None` when it is not an object with properties).
fn properties(schema: &Value) -> Option<BTreeSet<String>> {
    let p = schema.get("properties")?.as_object()?;
    Some(p.keys().cloned().collect())
}

#[test]
fn the_doc_lists_every_method_with_its_params_and_result_fields() {
    let schema = mochi_api::methods::schema();
    let table: Vec<&str> = mochi_api::methods::TABLE.iter().map(|e| e.name).collect();
    let rows = documented();
    let names: Vec<&str> = rows.iter().map(|(n, _, _)| n.as_str()).collect();
    assert_eq!(
        names, table,
        "docs/api.md's method table lists the table's methods, in its order"
    );
    for (name, params, result) in &rows {
        let m = &schema["methods"][name];
        let want = properties(&m["params"]).unwrap_or_default();
        let got = fields(params).unwrap_or_default();
        assert_eq!(
            got, want,
            "docs/api.md: the params of {name} are {want:?} in the table"
        );
        if let (Some(doc), Some(have)) = (fields(result), properties(&m["result"])) {
            let unknown: Vec<_> = doc.difference(&have).collect();
            assert!(
                unknown.is_empty(),
                "docs/api.md: {name}'s result has no field {unknown:?} (it has {have:?})"
            );
        }
    }
}

#[test]
fn the_field_reader_reads_the_doc_notation() {
    let f = |s: &str| fields(s).unwrap().into_iter().collect::<Vec<_>>();
    assert_eq!(f("`{blimp, mode}` with mode"), ["blimp", "mode"]);
    assert_eq!(
        f("`{blimps, to: \"stored\"\\|\"default\", commit}`"),
        ["blimps", "commit", "to"]
    );
    assert_eq!(
        f("`{blimps, entries: [{name, active}], error?}`"),
        ["blimps", "entries", "error"]
    );
    assert_eq!(fields("—"), None);
}
