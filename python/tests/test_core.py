"""The sans-IO core and the typed results, without a station."""

from __future__ import annotations

import inspect
import json
import os

import pytest

import mochi_swarm
from mochi_swarm import _core, errors
from mochi_swarm._methods import METHODS, Methods
from mochi_swarm._session import Session, socket_path
from mochi_swarm.types import BlimpView, Mode, PushReport, SwarmSnapshot, decode


def line(obj) -> bytes:
    return json.dumps(obj).encode() + b"\n"


def test_requests_carry_increasing_ids_and_one_line_each():
    p = _core.Protocol()
    a, la = p.request("swarm.snapshot")
    b, lb = p.request("blimp.stop", {"blimp": "mochi-01"})
    assert (a, b) == (1, 2)
    assert la.endswith(b"\n") and la.count(b"\n") == 1
    assert json.loads(lb) == {"jsonrpc": "2.0", "id": 2, "method": "blimp.stop", "params": {"blimp": "mochi-01"}}


def test_a_request_longer_than_the_station_accepts_is_refused_before_sending():
    p = _core.Protocol()
    with pytest.raises(ValueError, match="longer than the station accepts"):
        p.request("param.push", {"blimps": ["all"], "profile": "x" * (_core.MAX_LINE + 1)})
    rid, _ = p.request("param.push", {"blimps": ["all"], "profile": "kpz = 1"})
    assert rid == 2


def test_lines_split_across_reads_are_joined_and_notifications_told_from_answers():
    p = _core.Protocol()
    data = line({"jsonrpc": "2.0", "id": 7, "result": {"a": 1}}) + line(
        {"jsonrpc": "2.0", "method": "param.progress", "params": {"op": 1}}
    )
    events = []
    for i in range(0, len(data), 5):  # five bytes at a time
        events += p.feed(data[i : i + 5])
    assert events == [_core.Response(id=7, result={"a": 1}), _core.Note(method="param.progress", params={"op": 1})]
    assert p.pending_bytes() == 0


def test_error_answers_become_the_exception_of_their_code_with_data():
    (r,) = _core.Protocol().feed(
        line({"jsonrpc": "2.0", "id": 3, "error": {"code": -32002, "message": "held", "data": {"holder": "gamepad"}}})
    )
    assert isinstance(r.error, errors.LeaseHeld)
    assert (r.error.code, r.error.message, r.error.holder) == (-32002, "held", "gamepad")
    (r,) = _core.Protocol().feed(
        line({"jsonrpc": "2.0", "id": 4, "error": {"code": -32007, "message": "bad", "data": {"errors": ["p.toml:3: x"]}}})
    )
    assert isinstance(r.error, errors.BadProfile) and r.error.errors == ["p.toml:3: x"]
    (r,) = _core.Protocol().feed(line({"jsonrpc": "2.0", "id": 5, "error": {"code": -32099, "message": "new"}}))
    assert type(r.error) is errors.RpcError and r.error.code == -32099


@pytest.mark.parametrize(
    "bad",
    [b"not json\n", b"[1,2]\n", b'{"jsonrpc":"2.0"}\n', b'{"id":1,"error":"x"}\n', b"\xff\xfe\n"],
)
def test_a_line_that_is_not_json_rpc_raises_a_protocol_error_naming_it(bad):
    with pytest.raises(errors.ProtocolError):
        _core.Protocol().feed(bad)


def test_blank_lines_are_skipped():
    assert _core.Protocol().feed(b"\n  \n") == []


def test_a_snapshot_in_the_same_read_as_its_subscribe_answer_is_not_lost():
    s = Session()
    rid, _ = s.request("swarm.subscribe", {"rate_hz": 5, "events": False})
    data = line({"jsonrpc": "2.0", "id": rid, "result": {"subscription": 9}}) + line(
        {"jsonrpc": "2.0", "method": "swarm.snapshot", "params": {"subscription": 9, "snapshot": {"t_ms": 42}}}
    )
    (resp,) = s.feed(data)
    buf = s.open_subscription(resp.result["subscription"])
    snap = buf.pop()
    assert isinstance(snap, SwarmSnapshot) and snap.t_ms == 42


def test_a_subscription_buffer_drops_the_oldest_and_counts_it_and_keeps_station_drops():
    s = Session()
    buf = s.open_subscription(1)
    buf.maxlen = 3
    for t in range(5):
        snap = {"t_ms": t, "drops": {"api": 10 + t}}
        s.feed(line({"jsonrpc": "2.0", "method": "swarm.snapshot", "params": {"subscription": 1, "snapshot": snap}}))
    assert buf.local_dropped == 2
    assert [buf.pop().t_ms for _ in range(3)] == [2, 3, 4]
    assert buf.station_drops.api == 14


def test_unknown_enum_values_fall_back_to_unknown_and_keep_the_wire_text():
    b = decode(BlimpView, {"mac": "m", "mode": "hover", "state": "random_walk", "estop": "none", "new_field": 1})
    assert b.mode is Mode.UNKNOWN and b.unknown_fields["mode"] == "hover"
    assert b.state == "random_walk" and b.unknown_fields["new_field"] == 1


def test_a_result_of_the_wrong_shape_names_the_field():
    with pytest.raises(errors.DecodeError, match=r"\$\.results\[0\]\.attempts"):
        decode(PushReport, {"results": [{"blimp": "b", "attempts": "three"}]})


def test_the_socket_is_found_like_the_cli_finds_it(monkeypatch):
    for k in ("MOCHI_SOCKET", "XDG_RUNTIME_DIR", "TMPDIR", "USER"):
        monkeypatch.delenv(k, raising=False)
    assert socket_path() == f"/tmp/mochi-{os.getuid()}/station.sock"
    monkeypatch.setenv("USER", "ada")
    monkeypatch.setenv("TMPDIR", "/var/tmp")
    assert socket_path() == "/var/tmp/mochi-ada/station.sock"
    monkeypatch.setenv("XDG_RUNTIME_DIR", "/run/user/1000")
    assert socket_path() == "/run/user/1000/mochi/station.sock"
    monkeypatch.setenv("MOCHI_SOCKET", "/tmp/remote.sock")
    assert socket_path() == "/tmp/remote.sock"
    assert socket_path("/x.sock") == "/x.sock"


def test_both_clients_share_every_method_and_the_table_names_each():
    for wire, spec in METHODS.items():
        for cls in (mochi_swarm.Station, mochi_swarm.AsyncStation):
            assert callable(getattr(cls, spec.python, None)), f"{cls.__name__} lacks {spec.python} ({wire})"
            params = tuple(inspect.signature(getattr(cls, spec.python)).parameters)[1:]
            assert set(params) == set(spec.params), f"{cls.__name__}.{spec.python}{params} vs {wire} {spec.params}"
        if spec.python != "subscribe":
            assert getattr(mochi_swarm.Station, spec.python) is getattr(Methods, spec.python)
            assert getattr(mochi_swarm.AsyncStation, spec.python) is getattr(Methods, spec.python)


def test_connecting_to_a_missing_socket_says_where_it_looked(tmp_path):
    with pytest.raises(errors.ConnectError, match="station.sock"):
        mochi_swarm.Station(tmp_path / "station.sock")


def test_confirmations_are_a_list_per_blimp_also_from_a_station_that_answers_one_object():
    from typing import List

    from mochi_swarm.types import CommandResult

    one = {"blimp": "mochi-01", "confirmed": True, "attempts": 1, "elapsed_ms": 9}
    assert decode(List[CommandResult], [one, dict(one, blimp="mochi-02")])[1].blimp == "mochi-02"
    assert decode(List[CommandResult], one) == [CommandResult(blimp="mochi-01", confirmed=True, attempts=1, elapsed_ms=9)]
    with pytest.raises(errors.DecodeError):
        decode(List[str], {"a": 1})
