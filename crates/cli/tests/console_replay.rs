//! Replaying a flight in the console, end to end: `mochi station --sim 2` records a few
//! seconds, then `mochi replay FILE` opens the console on it under tmux. The timeline bar
//! follows the replay (paused, playing, speed, seek relative to the position, clamped to the
//! recording), nothing can be sent to a radio, and `q` quits. Every wait polls the pane with
//! a deadline.

mod console_common;
mod station_common;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use console_common::{Tmux, have_tmux};
use nix::sys::signal::Signal;
use station_common::{Proc, mochi_bin as mochi, recording, station, wait_flushes};

/// Record a short run of `mochi station --sim 2`; returns the finished file.
fn record(dir: &Path) -> PathBuf {
    let rec = dir.join("recordings");
    let mut st = Proc::spawn(
        station(dir, ["--sim", "2"]).arg("--record-dir").arg(&rec),
        "mochi station",
    );
    let file = recording(&rec, Duration::from_secs(30));
    // Some seconds of flight: the file grows as chunks are written.
    let t = Instant::now();
    wait_flushes(&file, 3, Duration::from_secs(60));
    if let Some(rest) = Duration::from_secs(4).checked_sub(t.elapsed()) {
        std::thread::sleep(rest);
    }
    // Ctrl-C: the station finishes the file (summary and index) and exits.
    st.signal(Signal::SIGINT);
    st.wait_exit(Duration::from_secs(20), "the station exiting");
    file
}

/// The timeline bar: the line with `REPLAY`.
fn bar(screen: &str) -> &str {
    screen
        .lines()
        .find(|l| l.contains(" REPLAY "))
        .unwrap_or("")
}

/// `MM:SS.s` as ms.
fn ms(t: &str) -> Option<u64> {
    let (m, s) = t.split_once(':')?;
    let m: u64 = m.parse().ok()?;
    let s: f64 = s.parse().ok()?;
    Some(m * 60_000 + (s * 1000.0).round() as u64)
}

/// The bar's position and length, ms.
fn clock(screen: &str) -> Option<(u64, u64)> {
    let times: Vec<u64> = bar(screen).split_whitespace().filter_map(ms).collect();
    match times.as_slice() {
        [pos, .., len] => Some((*pos, *len)),
        _ => None,
    }
}

#[test]
fn replay_a_recorded_flight_in_the_console() {
    if !have_tmux("the console replay e2e test") {
        return;
    }
    let dir = tempfile::tempdir().expect("a temporary folder");
    let file = record(dir.path());

    let t = Tmux::new("replay");
    t.start(
        100,
        30,
        &format!(
            "{} replay {} --paused --socket {} --log {}",
            mochi().display(),
            file.display(),
            dir.path().join("replay.sock").display(),
            dir.path().join("replay.log").display()
        ),
    );

    // Paused at the start, the recording's length on the bar, the blimps listed.
    let s = t.wait("the replay, paused at its start", 30, |s| {
        bar(s).contains("⏸ paused") && clock(s).is_some_and(|(p, l)| p == 0 && l >= 2_000)
    });
    let (_, len) = clock(&s).expect("the bar's clock");
    assert!(s.contains("mochi-01") && s.contains("mochi-02"), "{s}");
    assert!(s.contains("unavailable (replay)"), "{s}");

    // Play: the position moves.
    t.keys(&["p"]);
    t.wait("playing, the position moving", 15, |s| {
        bar(s).contains("▶ playing") && clock(s).is_some_and(|(p, _)| p > 0)
    });
    // Pause again, then faster: the speed is on the bar.
    t.keys(&["p"]);
    let s = t.wait("paused again", 10, |s| bar(s).contains("⏸ paused"));
    let (paused_at, _) = clock(&s).expect("clock");
    t.keys(&["]"]);
    t.wait("2× on the bar", 10, |s| bar(s).contains(" 2×"));

    // Seek forward 10 s from where it stands: clamped to the end of the recording.
    t.keys(&["}"]);
    t.wait("at the end", 15, |s| {
        clock(s).is_some_and(|(p, l)| p == (paused_at + 10_000).min(l))
    });
    // And back 10 s from there: clamped to the start when the recording is shorter.
    t.keys(&["{"]);
    let want = (paused_at + 10_000).min(len).saturating_sub(10_000);
    t.wait("10 s back", 15, |s| {
        clock(s).is_some_and(|(p, _)| p.abs_diff(want) <= 100)
    });

    // Nothing goes to a radio: Manual is refused on the spot, with the reason.
    t.keys(&["m"]);
    t.wait("Manual shown unavailable", 5, |s| {
        s.contains("Manual: unavailable") && !s.contains("MANUAL h_sp")
    });

    // q quits at once.
    t.keys(&["q"]);
    t.wait_gone(10);
}
