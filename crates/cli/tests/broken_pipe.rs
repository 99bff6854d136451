//! `mochi blimp status | head` and friends: when the reader of standard output goes away,
//! every subcommand that prints a lot exits quietly with status 0 (no panic, no message).
//!
//! The reader end of the pipe is closed before the command prints anything, so its first
//! write meets a closed pipe every time (a reader that closes after a few lines could let
//! a small output fit the pipe buffer and never see the error).

mod station_common;

use std::io::Read;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use station_common::{Proc, mochi_cmd as mochi, station, wait_socket};

/// Run `cmd` with its standard output closed by the reader at once; returns (exit code,
/// stderr).
fn run_into_closed_pipe(mut cmd: Command) -> (Option<i32>, String) {
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn mochi");
    drop(child.stdout.take()); // the reader goes away
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut err);
    }
    let t = Instant::now();
    loop {
        if let Some(s) = child.try_wait().expect("wait") {
            return (s.code(), err);
        }
        if t.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            panic!("mochi did not exit after its reader went away; stderr: {err}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn assert_quiet(what: &str, (code, err): (Option<i32>, String)) {
    assert!(
        !err.contains("panicked") && !err.contains("Broken pipe"),
        "{what}: stderr was {err:?}"
    );
    assert_eq!(code, Some(0), "{what}: exit status; stderr {err:?}");
}

#[test]
fn printing_commands_exit_quietly_when_the_reader_closes() {
    let dir = tempfile::tempdir().expect("tempdir");
    let socket = dir.path().join("station.sock");
    let _station = Proc::spawn(&mut station(dir.path(), ["--sim", "4"]), "mochi station");
    wait_socket(&socket, Duration::from_secs(30));
    let via_station: &[&[&str]] = &[
        &["blimp", "status"],
        &["blimp", "status", "--json"],
        &["param", "list"],
        &["param", "list", "--json"],
        &["roster", "list"],
        &["roster", "list", "--json"],
    ];
    for args in via_station {
        let mut c = mochi();
        c.args(*args).arg("--socket").arg(&socket);
        assert_quiet(&args.join(" "), run_into_closed_pipe(c));
    }
    // `param get` and `param diff` ask the blimps (which may still be booting) and may end
    // with status 1 for their own reasons (`diff`: blimps differ); a closed pipe never
    // makes them panic (status 101).
    let lenient: &[&[&str]] = &[
        &["param", "get"],
        &["param", "get", "--json"],
        &["param", "diff"],
    ];
    for args in lenient {
        let mut c = mochi();
        c.args(*args).arg("--socket").arg(&socket);
        let (code, err) = run_into_closed_pipe(c);
        let what = args.join(" ");
        assert!(
            !err.contains("panicked") && !err.contains("Broken pipe"),
            "{what}: {err:?}"
        );
        assert!(
            code == Some(0) || code == Some(1),
            "{what}: {code:?} {err:?}"
        );
    }
}

#[test]
fn decode_exits_quietly_when_the_reader_closes() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cap: PathBuf = dir.path().join("capture.bin");
    // Damaged bytes: one error line per delimiter, thousands of lines.
    let bytes: Vec<u8> = (0..200_000u32)
        .map(|i| if i % 7 == 0 { 0 } else { (i % 251) as u8 })
        .collect();
    std::fs::write(&cap, bytes).expect("write capture");
    for json in [false, true] {
        let mut c = mochi();
        c.arg("decode").arg(&cap);
        if json {
            c.arg("--json");
        }
        let (code, err) = run_into_closed_pipe(c);
        assert!(
            !err.contains("panicked") && !err.contains("Broken pipe"),
            "decode: {err:?}"
        );
        assert_eq!(code, Some(0), "decode: {err:?}");
    }
}
