"""Recordings as pandas DataFrames (``pip install mochi-swarm[analysis]``).

>>> rec = open_recording("recordings/mochi-20260101-120000.mcap")
>>> tel = rec.frame("mochi-01", "telemetry")        # or rec["mochi-01", "telemetry"]
>>> tel["height"].plot()

- One DataFrame per blimp and channel (``telemetry``, ``heartbeat``, ``camera``, ``link``),
  indexed by the absolute UTC time the station logged each message (``time``, a
  ``datetime64[ns, UTC]`` index). Nested fields are flattened with dots
  (``balloon.kind``, ``motors.0``), like ``mochi export --csv``.
- Units: ``df.attrs["units"]`` maps each numeric column to its unit (``height`` → ``m``);
  :func:`units` reads it, :func:`with_units` renames columns to ``"height [m]"``.
- Text fields (modes, flight states, detection kinds, levels) are pandas categoricals of
  their exact text: a detection kind ``"None"`` stays the string ``"None"``, never NaN.
- :attr:`Recording.events` (the station's event log), :attr:`Recording.commands` (the audit
  trail: every API request that changed something, with its result), :attr:`Recording.link`
  (link events) and :attr:`Recording.frames` (the raw radio frames' headers).
- A recording whose station was killed has no summary and may end in a torn chunk: it opens
  all the same with an :class:`IncompleteRecording` warning that says how much was
  recovered (messages, time span, bytes of the file).

The layout is docs/recording.md's (``mochi.recording.v1``).
"""

from __future__ import annotations

import base64
import json
import os
import warnings
from dataclasses import dataclass, field
from typing import Any, Dict, Iterable, List, Optional, Tuple, Union

try:
    import pandas as pd
    from mcap.records import Channel, Footer, Message, Metadata
    from mcap.stream_reader import StreamReader
except ImportError as e:  # pragma: no cover - depends on the environment
    raise ImportError(
        f"mochi_swarm.analysis needs the analysis extra ({e.name} is missing): pip install 'mochi-swarm[analysis]'"
    ) from None

PathLike = Union[str, "os.PathLike[str]"]

#: Per-blimp channel kinds (``/blimp/<blimp>/<kind>``).
BLIMP_CHANNELS = ("telemetry", "heartbeat", "camera", "link")

#: Units of the numeric fields of each channel kind (docs/recording.md, mochi-proto).
UNITS: Dict[str, Dict[str, str]] = {
    "telemetry": {
        "t_ms": "ms",
        "height": "m",
        "vz": "m/s",
        "roll": "rad",
        "pitch": "rad",
        "yaw": "rad",
        "yaw_rate": "rad/s",
        "height_sp": "m",
        "yaw_sp": "rad",
        "fx_sp": "1",
        "motors.0": "1",
        "motors.1": "1",
        "servos.0": "rad",
        "servos.1": "rad",
        "balloon.cx": "px",
        "balloon.cy": "px",
        "balloon.w": "px",
        "balloon.h": "px",
        "balloon.confidence": "1",
        "goal.cx": "px",
        "goal.cy": "px",
        "goal.w": "px",
        "goal.h": "px",
        "goal.confidence": "1",
        "overruns": "count",
    },
    "heartbeat": {
        "battery_mv": "mV",
        "uptime_ms": "ms",
        "rx": "count",
        "tx": "count",
        "drops": "count",
    },
    "camera": {"t_ms": "ms", "rows": "count", "cols": "count"},
    "link": {
        "rx_loss": "1",
        "tx_loss": "1",
        "rssi": "dBm",
        "mac_fail": "count",
        "rx_frames": "count",
        "tx_frames": "count",
        "age_ms": "ms",
        "duplicates": "count",
    },
}

#: ``foxglove.Log`` levels.
LOG_LEVELS = {0: "unknown", 1: "debug", 2: "info", 3: "warning", 4: "error", 5: "fatal"}
#: ``/mochi/frames`` verdicts.
VERDICTS = ["accepted", "bad_tag", "replay", "version", "other_swarm", "malformed", "sent"]


class IncompleteRecording(UserWarning):
    """The recording has no footer (its station was killed): it ends at its last whole chunk."""


@dataclass
class _Raw:
    log_time: List[int] = field(default_factory=list)
    data: List[bytes] = field(default_factory=list)


@dataclass
class Recording:
    """An opened recording; see the module's documentation."""

    path: str
    #: The file has its footer (the station stopped cleanly).
    complete: bool
    #: Messages read.
    messages: int
    #: Metadata records by name (values JSON-decoded where they are JSON).
    metadata: Dict[str, Dict[str, Any]]
    #: Why reading stopped early (``None`` for a complete file).
    error: Optional[str]
    _raw: Dict[str, _Raw] = field(repr=False)
    _cache: Dict[str, Any] = field(default_factory=dict, repr=False)

    # ---- what is in it

    @property
    def topics(self) -> List[str]:
        """Topics with at least one message."""
        return sorted(t for t, r in self._raw.items() if r.log_time)

    @property
    def blimps(self) -> List[str]:
        """Blimps with a per-blimp channel (roster names, or MACs of unknown blimps)."""
        out = set()
        for t in self.topics:
            parts = t.split("/")
            if len(parts) == 4 and parts[1] == "blimp":
                out.add(parts[2])
        return sorted(out)

    @property
    def start(self) -> Optional["pd.Timestamp"]:
        """The time of the first message (UTC)."""
        firsts = [r.log_time[0] for r in self._raw.values() if r.log_time]
        return pd.Timestamp(min(firsts), unit="ns", tz="UTC") if firsts else None

    @property
    def end(self) -> Optional["pd.Timestamp"]:
        """The time of the last message (UTC)."""
        lasts = [max(r.log_time) for r in self._raw.values() if r.log_time]
        return pd.Timestamp(max(lasts), unit="ns", tz="UTC") if lasts else None

    @property
    def station(self) -> Dict[str, Any]:
        """The ``station`` metadata (version, epoch, start time, links, layout)."""
        return self.metadata.get("station", {})

    @property
    def roster(self) -> Dict[str, Any]:
        """The latest ``roster`` metadata: blimp name → ``{mac, id, channel}``."""
        return {k: v for k, v in self.metadata.get("roster", {}).items() if k != "swarm"}

    # ---- DataFrames

    def frame(self, blimp: str, channel: str) -> "pd.DataFrame":
        """The DataFrame of ``/blimp/<blimp>/<channel>`` (empty when it has no message)."""
        if channel not in BLIMP_CHANNELS:
            raise KeyError(f"no per-blimp channel {channel!r} (channels: {', '.join(BLIMP_CHANNELS)})")
        topic = f"/blimp/{blimp}/{channel}"
        if topic not in self._cache:
            raw = self._raw.get(topic, _Raw())
            rows = [flatten(_json(d, topic)) for d in raw.data]
            self._cache[topic] = _frame(raw.log_time, rows, UNITS.get(channel, {}))
        return self._cache[topic]

    def __getitem__(self, key: Tuple[str, str]) -> "pd.DataFrame":
        return self.frame(*key)

    def frames_by_blimp(self, channel: str = "telemetry") -> Dict[str, "pd.DataFrame"]:
        """``{blimp: DataFrame}`` of one channel for every blimp."""
        return {b: self.frame(b, channel) for b in self.blimps}

    @property
    def events(self) -> "pd.DataFrame":
        """``/mochi/events``: ``level`` (categorical: debug, info, warning, error, fatal),
        ``kind``, ``blimp`` (when the event concerns one), ``message``."""
        if "events" not in self._cache:
            raw = self._raw.get("/mochi/events", _Raw())
            rows = []
            for d in raw.data:
                e = _json(d, "/mochi/events")
                name = str(e.get("name", ""))
                kind, _, blimp = name.partition("/")
                rows.append(
                    {
                        "level": LOG_LEVELS.get(e.get("level", 0), "unknown"),
                        "kind": kind,
                        "blimp": blimp or None,
                        "message": e.get("message", ""),
                    }
                )
            df = _frame(raw.log_time, rows, {})
            if "level" in df:
                df["level"] = pd.Categorical(df["level"].astype(str), categories=list(LOG_LEVELS.values()))
            self._cache["events"] = df
        return self._cache["events"]

    @property
    def commands(self) -> "pd.DataFrame":
        """``/mochi/commands``: one row per request, indexed by the request's time, with
        ``id``, ``client``, ``client_name``, ``method``, ``params``, then its result:
        ``answered`` (time), ``latency_ms``, ``ok``, ``result``, ``error`` (missing when the
        recording ends before the answer)."""
        if "commands" not in self._cache:
            raw = self._raw.get("/mochi/commands", _Raw())
            requests: Dict[Any, Dict[str, Any]] = {}
            order: List[Any] = []
            times: Dict[Any, int] = {}
            for t, d in zip(raw.log_time, raw.data):
                c = _json(d, "/mochi/commands")
                key = (c.get("client"), c.get("id"))
                if c.get("phase") == "request":
                    requests[key] = {
                        "id": c.get("id"),
                        "client": c.get("client"),
                        "client_name": c.get("client_name"),
                        "method": c.get("method"),
                        "params": c.get("params"),
                        "answered": pd.NaT,
                        "latency_ms": float("nan"),
                        "ok": None,
                        "result": None,
                        "error": None,
                    }
                    order.append(key)
                    times[key] = t
                elif c.get("phase") == "result" and key in requests:
                    r = requests[key]
                    r["answered"] = pd.Timestamp(t, unit="ns", tz="UTC")
                    r["latency_ms"] = (t - times[key]) / 1e6
                    r["ok"] = c.get("ok")
                    r["result"] = c.get("result")
                    r["error"] = c.get("error")
            df = _frame([times[k] for k in order], [requests[k] for k in order], {"latency_ms": "ms"})
            for col in ("params", "result"):
                if col in df:
                    df[col] = df[col].astype(object)
            self._cache["commands"] = df
        return self._cache["commands"]

    @property
    def link(self) -> "pd.DataFrame":
        """``/mochi/link``: the links' events (up, down, stats, log…), flattened."""
        if "link" not in self._cache:
            raw = self._raw.get("/mochi/link", _Raw())
            self._cache["link"] = _frame(raw.log_time, [flatten(_json(d, "/mochi/link")) for d in raw.data], {})
        return self._cache["link"]

    @property
    def frames(self) -> "pd.DataFrame":
        """``/mochi/frames``: each radio frame's record header (``dir``, ``link``, ``mac``,
        ``rssi`` dBm, ``verdict``) and its ``size`` in bytes."""
        if "frames" not in self._cache:
            raw = self._raw.get("/mochi/frames", _Raw())
            rows = []
            for d in raw.data:
                if d[:1] == b"{":
                    # The JSON form (schema mochi.Frame): header fields and base64 bytes.
                    j = _json(d, "/mochi/frames")
                    rows.append(
                        {
                            "dir": j.get("dir", "malformed"),
                            "link": j.get("link"),
                            "mac": j.get("mac"),
                            "rssi": j.get("rssi"),
                            "verdict": j.get("verdict"),
                            "size": len(base64.b64decode(j.get("data", ""))),
                        }
                    )
                    continue
                if len(d) < 10:
                    rows.append({"dir": "malformed", "size": len(d)})
                    continue
                rows.append(
                    {
                        "dir": "tx" if d[0] else "rx",
                        "link": d[1],
                        "mac": ":".join(f"{b:02x}" for b in d[2:8]),
                        "rssi": int.from_bytes(d[8:9], "little", signed=True),
                        "verdict": VERDICTS[d[9]] if d[9] < len(VERDICTS) else f"unknown({d[9]})",
                        "size": len(d) - 10,
                    }
                )
            self._cache["frames"] = _frame(raw.log_time, rows, {"rssi": "dBm", "size": "B"})
        return self._cache["frames"]

    def messages_of(self, topic: str) -> Iterable[Tuple["pd.Timestamp", Any]]:
        """``(time, message)`` of any JSON topic (``/mochi/snapshot``, ``/sim/scene``…), decoded."""
        raw = self._raw.get(topic, _Raw())
        for t, d in zip(raw.log_time, raw.data):
            yield pd.Timestamp(t, unit="ns", tz="UTC"), _json(d, topic)


def open_recording(path: PathLike) -> Recording:
    """Read a recording whole (finished or killed); see the module's documentation."""
    p = os.fspath(path)
    size = os.path.getsize(p)
    channels: Dict[int, str] = {}
    raw: Dict[str, _Raw] = {}
    metadata: Dict[str, Dict[str, Any]] = {}
    complete = False
    error: Optional[str] = None
    n = 0
    with open(p, "rb") as f:
        try:
            for rec in StreamReader(f, validate_crcs=True).records:
                if isinstance(rec, Message):
                    topic = channels.get(rec.channel_id)
                    if topic is None:
                        continue
                    r = raw.setdefault(topic, _Raw())
                    r.log_time.append(rec.log_time)
                    r.data.append(rec.data)
                    n += 1
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec.topic
                elif isinstance(rec, Metadata):
                    metadata[rec.name] = {k: _maybe_json(v) for k, v in rec.metadata.items()}
                elif isinstance(rec, Footer):
                    complete = True
        except Exception as e:  # a torn end: whatever error the reader meets there
            error = f"{type(e).__name__}: {e}"
    rec = Recording(path=p, complete=complete, messages=n, metadata=metadata, error=error, _raw=raw)
    if not complete:
        start, end = rec.start, rec.end
        span = (end - start).total_seconds() if start is not None and end is not None else 0.0
        warnings.warn(
            f"{p}: unfinished recording (no footer: its station was killed or crashed); "
            f"recovered {n} messages, {span:.1f} s from {start} to {end}, of a {size}-byte file"
            + (f"; reading stopped at: {error}" if error else ""),
            IncompleteRecording,
            stacklevel=2,
        )
    return rec


def flatten(obj: Any, prefix: str = "") -> Dict[str, Any]:
    """Nested objects and lists as one flat dict with dotted keys (``motors.0``)."""
    out: Dict[str, Any] = {}
    if isinstance(obj, dict):
        for k in sorted(obj):
            out.update(flatten(obj[k], f"{prefix}{k}."))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            out.update(flatten(v, f"{prefix}{i}."))
    else:
        out[prefix[:-1]] = obj
    return out


def units(df: "pd.DataFrame") -> Dict[str, str]:
    """Column → unit of a DataFrame of this module (numeric columns with a known unit)."""
    return dict(df.attrs.get("units", {}))


def with_units(df: "pd.DataFrame") -> "pd.DataFrame":
    """A copy whose columns carry their unit in the name: ``height`` → ``height [m]``."""
    u = units(df)
    return df.rename(columns={c: f"{c} [{u[c]}]" for c in df.columns if c in u})


def _frame(log_time: List[int], rows: List[Dict[str, Any]], unit_table: Dict[str, str]) -> "pd.DataFrame":
    index = pd.DatetimeIndex(pd.to_datetime(log_time, unit="ns", utc=True), name="time")
    df = pd.DataFrame.from_records(rows, index=index) if rows else pd.DataFrame(index=index)
    for col in df.columns:
        s = df[col]
        if s.dtype == object or isinstance(s.dtype, pd.StringDtype):
            present = s.dropna()
            if len(present) and all(isinstance(v, str) for v in present):
                df[col] = s.astype("category")
    df = df.sort_index(kind="stable")
    df.attrs["units"] = {c: u for c, u in unit_table.items() if c in df.columns}
    return df


def _json(data: bytes, topic: str) -> Any:
    try:
        return json.loads(data)
    except ValueError as e:
        raise ValueError(f"{topic}: a message is not JSON: {e}") from None


def _maybe_json(text: str) -> Any:
    try:
        return json.loads(text)
    except ValueError:
        return text
