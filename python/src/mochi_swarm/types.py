"""Typed results: what the station answers, as dataclasses and enums (docs/api.md).

Every dataclass is built from the station's JSON by :func:`decode`, which follows the type
hints: nested dataclasses, lists, optionals and enums. Fields the station adds that this
package does not name yet land in ``unknown_fields`` (never lost, never an error); enums fall
back to ``UNKNOWN`` for a wire value they do not list (the raw text stays in ``unknown_fields`` of the
enclosing object under the field's name). Enums are ``str`` subclasses, so
``blimp.mode == "auto"`` holds as well as ``blimp.mode is Mode.AUTO``.
"""

from __future__ import annotations

import dataclasses
import enum
import sys
import typing
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Tuple, Type, TypeVar, Union

from .errors import DecodeError

T = TypeVar("T")


class WireEnum(str, enum.Enum):
    """A string enum of the wire with an ``UNKNOWN`` member for values it does not list."""

    @classmethod
    def _missing_(cls, value: object) -> Any:
        return cls.__members__["UNKNOWN"]

    def __str__(self) -> str:
        return str(self.value)


class Mode(WireEnum):
    """A blimp's mode (``blimp.set_mode`` takes all but ``MANUAL``; Manual is ``manual.take``)."""

    STOP = "stop"
    MANUAL = "manual"
    AUTO = "auto"
    AUTO_BALLOON = "auto_balloon"
    AUTO_GOAL = "auto_goal"
    LAND = "land"
    UNKNOWN = "unknown"


class FlightState(WireEnum):
    """The flight state a blimp reports."""

    BOOTING = "booting"
    ARMING = "arming"
    CALIBRATING_ESC = "calibrating_esc"
    DISARMED = "disarmed"
    MANUAL = "manual"
    LEASE_HOLD = "lease_hold"
    RANDOM_WALK = "random_walk"
    MOVE_TO_GOAL = "move_to_goal"
    PASS_THROUGH_GOAL = "pass_through_goal"
    LANDING = "landing"
    LANDED = "landed"
    ESTOPPED = "estopped"
    LOW_BATTERY = "low_battery"
    SERVICE = "service"
    UNKNOWN = "unknown"


class EstopState(WireEnum):
    """A blimp's e-stop state (``SENT``: sent on a link that cannot confirm)."""

    NONE = "none"
    PENDING = "pending"
    CONFIRMED = "confirmed"
    UNREACHABLE = "unreachable"
    SENT = "sent"
    UNKNOWN = "unknown"


class LinkState(WireEnum):
    """A link's (dongle's) state."""

    UP = "up"
    CONNECTING = "connecting"
    DOWN = "down"
    INCOMPATIBLE = "incompatible"
    UNKNOWN = "unknown"


class EventLevel(WireEnum):
    """An event's level."""

    INFO = "info"
    WARN = "warn"
    ERROR = "error"
    UNKNOWN = "unknown"


class SeriesField(WireEnum):
    """A numeric telemetry field ``swarm.series`` can carry in a point's ``values``."""

    HEIGHT = "height"
    HEIGHT_SP = "height_sp"
    VZ = "vz"
    YAW = "yaw"
    YAW_SP = "yaw_sp"
    YAW_RATE = "yaw_rate"
    FORWARD = "forward"
    BATTERY_V = "battery_v"
    MOTOR0 = "motor0"
    MOTOR1 = "motor1"
    SERVO0 = "servo0"
    SERVO1 = "servo1"
    UNKNOWN = "unknown"


class RecordingState(WireEnum):
    """The state of the station's recording."""

    RECORDING = "recording"
    STOPPED = "stopped"
    ERROR = "error"
    UNKNOWN = "unknown"


class ParamKind(WireEnum):
    """A parameter's type."""

    BOOL = "bool"
    I32 = "i32"
    F32 = "f32"
    UNKNOWN = "unknown"


class Outcome(WireEnum):
    """How a parameter transaction ended on one blimp."""

    COMMITTED = "committed"
    APPLIED = "applied"
    NOT_COMMITTED = "not_committed"
    FAILED = "failed"
    UNKNOWN = "unknown"


class Service(WireEnum):
    """``blimp.service`` commands (they spin motors: ``confirm=True`` is required)."""

    ESC_CALIBRATE = "esc_calibrate"
    ACTUATOR_TEST = "actuator_test"
    UNKNOWN = "unknown"


class RevertTo(WireEnum):
    """``param.revert`` targets."""

    STORED = "stored"
    DEFAULT = "default"
    UNKNOWN = "unknown"


def _extra() -> Dict[str, Any]:
    return field(default_factory=dict, repr=False, compare=False)


@dataclass
class StationInfo:
    """``station.info``."""

    version: str = ""
    api_version: int = 0
    proto_major: int = 0
    epoch: int = 0
    socket: str = ""
    roster: int = 0
    client: str = ""
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class Hello:
    """``client.hello``: how other clients see this one."""

    client: str = ""
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class Subscribed:
    """``swarm.subscribe``."""

    subscription: int = 0
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class Capabilities:
    """What a link can do."""

    transmit: bool = False
    leases: bool = False
    confirmations: bool = False
    read_back: bool = False
    commit: bool = False
    seek: bool = False
    authenticated: bool = False
    max_telemetry_hz: Optional[float] = None
    telemetry_slots: Optional[int] = None
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class RejectCounts:
    """Received radio frames dropped, by cause (docs/protocol.md §7)."""

    bad_tag: int = 0
    replayed: int = 0
    stale_epoch: int = 0
    malformed: int = 0
    version: int = 0
    other_swarm: int = 0
    unknown_sender: int = 0
    reflected: int = 0
    wrong_mac: int = 0
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class FoxgloveStatus:
    """The live Foxglove view (`--foxglove`)."""

    addr: str = ""
    clients: int = 0
    subscriptions: int = 0
    sent: int = 0
    dropped: int = 0
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class LinkStatus:
    """One link (dongle)."""

    name: str = ""
    state: LinkState = LinkState.UNKNOWN
    error: Optional[str] = None
    dongle_mac: Optional[str] = None
    channel: Optional[int] = None
    firmware: Optional[str] = None
    connects: int = 0
    capabilities: Capabilities = field(default_factory=Capabilities)
    rejects: RejectCounts = field(default_factory=RejectCounts)
    rejects_by_id: Dict[str, RejectCounts] = field(default_factory=dict)
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class Drops:
    """Messages the station dropped on its bounded channels, by place."""

    link_rx: int = 0
    link_tx: int = 0
    api: int = 0
    auth_failed: int = 0
    bad_frames: int = 0
    dongle_queue: int = 0
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class TelemetryView:
    """A blimp's last telemetry (heights m, angles rad, forward -1…1)."""

    t_ms: int = 0
    rx_ms: int = 0
    height: float = 0.0
    vz: float = 0.0
    yaw: float = 0.0
    yaw_rate: float = 0.0
    height_sp: float = 0.0
    yaw_sp: float = 0.0
    forward: float = 0.0
    actuators: List[float] = field(default_factory=list)
    #: Any further fields the blimp sends, by name.
    extra: Dict[str, Any] = field(default_factory=dict)
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class CameraView:
    """A blimp's last detector grid."""

    rx_ms: int = 0
    rows: int = 0
    cols: int = 0
    cells: List[List[int]] = field(default_factory=list)
    centre: Optional[List[float]] = None
    detection: Optional[str] = None
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class LossCounts:
    """Frames lost of those expected, over a window or since the station started."""

    lost: int = 0
    expected: int = 0
    unknown_fields: Dict[str, Any] = _extra()

    def fraction(self) -> float:
        """lost / expected, 0 when nothing was expected."""
        return self.lost / self.expected if self.expected else 0.0


@dataclass
class LinkHealth:
    """A blimp's link health: loss both ways over the last `window_s` seconds (`rx_loss`,
    `tx_loss` and the counts behind them) beside the totals since the station started."""

    rx_loss: float = 0.0
    tx_loss: float = 0.0
    window_s: float = 0.0
    rx_window: LossCounts = field(default_factory=LossCounts)
    tx_window: LossCounts = field(default_factory=LossCounts)
    rx_total: LossCounts = field(default_factory=LossCounts)
    tx_total: LossCounts = field(default_factory=LossCounts)
    rssi: Optional[int] = None
    mac_fail: int = 0
    rx_frames: int = 0
    tx_frames: int = 0
    age_ms: Optional[int] = None
    duplicates: int = 0
    rejects: RejectCounts = field(default_factory=RejectCounts)
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class ParamState:
    """A blimp's parameter hashes and drift flags."""

    schema_hash: Optional[str] = None
    active_hash: Optional[str] = None
    stored_hash: Optional[str] = None
    expected_hash: Optional[str] = None
    schema_drift: bool = False
    uncommitted: bool = False
    drift: bool = False
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class LeaseView:
    """A Manual lease on a blimp."""

    holder: str = ""
    input_age_ms: int = 0
    confirmed: bool = False
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class BlimpView:
    """One blimp as the station sees it."""

    mac: str = ""
    name: Optional[str] = None
    id: Optional[int] = None
    channel: Optional[int] = None
    link_index: Optional[int] = None
    known: bool = False
    online: bool = False
    mode: Optional[Mode] = None
    state: Optional[FlightState] = None
    proto: Optional[int] = None
    proto_mismatch: bool = False
    battery_v: Optional[float] = None
    telemetry: Optional[TelemetryView] = None
    camera: Optional[CameraView] = None
    link: LinkHealth = field(default_factory=LinkHealth)
    params: ParamState = field(default_factory=ParamState)
    lease: Optional[LeaseView] = None
    estop: EstopState = EstopState.NONE
    unknown_fields: Dict[str, Any] = _extra()

    @property
    def label(self) -> str:
        """The roster name, else the MAC."""
        return self.name or self.mac


@dataclass
class ChannelAirtime:
    """The airtime budget of one radio channel (docs/airtime.md)."""

    channel: int = 0
    link: Optional[int] = None
    blimps: int = 0
    capacity_fps: float = 0.0
    used_fps: float = 0.0
    share: float = 0.0
    telemetry_hz: float = 0.0
    throttled: bool = False
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class ReplayStatus:
    """A replay's clock and controls."""

    file: str = ""
    duration_ms: int = 0
    position_ms: int = 0
    start_unix_ms: int = 0
    speed: float = 1.0
    paused: bool = False
    indexed: bool = False
    ended: bool = False
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class RecordingStatus:
    """The station's recording of this run (docs/recording.md)."""

    path: str = ""
    bytes: int = 0
    messages: int = 0
    state: RecordingState = RecordingState.UNKNOWN
    error: Optional[str] = None
    dropped: int = 0
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class SwarmSnapshot:
    """The station's view of the whole swarm at one instant."""

    t_ms: int = 0
    wall_ms: int = 0
    links: List[LinkStatus] = field(default_factory=list)
    blimps: List[BlimpView] = field(default_factory=list)
    drops: Drops = field(default_factory=Drops)
    estop_latched: bool = False
    airtime: List[ChannelAirtime] = field(default_factory=list)
    replay: Optional[ReplayStatus] = None
    recording: Optional[RecordingStatus] = None
    foxglove: Optional[FoxgloveStatus] = None
    unknown_fields: Dict[str, Any] = _extra()

    def blimp(self, name: str) -> Optional[BlimpView]:
        """The blimp named ``name`` (roster name, radio id or MAC), if the snapshot has it."""
        for b in self.blimps:
            if name in (b.name, b.mac, None if b.id is None else str(b.id)):
                return b
        return None


@dataclass
class Event:
    """Something that happened (the station's event log)."""

    t_ms: int = 0
    level: EventLevel = EventLevel.UNKNOWN
    blimp: Optional[str] = None
    kind: str = ""
    message: str = ""
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class SeriesPoint:
    """One sample of a blimp's time series (station time, ms)."""

    t_ms: int = 0
    height: float = 0.0
    height_sp: float = 0.0
    yaw: float = 0.0
    yaw_sp: float = 0.0
    forward: float = 0.0
    battery_v: float = 0.0
    actuators: List[float] = field(default_factory=list)
    #: The fields asked for with ``fields``, by name (empty when none were).
    values: Dict[str, float] = field(default_factory=dict)
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class CommandResult:
    """The result of a command the blimp confirms."""

    blimp: str = ""
    confirmed: bool = False
    attempts: int = 0
    elapsed_ms: int = 0
    detail: Optional[str] = None
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class EstopReport:
    """``estop.all``: each blimp's confirmation."""

    confirmed: List[str] = field(default_factory=list)
    unreachable: List[str] = field(default_factory=list)
    unconfirmed: List[str] = field(default_factory=list)
    burst: int = 0
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class ParamInfo:
    """One parameter of the table (``param.list``)."""

    id: int = 0
    name: str = ""
    type: ParamKind = ParamKind.UNKNOWN
    default: Any = None
    min: Any = None
    max: Any = None
    unit: str = ""
    doc: str = ""
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class ParamEntry:
    """One parameter's banks on one blimp."""

    name: str = ""
    active: Any = None
    stored: Any = None
    default: Any = None
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class BlimpParams:
    """``param.get``: the values of one blimp."""

    blimp: str = ""
    entries: List[ParamEntry] = field(default_factory=list)
    error: Optional[str] = None
    unknown_fields: Dict[str, Any] = _extra()

    def values(self) -> Dict[str, Any]:
        """Active values by name."""
        return {e.name: e.active for e in self.entries}


@dataclass
class ParamDiff:
    """``param.diff``: one difference between a blimp and the reference."""

    blimp: str = ""
    name: str = ""
    expected: Any = None
    active: Any = None
    stored: Any = None
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class BlimpResult:
    """The result of a parameter transaction on one blimp."""

    blimp: str = ""
    mac: str = ""
    outcome: Outcome = Outcome.FAILED
    stage: str = ""
    reason: Optional[str] = None
    attempts: int = 0
    stored_hash: Optional[str] = None
    elapsed_ms: int = 0
    unknown_fields: Dict[str, Any] = _extra()

    @property
    def ok(self) -> bool:
        """Committed, or applied when no commit was asked."""
        return self.outcome in (Outcome.COMMITTED, Outcome.APPLIED)


@dataclass
class PushReport:
    """The report of ``param.push``, ``param.set`` and ``param.revert``: one entry per blimp."""

    results: List[BlimpResult] = field(default_factory=list)
    unknown_fields: Dict[str, Any] = _extra()

    @property
    def all_ok(self) -> bool:
        """Every blimp ended committed (or applied when no commit was asked)."""
        return all(r.ok for r in self.results)

    def table(self) -> str:
        """The report as an aligned text table, one row per blimp."""
        rows = [("blimp", "outcome", "stage", "attempts", "ms", "reason")]
        for r in self.results:
            rows.append((r.blimp, str(r.outcome), r.stage, str(r.attempts), str(r.elapsed_ms), r.reason or ""))
        widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
        return "\n".join("  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in rows)


@dataclass
class PushProgress:
    """``param.progress``: a stage reached in a transaction this client started."""

    op: int = 0
    blimp: str = ""
    stage: str = ""
    done: int = 0
    total: int = 0
    values_done: Optional[int] = None
    values_total: Optional[int] = None
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class RosterEntry:
    """A roster entry."""

    name: str = ""
    id: int = 0
    mac: str = ""
    channel: int = 0
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class SnapshotNote:
    """A ``swarm.snapshot`` notification of a subscription."""

    subscription: int = 0
    snapshot: SwarmSnapshot = field(default_factory=SwarmSnapshot)
    unknown_fields: Dict[str, Any] = _extra()


@dataclass
class EventNote:
    """A ``swarm.event`` notification of a subscription."""

    subscription: int = 0
    event: Event = field(default_factory=Event)
    unknown_fields: Dict[str, Any] = _extra()


_HINTS: Dict[type, Dict[str, Any]] = {}


def _hints(cls: type) -> Dict[str, Any]:
    h = _HINTS.get(cls)
    if h is None:
        h = typing.get_type_hints(cls, vars(sys.modules[cls.__module__]))
        _HINTS[cls] = h
    return h


def decode(tp: Any, value: Any, where: str = "$") -> Any:
    """``value`` (parsed JSON) as type ``tp``; :class:`DecodeError` names the path on a mismatch."""
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin is Union:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return decode(args[0], value, where)
    if origin in (list, List):
        if isinstance(value, dict) and typing.get_args(tp) == (CommandResult,):
            # A station that confirms one blimp with one object: a list of one.
            return [decode(CommandResult, value, where)]
        if not isinstance(value, list):
            raise DecodeError(f"{where}: expected a list, got {type(value).__name__}")
        (item,) = typing.get_args(tp) or (Any,)
        return [decode(item, v, f"{where}[{i}]") for i, v in enumerate(value)]
    if origin in (dict, Dict):
        if not isinstance(value, dict):
            raise DecodeError(f"{where}: expected an object, got {type(value).__name__}")
        return dict(value)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        if not isinstance(value, str):
            raise DecodeError(f"{where}: expected a string, got {type(value).__name__}")
        return tp(value)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return _decode_dataclass(tp, value, where)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise DecodeError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise DecodeError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise DecodeError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise DecodeError(f"{where}: expected a string, got {value!r}")
        return value
    return value


def _decode_dataclass(cls: Type[T], value: Any, where: str) -> T:
    if not isinstance(value, dict):
        raise DecodeError(f"{where}: expected an object for {cls.__name__}, got {type(value).__name__}")
    hints = _hints(cls)
    kwargs: Dict[str, Any] = {}
    extra: Dict[str, Any] = {}
    names = {f.name for f in dataclasses.fields(cls)}
    for k, v in value.items():
        if k in names and k != "unknown_fields":
            tp = hints[k]
            kwargs[k] = decode(tp, v, f"{where}.{k}")
            if isinstance(kwargs[k], WireEnum) and kwargs[k].name == "UNKNOWN":
                extra[k] = v
        else:
            extra[k] = v
    obj = cls(**kwargs)
    if "unknown_fields" in names:
        obj.unknown_fields = extra  # type: ignore[attr-defined]
    return obj


def wire_fields(cls: type) -> Tuple[str, ...]:
    """The JSON field names of a result dataclass (``unknown_fields`` excluded)."""
    return tuple(f.name for f in dataclasses.fields(cls) if f.name != "unknown_fields")
