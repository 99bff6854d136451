"""Every method of docs/api.md, written once for both clients.

Each method builds its parameters and names its result type, then returns
``self._call(...)``: the synchronous client answers the decoded result, the asyncio client
an awaitable of it. :data:`METHODS` is the method table (wire name → Python name,
parameters, result type) that a test checks against ``docs/api.schema.json``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

from .types import (
    BlimpParams,
    CommandResult,
    EstopReport,
    Event,
    Hello,
    Mode,
    ParamDiff,
    ParamInfo,
    PushReport,
    ReplayStatus,
    RevertTo,
    RosterEntry,
    SeriesPoint,
    Service,
    StationInfo,
    Subscribed,
    SwarmSnapshot,
)

Blimps = Union[str, Sequence[str]]


@dataclass(frozen=True)
class MethodSpec:
    """One method: its Python name, its wire parameters, and the type of its result."""

    python: str
    params: Tuple[str, ...]
    result: Any


#: The method table, in docs/api.md's order.
METHODS: Dict[str, MethodSpec] = {
    "station.info": MethodSpec("info", (), StationInfo),
    "client.hello": MethodSpec("hello", ("name",), Hello),
    "swarm.snapshot": MethodSpec("snapshot", (), SwarmSnapshot),
    "swarm.subscribe": MethodSpec("subscribe", ("rate_hz", "events"), Subscribed),
    "swarm.unsubscribe": MethodSpec("unsubscribe", ("subscription",), bool),
    "swarm.series": MethodSpec("series", ("blimp", "since_ms", "fields"), List[SeriesPoint]),
    "swarm.events": MethodSpec("events", ("since_ms",), List[Event]),
    "blimp.set_mode": MethodSpec("set_mode", ("blimp", "mode"), List[CommandResult]),
    "blimp.stop": MethodSpec("stop", ("blimp",), List[CommandResult]),
    "blimp.land": MethodSpec("land", ("blimp",), List[CommandResult]),
    "blimp.service": MethodSpec(
        "service", ("blimp", "service", "confirm", "index", "level", "ms"), List[CommandResult]
    ),
    "manual.take": MethodSpec("manual_take", ("blimp",), CommandResult),
    "manual.input": MethodSpec("manual_input", ("blimp", "height", "yaw", "forward", "aux"), bool),
    "manual.release": MethodSpec("manual_release", ("blimp", "mode"), CommandResult),
    "estop.all": MethodSpec("estop_all", (), EstopReport),
    "estop.release": MethodSpec("estop_release", ("confirm",), List[CommandResult]),
    "param.list": MethodSpec("param_list", (), List[ParamInfo]),
    "param.get": MethodSpec("param_get", ("blimps", "names"), List[BlimpParams]),
    "param.set": MethodSpec("param_set", ("blimps", "values", "commit"), PushReport),
    "param.push": MethodSpec("param_push", ("blimps", "profile", "path", "commit"), PushReport),
    "param.diff": MethodSpec("param_diff", ("blimps", "profile", "path"), List[ParamDiff]),
    "param.revert": MethodSpec("param_revert", ("blimps", "to", "commit"), PushReport),
    "roster.list": MethodSpec("roster_list", (), List[RosterEntry]),
    "roster.add": MethodSpec("roster_add", ("mac", "name"), RosterEntry),
    "replay.status": MethodSpec("replay_status", (), ReplayStatus),
    "replay.pause": MethodSpec("replay_pause", ("paused",), ReplayStatus),
    "replay.speed": MethodSpec("replay_speed", ("speed",), ReplayStatus),
    "replay.seek": MethodSpec("replay_seek", ("t_ms",), ReplayStatus),
}

#: Notifications: wire name → the fields of their ``params``.
NOTIFICATIONS: Dict[str, Tuple[str, ...]] = {
    "swarm.snapshot": ("subscription", "snapshot"),
    "swarm.event": ("subscription", "event"),
    "param.progress": ("op", "blimp", "stage", "done", "total", "values_done", "values_total"),
}


def _blimps(b: Blimps) -> List[str]:
    return [b] if isinstance(b, str) else [str(x) for x in b]


def _drop_none(d: Dict[str, Any]) -> Dict[str, Any]:
    return {k: v for k, v in d.items() if v is not None}


class Methods:
    """The station's methods with keyword arguments and typed results (docs/api.md)."""

    def _call(self, method: str, params: Optional[Dict[str, Any]], result: Any) -> Any:
        raise NotImplementedError

    # ---- station and swarm

    def info(self) -> StationInfo:
        """``station.info``: version, protocol, epoch, socket, roster size, this client's name."""
        return self._call("station.info", None, StationInfo)

    def hello(self, name: str) -> Hello:
        """``client.hello``: name this client (other clients see it as a lease holder)."""
        return self._call("client.hello", {"name": name}, Hello)

    def snapshot(self) -> SwarmSnapshot:
        """``swarm.snapshot``: the whole swarm now."""
        return self._call("swarm.snapshot", None, SwarmSnapshot)

    def _subscribe(self, rate_hz: float, events: bool) -> Subscribed:
        return self._call("swarm.subscribe", {"rate_hz": rate_hz, "events": events}, Subscribed)

    def unsubscribe(self, subscription: int) -> bool:
        """``swarm.unsubscribe``: ``True`` if the subscription existed."""
        return self._call("swarm.unsubscribe", {"subscription": subscription}, bool)

    def series(
        self, blimp: str, since_ms: int = 0, fields: Optional[List[str]] = None
    ) -> List[SeriesPoint]:
        """``swarm.series``: the blimp's ring buffer newer than station time ``since_ms``;
        ``fields`` (``SeriesField`` names) are carried in each point's ``values``."""
        params: Dict[str, Any] = {"blimp": blimp, "since_ms": since_ms}
        if fields:
            params["fields"] = [str(getattr(f, "value", f)) for f in fields]
        return self._call("swarm.series", params, List[SeriesPoint])

    def events(self, since_ms: int = 0) -> List[Event]:
        """``swarm.events``: recent events newer than station time ``since_ms``."""
        return self._call("swarm.events", {"since_ms": since_ms}, List[Event])

    # ---- commands

    def set_mode(self, blimp: str, mode: Union[Mode, str]) -> List[CommandResult]:
        """``blimp.set_mode``: ``stop``, ``auto``, ``auto_balloon``, ``auto_goal`` or ``land``;
        one blimp or ``"all"``, one confirmation per blimp."""
        return self._call("blimp.set_mode", {"blimp": blimp, "mode": str(mode)}, List[CommandResult])

    def stop(self, blimp: str) -> List[CommandResult]:
        """``blimp.stop``: one blimp or ``"all"``, one confirmation per blimp."""
        return self._call("blimp.stop", {"blimp": blimp}, List[CommandResult])

    def land(self, blimp: str = "all") -> List[CommandResult]:
        """``blimp.land``: one blimp, or ``"all"``."""
        return self._call("blimp.land", {"blimp": blimp}, List[CommandResult])

    def service(
        self,
        blimp: str,
        service: Union[Service, str],
        *,
        confirm: bool,
        index: Optional[int] = None,
        level: Optional[float] = None,
        ms: Optional[int] = None,
    ) -> List[CommandResult]:
        """``blimp.service``: ``esc_calibrate``, or ``actuator_test`` with ``index`` 0–3,
        ``level`` 0–1 and ``ms``. These spin motors: ``confirm=True`` is required."""
        p = _drop_none(
            {"blimp": blimp, "service": str(service), "confirm": confirm, "index": index, "level": level, "ms": ms}
        )
        return self._call("blimp.service", p, List[CommandResult])

    def manual_take(self, blimp: str) -> CommandResult:
        """``manual.take``: hold the blimp in Manual (see :meth:`manual` for a block of code)."""
        return self._call("manual.take", {"blimp": blimp}, CommandResult)

    def manual_input(self, blimp: str, height: float, yaw: float, forward: float, aux: float = 0.0) -> bool:
        """``manual.input``: absolute setpoints (height m, yaw rad, forward and aux -1…1)."""
        p = {"blimp": blimp, "height": height, "yaw": yaw, "forward": forward, "aux": aux}
        return self._call("manual.input", p, bool)

    def manual_release(self, blimp: str, mode: Union[Mode, str, None] = None) -> CommandResult:
        """``manual.release``: hand the blimp back to ``mode`` (default ``auto``)."""
        p = _drop_none({"blimp": blimp, "mode": None if mode is None else str(mode)})
        return self._call("manual.release", p, CommandResult)

    def estop_all(self) -> EstopReport:
        """``estop.all``: e-stop every blimp; answers once each confirmed or timed out."""
        return self._call("estop.all", None, EstopReport)

    def estop_release(self, *, confirm: bool) -> List[CommandResult]:
        """``estop.release``: clear a latched e-stop (``confirm=True`` required)."""
        return self._call("estop.release", {"confirm": confirm}, List[CommandResult])

    # ---- parameters

    def param_list(self) -> List[ParamInfo]:
        """``param.list``: the parameter table."""
        return self._call("param.list", None, List[ParamInfo])

    def param_get(self, blimps: Blimps = "all", names: Optional[Sequence[str]] = None) -> List[BlimpParams]:
        """``param.get``: active, stored and default values per blimp (all or ``names``)."""
        p = _drop_none({"blimps": _blimps(blimps), "names": None if names is None else list(names)})
        return self._call("param.get", p, List[BlimpParams])

    def param_set(self, values: Mapping[str, Any], blimps: Blimps = "all", commit: bool = False) -> PushReport:
        """``param.set``: set values by name, optionally committing them to flash."""
        p = {"blimps": _blimps(blimps), "values": dict(values), "commit": commit}
        return self._call("param.set", p, PushReport)

    def param_push(
        self, profile: str, blimps: Blimps = "all", path: Optional[str] = None, commit: bool = True
    ) -> PushReport:
        """``param.push``: a profile's TOML text (``path`` names it in ``file:line`` errors)."""
        p = _drop_none({"blimps": _blimps(blimps), "profile": profile, "path": path, "commit": commit})
        return self._call("param.push", p, PushReport)

    def param_diff(
        self, blimps: Blimps = "all", profile: Optional[str] = None, path: Optional[str] = None
    ) -> List[ParamDiff]:
        """``param.diff``: differences against a profile's TOML text, or the defaults."""
        p = _drop_none({"blimps": _blimps(blimps), "profile": profile, "path": path})
        return self._call("param.diff", p, List[ParamDiff])

    def param_revert(self, to: Union[RevertTo, str], blimps: Blimps = "all", commit: bool = False) -> PushReport:
        """``param.revert``: back to the ``stored`` or the ``default`` values."""
        p = {"blimps": _blimps(blimps), "to": str(to), "commit": commit}
        return self._call("param.revert", p, PushReport)

    def push_profile(
        self, file: Union[str, "os.PathLike[str]"], blimps: Blimps = "all", commit: bool = True
    ) -> PushReport:
        """Push a profile file (``config/params/*.toml``) to some or all blimps.

        The answer is the per-blimp report; ``report.table()`` prints it, ``report.all_ok``
        says whether every blimp took it."""
        with open(file, encoding="utf-8") as f:
            text = f.read()
        return self.param_push(profile=text, blimps=blimps, path=os.fspath(file), commit=commit)

    # ---- roster

    def roster_list(self) -> List[RosterEntry]:
        """``roster.list``."""
        return self._call("roster.list", None, List[RosterEntry])

    def roster_add(self, mac: str, name: Optional[str] = None) -> RosterEntry:
        """``roster.add``: adopt a heard unknown blimp (the roster file is rewritten)."""
        return self._call("roster.add", _drop_none({"mac": mac, "name": name}), RosterEntry)

    # ---- replay (a replay station only; a live one raises Unsupported)

    def replay_status(self) -> ReplayStatus:
        """``replay.status``."""
        return self._call("replay.status", None, ReplayStatus)

    def replay_pause(self, paused: bool) -> ReplayStatus:
        """``replay.pause``: pause (``True``) or play."""
        return self._call("replay.pause", {"paused": paused}, ReplayStatus)

    def replay_speed(self, speed: float) -> ReplayStatus:
        """``replay.speed``: 0.1–64 (1 = the recorded pace)."""
        return self._call("replay.speed", {"speed": speed}, ReplayStatus)

    def replay_seek(self, t_ms: int) -> ReplayStatus:
        """``replay.seek``: ms from the start of the recording; answers once it stands there."""
        return self._call("replay.seek", {"t_ms": t_ms}, ReplayStatus)
