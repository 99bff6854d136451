//! The experiments at a tiny size through the real binary (`mochi sim experiment …`): CSV
//! rows for every run and a non-empty figure; the sweep's table has one row per cell and
//! configuration and its funnel adds up; bad arguments refused.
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

/// A CSV file as maps from column name to value.
fn table(path: &std::path::Path) -> Vec<std::collections::HashMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(str::to_string))
                .collect()
        })
        .collect()
}

fn num(row: &std::collections::HashMap<String, String>, col: &str) -> f64 {
    row.get(col)
        .unwrap_or_else(|| panic!("no column {col}"))
        .parse()
        .unwrap_or_else(|e| panic!("{col}: {e}"))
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
        && c.len() == 25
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
    let o = mochi_sim_experiment(&["pickup", "--first-seed", "x"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("--first-seed"));
    let o = mochi_sim_experiment(&["mapd", "--duration=-3"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--duration"));
    let o = mochi_sim_experiment(&["fly"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("fly"));
}

#[test]
fn a_two_by_two_sweep_has_every_cell_and_its_funnel_adds_up() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let o = mochi_sim_experiment(&[
        "sweep",
        "--wind",
        "calm,ac:1:0.1",
        "--net",
        "0.5,0.6",
        "--seeds",
        "2",
        "--duration",
        "60",
        "--out",
        out,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("48 runs"), "{stdout}");
    // The table: 4 cells × (3 MAPD + 3 pickup configurations), 2 runs each.
    let cells = table(&dir.path().join("sweep-cells.csv"));
    assert_eq!(cells.len(), 4 * 6, "{cells:?}");
    let keys: std::collections::BTreeSet<(String, String, String, String, String)> = cells
        .iter()
        .map(|c| {
            (
                c["wind"].clone(),
                c["net_m"].clone(),
                c["experiment"].clone(),
                c["blimps"].clone(),
                c["balloons"].clone(),
            )
        })
        .collect();
    assert_eq!(keys.len(), 24, "every cell and configuration once");
    for w in ["calm", "ac:1:0.1"] {
        for n in ["0.5", "0.6"] {
            for (e, b, k) in [
                ("mapd", "4", "8"),
                ("mapd", "4", "12"),
                ("mapd", "8", "12"),
                ("pickup", "4", "1"),
                ("pickup", "4", "4"),
                ("pickup", "4", "8"),
            ] {
                let key = (w.into(), n.into(), e.into(), b.into(), k.into());
                assert!(keys.contains(&key), "{key:?} missing");
            }
        }
    }
    assert!(cells.iter().all(|c| c["runs"] == "2"));
    // The runs behind it: the cells' means are the runs' means, the shares add up to 1.
    let runs = table(&dir.path().join("sweep.csv"));
    assert_eq!(runs.len(), 48);
    for c in &cells {
        let mine: Vec<_> = runs
            .iter()
            .filter(|r| {
                ["wind", "net_m", "experiment", "blimps", "balloons"]
                    .iter()
                    .all(|k| r[*k] == c[*k])
            })
            .collect();
        assert_eq!(mine.len(), 2);
        for col in ["approaches", "charges", "captures", "deliveries"] {
            let mean = mine.iter().map(|r| num(r, col)).sum::<f64>() / 2.0;
            assert!(
                (mean - num(c, &format!("{col}_mean"))).abs() < 1e-3,
                "{col}: {c:?}"
            );
        }
        let share: f64 = c
            .keys()
            .filter(|k| k.starts_with("share_"))
            .map(|k| num(c, k))
            .sum();
        assert!((share - 1.0).abs() < 1e-3, "{share}: {c:?}");
        if c["experiment"] == "mapd" {
            assert!(!c["paper_deliveries"].is_empty());
        }
    }
    // Every blimp's funnel adds up to its run's.
    let blimps = table(&dir.path().join("sweep-blimps.csv"));
    for r in &runs {
        let mine: Vec<_> = blimps
            .iter()
            .filter(|b| {
                ["wind", "net_m", "experiment", "blimps", "balloons", "seed"]
                    .iter()
                    .all(|k| b[*k] == r[*k])
            })
            .collect();
        assert_eq!(mine.len() as f64, num(r, "blimps"));
        for col in ["approaches", "charges", "captures", "deliveries"] {
            let sum: f64 = mine.iter().map(|b| num(b, col)).sum();
            assert_eq!(sum, num(r, col), "{col}: {r:?}");
        }
    }
    // Not vacuous: the minute of flight got through the funnel somewhere.
    assert!(runs.iter().map(|r| num(r, "charges")).sum::<f64>() > 0.0);
    // A figure for the sweep and one funnel per cell.
    let svg = std::fs::read_to_string(dir.path().join("sweep.svg")).unwrap();
    assert!(svg.contains("MAPD deliveries") && svg.contains("cell 4"));
    for k in 1..=4 {
        let f = std::fs::read_to_string(dir.path().join(format!("sweep-cell-{k}.svg"))).unwrap();
        assert!(f.contains("approaches") && f.contains("search_balloon"));
    }
    // A bad cell is refused with the value named.
    let o = mochi_sim_experiment(&["sweep", "--wind", "storm"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("storm"));
    let o = mochi_sim_experiment(&["sweep", "--net", "0.6,-1"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--net"));
}
