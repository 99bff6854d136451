//! `docs/api.md`'s method table and `mochi_api::methods::name` say the same thing: every
//! method the API has is documented, and the doc lists no method the API lacks.

use std::collections::BTreeSet;

fn doc() -> String {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/api.md");
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Method names in the first column of the doc's `## Methods` table.
fn documented() -> Vec<String> {
    let d = doc();
    let start = d.find("## Methods").expect("a ## Methods section");
    d[start..]
        .lines()
        .skip(1)
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .filter_map(|l| {
            let cell = l.split('|').nth(1)?.trim();
            cell.strip_prefix('`')?
                .strip_suffix('`')
                .map(str::to_string)
        })
        .collect()
}

/// Values of every `pub const X: &str = "…";` in the `name` module's source, so that a new
/// constant left out of `name::ALL` is caught too.
fn declared() -> BTreeSet<String> {
    let src = include_str!("../src/methods.rs");
    let start = src.find("pub mod name").expect("the name module");
    src[start..]
        .lines()
        .take_while(|l| *l != "}")
        .filter(|l| l.trim_start().starts_with("pub const") && l.contains("&str"))
        .filter_map(|l| l.split('"').nth(1).map(str::to_string))
        .collect()
}

#[test]
fn every_method_is_documented_and_the_doc_lists_no_other() {
    let all: BTreeSet<String> = mochi_api::methods::name::ALL
        .iter()
        .map(|s| s.to_string())
        .collect();
    assert_eq!(
        all,
        declared(),
        "name::ALL lists every constant of the name module"
    );
    let doc: Vec<String> = documented();
    let doc_set: BTreeSet<String> = doc.iter().cloned().collect();
    assert_eq!(
        doc.len(),
        doc_set.len(),
        "a method listed twice in docs/api.md"
    );
    let missing: Vec<_> = all.difference(&doc_set).collect();
    let extra: Vec<_> = doc_set.difference(&all).collect();
    assert!(
        missing.is_empty() && extra.is_empty(),
        "docs/api.md is out of step with mochi_api::methods: undocumented {missing:?}, unknown {extra:?}"
    );
}
