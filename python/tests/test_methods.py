"""Every method of docs/api.md against a real ``mochi station --sim 4`` (and a replay station).

The last test checks that the tests above called every method of the table.
"""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Set

import pytest

import mochi_swarm
from mochi_swarm import (
    BadProfile,
    CommandResult,
    EventLevel,
    FlightState,
    LeaseHeld,
    LinkState,
    Mode,
    NeedsConfirm,
    NotHolder,
    Outcome,
    ParamKind,
    UnknownBlimp,
    Unsupported,
)
from mochi_swarm._methods import METHODS

from conftest import Sim, start_station, wait_until

CALLED: Set[str] = set()
BLIMPS = ["mochi-01", "mochi-02", "mochi-03", "mochi-04"]


@pytest.fixture(autouse=True)
def _record_calls(monkeypatch):
    for cls in (mochi_swarm.Station, mochi_swarm.AsyncStation):
        orig = cls._call

        def spy(self, method, params, result, _orig=orig):
            CALLED.add(method)
            return _orig(self, method, params, result)

        monkeypatch.setattr(cls, "_call", spy)


def test_station_info_and_hello(station, sim):
    info = station.info()
    assert info.version and info.proto_major >= 1
    assert info.roster == 4 and info.socket == str(sim.socket)
    hello = station.hello("pytest-renamed")
    assert hello.client
    assert station.info().client == hello.client


def test_snapshot_is_typed_with_enums(station):
    snap = station.snapshot()
    assert [b.name for b in snap.blimps] == BLIMPS
    assert all(isinstance(b.mode, Mode) and b.mode is not Mode.UNKNOWN for b in snap.blimps)
    assert all(isinstance(b.state, FlightState) and b.state is not FlightState.UNKNOWN for b in snap.blimps)
    assert snap.links and snap.links[0].state is LinkState.UP and snap.links[0].capabilities.transmit
    assert snap.recording is not None and snap.recording.state == "recording"
    assert snap.blimp("mochi-02") is snap.blimps[1] and snap.blimp("2") is snap.blimps[1]
    assert snap.blimps[0].telemetry is not None and isinstance(snap.blimps[0].telemetry.height, float)


def test_subscription_yields_snapshots_and_events_with_drop_counts(station):
    with station.subscribe(rate_hz=10, events=True) as sub:
        snaps = []
        for item in sub:
            if isinstance(item, mochi_swarm.SwarmSnapshot):
                snaps.append(item)
            if len(snaps) == 6:
                break
        ts = [s.t_ms for s in snaps]
        assert ts == sorted(ts) and ts[0] < ts[-1]
        assert sub.station_drops is not None and sub.station_drops.api >= 0
        assert sub.local_dropped == 0
        sub_id = sub.id
    assert station.unsubscribe(sub_id) is False  # closing unsubscribed it already


def test_events_arrive_on_a_subscription(station):
    with station.subscribe(rate_hz=0, events=True) as sub:
        station.manual_take("mochi-04")
        station.manual_release("mochi-04")
        kinds = []
        for item in sub:
            assert isinstance(item, mochi_swarm.Event)
            assert isinstance(item.level, EventLevel) and item.level is not EventLevel.UNKNOWN
            kinds.append((item.kind, item.blimp))
            if len(kinds) == 2:
                break
        assert kinds == [("manual_take", "mochi-04"), ("manual_end", "mochi-04")]


def test_series_and_events(station):
    pts = station.series("mochi-01", since_ms=0)
    assert len(pts) > 3 and pts[0].t_ms < pts[-1].t_ms
    assert isinstance(pts[-1].height, float) and len(pts[-1].actuators) == 4
    rates = station.series("mochi-01", since_ms=0, fields=["vz", "yaw_rate"])
    assert rates and set(rates[-1].values) == {"vz", "yaw_rate"}
    assert all(isinstance(v, float) for v in rates[-1].values.values())
    assert pts[-1].values == {}
    later = station.series("mochi-01", since_ms=pts[-1].t_ms)
    assert all(p.t_ms > pts[-1].t_ms for p in later)
    events = station.events(since_ms=0)
    assert events and all(isinstance(e, mochi_swarm.Event) for e in events)
    assert any(e.blimp == "mochi-01" for e in events)


def test_modes_stop_and_land(station):
    (r,) = station.set_mode("mochi-02", Mode.STOP)
    assert isinstance(r, CommandResult) and r.confirmed and r.blimp == "mochi-02"
    wait_until("mochi-02 in stop", 10, lambda: station.snapshot().blimp("mochi-02").mode is Mode.STOP)
    assert station.set_mode("mochi-02", "auto")[0].confirmed
    assert station.stop("mochi-03")[0].confirmed
    landed = station.land("mochi-03")
    assert [x.blimp for x in landed] == ["mochi-03"] and landed[0].confirmed
    assert station.set_mode("mochi-03", "auto")[0].confirmed
    with pytest.raises(UnknownBlimp):
        station.set_mode("mochi-99", "auto")
    with pytest.raises(mochi_swarm.InvalidParams):
        station.set_mode("mochi-02", "hover")


def test_service_needs_confirm(station):
    with pytest.raises(NeedsConfirm):
        station.service("mochi-04", "esc_calibrate", confirm=False)
    station.stop("mochi-04")
    (r,) = station.service("mochi-04", "actuator_test", confirm=True, index=0, level=0.1, ms=200)
    assert isinstance(r, CommandResult) and r.blimp == "mochi-04"
    wait_until(
        "mochi-04 out of service",
        20,
        lambda: station.snapshot().blimp("mochi-04").state is not FlightState.SERVICE,
        every=0.25,
    )
    assert station.set_mode("mochi-04", "auto")[0].confirmed


def test_manual_take_input_release_and_the_lease_holder(station, sim):
    taken = station.manual_take("mochi-01")
    assert taken.confirmed
    assert station.manual_input("mochi-01", height=1.5, yaw=0.0, forward=0.0, aux=0.0) is True
    lease = station.snapshot().blimp("mochi-01").lease
    assert lease is not None and lease.holder == station.info().client
    with sim.client("intruder") as other:
        with pytest.raises(LeaseHeld) as e:
            other.manual_take("mochi-01")
        assert e.value.holder == station.info().client
        with pytest.raises(LeaseHeld):
            other.manual_input("mochi-01", height=1.0, yaw=0.0, forward=0.0)
    assert station.manual_release("mochi-01", mode="auto").confirmed
    with pytest.raises(NotHolder):
        station.manual_release("mochi-01")


def test_parameter_table_get_set_push_diff_revert(station, tmp_path):
    table = station.param_list()
    kpz = next(p for p in table if p.name == "kpz")
    assert kpz.type is ParamKind.F32 and kpz.unit == "1/m"
    assert all(p.type is not ParamKind.UNKNOWN for p in table)

    seen = []
    with station.on_progress(seen.append):
        rep = station.param_set({"kpz": 1.05}, blimps="all", commit=False)
    assert rep.all_ok and {r.outcome for r in rep.results} == {Outcome.APPLIED}
    assert {p.blimp for p in seen} == set(BLIMPS) and seen[-1].done <= seen[-1].total == 4
    got = station.param_get(blimps=["mochi-01", "mochi-02"], names=["kpz"])
    assert [g.blimp for g in got] == ["mochi-01", "mochi-02"]
    assert all(abs(g.values()["kpz"] - 1.05) < 1e-6 for g in got)

    profile = tmp_path / "gentle.toml"
    profile.write_text("kpz = 0.95\nkdz = 1.1\n")
    rep = station.push_profile(profile, blimps="mochi-01,mochi-02")
    assert [r.blimp for r in rep.results] == ["mochi-01", "mochi-02"], rep.table()
    assert rep.all_ok, rep.table()
    assert "mochi-01" in rep.table() and "committed" in rep.table()

    diffs = station.param_diff(blimps="mochi-01")
    assert {d.name for d in diffs} >= {"kpz", "kdz"}
    against = station.param_diff(blimps="mochi-01", profile=profile.read_text(), path=str(profile))
    assert not [d for d in against if d.name in ("kpz", "kdz")]

    bad = tmp_path / "bad.toml"
    bad.write_text("kpz = 0.9\nno_such_param = 1\n")
    with pytest.raises(BadProfile) as e:
        station.push_profile(bad)
    assert any(f"{bad}:2" in x for x in e.value.errors), e.value.errors

    rep = station.param_revert(to="default", blimps=["mochi-01", "mochi-02"], commit=True)
    assert rep.all_ok, rep.table()
    assert not [d for d in station.param_diff(blimps="mochi-01") if d.name in ("kpz", "kdz")]


def test_roster(station):
    roster = station.roster_list()
    assert [r.name for r in roster] == BLIMPS and roster[0].mac == "02:4d:42:00:00:00"
    with pytest.raises(UnknownBlimp):
        station.roster_add("02:4d:42:00:00:7f", name="ghost")


def test_replay_methods_are_refused_on_a_live_station(station):
    with pytest.raises(Unsupported):
        station.replay_status()


def test_the_asyncio_client_overlaps_calls_and_iterates_a_subscription(sim):
    async def main():
        async with await mochi_swarm.AsyncStation.connect(sim.socket, name="pytest-async") as st:
            info, snap, params = await asyncio.gather(st.info(), st.snapshot(), st.param_get(names=["kpz"]))
            assert info.client and len(snap.blimps) == 4 and len(params) == 4
            sub = await st.subscribe(rate_hz=20)
            ts = []
            async for s in sub:
                ts.append(s.t_ms)
                if len(ts) == 6:
                    break
            assert ts == sorted(ts) and ts[0] < ts[-1] and sub.station_drops is not None
            await sub.close()
            with pytest.raises(UnknownBlimp):
                await st.stop("mochi-99")
            async with st.manual("mochi-02") as m:
                await m.input(height=1.2)
            assert (await st.snapshot()).blimp("mochi-02").lease is None

    asyncio.run(main())


def test_estop_all_and_release(station):
    rep = station.estop_all()
    assert sorted(rep.confirmed) == BLIMPS and not rep.unreachable and rep.burst > 0
    assert station.snapshot().estop_latched
    with pytest.raises(NeedsConfirm):
        station.estop_release(confirm=False)
    released = station.estop_release(confirm=True)
    assert sorted(r.blimp for r in released) == BLIMPS
    assert not station.snapshot().estop_latched


@pytest.fixture(scope="module")
def replay(killed_recording: Path, tmp_path_factory) -> Sim:
    s = start_station(tmp_path_factory.mktemp("replay"), 0, wait_boot=False, replay=killed_recording)
    yield s
    s.stop()


def test_replay_status_pause_speed_seek(replay):
    with replay.client() as st:
        status = st.replay_status()
        assert status.file.endswith(".mcap") and status.duration_ms > 0 and not status.indexed
        assert st.replay_pause(True).paused
        assert st.replay_speed(4.0).speed == 4.0
        at = st.replay_seek(t_ms=status.duration_ms // 2)
        assert abs(at.position_ms - status.duration_ms // 2) < 1000
        assert not st.replay_pause(False).paused
        with pytest.raises(Unsupported):
            st.stop("mochi-01")


def test_every_method_of_the_table_was_called():
    missing = sorted(set(METHODS) - CALLED)
    assert not missing, f"methods no test called: {missing}"
