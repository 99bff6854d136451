//! `mochi colors sample` → `mochi colors train` → `mochi colors show`, end to end.
#![allow(clippy::unwrap_used)]
use std::process::Command;

fn mochi() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mochi"))
}

#[test]
fn colors_train_on_a_sample_set_writes_a_family_file_and_reports_rates() {
    let dir = tempfile::tempdir().unwrap();
    let set = dir.path().join("set");
    let out = dir.path().join("colors");
    let st = mochi()
        .args(["colors", "sample", "--out"])
        .arg(&set)
        .args(["--images", "8", "--seed", "5"])
        .status()
        .unwrap();
    assert!(st.success());
    assert!(set.join("labels.toml").exists() && set.join("img000.png").exists());

    let o = mochi()
        .args(["colors", "train", "--name", "red", "--json", "--labels"])
        .arg(set.join("labels.toml"))
        .arg("--out-dir")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let fam = &v["report"]["families"][0];
    assert_eq!(fam["name"], "red");
    assert!(fam["hit_rate"].as_f64().unwrap() > 0.8, "{v}");
    assert!(fam["false_positive_rate"].as_f64().unwrap() < 0.03, "{v}");
    let file = out.join("red.toml");
    let text = std::fs::read_to_string(&file).unwrap();
    assert!(text.contains("[[family]]") && text.contains("inv_cov"));

    let o = mochi()
        .args(["colors", "show"])
        .arg(&file)
        .output()
        .unwrap();
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("red"));
}

#[test]
fn colors_train_reports_unreadable_labels() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing-labels.toml");
    let o = mochi()
        .args(["colors", "train", "--name", "x", "--labels"])
        .arg(&missing)
        .arg("--out-dir")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("missing-labels.toml"), "{err}");
    assert!(!dir.path().join("x.toml").exists());
}
