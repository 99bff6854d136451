//! The console on an original MochiSwarm transceiver, end to end (#11 "done when"):
//! `mochi station --legacy --port <pty>` where the pty's other side is the byte-exact fake of
//! the original transceiver and its Arduino blimps (`mochi_legacy::fake`, run in this test
//! process), and `mochi console --socket S` under tmux. Asserted: the blimps are listed with
//! their telemetry and honestly marked (no lease, no confirmations); Manual driving reaches
//! the fake as the original expects (mode 1, height and yaw increments that its firmware
//! multiplies by 5); a parameter edited in the console reaches the fake blimp as a 0x68
//! preference message under the original's key. Every wait polls with a deadline.

#![allow(clippy::unwrap_used)]

mod console_common;
mod station_common;

use std::os::fd::AsFd;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use console_common::{Tmux, have_tmux, row};
use mochi_legacy::codec::{LegacyTelemetry, PREF_MAGIC, PrefValue, op, parse_pref_message};
use mochi_legacy::fake::{FakeBlimp, FakeRig, FakeTransceiver, serve};
use mochi_proto::ids::Mac;
use station_common::{Proc, mochi_bin as mochi, wait_socket};

const TRANSCEIVER: Mac = Mac([0x34, 0x85, 0x18, 0, 0, 0x99]);
const B1: Mac = Mac([0xdc, 0xda, 0x0c, 0, 0, 1]);
const B2: Mac = Mac([0xdc, 0xda, 0x0c, 0, 0, 2]);
const HEIGHT: f32 = 2.0;
const YAW: f32 = 0.5;

fn mac_text(m: Mac) -> String {
    m.0.iter()
        .map(|b| format!("{b:02x}"))
        .collect::<Vec<_>>()
        .join(":")
}

/// Poll `f` on the fake rig until it holds, or fail saying `what` after `secs`.
fn until(rig: &Arc<Mutex<FakeRig>>, what: &str, secs: u64, f: impl Fn(&FakeRig) -> bool) {
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        if f(&rig.lock().unwrap()) {
            return;
        }
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Does the transceiver's serial input hold `needle`?
fn received(rig: &FakeRig, needle: &[u8]) -> bool {
    rig.transceiver
        .serial_in
        .windows(needle.len())
        .any(|w| w == needle)
}

#[test]
fn console_on_the_fake_original_transceiver() {
    if !have_tmux("the console-on-legacy e2e test") {
        return;
    }
    let dir = tempfile::tempdir().expect("a temporary folder");

    // The fake transceiver on the master side of a pty; the station opens the slave path as
    // it would open /dev/ttyUSB0. The slave is put in raw mode now (the boot banner must not
    // be echoed back as opcodes) and kept open, so the master never sees a hang-up while the
    // station (re)opens the port.
    let pty = nix::pty::openpty(None, None).expect("openpty");
    let mut tio = nix::sys::termios::tcgetattr(pty.slave.as_fd()).expect("tcgetattr");
    nix::sys::termios::cfmakeraw(&mut tio);
    nix::sys::termios::tcsetattr(pty.slave.as_fd(), nix::sys::termios::SetArg::TCSANOW, &tio)
        .expect("raw mode");
    let slave_path: PathBuf = std::fs::read_link(format!(
        "/proc/self/fd/{}",
        std::os::fd::AsRawFd::as_raw_fd(&pty.slave)
    ))
    .expect("the slave's path");
    let mut b1 = FakeBlimp::new(B1);
    b1.sample = LegacyTelemetry {
        height: HEIGHT,
        yaw: YAW,
        nicla_x: 120.0,
        nicla_y: 80.0,
        nicla_w: 30.0,
        battery: 3.9,
    };
    let rig = Arc::new(Mutex::new(FakeRig {
        transceiver: FakeTransceiver::new(TRANSCEIVER),
        blimps: vec![b1, FakeBlimp::new(B2)],
    }));
    let master = std::fs::File::from(pty.master);
    let rig2 = rig.clone();
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .expect("a runtime for the fake");
        rt.block_on(serve(
            tokio::fs::File::from_std(master),
            rig2,
            Duration::from_millis(333),
        ));
    });

    // The transceiver's slot is not cleared by reading it, so the driver takes 24 identical
    // bytes for the stale slot, not a new sample: a live blimp's camera reading moves.
    let rig3 = rig.clone();
    std::thread::spawn(move || {
        let mut w = 30.0;
        loop {
            std::thread::sleep(Duration::from_millis(150));
            w = if w == 30.0 { 31.0 } else { 30.0 };
            match rig3.lock() {
                Ok(mut r) => r.blimps[0].sample.nicla_w = w,
                Err(_) => return,
            }
        }
    });

    // The station on it.
    let roster = dir.path().join("swarm.toml");
    std::fs::write(
        &roster,
        format!(
            "swarm = 1\n[[blimp]]\nname = \"orig-1\"\nid = 1\nmac = \"{}\"\nchannel = 1\n\
             [[blimp]]\nname = \"orig-2\"\nid = 2\nmac = \"{}\"\nchannel = 1\n",
            mac_text(B1),
            mac_text(B2)
        ),
    )
    .expect("roster");
    let socket = dir.path().join("station.sock");
    let bin = mochi();
    let help = Command::new(&bin)
        .args(["station", "--help"])
        .output()
        .expect("mochi station --help");
    let mut station = Command::new(&bin);
    station
        .arg("station")
        .arg("--legacy")
        .arg("--port")
        .arg(&slave_path)
        .arg("--legacy-config")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/legacy.toml"
        ))
        .arg("--roster")
        .arg(&roster)
        .arg("--socket")
        .arg(&socket)
        .arg("--state-dir")
        .arg(dir.path().join("state"))
        .arg("--log-file")
        .arg(dir.path().join("station.log"));
    // Nothing to record here (the flag exists once the recorder is in).
    if String::from_utf8_lossy(&help.stdout).contains("--no-record") {
        station.arg("--no-record");
    }
    let _station = Proc::spawn(
        station.stdout(Stdio::null()).stderr(Stdio::null()),
        "mochi station --legacy",
    );
    wait_socket(&socket, Duration::from_secs(20));

    // The console under tmux.
    let t = Tmux::new("legacy");
    t.start(
        100,
        30,
        &format!(
            "{} console --socket {} --log {} --name console@legacy-test",
            bin.display(),
            socket.display(),
            dir.path().join("console.log").display()
        ),
    );

    // Both blimps listed, marked as unconfirmable; orig-1's telemetry shown (its height).
    let s = t.wait("the blimps and orig-1's telemetry", 30, |s| {
        row(s, "orig-1").contains("2.00") && row(s, "orig-2").contains("~legacy")
    });
    assert!(row(&s, "orig-1").contains("~legacy"), "{s}");
    assert!(
        s.contains("legacy:"),
        "the header names the legacy link: {s}"
    );
    // The peers were set up as the original ground station does.
    until(&rig, "both peers added", 5, |r| {
        r.transceiver.peers().contains(&B1) && r.transceiver.peers().contains(&B2)
    });

    // Select orig-1: the focus pane lists what its link cannot do.
    t.keys(&["1", "Enter"]);
    t.wait("orig-1's limits in the focus pane", 10, |s| {
        s.contains("no lease") && s.contains("no confirm") && s.contains("≤ 3 Hz")
    });

    // Manual: sent, never confirmed; then two height steps and one yaw step.
    t.keys(&["m"]);
    t.wait("orig-1 held by this console, unconfirmable", 10, |s| {
        row(s, "orig-1").contains("you ~") && s.contains("MANUAL h_sp 2.00")
    });
    t.keys(&["+", "+", ","]);
    t.wait("the setpoints on screen", 10, |s| {
        s.contains("MANUAL h_sp 2.20") && s.contains("yaw_sp 39°")
    });
    // The original firmware sets z_sp = z + 5·v[2] and yaw_sp = yaw + 5·v[4] in mode 1: the
    // console's absolute setpoints arrive as increments a fifth of the error.
    until(&rig, "mode-1 vectors that move the setpoints", 10, |r| {
        let b = &r.blimps[0];
        let c = b.control.unwrap_or_default();
        c[0] == 1.0
            && (b.z_sp - 2.2).abs() < 1e-3
            && (b.yaw_sp - (YAW + 10f32.to_radians())).abs() < 1e-3
    });
    {
        let r = rig.lock().unwrap();
        let c = r.blimps[0].control.unwrap();
        assert!((c[2] - 0.2 / 5.0).abs() < 1e-4, "height increment: {c:?}");
        assert!(
            (c[4] - 10f32.to_radians() / 5.0).abs() < 1e-4,
            "yaw increment: {c:?}"
        );
        assert_eq!(c[6], 1.0, "feedback on for the driven blimp: {c:?}");
        // On the serial line: 'C', orig-1's MAC, then mode 1.0 as a little-endian float.
        let mut frame = vec![op::CONTROL];
        frame.extend_from_slice(&B1.0);
        frame.extend_from_slice(&1.0f32.to_le_bytes());
        assert!(received(&r, &frame), "a mode-1 C frame to orig-1");
        assert!(
            r.blimps[1].controls.iter().all(|c| c[0] != 1.0),
            "orig-2 was not driven"
        );
    }

    // Hand it back before editing: the original's autonomous sequence (3, then 2).
    t.keys(&["a"]);
    t.wait("orig-1 handed back", 10, |s| {
        !s.contains("MANUAL h_sp") && !row(s, "orig-1").contains("you")
    });

    // A preference: z_en (the original's key zEn) set to false in the parameters pane.
    t.keys(&["Tab"]);
    t.wait("the parameters pane, without read-back", 10, |s| {
        s.contains("read-back unavailable") && s.lines().any(|l| l.starts_with("z_en"))
    });
    t.keys(&["Enter"]);
    t.wait("the editor", 5, |s| s.contains("edit parameter"));
    t.keys(&["BSpace", "BSpace", "BSpace", "BSpace", "BSpace"]);
    t.type_text("false");
    t.keys(&["Enter"]);
    t.wait("z_en staged", 5, |s| s.contains("1 staged"));
    t.keys(&["c"]);
    t.wait("the commit question", 5, |s| {
        s.contains("commit parameters")
    });
    t.keys(&["y"]);
    until(&rig, "zEn = false in orig-1's flash", 15, |r| {
        r.blimps[0].nvs.get("zEn") == Some(&PrefValue::Bool(false))
    });
    {
        let r = rig.lock().unwrap();
        // On the serial line: 'D', orig-1's MAC, then the 0x68 message with the mapped key.
        let mut head = vec![op::PREF];
        head.extend_from_slice(&B1.0);
        head.push(PREF_MAGIC);
        let i = r
            .transceiver
            .serial_in
            .windows(head.len())
            .position(|w| w == head.as_slice())
            .expect("a D frame to orig-1 with a 0x68 message");
        let msg = &r.transceiver.serial_in[i + 7..];
        let (key, value) = parse_pref_message(msg).expect("a preference message");
        assert_eq!((key.as_str(), value), ("zEn", PrefValue::Bool(false)));
        assert!(r.blimps[1].nvs.is_empty(), "only orig-1 was pushed");
    }

    // Close the results (any key), then quit: nothing held, no question. (Not in one go: a
    // terminal reads Esc followed at once by q as Alt-q.)
    t.wait("the push results", 10, |s| s.contains("any key closes"));
    t.keys(&["Escape"]);
    t.wait("the results closed", 5, |s| !s.contains("any key closes"));
    t.keys(&["q"]);
    t.wait_gone(10);
}
