//! End to end under tmux: `mochi console --sim 4` in a real pseudo-terminal; take blimp 2
//! into Manual, drive it, hand it back, quit, asserting the screen at each step. Every wait
//! polls `capture-pane` until a deadline; there are no fixed sleeps. Skips (with a message)
//! when tmux is not installed; CI installs it.

use std::path::PathBuf;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

struct Tmux {
    socket: String,
    session: String,
}

impl Tmux {
    fn cmd(&self, args: &[&str]) -> Output {
        Command::new("tmux")
            .args(["-L", &self.socket, "-f", "/dev/null"])
            .args(args)
            .output()
            .expect("running tmux")
    }
    fn screen(&self) -> String {
        let o = self.cmd(&["capture-pane", "-p", "-t", &self.session]);
        String::from_utf8_lossy(&o.stdout).into_owned()
    }
    fn keys(&self, keys: &[&str]) {
        for k in keys {
            let o = self.cmd(&["send-keys", "-t", &self.session, k]);
            assert!(
                o.status.success(),
                "send-keys {k}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
    }
    fn alive(&self) -> bool {
        self.cmd(&["has-session", "-t", &self.session])
            .status
            .success()
    }
    /// Poll the pane until `ok` holds, or fail with the last screen after `secs`.
    fn wait(&self, what: &str, secs: u64, ok: impl Fn(&str) -> bool) -> String {
        let deadline = Instant::now() + Duration::from_secs(secs);
        loop {
            let s = self.screen();
            if ok(&s) {
                return s;
            }
            if Instant::now() > deadline {
                panic!("timed out waiting for {what}; the screen was:\n{s}");
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = self.cmd(&["kill-server"]);
    }
}

fn mochi() -> PathBuf {
    std::env::var_os("MOCHI_BIN")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_BIN_EXE_mochi")))
}

/// The height setpoint shown in the focus pane's MANUAL title.
fn h_sp(screen: &str) -> Option<f32> {
    let i = screen.find("MANUAL h_sp ")? + "MANUAL h_sp ".len();
    screen[i..].split_whitespace().next()?.parse().ok()
}

fn row<'a>(screen: &'a str, name: &str) -> &'a str {
    screen
        .lines()
        .find(|l| l.contains(name) && !l.contains(" 02:4d"))
        .unwrap_or("")
}

#[test]
fn take_drive_and_hand_back_blimp_2_under_tmux() {
    if Command::new("tmux")
        .arg("-V")
        .output()
        .map(|o| !o.status.success())
        .unwrap_or(true)
    {
        // CI installs tmux and sets MOCHI_CI: there a missing tmux is a failure, not a skip.
        assert!(
            std::env::var_os("MOCHI_CI").is_none(),
            "tmux is missing under CI: .ci/run should have installed it"
        );
        println!("SKIP: tmux is not installed (CI installs it); the console e2e test did not run");
        return;
    }
    let bin = mochi();
    let dir = tempfile::tempdir().expect("a temporary folder");
    let log = dir.path().join("console.log");
    let t = Tmux {
        socket: format!("mochi-e2e-{}", std::process::id()),
        session: "console".into(),
    };
    let cmdline = format!(
        "{} console --sim 4 --socket {} --log {}",
        bin.display(),
        dir.path().join("station.sock").display(),
        log.display()
    );
    let o = t.cmd(&[
        "new-session",
        "-d",
        "-s",
        &t.session,
        "-x",
        "100",
        "-y",
        "30",
        &cmdline,
    ]);
    assert!(
        o.status.success(),
        "tmux new-session: {}",
        String::from_utf8_lossy(&o.stderr)
    );

    // Four blimps appear, online.
    t.wait("4 blimps online", 30, |s| {
        s.contains("swarm 4/4 online") && s.contains("● connected")
    });

    // The embedded swarm goes autonomous once each blimp has calibrated and armed.
    t.wait("blimp-02 flying autonomously", 40, |s| {
        let r = row(s, "blimp-02");
        r.contains("auto") && !r.contains("boot") && !r.contains("arm")
    });

    // Select blimp 2 by number.
    t.keys(&["2", "Enter"]);
    t.wait("blimp-02 in the focus pane", 10, |s| {
        s.contains(" blimp-02 02:4d")
    });

    // Take it into Manual: the row shows the blimp's confirmation.
    t.keys(&["m"]);
    let s = t.wait("blimp-02 confirmed in Manual", 10, |s| {
        row(s, "blimp-02").contains("you ✓")
            && row(s, "blimp-02").contains("manual")
            && h_sp(s).is_some()
    });
    let h0 = h_sp(&s).expect("the height setpoint on screen");
    assert!(!row(&s, "blimp-01").contains("you"), "only blimp 2 is held");

    // Drive: two height steps and one thrust step, each shown on screen.
    t.keys(&["+", "+", "f"]);
    t.wait("the setpoint two steps up, still held", 10, |s| {
        h_sp(s).is_some_and(|h| (h - (h0 + 0.2)).abs() < 0.011)
            && s.contains("thrust +0.10")
            && row(s, "blimp-02").contains("you ✓")
    });

    // Hand it back to autonomy: the blimp confirms and the lease ends.
    t.keys(&["a"]);
    t.wait("blimp-02 back in autonomy, its lease gone", 10, |s| {
        let r = row(s, "blimp-02");
        s.contains("mode auto confirmed")
            && r.contains("auto")
            && !r.contains("you")
            && !s.contains("MANUAL h_sp")
    });

    // Quit (not holding anything: no question asked).
    t.keys(&["q"]);
    let deadline = Instant::now() + Duration::from_secs(10);
    while t.alive() {
        assert!(
            Instant::now() < deadline,
            "the console did not exit; screen:\n{}",
            t.screen()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let logged = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(
        logged.contains("console starting"),
        "the console logs to its file:\n{logged}"
    );
}
