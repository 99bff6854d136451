//! End-to-end tests of `mochi keygen` and `mochi decode` through the real binary.

#![allow(clippy::unwrap_used)]

use std::os::unix::fs::PermissionsExt;
use std::process::{Command, Output};

use mochi_proto::auth::{self, Key};
use mochi_proto::frame;
use mochi_proto::ids::Mac;
use mochi_proto::radio::{Body, FlightState, Header, Heartbeat, Mode};
use mochi_proto::serial::DongleToHost;

fn mochi() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mochi"))
}

/// Run `cmd`, asserting it succeeds (its stderr in the failure); its output.
fn run_ok(cmd: &mut Command) -> Output {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

#[test]
fn keygen_writes_0600_and_refuses_to_overwrite() {
    let dir = tempfile::tempdir().unwrap();
    let key = dir.path().join("cfg").join("swarm.key");
    run_ok(mochi().arg("keygen").arg("--key").arg(&key));
    let mode = std::fs::metadata(&key).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600);
    let first = std::fs::read_to_string(&key).unwrap();
    assert_eq!(first.trim().len(), 64);

    let again = mochi()
        .arg("keygen")
        .arg("--key")
        .arg(&key)
        .output()
        .unwrap();
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
    assert_eq!(
        std::fs::read_to_string(&key).unwrap(),
        first,
        "key unchanged"
    );

    let forced = mochi()
        .args(["keygen", "--force", "--key"])
        .arg(&key)
        .output()
        .unwrap();
    assert!(forced.status.success());
    assert_ne!(std::fs::read_to_string(&key).unwrap(), first);
}

#[test]
fn keygen_default_path_follows_xdg_config_home() {
    let dir = tempfile::tempdir().unwrap();
    let out = mochi()
        .arg("keygen")
        .env("XDG_CONFIG_HOME", dir.path())
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(dir.path().join("mochi/swarm.key").exists());
}

fn heartbeat_frame(key: &Key, counter: u32) -> Vec<u8> {
    let hb = Heartbeat {
        mode: Mode::Auto,
        state: FlightState::RandomWalk,
        battery_mv: 3950,
        schema_hash: 1,
        active_hash: 2,
        stored_hash: 2,
        rx: 10,
        tx: 20,
        drops: 0,
        uptime_ms: 12_345,
        faults: 0,
    };
    let h = Header::new(1, 7, 0, 3, counter);
    let mut radio = [0u8; 250];
    let n = auth::seal(key, &h, &Body::Heartbeat(hb), &mut radio).unwrap();
    let msg = DongleToHost::Received {
        src: Mac([0x24, 0x6f, 0x28, 0, 0, 7]),
        rssi: -51,
        payload: heapless::Vec::from_slice(&radio[..n]).unwrap(),
    };
    let mut buf = [0u8; frame::MAX_FRAME];
    let n = frame::encode(&msg, &mut buf).unwrap();
    buf[..n].to_vec()
}

/// A capture as `cat /dev/ttyACM0 > capture.bin` would give: frames, line noise, a damaged
/// frame, and a cut at the end.
fn capture(key: &Key) -> Vec<u8> {
    let mut s = Vec::new();
    let mut buf = [0u8; frame::MAX_FRAME];
    let n = frame::encode(&DongleToHost::Pong { nonce: 42 }, &mut buf).unwrap();
    s.extend_from_slice(&buf[..n]);
    s.extend_from_slice(&heartbeat_frame(key, 1));
    s.extend_from_slice(b"\x13\x37noise\x00");
    let mut damaged = heartbeat_frame(key, 2);
    damaged[10] ^= 0xff;
    s.extend_from_slice(&damaged);
    s.extend_from_slice(&heartbeat_frame(key, 3));
    s.extend_from_slice(&heartbeat_frame(key, 4)[..20]);
    s
}

#[test]
fn decode_prints_each_frame_and_each_error_one_per_line() {
    let dir = tempfile::tempdir().unwrap();
    let key = Key([9; 32]);
    let path = dir.path().join("capture.bin");
    std::fs::write(&path, capture(&key)).unwrap();
    let out = mochi().arg("decode").arg(&path).output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 6, "{text}");
    assert!(lines[0].starts_with("@0 Pong"), "{}", lines[0]);
    assert!(lines[1].contains("Received") && lines[1].contains("\"rssi\":-51"));
    assert!(lines[2].contains("error"), "noise reported: {}", lines[2]);
    assert!(
        lines[3].contains("error") && lines[3].contains("CRC"),
        "{}",
        lines[3]
    );
    assert!(lines[4].contains("Received"));
    assert!(lines[5].contains("incomplete"));
}

#[test]
fn decode_with_key_authenticates_the_radio_frames_and_json_is_one_object_per_line() {
    let dir = tempfile::tempdir().unwrap();
    let key = Key([9; 32]);
    let key_path = dir.path().join("swarm.key");
    mochi_link::keyfile::write(&key_path, &key.0, false).unwrap();
    let path = dir.path().join("capture.bin");
    std::fs::write(&path, capture(&key)).unwrap();
    let out = run_ok(
        mochi()
            .args(["decode", "--json", "--key"])
            .arg(&key_path)
            .arg(&path),
    );
    let objs: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(objs.len(), 6);
    assert_eq!(objs[1]["type"], "Received");
    assert_eq!(objs[1]["radio"]["authentic"], true);
    assert!(
        objs[1]["radio"]["body"]
            .as_str()
            .unwrap()
            .contains("RandomWalk")
    );
    assert_eq!(objs[3]["error"], "BadCrc");

    // With the wrong key the radio frames are reported as not authentic, not decoded.
    let wrong = dir.path().join("wrong.key");
    mochi_link::keyfile::write(&wrong, &[1; 32], false).unwrap();
    let out = mochi()
        .args(["decode", "--json", "--key"])
        .arg(&wrong)
        .arg(&path)
        .output()
        .unwrap();
    let first: serde_json::Value = serde_json::from_str(
        String::from_utf8(out.stdout)
            .unwrap()
            .lines()
            .nth(1)
            .unwrap(),
    )
    .unwrap();
    assert_eq!(first["radio"]["error"], "BadTag");
}

#[test]
fn decode_reads_stdin_and_a_missing_file_is_a_clear_error() {
    use std::io::Write;
    let mut child = mochi()
        .args(["decode", "--from", "dongle"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut buf = [0u8; frame::MAX_FRAME];
    let n = frame::encode(&DongleToHost::Pong { nonce: 5 }, &mut buf).unwrap();
    child.stdin.take().unwrap().write_all(&buf[..n]).unwrap();
    let out = child.wait_with_output().unwrap();
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.starts_with("@0 Pong") && text.contains("\"nonce\":5"),
        "{text}"
    );

    let out = mochi()
        .args(["decode", "/no/such/capture.bin"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/no/such/capture.bin"));
}
