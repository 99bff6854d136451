"""The Manual context manager hands the blimp back whatever ends the block."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest

import mochi_swarm
from mochi_swarm import LeaseHeld, Mode

from conftest import PY, wait_until


def held_by(station, blimp):
    lease = station.snapshot().blimp(blimp).lease
    return lease.holder if lease else None


def test_an_exception_in_the_block_still_hands_the_blimp_back(station):
    with pytest.raises(ZeroDivisionError):
        with station.manual("mochi-03") as m:
            assert m.taken.confirmed
            m.input(height=1.4, forward=0.1)
            assert held_by(station, "mochi-03") == station.info().client
            1 / 0
    assert m.released is not None and m.released.confirmed
    assert held_by(station, "mochi-03") is None
    wait_until("mochi-03 back in auto", 10, lambda: station.snapshot().blimp("mochi-03").mode is Mode.AUTO)


def test_keyboard_interrupt_in_the_block_hands_back_to_the_chosen_mode(station):
    with pytest.raises(KeyboardInterrupt):
        with station.manual("mochi-03", release_to="stop"):
            raise KeyboardInterrupt
    assert held_by(station, "mochi-03") is None
    wait_until("mochi-03 in stop", 10, lambda: station.snapshot().blimp("mochi-03").mode is Mode.STOP)


def test_a_held_blimp_refuses_a_second_manual_block_naming_the_holder(station, sim):
    with station.manual("mochi-03"):
        with sim.client("second") as other:
            with pytest.raises(LeaseHeld) as e:
                with other.manual("mochi-03"):
                    pass
            assert e.value.holder == station.info().client


SCRIPT = """
import sys, time
sys.path.insert(0, {src!r})
import mochi_swarm
st = mochi_swarm.Station({sock!r}, name="ctrl-c-script")
with st.manual("mochi-04", release_to="stop") as m:
    m.input(height=1.3)
    print("held", flush=True)
    while True:
        time.sleep(0.05)
"""


def test_ctrl_c_in_a_script_hands_the_blimp_back(station, sim):
    code = SCRIPT.format(src=str(PY / "src"), sock=str(sim.socket))
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "held", p.stderr.read()
        assert held_by(station, "mochi-04") == "ctrl-c-script"
        os.kill(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode != 0 and "KeyboardInterrupt" in err
    # Released by the script (to stop), not merely lapsed with the connection.
    wait_until("mochi-04 in stop", 10, lambda: station.snapshot().blimp("mochi-04").mode is Mode.STOP)
    assert held_by(station, "mochi-04") is None


def test_a_release_the_station_never_answers_does_not_hang_the_script(tmp_path):
    """A station that takes the release and never answers: the block's exception goes on
    after the bounded wait, with the timeout attached; without an exception it raises."""
    import socket as so
    import threading

    from mochi_swarm.client import Manual

    path = str(tmp_path / "silent.sock")
    srv = so.socket(so.AF_UNIX, so.SOCK_STREAM)
    srv.bind(path)
    srv.listen(1)
    got = []

    def serve():
        c, _ = srv.accept()
        with c:
            while True:
                data = c.recv(1 << 16)
                if not data:
                    return
                got.append(data)

    threading.Thread(target=serve, daemon=True).start()
    st = mochi_swarm.Station(path)
    m = Manual(st, "mochi-04", "stop")
    m.release_timeout = 0.3
    ki = KeyboardInterrupt()
    m.__exit__(KeyboardInterrupt, ki, None)
    assert isinstance(ki.release_error, TimeoutError)
    assert b"manual.release" in b"".join(got)
    assert st._sock.gettimeout() is None, "the station's own timeout is restored"
    with pytest.raises(TimeoutError):
        m.__exit__(None, None, None)
    st.close()
    srv.close()
