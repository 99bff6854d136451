//! `docs/operator.md` run as written: a station on the twin, then the guide's commands, each
//! of which must succeed.

mod station_common;

use std::process::{Command, Stdio};
use std::time::Duration;

use station_common::{Proc, repo, wait_booted, wait_socket};

fn guide_commands() -> Vec<String> {
    let doc = std::fs::read_to_string(repo().join("docs/operator.md")).expect("docs/operator.md");
    let start = doc
        .find("<!-- guide:begin -->")
        .expect("guide start marker");
    let end = doc.find("<!-- guide:end -->").expect("guide end marker");
    doc[start..end]
        .lines()
        .filter(|l| l.starts_with("mochi "))
        .map(str::to_string)
        .collect()
}

#[test]
fn the_operator_guide_runs_from_sim_to_push_and_manual_flight() {
    let dir = tempfile::tempdir().expect("tempdir");
    let run = dir.path().join("run");
    std::fs::create_dir_all(&run).expect("run dir");
    let state = dir.path().join("state");
    let bin = env!("CARGO_BIN_EXE_mochi");
    let child = Command::new(bin)
        .args(["station", "--sim", "8", "--speed", "2", "--no-record"])
        .env("XDG_RUNTIME_DIR", &run)
        .env("XDG_STATE_HOME", &state)
        .current_dir(repo())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn mochi station");
    let _station = Proc(child);
    wait_socket(
        &run.join("mochi").join("station.sock"),
        Duration::from_secs(20),
    );
    // Wait until the twin's blimps finished booting (the guide's reader would see that in
    // `mochi blimp status` too).
    wait_booted(8, || {
        let mut c = Command::new(bin);
        c.args(["blimp", "status", "--json"])
            .env("XDG_RUNTIME_DIR", &run);
        c
    });
    let cmds = guide_commands();
    assert!(cmds.len() >= 8, "{cmds:?}");
    let mut log = String::new();
    for c in &cmds {
        let args: Vec<&str> = c.split_whitespace().skip(1).collect();
        let out = Command::new(bin)
            .args(&args)
            .env("XDG_RUNTIME_DIR", &run)
            .current_dir(repo())
            .output()
            .expect("run guide command");
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        log.push_str(&format!(
            "$ {c}\n{text}{}\n",
            String::from_utf8_lossy(&out.stderr)
        ));
        // `param diff` exits 1 when there are differences; the guide's diff must show none.
        assert!(out.status.success(), "`{c}` failed:\n{log}");
        if c.starts_with("mochi param push") {
            assert!(text.contains("8 of 8 blimps ok"), "{log}");
        }
        if c.starts_with("mochi param get") {
            assert!(
                text.contains("target_color") && text.contains("129"),
                "{log}"
            );
        }
        if c.starts_with("mochi blimp manual") {
            assert_eq!(
                text.matches("confirmed").count(),
                2,
                "take and release confirmed:\n{log}"
            );
        }
    }
    let last = log
        .rsplit("$ mochi blimp status")
        .next()
        .unwrap_or_default();
    assert_eq!(last.matches("mochi-0").count(), 8, "{log}");
}
