#![allow(clippy::unwrap_used)]
//! The legacy driver is a driver like any other: it depends on the driver contract
//! (mochi-link), never on the station daemon (`.ci/run` checks the whole tree with
//! `cargo tree`).

#[test]
fn the_legacy_driver_depends_on_the_contract_not_on_the_station() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml")).unwrap();
    let manifest: toml::Table = toml::from_str(&text).unwrap();
    let deps = |section: &str| -> Vec<String> {
        manifest
            .get(section)
            .and_then(toml::Value::as_table)
            .map(|t| t.keys().cloned().collect())
            .unwrap_or_default()
    };
    for section in ["dependencies", "dev-dependencies", "build-dependencies"] {
        let d = deps(section);
        assert!(
            !d.iter().any(|k| k == "mochi-station"),
            "[{section}] names mochi-station: {d:?}"
        );
    }
    assert!(deps("dependencies").iter().any(|k| k == "mochi-link"));
}
