//! `mochi station --sim 4` records its run: SIGINT finishes a file with its summary (and the
//! twin's 3D scene channel); after SIGKILL the file reads up to its last flush, with the
//! Rust mcap crate and with the Python `mcap` package (skipped with a reason when it is not
//! installed, except under CI: `MOCHI_CI=1`).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use mochi_record::mcap;
use mochi_record::{FrameRecord, topics};
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;

/// A child process, killed by its own pid when dropped.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn station(dir: &Path, rec: &Path) -> Proc {
    let child = Command::new(env!("CARGO_BIN_EXE_mochi"))
        .args(["station", "--sim", "4", "--speed", "2"])
        .arg("--record-dir")
        .arg(rec)
        .arg("--socket")
        .arg(dir.join("station.sock"))
        .arg("--state-dir")
        .arg(dir.join("state"))
        .current_dir(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn mochi station");
    Proc(child)
}

/// The one recording in `rec`, once it exists.
fn recording(rec: &Path, within: Duration) -> PathBuf {
    let t = Instant::now();
    loop {
        if let Ok(rd) = std::fs::read_dir(rec) {
            let files: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
            if let [f] = files.as_slice() {
                return f.clone();
            }
            assert!(files.len() <= 1, "one file per run: {files:?}");
        }
        assert!(t.elapsed() < within, "no recording in {}", rec.display());
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Waits until the file grew `n` times (each growth is a flush: chunks are written whole).
fn wait_flushes(path: &Path, n: usize, within: Duration) {
    let t = Instant::now();
    let mut last = 0;
    let mut grew = 0;
    while grew < n {
        let len = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
        if len > last {
            if last > 0 {
                grew += 1;
            }
            last = len;
        }
        assert!(t.elapsed() < within, "only {grew} flushes");
        std::thread::sleep(Duration::from_millis(30));
    }
}

/// Messages read in file order until the first error: (count, frames, error?).
fn rust_read(bytes: &[u8]) -> (usize, usize, Option<String>) {
    let mut n = 0;
    let mut frames = 0;
    for m in mcap::MessageStream::new(bytes).expect("mcap magic") {
        match m {
            Ok(m) => {
                n += 1;
                if m.channel.topic == topics::FRAMES {
                    FrameRecord::decode(&m.data).expect("a frame record");
                    frames += 1;
                }
            }
            Err(e) => return (n, frames, Some(e.to_string())),
        }
    }
    (n, frames, None)
}

const PY: &str = r#"
import sys
from mcap.reader import NonSeekingReader
n = 0
err = ""
with open(sys.argv[1], "rb") as f:
    try:
        for _schema, _channel, _message in NonSeekingReader(f).iter_messages(log_time_order=False):
            n += 1
    except Exception as e:
        err = type(e).__name__
print(n, err)
"#;

/// (messages, error class) read by the Python package; `None` when it is not installed.
fn python_read(path: &Path) -> Option<(usize, String)> {
    let have = Command::new("python3")
        .args(["-c", "import mcap.reader"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !have {
        assert!(
            std::env::var("MOCHI_CI").as_deref() != Ok("1"),
            "CI must have the Python mcap package (.ci/requirements.txt)"
        );
        println!("skipped the Python check: `import mcap` failed (pip install mcap)");
        return None;
    }
    let out = Command::new("python3")
        .args(["-c", PY])
        .arg(path)
        .output()
        .expect("python3");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    let mut it = text.split_whitespace();
    let n = it.next().and_then(|s| s.parse().ok()).expect("a count");
    Some((n, it.next().unwrap_or("").to_string()))
}

#[test]
fn sigkill_leaves_a_file_readable_up_to_its_last_flush_in_rust_and_python() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("recs");
    let mut st = station(dir.path(), &rec);
    let path = recording(&rec, Duration::from_secs(30));
    wait_flushes(&path, 3, Duration::from_secs(30));
    kill(Pid::from_raw(st.0.id() as i32), Signal::SIGKILL).unwrap();
    let _ = st.0.wait();
    let bytes = std::fs::read(&path).unwrap();
    let (n, frames, err) = rust_read(&bytes);
    assert!(err.is_some(), "an unfinished file ends in an error");
    assert!(n > 50 && frames > 20, "{n} messages, {frames} frames");
    // The error is at the very end: every chunk before it was read. The reader built for
    // unfinished files agrees on the count.
    let mut r = mochi_record::read::Recording::open(&path).unwrap();
    assert!(!r.indexed());
    let mut m2 = 0;
    let mut cur = r.cursor(0);
    while let Some(m) = cur.next(&mut r) {
        m.unwrap();
        m2 += 1;
    }
    assert_eq!(m2, n);
    if let Some((py, py_err)) = python_read(&path) {
        assert_eq!(py, n, "Python reads as many messages (then {py_err})");
    }
}

#[test]
fn sigint_finishes_a_file_with_its_summary_and_the_twin_scene() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("recs");
    let mut st = station(dir.path(), &rec);
    let path = recording(&rec, Duration::from_secs(30));
    wait_flushes(&path, 2, Duration::from_secs(30));
    kill(Pid::from_raw(st.0.id() as i32), Signal::SIGINT).unwrap();
    let t = Instant::now();
    let status = loop {
        if let Some(s) = st.0.try_wait().unwrap() {
            break s;
        }
        assert!(
            t.elapsed() < Duration::from_secs(15),
            "station did not stop"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "{status:?}");
    let bytes = std::fs::read(&path).unwrap();
    let (n, frames, err) = rust_read(&bytes);
    assert_eq!(err, None, "a finished file reads to its end");
    assert!(frames > 20);
    let summary = mcap::Summary::read(&bytes).unwrap().expect("summary");
    let stats = summary.stats.as_ref().unwrap();
    assert_eq!(stats.message_count as usize, n);
    assert!(!summary.chunk_indexes.is_empty());
    let scene = summary
        .channels
        .values()
        .find(|c| c.topic == topics::SIM_SCENE)
        .expect("the twin's scene channel");
    assert_eq!(scene.message_encoding, "json");
    assert_eq!(
        scene.schema.as_ref().unwrap().name,
        topics::SCHEMA_SCENE_UPDATE
    );
    let scenes = stats.channel_message_counts.get(&scene.id).copied();
    assert!(scenes.unwrap_or(0) >= 5, "{scenes:?} scene updates");
    let r = mochi_record::read::Recording::open(&path).unwrap();
    assert!(r.indexed());
    if let Some((py, py_err)) = python_read(&path) {
        assert_eq!((py, py_err.as_str()), (n, ""));
    }
}
