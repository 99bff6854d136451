//! The checked-in generated files must match the table. Regenerate with
//! `MOCHI_BLESS=1 cargo test -p mochi-params --test generated`.

#![allow(clippy::unwrap_used)] // tests may unwrap

use std::path::PathBuf;

use mochi_params::profile::{
    BLESS_ENV, DEFAULT_PROFILE_PATH, DOCS_PATH, parse_profile, render_default_profile,
    render_markdown,
};
use mochi_params::{COUNT, Params};

fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn check_or_bless(rel: &str, rendered: &str) {
    let path = repo_root().join(rel);
    if std::env::var(BLESS_ENV).is_ok_and(|v| v == "1") {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).unwrap();
        }
        std::fs::write(&path, rendered).unwrap();
        return;
    }
    let on_disk = std::fs::read_to_string(&path).unwrap_or_default();
    if on_disk != rendered {
        let first = on_disk
            .lines()
            .zip(rendered.lines())
            .position(|(a, b)| a != b)
            .unwrap_or_else(|| on_disk.lines().count().min(rendered.lines().count()))
            + 1;
        panic!(
            "{rel} is out of date with crates/params/src/table.rs (first difference at line \
             {first}).\nRegenerate it with:\n    {BLESS_ENV}=1 cargo test -p mochi-params --test generated\n"
        );
    }
}

#[test]
fn docs_parameters_md_is_up_to_date() {
    check_or_bless(DOCS_PATH, &render_markdown());
}

#[test]
fn default_profile_is_up_to_date() {
    check_or_bless(DEFAULT_PROFILE_PATH, &render_default_profile());
}

#[test]
fn default_profile_parses_back_to_the_defaults() {
    let text = render_default_profile();
    let p = parse_profile(DEFAULT_PROFILE_PATH, &text).unwrap();
    assert_eq!(p.settings.len(), COUNT);
    assert_eq!(p.name(), Some("default"));
    assert_eq!(p.to_params(), Params::defaults());
}

#[test]
fn docs_list_every_parameter_once() {
    let md = render_markdown();
    for d in mochi_params::TABLE.iter() {
        let cell = format!("| {} | `{}` |", d.id, d.name);
        assert_eq!(md.matches(&cell).count(), 1, "{}", d.name);
    }
}

#[test]
fn example_profiles_in_config_are_valid() {
    let dir = repo_root().join("config/params");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            mochi_params::profile::load_profile(&path).unwrap_or_else(|e| panic!("{e}"));
            n += 1;
        }
    }
    assert!(n >= 1);
}
