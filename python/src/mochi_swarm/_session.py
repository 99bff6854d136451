"""The state of one connection above the framing, still without I/O.

:class:`Session` owns the :class:`~mochi_swarm._core.Protocol`, routes notifications to
their subscriptions (bounded buffers that count what they drop) and to the progress log, and
hands responses back to the client that waits for them. Both clients use it unchanged.
"""

from __future__ import annotations

import collections
import os
from typing import Any, Callable, Deque, Dict, List, Optional, Union

from ._core import Note, Protocol, Response
from .types import Drops, Event, EventNote, PushProgress, SnapshotNote, SwarmSnapshot, decode

#: Notifications a subscription buffers before it drops the oldest (and counts it).
SUBSCRIPTION_BUFFER = 1024
#: ``param.progress`` notifications kept in :attr:`Session.progress`.
PROGRESS_BUFFER = 1024

Item = Union[SwarmSnapshot, Event]


def socket_path(explicit: Union[str, "os.PathLike[str]", None] = None) -> str:
    """The station's socket, found the way the ``mochi`` CLI finds it.

    ``explicit`` (a ``--socket`` argument), else ``$MOCHI_SOCKET``, else
    ``$XDG_RUNTIME_DIR/mochi/station.sock``, else ``<temp dir>/mochi-<user>/station.sock``
    where the temp dir is ``$TMPDIR`` or ``/tmp`` and the user ``$USER`` or the numeric uid.
    """
    if explicit is not None:
        return os.fspath(explicit)
    env = os.environ.get("MOCHI_SOCKET")
    if env:
        return env
    run = os.environ.get("XDG_RUNTIME_DIR")
    if run:
        return os.path.join(run, "mochi", "station.sock")
    tmp = os.environ.get("TMPDIR")
    if tmp is None:
        tmp = "/tmp"
    user = os.environ.get("USER") or str(os.getuid())
    return os.path.join(tmp, "mochi-" + user, "station.sock")


class SubscriptionBuffer:
    """What arrived for one subscription and not yet read, and what was dropped."""

    def __init__(self, sub_id: int, maxlen: int = SUBSCRIPTION_BUFFER) -> None:
        self.id = sub_id
        self.items: Deque[Item] = collections.deque()
        self.maxlen = maxlen
        #: Notifications this client dropped because the script did not read them in time.
        self.local_dropped = 0
        #: The station's drop counters, as of the latest snapshot of this subscription
        #: (``drops.api`` counts notifications the station dropped towards slow clients).
        self.station_drops: Optional[Drops] = None
        #: No more notifications will come (unsubscribed, or the connection closed).
        self.closed = False

    def push(self, item: Item) -> None:
        if isinstance(item, SwarmSnapshot):
            self.station_drops = item.drops
        if len(self.items) >= self.maxlen:
            self.items.popleft()
            self.local_dropped += 1
        self.items.append(item)

    def pop(self) -> Optional[Item]:
        return self.items.popleft() if self.items else None


class SubscriptionView:
    """What both clients' subscriptions show of their buffer: id and drop counts."""

    def __init__(self, station: Any, buf: SubscriptionBuffer) -> None:
        self._station = station
        self._buf = buf
        self.id = buf.id

    @property
    def local_dropped(self) -> int:
        """Notifications dropped here because they were not read in time."""
        return self._buf.local_dropped

    @property
    def station_drops(self) -> Optional[Drops]:
        """The station's drop counters of the latest snapshot (``.api``: towards slow clients)."""
        return self._buf.station_drops


class Session:
    """Requests out, responses and notifications in; no I/O."""

    def __init__(self) -> None:
        self.protocol = Protocol()
        self.subscriptions: Dict[int, SubscriptionBuffer] = {}
        self.progress: Deque[PushProgress] = collections.deque(maxlen=PROGRESS_BUFFER)
        #: Called with each ``param.progress`` as it arrives (set by a caller that wants it).
        self.on_progress: Optional[Callable[[PushProgress], None]] = None
        #: Notifications of other kinds, newest last (bounded).
        self.other: Deque[Note] = collections.deque(maxlen=PROGRESS_BUFFER)
        self.closed = False
        self._early: Deque["tuple[int, Item]"] = collections.deque(maxlen=SUBSCRIPTION_BUFFER)
        self._closed_subs: "set[int]" = set()

    def request(self, method: str, params: Optional[Dict[str, Any]]) -> "tuple[int, bytes]":
        return self.protocol.request(method, params)

    def feed(self, data: bytes) -> List[Response]:
        """Route every complete line of ``data``; return the responses among them."""
        out: List[Response] = []
        for ev in self.protocol.feed(data):
            if isinstance(ev, Response):
                out.append(ev)
            else:
                self._note(ev)
        return out

    def _note(self, note: Note) -> None:
        params = note.params if isinstance(note.params, dict) else {}
        if note.method == "swarm.snapshot":
            n = decode(SnapshotNote, params, "swarm.snapshot")
            self._route(n.subscription, n.snapshot)
        elif note.method == "swarm.event":
            e = decode(EventNote, params, "swarm.event")
            self._route(e.subscription, e.event)
        elif note.method == "param.progress":
            p = decode(PushProgress, params, "param.progress")
            self.progress.append(p)
            if self.on_progress is not None:
                self.on_progress(p)
        else:
            self.other.append(note)

    def _route(self, sub_id: int, item: Item) -> None:
        buf = self.subscriptions.get(sub_id)
        if buf is not None:
            buf.push(item)
        elif sub_id not in self._closed_subs:
            # Its subscribe answer is in the same read, not handled yet: keep it for then.
            self._early.append((sub_id, item))

    def open_subscription(self, sub_id: int) -> SubscriptionBuffer:
        buf = SubscriptionBuffer(sub_id)
        self.subscriptions[sub_id] = buf
        for sid, item in list(self._early):
            if sid == sub_id:
                buf.push(item)
        self._early = collections.deque((e for e in self._early if e[0] != sub_id), maxlen=SUBSCRIPTION_BUFFER)
        return buf

    def close_subscription(self, sub_id: int) -> None:
        self._closed_subs.add(sub_id)
        buf = self.subscriptions.pop(sub_id, None)
        if buf is not None:
            buf.closed = True

    def close(self) -> None:
        self.closed = True
        for buf in self.subscriptions.values():
            buf.closed = True
