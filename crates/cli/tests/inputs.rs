#![allow(clippy::unwrap_used)]
//! Bad inputs to the `mochi` binary, each beside the valid input that still works: the API
//! socket path and folder of `mochi station`, and damaged or foreign recordings given to
//! `mochi replay` and `mochi export`.

use std::os::unix::fs::{FileExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use mochi_record::read::Recording;
use mochi_record::{Writer, WriterOptions};

fn mochi() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_mochi"));
    c.env_remove("MOCHI_LOG");
    c
}

fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// Waits for `child` to exit (killing it after 30 s).
fn wait_exit(mut child: Child) -> Output {
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > Duration::from_secs(30) {
            child.kill().unwrap();
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    child.wait_with_output().unwrap()
}

/// Waits until `sock` is a socket, then stops `child`; panics when it exits first.
fn serves_then_stop(mut child: Child, sock: &Path) {
    use std::os::unix::fs::FileTypeExt;
    let t0 = Instant::now();
    loop {
        if std::fs::symlink_metadata(sock).is_ok_and(|m| m.file_type().is_socket()) {
            break;
        }
        if let Some(st) = child.try_wait().unwrap() {
            let o = child.wait_with_output().unwrap();
            panic!("station exited ({st}): {}", text(&o).1);
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "no socket at {}",
            sock.display()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    child.kill().unwrap();
    child.wait().unwrap();
}

/// `mochi station --fake 1` in `dir` (no recording, state and log in `dir`), with `extra`.
fn station(dir: &Path, extra: &[&str]) -> Command {
    let mut c = mochi();
    c.current_dir(dir)
        .args(["station", "--fake", "1", "--no-record", "--state-dir"])
        .arg(dir.join("state"))
        .arg("--log-file")
        .arg(dir.join("station.log"))
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

#[test]
fn the_socket_bind_never_removes_a_file_that_is_not_a_socket() {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("notes.txt"), "my notes").unwrap();
    let o = wait_exit(
        station(d.path(), &["--socket", "notes.txt"])
            .spawn()
            .unwrap(),
    );
    let (_, err) = text(&o);
    assert!(!o.status.success());
    assert!(err.contains("not a socket"), "{err}");
    assert_eq!(
        std::fs::read_to_string(d.path().join("notes.txt")).unwrap(),
        "my notes"
    );
    // Positive control: a free path serves.
    let child = station(d.path(), &["--socket", "ok.sock"]).spawn().unwrap();
    serves_then_stop(child, &d.path().join("ok.sock"));
}

#[test]
fn the_default_socket_folder_in_the_temp_dir_must_be_private() {
    let tmp = tempfile::tempdir().unwrap();
    let work = tempfile::tempdir().unwrap();
    let folder = tmp.path().join("mochi-tester");
    std::fs::create_dir(&folder).unwrap();
    std::fs::set_permissions(&folder, std::fs::Permissions::from_mode(0o777)).unwrap();
    let run = |c: &mut Command| {
        c.env_remove("XDG_RUNTIME_DIR")
            .env("TMPDIR", tmp.path())
            .env("USER", "tester");
    };
    let mut c = station(work.path(), &[]);
    run(&mut c);
    let o = wait_exit(c.spawn().unwrap());
    let (_, err) = text(&o);
    assert!(!o.status.success());
    assert!(err.contains("not safe") && err.contains("0777"), "{err}");
    assert!(!folder.join("station.sock").exists());
    // Positive control: the same folder at 0700 is used.
    std::fs::set_permissions(&folder, std::fs::Permissions::from_mode(0o700)).unwrap();
    let mut c = station(work.path(), &[]);
    run(&mut c);
    serves_then_stop(c.spawn().unwrap(), &folder.join("station.sock"));
}

const T0: u64 = 1_700_000_000_000_000_000;

/// 4 s of one blimp's telemetry at 20 Hz, one chunk per second; returns the file.
fn recording(dir: &Path, name: &str) -> PathBuf {
    let p = dir.join(name);
    let mut w = Writer::new(std::fs::File::create(&p).unwrap(), WriterOptions::default()).unwrap();
    let c = w
        .json_channel("/blimp/x/telemetry", "mochi.Telemetry", "{}")
        .unwrap();
    for k in 0..80u64 {
        let v = serde_json::json!({ "k": k, "height": (k as f64 * 0.37).sin(), "note": format!("sample {k} of the test flight") });
        w.write_json(c, T0 + k * 50_000_000, None, &v).unwrap();
        if k % 20 == 19 {
            w.flush().unwrap();
        }
    }
    w.finish().unwrap();
    p
}

/// A copy of `src` with 64 bytes zeroed in the middle of its second chunk; and that chunk's
/// offset.
fn damaged_copy(src: &Path, dst: &Path) -> u64 {
    std::fs::copy(src, dst).unwrap();
    let c = Recording::open(src).unwrap().chunks()[1];
    let f = std::fs::OpenOptions::new().write(true).open(dst).unwrap();
    f.write_all_at(&[0u8; 64], c.offset + c.length / 2).unwrap();
    c.offset
}

fn run(args: &[&str], file: &Path, extra: &[&str]) -> Output {
    let mut c = mochi();
    c.args(args).arg(file).args(extra);
    c.output().unwrap()
}

#[test]
fn replay_and_export_agree_on_a_damaged_recording() {
    let d = tempfile::tempdir().unwrap();
    let good = recording(d.path(), "good.mcap");
    let bad = d.path().join("bad.mcap");
    let at = damaged_copy(&good, &bad);
    let where_ = format!("offset {at}");
    let out = d.path().join("csv");
    let csv = out.to_str().unwrap();
    let print = ["--print", "--speed", "64"];
    // Without the flag: both list the damage and fail.
    for (args, extra) in [
        (&["replay"][..], &print[..]),
        (&["export"][..], &["--csv", csv][..]),
    ] {
        let o = run(args, &bad, extra);
        let (_, err) = text(&o);
        assert!(!o.status.success(), "{args:?} succeeded: {err}");
        assert!(
            err.contains(&where_) && err.contains("damaged"),
            "{args:?}: {err}"
        );
        assert!(err.contains("--allow-damaged"), "{args:?}: {err}");
    }
    // With it: both list it and succeed; the export holds every row but the lost chunk's.
    let o = run(
        &["replay"],
        &bad,
        &[&print[..], &["--allow-damaged"]].concat(),
    );
    let (stdout, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains(&where_), "{err}");
    assert!(stdout.contains("end of the recording"), "{stdout}");
    let o = run(&["export"], &bad, &["--csv", csv, "--allow-damaged"]);
    let (_, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains(&where_), "{err}");
    let rows = std::fs::read_to_string(out.join("x_telemetry.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    assert!(
        (60..80).contains(&rows),
        "{rows}: the damaged chunk's rows lost, no more"
    );
    // Positive control: the intact file, no flag, no word of damage.
    let o = run(&["replay"], &good, &print);
    let (stdout, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(!err.contains("damaged"), "{err}");
    assert!(stdout.contains("end of the recording"), "{stdout}");
    let o = run(&["export"], &good, &["--csv", csv]);
    assert!(o.status.success(), "{}", text(&o).1);
    let rows = std::fs::read_to_string(out.join("x_telemetry.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    assert_eq!(rows, 80);
}

#[test]
fn a_file_that_is_not_a_recording_is_refused() {
    let d = tempfile::tempdir().unwrap();
    let good = recording(d.path(), "good.mcap");
    let short = d.path().join("short.mcap");
    std::fs::write(&short, &std::fs::read(&good).unwrap()[..16]).unwrap();
    let csv = d.path().join("csv");
    for (args, extra) in [
        (&["replay"][..], &["--print"][..]),
        (&["export"][..], &["--csv", csv.to_str().unwrap()][..]),
    ] {
        let o = run(args, &short, extra);
        let (_, err) = text(&o);
        assert!(!o.status.success(), "{args:?}: {err}");
        assert!(err.contains("not an MCAP recording"), "{args:?}: {err}");
        // Positive control: the whole file.
        let o = run(args, &good, extra);
        assert!(o.status.success(), "{args:?}: {}", text(&o).1);
    }
}
