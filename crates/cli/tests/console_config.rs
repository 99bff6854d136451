//! `mochi console --config FILE`: a gamepad layout with a mistake stops the console before
//! it takes the terminal, naming the file and line; a missing file is named too.

#![allow(clippy::unwrap_used)]

use std::process::Command;

fn console(config: &std::path::Path, dir: &std::path::Path) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_mochi"))
        .arg("console")
        .arg("--gamepad")
        .arg("--config")
        .arg(config)
        .arg("--socket")
        .arg(dir.join("none.sock"))
        .arg("--log")
        .arg(dir.join("console.log"))
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_bad_gamepad_layout_names_its_file_and_line_before_the_console_opens() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("console.toml");
    std::fs::write(
        &bad,
        "[gamepad]\n\n[[gamepad.layout]]\nname = \"mine\"\nleft_y = \"-ABS_Y\"\nright_x = \"ABS_RUDER\"\n",
    )
    .unwrap();
    let (ok, err) = console(&bad, dir.path());
    assert!(!ok);
    assert!(
        err.contains(&format!("{}:6: unknown axis `ABS_RUDER`", bad.display())),
        "{err}"
    );
    let (ok, err) = console(&dir.path().join("missing.toml"), dir.path());
    assert!(!ok);
    assert!(err.contains("missing.toml"), "{err}");
}
