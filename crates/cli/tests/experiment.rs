//! The experiments at a tiny size through the real binary (`mochi sim experiment …`): CSV
//! rows for every run and a non-empty figure; bad arguments refused.
#![allow(clippy::unwrap_used)]

use std::process::{Command, Output};

fn mochi_sim_experiment(argv: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mochi"))
        .args(["sim", "experiment"])
        .args(argv)
        .output()
        .unwrap()
}

fn run(argv: &[&str]) {
    let o = mochi_sim_experiment(argv);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn rows(path: &std::path::Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

#[test]
fn pickup_at_a_tiny_size_writes_csv_and_figure() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    run(&[
        "pickup",
        "--blimps",
        "1,2",
        "--balloons",
        "1,3",
        "--seeds",
        "2",
        "--duration",
        "3",
        "--out",
        out,
    ]);
    let r = rows(&dir.path().join("pickup.csv"));
    assert_eq!(r.len(), 2 * 2 * 2, "{r:?}");
    assert!(r.iter().all(|c| c[0] == "pickup"
        && c.len() == 14
        && c[11] == "geometric"
        && c[12] == "ac:1:0.1"
        && c[13] == "0.6"));
    let cells: std::collections::BTreeSet<(String, String, String)> = r
        .iter()
        .map(|c| (c[1].clone(), c[2].clone(), c[3].clone()))
        .collect();
    assert_eq!(cells.len(), 8, "every blimps × balloons × seed once");
    let svg = std::fs::read_to_string(dir.path().join("pickup.svg")).unwrap();
    assert!(svg.len() > 1000 && svg.contains("successful pickups"));
}

#[test]
fn pickup_with_rendered_cameras_at_a_tiny_size() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let o = mochi_sim_experiment(&[
        "pickup",
        "--blimps",
        "1",
        "--balloons",
        "2",
        "--seeds",
        "1",
        "--duration",
        "2",
        "--camera",
        "rendered",
        "--profile",
        "--out",
        out,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = rows(&dir.path().join("pickup.csv"));
    assert_eq!(r.len(), 1, "{r:?}");
    assert_eq!(r[0][11], "rendered");
    // The profile names every phase and the camera's share is there.
    let stdout = String::from_utf8_lossy(&o.stdout);
    for phase in [
        "world physics",
        "air/radio",
        "dongles",
        "sensors",
        "camera/render",
        "brains",
    ] {
        assert!(stdout.contains(phase), "{phase} missing from:\n{stdout}");
    }
    let o = mochi_sim_experiment(&["pickup", "--camera", "photo"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("photo"));
}

#[test]
fn mapd_at_a_tiny_size_writes_csv_and_figure() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    run(&["mapd", "--seeds", "1", "--duration", "2", "--out", out]);
    let r = rows(&dir.path().join("mapd.csv"));
    let configs: Vec<(&str, &str)> = r.iter().map(|c| (c[1].as_str(), c[2].as_str())).collect();
    assert_eq!(configs, [("4", "8"), ("4", "12"), ("8", "12")]);
    let svg = std::fs::read_to_string(dir.path().join("mapd.svg")).unwrap();
    assert!(svg.len() > 1000 && svg.contains("8 blimps / 12 balloons"));
}

#[test]
fn bad_arguments_are_refused() {
    let o = mochi_sim_experiment(&["pickup", "--seeds", "0"]);
    assert!(!o.status.success());
    assert!(!String::from_utf8_lossy(&o.stderr).is_empty());
    let o = mochi_sim_experiment(&["fly"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("fly"));
}
