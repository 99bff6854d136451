//! The Python package's tests (`python/tests`, pytest) against this build's `mochi`.
//!
//! They need python3 with pytest and the analysis extra's packages (pandas, mcap,
//! matplotlib; `.ci/requirements.txt`). Where those are missing the test prints why and
//! passes, except under CI (`MOCHI_CI=1`), where a missing tool, a pytest run that collected
//! no test (exit code 5) or any skipped pytest test is a failure. `MOCHI_PYTHON` chooses the
//! interpreter (default `python3`).

use std::path::{Path, PathBuf};
use std::process::Command;

fn under_ci() -> bool {
    std::env::var("MOCHI_CI").as_deref() == Ok("1")
}

fn python() -> String {
    std::env::var("MOCHI_PYTHON").unwrap_or_else(|_| "python3".into())
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Why the Python tests cannot run here, if they cannot.
fn missing_tools(python: &str) -> Option<String> {
    let probe = Command::new(python)
        .args(["-c", "import pytest, pandas, mcap, matplotlib"])
        .output();
    match probe {
        Err(e) => Some(format!("{python} cannot be started: {e}")),
        Ok(o) if !o.status.success() => Some(format!(
            "{python} lacks a test dependency (pip install -r .ci/requirements.txt): {}",
            String::from_utf8_lossy(&o.stderr).trim()
        )),
        Ok(_) => None,
    }
}

/// The count before `word` in pytest's closing line (`3 passed, 1 skipped in 2.0s`).
fn summary_count(output: &str, word: &str) -> u32 {
    let closing = |l: &&str| {
        [" passed", " failed", " skipped", "no tests ran"]
            .iter()
            .any(|k| l.contains(k))
    };
    let Some(last) = output.lines().rev().find(closing) else {
        return 0;
    };
    let words: Vec<&str> = last
        .split(|c: char| c == ',' || c.is_whitespace() || c == '=')
        .filter(|w| !w.is_empty())
        .collect();
    words
        .windows(2)
        .find(|w| w[1].starts_with(word))
        .and_then(|w| w[0].parse().ok())
        .unwrap_or(0)
}

#[test]
fn the_python_package_passes_its_tests_against_this_station() {
    let py = python();
    if let Some(why) = missing_tools(&py) {
        assert!(
            !under_ci(),
            "{why}: under CI .ci/run installs .ci/requirements.txt"
        );
        println!("SKIP: {why}; the Python package's tests did not run");
        return;
    }
    let out = Command::new(&py)
        .args([
            "-m",
            "pytest",
            "-q",
            "-rs",
            "-p",
            "no:cacheprovider",
            "python/tests",
        ])
        .current_dir(repo())
        .env("MOCHI_BIN", env!("CARGO_BIN_EXE_mochi"))
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .output()
        .expect("run pytest");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{text}");
    match out.status.code() {
        Some(0) => {}
        Some(5) => panic!("pytest collected no test in python/tests:\n{text}"),
        other => panic!("pytest failed ({other:?}):\n{text}"),
    }
    let skipped = summary_count(&text, "skipped");
    assert!(
        !(under_ci() && skipped > 0),
        "{skipped} Python tests skipped under CI:\n{text}"
    );
    assert!(
        summary_count(&text, "passed") > 0,
        "no Python test passed:\n{text}"
    );
}

#[test]
fn pytest_closing_lines_are_read_for_skips() {
    let out = "....s\nSKIPPED [1] python/tests/test_schema.py:30: missing\n4 passed, 1 skipped in 2.50s\n";
    assert_eq!(summary_count(out, "skipped"), 1);
    assert_eq!(summary_count(out, "passed"), 4);
    assert_eq!(summary_count("12 passed in 0.1s\n", "skipped"), 0);
    assert_eq!(
        summary_count("1 failed, 2 passed, 3 skipped in 1s", "failed"),
        1
    );
}
