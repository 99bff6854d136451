//! `docs/api.md`'s Python example (`python/examples/push_and_watch.py`, standard library and
//! the package in `python/src` only), run as a user runs it against `mochi station --sim 4`.

mod station_common;

use std::process::Command;
use std::time::Duration;

use station_common::{Proc, mochi_cmd, repo, station, wait_booted, wait_socket};

#[test]
fn the_python_example_of_the_api_doc_pushes_and_prints_telemetry() {
    if Command::new("python3").arg("--version").output().is_err() {
        eprintln!("python3 not installed: skipped");
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let socket = dir.path().join("station.sock");
    let _station = Proc::spawn(
        &mut station(dir.path(), ["--sim", "4", "--speed", "2"]),
        "mochi station",
    );
    wait_socket(&socket, Duration::from_secs(20));
    // Wait until the twin's blimps have booted (flash writes are refused while arming).
    wait_booted(4, || {
        let mut c = mochi_cmd();
        c.args(["blimp", "status", "--json", "--socket"])
            .arg(&socket);
        c
    });
    let out = Command::new("python3")
        .arg(repo().join("python/examples/push_and_watch.py"))
        .arg(&socket)
        .env("PYTHONPATH", repo().join("python/src"))
        .output()
        .expect("run python3");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "example failed: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for k in 1..=4 {
        let name = format!("mochi-{k:02}");
        assert!(
            stdout.contains(&format!("push {name} committed")),
            "{name} not committed:\n{stdout}"
        );
        assert!(
            stdout.contains(&format!("telemetry {name} ")),
            "no telemetry of {name}:\n{stdout}"
        );
    }
    let telemetry_lines = stdout
        .lines()
        .filter(|l| l.starts_with("telemetry "))
        .count();
    assert!(telemetry_lines >= 8, "{stdout}");
}
