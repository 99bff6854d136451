//! Profile parsing and validation: good profiles, and bad ones with exact line numbers.

#![allow(clippy::unwrap_used)] // tests may unwrap

use mochi_params::profile::{
    ProfileErrorKind, diff_lines, format_value, load_profile, parse_profile, render_profile,
    suggest,
};
use mochi_params::{Params, TABLE, Value, ids};
use proptest::prelude::*;

fn errors(text: &str) -> Vec<(usize, ProfileErrorKind)> {
    match parse_profile("test.toml", text) {
        Ok(p) => panic!("expected errors, parsed {p:?}"),
        Err(e) => e.0.into_iter().map(|e| (e.line, e.kind)).collect(),
    }
}

#[test]
fn good_profile_applies_over_defaults() {
    let text = "\
# a comment
kpz = 1.5
lease_ms = 800
z_en = false
kdz = 2          # an integer is fine for an f32 parameter
target_color = 0x81

[meta]
name = \"orange\"
description = \"chase the orange goal\"
";
    let p = parse_profile("orange.toml", text).unwrap();
    assert_eq!(p.name(), Some("orange"));
    assert_eq!(p.settings.len(), 5);
    // settings are in id order, with their lines
    let lines: Vec<_> = p.settings.iter().map(|s| (s.def.name, s.line)).collect();
    assert_eq!(
        lines,
        [
            ("z_en", 4),
            ("kpz", 2),
            ("kdz", 5),
            ("target_color", 6),
            ("lease_ms", 3)
        ]
    );
    let v = p.to_params();
    assert_eq!(v.f32(ids::KPZ), 1.5);
    assert_eq!(v.f32(ids::KDZ), 2.0);
    assert_eq!(v.i32(ids::LEASE_MS), 800);
    assert!(!v.bool(ids::Z_EN));
    assert_eq!(v.i32(ids::TARGET_COLOR), 0x81);
    assert_eq!(v.f32(ids::KPYAW), Params::defaults().f32(ids::KPYAW));
    assert_eq!(
        diff_lines(&Params::defaults(), &v),
        [
            "z_en: true -> false",
            "kpz: 0.9 -> 1.5",
            "kdz: 1.2 -> 2.0",
            "target_color: 128 -> 129",
            "lease_ms: 500 -> 800"
        ]
    );
    // apply keeps what the profile does not name
    let mut base = Params::defaults();
    base.set_f32(ids::KPYAW, 3.0).unwrap();
    p.apply(&mut base);
    assert_eq!(base.f32(ids::KPYAW), 3.0);
    assert_eq!(base.f32(ids::KPZ), 1.5);
}

#[test]
fn unknown_name_reports_line_and_suggestion() {
    let text = "kpz = 1.0\nkpzz = 1.0\n\nservoBeta = 90.0\nrange_for_forward = 0.2\nzzzzzzzz = 1\n";
    let e = errors(text);
    assert_eq!(
        e,
        [
            (
                2,
                ProfileErrorKind::UnknownName {
                    name: "kpzz".into(),
                    suggestion: Some("kpz")
                }
            ),
            (
                4,
                ProfileErrorKind::UnknownName {
                    name: "servoBeta".into(),
                    suggestion: Some("servo_beta")
                }
            ),
            (
                5,
                ProfileErrorKind::UnknownName {
                    name: "range_for_forward".into(),
                    suggestion: Some("range_fwd")
                }
            ),
            (
                6,
                ProfileErrorKind::UnknownName {
                    name: "zzzzzzzz".into(),
                    suggestion: None
                }
            ),
        ]
    );
    let msg = parse_profile("p.toml", text).unwrap_err().to_string();
    assert!(
        msg.contains("p.toml:2: unknown parameter `kpzz` (did you mean `kpz`?)"),
        "{msg}"
    );
}

#[test]
fn wrong_types_report_their_line() {
    let text = "kpz = 1.0\nz_en = 1\nlease_ms = 500.0\nkdz = \"fast\"\nmixer = true\n";
    let e = errors(text);
    let got: Vec<_> = e
        .iter()
        .map(|(l, k)| match k {
            ProfileErrorKind::WrongType {
                name, found, value, ..
            } => (*l, name.as_str(), *found, value.as_str()),
            other => panic!("{other:?}"),
        })
        .collect();
    assert_eq!(
        got,
        [
            (2, "z_en", "an integer", "1"),
            (3, "lease_ms", "a float", "500.0"),
            (4, "kdz", "a string", "\"fast\""),
            (5, "mixer", "a boolean", "true"),
        ]
    );
}

#[test]
fn out_of_range_reports_line_value_and_range() {
    let text = "\n\nkpz = 10.5\nlease_ms = 10\nmixer = 3\nlx = nan\nlease_ms_ok = 1\nhb_hz = 99999999999\n";
    let e = errors(text);
    assert_eq!(e.len(), 6);
    assert_eq!(
        e[0],
        (
            3,
            ProfileErrorKind::OutOfRange {
                name: "kpz".into(),
                value: "10.5".into(),
                min: "0.0".into(),
                max: "10.0".into()
            }
        )
    );
    assert!(matches!(&e[1], (4, ProfileErrorKind::OutOfRange { name, .. }) if name == "lease_ms"));
    assert!(matches!(&e[2], (5, ProfileErrorKind::OutOfRange { name, .. }) if name == "mixer"));
    assert!(matches!(&e[3], (6, ProfileErrorKind::OutOfRange { name, .. }) if name == "lx"));
    assert!(matches!(&e[4], (7, ProfileErrorKind::UnknownName { .. })));
    assert!(matches!(&e[5], (8, ProfileErrorKind::OutOfRange { name, .. }) if name == "hb_hz"));
    let msg = parse_profile("r.toml", text).unwrap_err().to_string();
    assert!(
        msg.starts_with("r.toml:3: `kpz` = 10.5 is out of range [0.0, 10.0]"),
        "{msg}"
    );
}

#[test]
fn malformed_toml_reports_the_line() {
    let e = errors("kpz = 1.0\nkdz = 1.0\nkiz = = 2\n");
    assert_eq!(e.len(), 1);
    assert_eq!(e[0].0, 3);
    assert!(matches!(e[0].1, ProfileErrorKind::Syntax(_)));

    let e = errors("kpz = 1.0\n\nkpz = 2.0\n");
    assert_eq!(e.len(), 1);
    assert_eq!(e[0].0, 3, "duplicate key: {:?}", e[0]);

    let e = errors("kpz = 1.0\nkdz = [1.0\n");
    assert!(matches!(e[0].1, ProfileErrorKind::Syntax(_)));
    assert!(e[0].0 >= 2);
}

#[test]
fn tables_other_than_meta_are_refused() {
    let e = errors("kpz = 1.0\n[gains]\nkdz = 1.0\n");
    assert_eq!(e, [(2, ProfileErrorKind::UnknownTable("gains".into()))]);
}

#[test]
fn missing_file_is_an_error_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let e = load_profile(&dir.path().join("nope.toml")).unwrap_err();
    assert!(matches!(e.0[0].kind, ProfileErrorKind::Io(_)));
    let path = dir.path().join("ok.toml");
    std::fs::write(&path, "kpz = 2.0\n").unwrap();
    assert_eq!(load_profile(&path).unwrap().to_params().f32(ids::KPZ), 2.0);
}

#[test]
fn suggestions() {
    assert_eq!(suggest("KPZ"), Some("kpz"));
    assert_eq!(suggest("yawRateIntRange"), Some("yawrate_int"));
    assert_eq!(suggest("brange_for_forward"), Some("brange_fwd"));
    assert_eq!(suggest("calibrate"), Some("esc_calibrate"));
    assert_eq!(suggest("leas_ms"), Some("lease_ms"));
    assert_eq!(suggest("completely_else"), None);
}

fn arb_params() -> impl Strategy<Value = Params> {
    let per_param: Vec<_> = TABLE
        .iter()
        .map(|d| match (d.min, d.max) {
            (Value::Bool(_), _) => any::<bool>().prop_map(Value::Bool).boxed(),
            (Value::I32(lo), Value::I32(hi)) => (lo..=hi).prop_map(Value::I32).boxed(),
            (Value::F32(lo), Value::F32(hi)) => (lo..=hi).prop_map(Value::F32).boxed(),
            _ => unreachable!(),
        })
        .collect();
    per_param.prop_map(|vals| {
        let mut p = Params::defaults();
        for (d, v) in TABLE.iter().zip(vals) {
            p.set(d.id, v).unwrap();
        }
        p
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn rendered_profiles_parse_back_bit_exact(p in arb_params(), only_changed in any::<bool>()) {
        let text = render_profile(&p, only_changed, &[("name", "x \"quoted\"")]);
        let back = parse_profile("gen.toml", &text).unwrap();
        prop_assert_eq!(back.name(), Some("x \"quoted\""));
        prop_assert_eq!(back.to_params().hash(), p.hash());
        prop_assert_eq!(back.to_params(), p);
    }

    #[test]
    fn f32_text_roundtrips(f in proptest::num::f32::NORMAL | proptest::num::f32::SUBNORMAL | proptest::num::f32::ZERO) {
        let s = format_value(Value::F32(f));
        let parsed: toml::Value = toml::from_str::<toml::Table>(&format!("x = {s}")).unwrap()["x"].clone();
        prop_assert!(parsed.is_float(), "{} is not a TOML float", s);
        prop_assert_eq!(s.parse::<f32>().unwrap().to_bits(), f.to_bits());
    }

    #[test]
    fn arbitrary_text_never_panics(s in "\\PC{0,200}") {
        let _ = parse_profile("fuzz.toml", &s);
    }
}
