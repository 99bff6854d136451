//! `docs/api.md`'s Python example, run as written against `mochi station --sim 4`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A station process, killed (by its own pid) when dropped.
pub struct StationProc(pub Child);

impl Drop for StationProc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn wait_socket(p: &Path) {
    let t = Instant::now();
    while std::os::unix::net::UnixStream::connect(p).is_err() {
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "station socket {} never answered",
            p.display()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn python_example() -> String {
    let doc = std::fs::read_to_string(repo().join("docs/api.md")).expect("docs/api.md");
    let start = doc
        .find("<!-- example:begin -->")
        .expect("example start marker");
    let end = doc
        .find("<!-- example:end -->")
        .expect("example end marker");
    let block = &doc[start..end];
    let code_start = block.find("```python\n").expect("python block") + "```python\n".len();
    let code_end = block[code_start..].find("```").expect("end of block") + code_start;
    block[code_start..code_end].to_string()
}

#[test]
fn the_python_example_of_the_api_doc_pushes_and_prints_telemetry() {
    if Command::new("python3").arg("--version").output().is_err() {
        eprintln!("python3 not installed: skipped");
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let socket = dir.path().join("station.sock");
    let child = Command::new(env!("CARGO_BIN_EXE_mochi"))
        .args(["station", "--sim", "4", "--speed", "2"])
        .arg("--socket")
        .arg(&socket)
        .arg("--state-dir")
        .arg(dir.path().join("state"))
        .current_dir(dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn mochi station");
    let _station = StationProc(child);
    wait_socket(&socket);
    // Wait until the twin's blimps have booted (flash writes are refused while arming).
    let t = Instant::now();
    loop {
        let out = Command::new(env!("CARGO_BIN_EXE_mochi"))
            .args(["blimp", "status", "--json", "--socket"])
            .arg(&socket)
            .output()
            .expect("status");
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        if booted(&text, 4) {
            break;
        }
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "blimps never became ready:\n{text}"
        );
        std::thread::sleep(Duration::from_millis(250));
    }
    let script = dir.path().join("example.py");
    std::fs::write(&script, python_example()).expect("write example");
    let out = Command::new("python3")
        .arg(&script)
        .arg(&socket)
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

/// `mochi blimp status --json` shows `n` blimps, each past booting and arming.
fn booted(json: &str, n: usize) -> bool {
    let Ok(v) = serde_json::from_str::<serde_json::Value>(json) else {
        return false;
    };
    let Some(bs) = v["blimps"].as_array() else {
        return false;
    };
    bs.len() == n
        && bs
            .iter()
            .all(|b| matches!(b["state"].as_str(), Some(s) if s != "booting" && s != "arming"))
}
