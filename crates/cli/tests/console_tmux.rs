//! End to end under tmux: `mochi console --sim 4` in a real pseudo-terminal; a typed number
//! that is not yet selected holds back `m`; take blimp 2 into Manual, drive it, hand it
//! back, quit, asserting the screen at each step; and `mochi console --sim 100` on a 45-line
//! terminal: sort by name, filter by name, mode and attention, every blimp on the grid. Every wait
//! polls `capture-pane` until a deadline; there are no fixed sleeps. Skips (with a message)
//! when tmux is not installed; CI installs it.

mod console_common;
mod station_common;

use console_common::{Tmux, h_sp, have_tmux, row};
use station_common::mochi_bin as mochi;

#[test]
fn take_drive_and_hand_back_blimp_2_under_tmux() {
    if !have_tmux("the console e2e test") {
        return;
    }
    let bin = mochi();
    let dir = tempfile::tempdir().expect("a temporary folder");
    let log = dir.path().join("console.log");
    let t = Tmux::new("e2e");
    let cmdline = format!(
        "{} console --sim 4 --socket {} --log {} --record-dir {}",
        bin.display(),
        dir.path().join("station.sock").display(),
        log.display(),
        dir.path().join("rec").display()
    );
    t.start(100, 30, &cmdline);

    // Four blimps appear, online.
    t.wait("4 blimps online", 30, |s| {
        s.contains("swarm 4/4 online") && s.contains("● connected")
    });

    // The embedded swarm goes autonomous once each blimp has calibrated and armed.
    t.wait("mochi-02 flying autonomously", 40, |s| {
        let r = row(s, "mochi-02");
        r.contains("auto") && !r.contains("boot") && !r.contains("arm")
    });

    // Heights say what they are measured from, yaw its unit.
    let s = t.screen();
    assert!(
        s.contains("h above launch") && s.contains("yaw°"),
        "the table states the height's reference and the yaw unit:\n{s}"
    );

    // A number typed and not yet confirmed: the header and its row show it, and `m` does
    // nothing but say so (it would otherwise take mochi-01, the blimp selected now).
    t.keys(&["3"]);
    t.wait("#3 pending in the header and on its row", 10, |s| {
        s.lines().next().unwrap_or("").contains("▸ #3 mochi-03?")
            && row(s, "mochi-03").trim_start().starts_with("▸3")
    });
    t.keys(&["m"]);
    let s = t.wait("m refused while #3 is pending", 10, |s| {
        s.contains("press Enter to select #3 first, Esc to cancel")
    });
    for b in ["mochi-01", "mochi-02", "mochi-03"] {
        let r = row(&s, b);
        assert!(
            !r.contains("you") && !r.contains("→manual"),
            "{b} not taken: {r}\n{s}"
        );
    }
    t.keys(&["Escape"]);
    t.wait("nothing pending after Esc", 10, |s| !s.contains("▸ #3"));

    // Select blimp 2 by number.
    t.keys(&["2", "Enter"]);
    t.wait("mochi-02 in the focus pane", 10, |s| {
        s.contains(" mochi-02 02:4d")
    });

    // Take it into Manual: the row shows the blimp's confirmation.
    t.keys(&["m"]);
    let s = t.wait("mochi-02 confirmed in Manual", 10, |s| {
        row(s, "mochi-02").contains("you ✓")
            && row(s, "mochi-02").contains("manual")
            && h_sp(s).is_some()
    });
    let h0 = h_sp(&s).expect("the height setpoint on screen");
    assert!(!row(&s, "mochi-01").contains("you"), "only blimp 2 is held");

    // Drive: two height steps and one thrust step, each shown on screen.
    t.keys(&["+", "+", "f"]);
    t.wait("the setpoint two steps up, still held", 10, |s| {
        h_sp(s).is_some_and(|h| (h - (h0 + 0.2)).abs() < 0.011)
            && s.contains("thrust +0.10")
            && row(s, "mochi-02").contains("you ✓")
    });

    // Hand it back to autonomy: the blimp confirms and the lease ends.
    t.keys(&["a"]);
    t.wait("mochi-02 back in autonomy, its lease gone", 10, |s| {
        let r = row(s, "mochi-02");
        s.contains("mode auto confirmed")
            && r.contains("auto")
            && !r.contains("you")
            && !s.contains("MANUAL h_sp")
    });

    // Quit (not holding anything: no question asked).
    t.keys(&["q"]);
    t.wait_gone(10);
    let logged = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(
        logged.contains("console starting"),
        "the console logs to its file:\n{logged}"
    );
    // The flight was recorded, and quitting finished the file (an MCAP file ends with its
    // magic only once its summary is written), so `mochi replay` can open it.
    let files: Vec<_> = std::fs::read_dir(dir.path().join("rec"))
        .expect("the recording folder")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    assert_eq!(files.len(), 1, "one recording per run: {files:?}");
    let bytes = std::fs::read(&files[0]).expect("the recording");
    assert!(
        bytes.len() > 10_000 && bytes.ends_with(b"\x89MCAP0\r\n"),
        "a finished recording of the flight ({} bytes)",
        bytes.len()
    );
}

/// The swarm table's rows, top to bottom: (row number, name). A name may be cut short: the
/// number is the roster's.
fn table_rows(screen: &str) -> Vec<(u32, String)> {
    screen
        .lines()
        .skip(3)
        .take_while(|l| !l.starts_with(' '))
        .filter_map(|l| {
            let mut w = l.split_whitespace();
            let num = w.next()?.trim_start_matches(['▸', '*']).parse().ok()?;
            Some((num, w.next()?.to_string()))
        })
        .collect()
}

/// The words in the grid's cells: the lines between the column titles'
/// legend and the selected blimp's detail pane.
fn grid_cells(screen: &str) -> Vec<String> {
    let lines: Vec<&str> = screen.lines().collect();
    let Some(hdr) = lines.iter().position(|l| l.starts_with('#')) else {
        return Vec::new();
    };
    lines
        .iter()
        .skip(hdr + 3)
        .take_while(|l| !l.contains(" 02:4d") && !l.contains(" dc:da"))
        .flat_map(|l| l.split(['▸', ' ']))
        .filter(|w| !w.is_empty())
        .map(str::to_string)
        .collect()
}

/// The numbers on the table's rows.
fn numbers(screen: &str) -> Vec<u32> {
    table_rows(screen).into_iter().map(|r| r.0).collect()
}

#[test]
fn a_hundred_twin_blimps_sorted_filtered_and_all_on_one_grid_under_tmux() {
    if !have_tmux("the console's hundred-blimp e2e test") {
        return;
    }
    let bin = mochi();
    let dir = tempfile::tempdir().expect("a temporary folder");
    let t = Tmux::new("hundred");
    let cmdline = format!(
        "{} console --sim 100 --no-record --socket {} --log {}",
        bin.display(),
        dir.path().join("station.sock").display(),
        dir.path().join("console.log").display(),
    );
    t.start(120, 45, &cmdline);
    t.wait("100 blimps in the table", 60, |s| {
        s.contains("● connected") && s.contains("/100 online") && !row(s, "mochi-02").is_empty()
    });

    // By name: mochi-100 sorts right after mochi-10.
    t.keys(&["o"]);
    let s = t.wait("sorted by name, mochi-100 after mochi-10", 10, |s| {
        let rows = numbers(s);
        s.contains("by name")
            && rows
                .iter()
                .position(|n| *n == 10)
                .is_some_and(|i| rows.get(i + 1) == Some(&100))
    });
    let rows = numbers(&s);
    assert_eq!(rows.first(), Some(&1), "{s}");
    let i = rows
        .iter()
        .position(|n| *n == 10)
        .unwrap_or_else(|| panic!("mochi-10 on screen:\n{s}"));
    assert_eq!(rows.get(i + 1), Some(&100), "{s}");

    // By name substring: the table follows the keys.
    t.keys(&["/"]);
    t.type_text("mochi-1");
    let s = t.wait("11 blimps named mochi-1…", 10, |s| {
        s.contains("11 shown · by name · name ~ mochi-1") && numbers(s).len() == 11
    });
    let mut rows = numbers(&s);
    rows.sort();
    let expected: Vec<u32> = (10..=19).chain([100]).collect();
    assert_eq!(rows, expected, "mochi-10…19 and mochi-100:\n{s}");
    t.keys(&["Enter"]);
    t.wait("the filter kept", 10, |s| {
        s.contains("name ~ mochi-1") && !s.contains("name contains:")
    });
    // `/` then Esc clears it.
    t.keys(&["/", "Escape"]);
    t.wait("every blimp again", 10, |s| {
        !s.contains("name ~") && numbers(s).len() > 11
    });

    // By mode (all → auto → manual → stop): every row shown is stopped.
    t.keys(&["F", "F", "F"]);
    let s = t.wait("mode stop, every row stopped", 10, |s| {
        let rows = table_rows(s);
        s.contains("· mode stop")
            && !rows.is_empty()
            && rows.iter().all(|(_, n)| row(s, n).contains("stop"))
    });
    let rows = table_rows(&s);
    assert!(!rows.is_empty(), "{s}");
    for (_, n) in rows {
        assert!(row(&s, &n).contains("stop"), "{n} stopped:\n{s}");
    }
    t.keys(&["F", "F"]);
    t.wait("every mode again", 10, |s| !s.contains("· mode "));

    // The grid: every one of the 100 blimps on the 45-line screen. The wait
    // reads whole captures until one holds the complete grid: tmux may
    // capture a screen halfway through a redraw.
    t.keys(&["g"]);
    let s = t.wait("the grid with all 100 blimps", 10, |s| {
        s.contains("need attention · grid") && {
            let cells = grid_cells(s);
            (1..=100).all(|i| cells.contains(&i.to_string()))
        }
    });
    let cells = grid_cells(&s);
    for i in 1..=100 {
        assert!(
            cells.contains(&i.to_string()),
            "blimp {i} on the grid:\n{s}"
        );
    }
    // Attention only, on the grid: the title counts what is shown.
    t.keys(&["!"]);
    t.wait("attention only", 10, |s| {
        s.contains("shown · by name · attention only")
    });

    t.keys(&["q"]);
    t.wait_gone(10);
}
