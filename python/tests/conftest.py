"""Fixtures: real ``mochi station --sim N`` processes on sockets in temporary folders.

The binary is ``$MOCHI_BIN``, else ``target/debug/mochi`` of this repository (build it with
``cargo build -p mochi``). The package under test is the one in ``python/src`` (put first on
``sys.path`` here), so an older installed copy is never what runs.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator, List, Optional

import pytest

PY = Path(__file__).resolve().parents[1]
REPO = PY.parent
sys.path.insert(0, str(PY / "src"))

import mochi_swarm  # noqa: E402


def mochi_bin() -> Path:
    env = os.environ.get("MOCHI_BIN")
    p = Path(env).resolve() if env else REPO / "target" / "debug" / "mochi"
    if not p.exists():
        pytest.exit(f"no mochi binary at {p}: run `cargo build -p mochi` or set MOCHI_BIN", returncode=3)
    return p


def wait_until(what: str, within: float, ok: Callable[[], bool], every: float = 0.1) -> None:
    """Poll ``ok`` until it holds; fail naming ``what`` after ``within`` seconds."""
    deadline = time.monotonic() + within
    while not ok():
        if time.monotonic() > deadline:
            pytest.fail(f"{what}: not within {within} s")
        time.sleep(every)


def connectable(path: Path) -> bool:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        s.connect(str(path))
        return True
    except OSError:
        return False
    finally:
        s.close()


@dataclass
class Sim:
    """A running station on the twin."""

    dir: Path
    socket: Path
    record_dir: Path
    proc: subprocess.Popen
    blimps: int

    def client(self, name: str = "pytest", timeout: float = 60.0) -> mochi_swarm.Station:
        return mochi_swarm.Station(self.socket, name=name, timeout=timeout)

    def recording(self) -> Optional[Path]:
        files = sorted(self.record_dir.glob("*.mcap"))
        return files[0] if files else None

    def stop(self, sig: int = signal.SIGINT, within: float = 20.0) -> int:
        """Signal the station and wait for it to exit; its exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            return self.proc.wait(timeout=within)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            pytest.fail(f"the station did not exit within {within} s of signal {sig}")


def booted(st: mochi_swarm.Station, n: int) -> bool:
    snap = st.snapshot()
    return len(snap.blimps) == n and all(
        b.state not in (None, mochi_swarm.FlightState.BOOTING, mochi_swarm.FlightState.ARMING) for b in snap.blimps
    )


def start_station(
    tmp: Path, blimps: int, extra: List[str] = (), wait_boot: bool = True, replay: Optional[Path] = None
) -> Sim:
    """``mochi station --sim N`` (or ``--replay FILE``) in ``tmp``, once it serves its socket."""
    tmp.mkdir(parents=True, exist_ok=True)
    sock = tmp / "station.sock"
    rec = tmp / "rec"
    args = [str(mochi_bin()), "station"]
    args += ["--replay", str(replay)] if replay else ["--sim", str(blimps), "--speed", "2", "--record-dir", str(rec)]
    args += ["--socket", str(sock), "--state-dir", str(tmp / "state"), *extra]
    log = open(tmp / "station.log", "wb")
    proc = subprocess.Popen(args, cwd=tmp, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    sim = Sim(dir=tmp, socket=sock, record_dir=rec, proc=proc, blimps=blimps)
    try:
        wait_until(f"the station serving {sock}", 30, lambda: proc.poll() is None and connectable(sock))
        if wait_boot:
            with sim.client("pytest-boot") as st:
                wait_until(f"{blimps} booted blimps", 90, lambda: booted(st, blimps), every=0.25)
    except BaseException:
        proc.kill()
        proc.wait()
        raise
    return sim


@pytest.fixture(scope="session")
def sim(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Sim]:
    """The shared station: ``--sim 4``, blimps mochi-01…04, booted."""
    s = start_station(tmp_path_factory.mktemp("sim4"), 4)
    yield s
    s.stop()


@pytest.fixture()
def station(sim: Sim) -> Iterator[mochi_swarm.Station]:
    """A client of the shared station; afterwards every blimp is back in ``stop`` (as booted:
    parameters commit to flash only in a safe state)."""
    with sim.client() as st:
        yield st
        me = st.info().client
        for b in st.snapshot().blimps:
            if b.lease is not None and b.lease.holder == me:
                st.manual_release(b.label, mode="stop")
            else:
                st.set_mode(b.label, "stop")
        safe = (mochi_swarm.FlightState.DISARMED, mochi_swarm.FlightState.LANDED)
        states = lambda: [(b.label, str(b.mode), str(b.state), b.lease) for b in st.snapshot().blimps]  # noqa: E731
        try:
            wait_until("every blimp stopped", 30, lambda: all(b.state in safe for b in st.snapshot().blimps), 0.2)
        except BaseException:
            print("blimps:", states())
            raise


def wait_flushes(path: Path, n: int, within: float = 60.0) -> None:
    """Wait until ``path`` grew ``n`` times (each growth is a flush of whole chunks)."""
    state = {"last": 0, "grew": 0}

    def grew() -> bool:
        size = path.stat().st_size if path.exists() else 0
        if size > state["last"]:
            if state["last"] > 0:
                state["grew"] += 1
            state["last"] = size
        return state["grew"] >= n

    wait_until(f"{n} flushes of {path}", within, grew, every=0.05)


def roster_toml(n: int) -> str:
    """A roster of the twin's first ``n`` blimps, ``mochi-01``…, on channel 1."""
    out = "swarm = 1\n"
    for i in range(n):
        out += f'[[blimp]]\nname = "mochi-{i + 1:02}"\nid = {i + 1}\nmac = "02:4d:42:00:00:{i:02x}"\nchannel = 1\n'
    return out


@pytest.fixture(scope="session")
def killed_recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The recording of a ``--sim 2`` station killed with SIGKILL after a few flushes."""
    s = start_station(tmp_path_factory.mktemp("killed"), 2)
    wait_until("a recording file", 20, lambda: s.recording() is not None)
    path = s.recording()
    wait_flushes(path, 4)
    s.stop(signal.SIGKILL)
    return path


@pytest.fixture(scope="session")
def finished_recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A complete recording (SIGINT) of a ``--sim 3`` station whose roster lists two of its
    blimps: the third is adopted with ``roster.add``, and each blimp's mode is changed."""
    tmp = tmp_path_factory.mktemp("finished")
    tmp.mkdir(parents=True, exist_ok=True)
    (tmp / "swarm.toml").write_text(roster_toml(2))
    s = start_station(tmp, 3, extra=["--roster", str(tmp / "swarm.toml")])
    with s.client("pytest-rec") as st:
        entry = st.roster_add("02:4d:42:00:00:02", name="mochi-03")
        assert entry.name == "mochi-03"
        for b in ("mochi-01", "mochi-02", "mochi-03"):
            st.set_mode(b, "stop")
        wait_until("a recording file", 20, lambda: s.recording() is not None)
        wait_flushes(s.recording(), 2)
        for b in ("mochi-01", "mochi-02", "mochi-03"):
            st.set_mode(b, "auto")
        wait_flushes(s.recording(), 3)
    path = s.recording()
    assert s.stop() == 0
    return path
