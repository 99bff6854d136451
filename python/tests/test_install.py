"""``pip install ./python`` into a fresh venv, then the docs/api.md example from it."""

from __future__ import annotations

import shutil
import subprocess
import sys

from conftest import PY


def test_the_package_installs_into_a_fresh_venv_and_its_example_runs(sim, tmp_path):
    src = tmp_path / "python"
    shutil.copytree(PY, src, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__", "tests"))
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    pip = subprocess.run(
        [str(py), "-m", "pip", "install", "-q", str(src)], capture_output=True, text=True, timeout=300
    )
    if pip.returncode != 0:  # no index reachable: build with the venv's own setuptools
        retry = [str(py), "-m", "pip", "install", "-q", "--no-build-isolation", str(src)]
        pip = subprocess.run(retry, capture_output=True, text=True, timeout=300)
    assert pip.returncode == 0, pip.stdout + pip.stderr
    where = subprocess.run(
        [str(py), "-c", "import mochi_swarm; print(mochi_swarm.__file__)"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert where.startswith(str(venv)), where
    out = subprocess.run(
        [str(py), str(src / "examples" / "push_and_watch.py"), str(sim.socket)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert "push mochi-01 committed" in out.stdout and "telemetry mochi-04 " in out.stdout
