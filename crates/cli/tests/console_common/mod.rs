//! Shared by the console's end-to-end tests: a private tmux server whose pane is polled with
//! deadlines (never fixed sleeps), and reading the console's screen. The `mochi` binary
//! under test and its processes are `station_common`'s.
#![allow(dead_code)]

use std::process::{Command, Output};
use std::time::{Duration, Instant};

/// A private tmux server (its own socket name) with one session; killed when dropped.
pub struct Tmux {
    /// The `-L` socket name.
    pub socket: String,
    /// The session name.
    pub session: String,
    /// The state directory (`XDG_STATE_HOME`) of what runs in the session: the console's
    /// saved view of the developer's own runs never reaches a test.
    pub state: tempfile::TempDir,
}

impl Tmux {
    /// A server named after this test process and `tag`.
    pub fn new(tag: &str) -> Tmux {
        Tmux {
            socket: format!("mochi-{tag}-{}", std::process::id()),
            session: "console".into(),
            state: tempfile::tempdir().expect("a state directory for the session"),
        }
    }
    /// Run a tmux command against this server.
    pub fn cmd(&self, args: &[&str]) -> Output {
        Command::new("tmux")
            .args(["-L", &self.socket, "-f", "/dev/null"])
            .args(args)
            .output()
            .expect("running tmux")
    }
    /// Start `cmdline` in a detached session of `w`×`h`.
    pub fn start(&self, w: u16, h: u16, cmdline: &str) {
        let (w, h) = (w.to_string(), h.to_string());
        let cmdline = format!(
            "env XDG_STATE_HOME={} {cmdline}",
            self.state.path().display()
        );
        let o = self.cmd(&[
            "new-session",
            "-d",
            "-s",
            &self.session,
            "-x",
            &w,
            "-y",
            &h,
            &cmdline,
        ]);
        assert!(
            o.status.success(),
            "tmux new-session: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    /// The pane's text now.
    pub fn screen(&self) -> String {
        let o = self.cmd(&["capture-pane", "-p", "-t", &self.session]);
        String::from_utf8_lossy(&o.stdout).into_owned()
    }
    /// Type keys (tmux key names: `Enter`, `Tab`, or characters).
    pub fn keys(&self, keys: &[&str]) {
        for k in keys {
            let o = self.cmd(&["send-keys", "-t", &self.session, k]);
            assert!(
                o.status.success(),
                "send-keys {k}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
    }
    /// Type text literally (`send-keys -l`).
    pub fn type_text(&self, text: &str) {
        let o = self.cmd(&["send-keys", "-t", &self.session, "-l", text]);
        assert!(o.status.success(), "send-keys -l {text}");
    }
    /// The session still runs.
    pub fn alive(&self) -> bool {
        self.cmd(&["has-session", "-t", &self.session])
            .status
            .success()
    }
    /// Poll the pane until `ok` holds, or fail with the last screen after `secs`.
    pub fn wait(&self, what: &str, secs: u64, ok: impl Fn(&str) -> bool) -> String {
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
    /// Wait for the session to end (the console quit), failing after `secs`.
    pub fn wait_gone(&self, secs: u64) {
        let deadline = Instant::now() + Duration::from_secs(secs);
        while self.alive() {
            assert!(
                Instant::now() < deadline,
                "the console did not exit; screen:\n{}",
                self.screen()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = self.cmd(&["kill-server"]);
    }
}

/// tmux is installed. When it is not: a failure under CI (`MOCHI_CI` set: `.ci/run` installs
/// it), else `false` with a message, and the caller skips.
pub fn have_tmux(test: &str) -> bool {
    let ok = Command::new("tmux")
        .arg("-V")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !ok {
        assert!(
            std::env::var_os("MOCHI_CI").is_none(),
            "tmux is missing under CI: .ci/run should have installed it"
        );
        println!("SKIP: tmux is not installed (CI installs it); {test} did not run");
    }
    ok
}

/// The table row of blimp `name` (not the focus pane's title, which shows its MAC).
pub fn row<'a>(screen: &'a str, name: &str) -> &'a str {
    screen
        .lines()
        // Past the header (a pending number names its blimp there), outside the focus pane.
        .skip(1)
        .find(|l| l.contains(name) && !l.contains(" 02:4d") && !l.contains(" dc:da"))
        .unwrap_or("")
}

/// The height setpoint shown in the focus pane's MANUAL title.
pub fn h_sp(screen: &str) -> Option<f32> {
    let i = screen.find("MANUAL h_sp ")? + "MANUAL h_sp ".len();
    screen[i..].split_whitespace().next()?.parse().ok()
}
