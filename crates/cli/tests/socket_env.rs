//! Every client honours `MOCHI_SOCKET`, and an error is printed once (not its cause again).

mod station_common;

use station_common::mochi_cmd;

#[test]
fn every_client_uses_mochi_socket_and_says_each_error_once() {
    let dir = tempfile::tempdir().expect("tempdir");
    let sock = dir.path().join("nobody-here.sock");
    for args in [
        &["blimp", "status"][..],
        &["param", "list"][..],
        &["roster", "list"][..],
    ] {
        let out = mochi_cmd()
            .args(args)
            .env("MOCHI_SOCKET", &sock)
            .output()
            .expect("run mochi");
        assert!(
            !out.status.success(),
            "{args:?} without a station succeeded"
        );
        let err = String::from_utf8_lossy(&out.stderr);
        let path = sock.display().to_string();
        assert_eq!(
            err.matches(&path).count(),
            1,
            "{args:?}: the socket of MOCHI_SOCKET, named once: {err}"
        );
        assert_eq!(
            err.matches("cannot connect").count(),
            1,
            "{args:?}: the error once: {err}"
        );
        assert_eq!(
            err.matches("No such file or directory").count(),
            1,
            "{args:?}: its cause once: {err}"
        );
    }
}
