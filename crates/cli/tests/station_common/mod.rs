//! Shared by the end-to-end tests that run `mochi station` (and the twin on a pty, `mochi sim
//! --pty`) as processes: children killed by their own pid when dropped, the station's command
//! line, and waits with deadlines (never fixed sleeps) for a socket, a pty, a recording, the
//! swarm's state and a process's exit.
#![allow(dead_code)]

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use mochi_api::{Client, SwarmSnapshot};
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;

/// A child process, killed by its own pid when dropped.
pub struct Proc(pub Child);

impl Proc {
    /// Spawn `cmd` (`what` names it in the failure).
    pub fn spawn(cmd: &mut Command, what: &str) -> Proc {
        Proc(cmd.spawn().unwrap_or_else(|e| panic!("spawn {what}: {e}")))
    }

    /// Send `sig` to the process.
    pub fn signal(&self, sig: Signal) {
        let pid = Pid::from_raw(i32::try_from(self.0.id()).expect("a pid"));
        kill(pid, sig).unwrap_or_else(|e| panic!("{sig}: {e}"));
    }

    /// Wait for the process to exit, failing with `what` after `within`.
    pub fn wait_exit(&mut self, within: Duration, what: &str) -> ExitStatus {
        let t = Instant::now();
        loop {
            if let Some(s) = self.0.try_wait().expect("wait") {
                return s;
            }
            assert!(t.elapsed() < within, "{what}: not within {within:?}");
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The `mochi` binary under test (`MOCHI_BIN` overrides).
pub fn mochi_bin() -> PathBuf {
    std::env::var_os("MOCHI_BIN")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_BIN_EXE_mochi")))
}

/// A command running the `mochi` binary under test.
pub fn mochi_cmd() -> Command {
    Command::new(mochi_bin())
}

/// The repository's root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// `mochi station ARGS --socket DIR/station.sock --state-dir DIR/state`, run in `dir`, its
/// output discarded.
pub fn station(dir: &Path, args: impl IntoIterator<Item = impl AsRef<OsStr>>) -> Command {
    let mut c = mochi_cmd();
    c.arg("station")
        .args(args)
        .arg("--socket")
        .arg(dir.join("station.sock"))
        .arg("--state-dir")
        .arg(dir.join("state"))
        .current_dir(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    c
}

/// Poll every 50 ms until `ok` holds, failing with `what` after `within`.
pub fn poll(what: &str, within: Duration, mut ok: impl FnMut() -> bool) {
    let t = Instant::now();
    while !ok() {
        assert!(t.elapsed() < within, "{what}: not within {within:?}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Wait until the station answers on `socket`.
pub fn wait_socket(socket: &Path, within: Duration) {
    poll(
        &format!("the station serving {}", socket.display()),
        within,
        || std::os::unix::net::UnixStream::connect(socket).is_ok(),
    );
}

/// A roster file of `n` blimps `mochi-01`… with the twin's MACs, all on channel 1.
pub fn roster_toml(n: usize) -> String {
    let mut s = String::from("swarm = 1\n");
    for i in 0..n {
        s.push_str(&format!(
            "[[blimp]]\nname = \"mochi-{:02}\"\nid = {}\nmac = \"02:4d:42:00:00:{:02x}\"\nchannel = 1\n",
            i + 1,
            i + 1,
            i
        ));
    }
    s
}

/// The twin on a pty (`mochi sim --pty`) in a temporary folder that also holds the swarm key,
/// a roster of its blimps and (once a station runs) the station's socket.
pub struct SimPty {
    /// The folder (removed when dropped).
    pub dir: tempfile::TempDir,
    /// The twin's process.
    pub sim: Proc,
    /// The swarm key file the twin wrote.
    pub key: PathBuf,
    /// The pty's stable symlink.
    pub link: PathBuf,
    /// The roster file.
    pub roster: PathBuf,
    /// Where a station started by [`SimPty::station`] serves.
    pub socket: PathBuf,
}

/// Start `mochi sim --pty --blimps N --seed SEED EXTRA`; returns once its pty and key exist.
pub fn sim_pty(n: usize, seed: u64, extra: &[&str]) -> SimPty {
    let dir = tempfile::tempdir().expect("tempdir");
    let key = dir.path().join("swarm.key");
    let link = dir.path().join("dongle");
    let roster = dir.path().join("swarm.toml");
    std::fs::write(&roster, roster_toml(n)).expect("roster");
    let sim = Proc::spawn(
        mochi_cmd()
            .args(["sim", "--pty", "--blimps", &n.to_string()])
            .args(["--seed", &seed.to_string()])
            .args(extra)
            .arg("--key")
            .arg(&key)
            .arg("--link")
            .arg(&link)
            .stdout(Stdio::null())
            .stderr(Stdio::null()),
        "mochi sim",
    );
    poll("the twin's pty and key", Duration::from_secs(20), || {
        std::fs::read_link(&link).is_ok() && key.exists()
    });
    SimPty {
        socket: dir.path().join("station.sock"),
        dir,
        sim,
        key,
        link,
        roster,
    }
}

impl SimPty {
    /// `mochi station --port` on the twin's pty with its key and roster and `extra`
    /// arguments; returns once it serves its socket.
    pub fn station(&self, extra: impl IntoIterator<Item = impl AsRef<OsStr>>) -> Proc {
        let st = Proc::spawn(
            station(self.dir.path(), extra)
                .arg("--port")
                .arg(&self.link)
                .arg("--key")
                .arg(&self.key)
                .arg("--roster")
                .arg(&self.roster),
            "mochi station",
        );
        wait_socket(&self.socket, Duration::from_secs(20));
        st
    }
}

/// A client of the station on `socket`, introduced as `name`.
pub async fn connect(socket: &Path, name: &str) -> Client {
    let (c, _n) = Client::connect(socket).await.expect("connect");
    c.hello(name).await.expect("hello");
    c
}

/// Poll the station's snapshot until `f` holds; fails with `what` (and the links) after
/// `secs`.
pub async fn wait_for(
    c: &Client,
    secs: u64,
    what: &str,
    mut f: impl FnMut(&SwarmSnapshot) -> bool,
) -> SwarmSnapshot {
    let t = Instant::now();
    loop {
        let s = c.snapshot().await.expect("snapshot");
        if f(&s) {
            return s;
        }
        assert!(
            t.elapsed() < Duration::from_secs(secs),
            "{what}: not within {secs} s: {:#?}",
            s.links
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// `mochi blimp status --json` shows `n` blimps, each past booting and arming.
pub fn booted(json: &str, n: usize) -> bool {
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

/// Run `status()` (a `mochi blimp status --json` command) until it shows `n` booted blimps
/// (flash writes are refused while arming); fails after a minute.
pub fn wait_booted(n: usize, mut status: impl FnMut() -> Command) {
    let t = Instant::now();
    loop {
        let out = status().output().expect("mochi blimp status");
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        if booted(&text, n) {
            return;
        }
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "blimps never became ready:\n{text}"
        );
        std::thread::sleep(Duration::from_millis(250));
    }
}

/// The one recording in `rec`, once it exists (a second file fails: one file per run).
pub fn recording(rec: &Path, within: Duration) -> PathBuf {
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
pub fn wait_flushes(path: &Path, n: usize, within: Duration) {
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
