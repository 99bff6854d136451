//! `mochi station --sim 4` records its run: SIGINT finishes a file with its summary (and the
//! twin's 3D scene channel); after SIGKILL the file reads up to its last flush, with the
//! Rust mcap crate and with the Python `mcap` package (skipped with a reason when it is not
//! installed, except under CI: `MOCHI_CI=1`).

mod station_common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use mochi_record::mcap;
use mochi_record::{FrameRecord, topics};
use nix::sys::signal::Signal;
use station_common::{Proc, recording, wait_flushes};

/// `mochi station --sim 4` recording into a temporary folder, once its file was flushed
/// `flushes` times: (the folder, the station, the file).
fn recording_run(flushes: usize) -> (tempfile::TempDir, Proc, PathBuf) {
    let dir = tempfile::tempdir().expect("tempdir");
    let rec = dir.path().join("recs");
    // Its standard error goes to a file: not a terminal.
    let err = std::fs::File::create(dir.path().join("stderr.txt")).expect("stderr file");
    let st = Proc::spawn(
        station_common::station(dir.path(), ["--sim", "4", "--speed", "2"])
            .arg("--record-dir")
            .arg(&rec)
            .stderr(err),
        "mochi station",
    );
    let path = recording(&rec, Duration::from_secs(30));
    wait_flushes(&path, flushes, Duration::from_secs(30));
    (dir, st, path)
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
    let (_dir, mut st, path) = recording_run(3);
    st.signal(Signal::SIGKILL);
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
    let (dir, mut st, path) = recording_run(2);
    st.signal(Signal::SIGINT);
    let status = st.wait_exit(Duration::from_secs(15), "the station stopping");
    assert!(status.success(), "{status:?}");
    // What the operator's terminal (here a file) got: plain text, each event once, and the
    // recording's path, size and replay command at the end.
    let err = std::fs::read_to_string(dir.path().join("stderr.txt")).unwrap();
    assert!(
        !err.contains('\x1b'),
        "no ANSI codes when not a terminal:\n{err}"
    );
    assert_eq!(
        err.matches("up (firmware").count(),
        1,
        "the dongle's link-up event is logged once:\n{err}"
    );
    assert!(!err.contains("dongle link up"), "{err}");
    let p = path.display().to_string();
    let last = err.lines().last().unwrap_or("");
    assert!(
        last.starts_with(&format!("recorded {p} ("))
            && last.contains(" messages); replay it with `mochi replay "),
        "the recording's summary closes the output:\n{err}"
    );
    assert!(
        last.contains(" MB, ") || last.contains(" kB, "),
        "its size: {last}"
    );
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
