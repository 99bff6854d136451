"""The example scripts, run as a user runs them, against real stations and recordings."""

from __future__ import annotations

import csv
import os
import subprocess
import sys

from conftest import PY, REPO

EXAMPLES = PY / "examples"


def run(args, cwd, timeout=180):
    env = dict(os.environ, PYTHONPATH=str(PY / "src"))
    return subprocess.run(
        [sys.executable, *map(str, args)], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )


def test_push_and_watch_pushes_to_every_blimp_and_prints_telemetry(sim, tmp_path):
    out = run([EXAMPLES / "push_and_watch.py", sim.socket], tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    for k in range(1, 5):
        assert f"push mochi-{k:02} committed" in out.stdout, out.stdout
        assert f"telemetry mochi-{k:02} " in out.stdout, out.stdout
    assert sum(1 for l in out.stdout.splitlines() if l.startswith("telemetry ")) == 12


def test_push_and_watch_finds_the_socket_through_mochi_socket(sim, tmp_path):
    env_run = dict(os.environ, PYTHONPATH=str(PY / "src"), MOCHI_SOCKET=str(sim.socket))
    out = subprocess.run(
        [sys.executable, str(EXAMPLES / "push_and_watch.py")],
        cwd=tmp_path,
        env=env_run,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_sweep_pushes_three_profiles_and_keeps_each_ones_telemetry(sim, tmp_path):
    profiles = [REPO / "config" / "params" / f"{p}.toml" for p in ("default", "orange", "bicopter")]
    out = run([EXAMPLES / "sweep.py", "--socket", sim.socket, "--seconds", "2", "--out", tmp_path / "sw", *profiles], tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    for p in ("default", "orange", "bicopter"):
        assert f"== {p} " in out.stdout
        for k in range(1, 5):
            with open(tmp_path / "sw" / p / f"mochi-{k:02}.csv") as f:
                rows = list(csv.DictReader(f))
            assert len(rows) > 5, (p, k)
            assert float(rows[-1]["t_ms"]) > float(rows[0]["t_ms"])
    # The profiles went back to the defaults for the tests after this one.
    run([EXAMPLES / "sweep.py", "--socket", sim.socket, "--seconds", "0", "--out", tmp_path / "x", profiles[0]], tmp_path)


def test_plot_heights_writes_a_png_of_every_blimp(finished_recording, tmp_path):
    png = tmp_path / "heights.png"
    out = run([EXAMPLES / "plot_heights.py", finished_recording, png], tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    assert "4 blimps" in out.stdout  # mochi-01…03 and the third one's MAC from before its adoption


def test_plot_heights_on_a_killed_recording_warns_and_plots(killed_recording, tmp_path):
    png = tmp_path / "killed.png"
    out = run([EXAMPLES / "plot_heights.py", killed_recording, png], tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "unfinished recording" in out.stderr and "recovered" in out.stderr
    assert png.exists()
