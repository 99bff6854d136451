"""The synchronous client: :class:`Station`.

One blocking Unix socket; notifications that arrive while a call waits are kept for their
subscription. Use one :class:`Station` from one thread (open one per thread otherwise).
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import threading
from typing import Any, Callable, Dict, Iterator, Optional, Union

from ._methods import Methods
from ._session import Item, Session, SubscriptionView, socket_path
from .errors import ConnectError, ConnectionClosed, NotHolder
from .types import CommandResult, Mode, PushProgress, decode

PathLike = Union[str, "os.PathLike[str]", None]


class Station(Methods):
    """A connection to ``mochi station``.

    ``Station()`` connects to the socket the CLI would use (``$MOCHI_SOCKET``, then the XDG
    default); ``name`` introduces this client (``client.hello``). Every method of
    docs/api.md is a method here (:class:`~mochi_swarm._methods.Methods`); errors raise
    :class:`~mochi_swarm.errors.RpcError` subclasses. ``timeout`` (seconds, default none)
    bounds each wait for the station.
    """

    def __init__(self, path: PathLike = None, *, name: Optional[str] = None, timeout: Optional[float] = None) -> None:
        self.path = socket_path(path)
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            self._sock.connect(self.path)
        except OSError as e:
            self._sock.close()
            raise ConnectError(self.path, e) from None
        self._sock.settimeout(timeout)
        self._session = Session()
        self._responses: Dict[Any, Any] = {}
        if name is not None:
            self.hello(name)

    # ---- I/O

    def _read(self) -> None:
        try:
            data = self._sock.recv(1 << 16)
        except socket.timeout:
            raise TimeoutError(f"no answer from the station at {self.path} in time") from None
        except OSError as e:
            self._session.close()
            raise ConnectionClosed(f"the connection to {self.path} broke: {e}") from None
        if not data:
            self._session.close()
            raise ConnectionClosed(f"the station at {self.path} closed the connection")
        for r in self._session.feed(data):
            self._responses[r.id] = r

    def _call(self, method: str, params: Optional[Dict[str, Any]], result: Any) -> Any:
        if self._session.closed:
            raise ConnectionClosed(f"the connection to {self.path} is closed")
        rid, line = self._session.request(method, params)
        try:
            self._sock.sendall(line)
        except OSError as e:
            self._session.close()
            raise ConnectionClosed(f"cannot send to {self.path}: {e}") from None
        try:
            while rid not in self._responses:
                self._read()
        finally:
            # An interrupted call (Ctrl-C) leaves no answer behind for later.
            resp = self._responses.pop(rid, None)
            self._responses.clear()
        if resp.error is not None:
            raise resp.error
        return decode(result, resp.result, method)

    def close(self) -> None:
        """Close the connection (a held Manual lease then lapses within 500 ms)."""
        self._session.close()
        self._sock.close()

    def __enter__(self) -> "Station":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- subscriptions, progress, Manual

    def subscribe(self, rate_hz: float = 5.0, events: bool = False) -> "Subscription":
        """``swarm.subscribe``: snapshots at ``rate_hz`` (≤ 50; 0 = none) and, with
        ``events=True``, events. Iterate the answer; ``close()`` it (or use ``with``)."""
        s = self._subscribe(rate_hz, events)
        return Subscription(self, self._session.open_subscription(s.subscription))

    @property
    def progress(self) -> "list[PushProgress]":
        """The ``param.progress`` notifications received so far (newest last, bounded)."""
        return list(self._session.progress)

    @contextlib.contextmanager
    def on_progress(self, callback: Callable[[PushProgress], None]) -> Iterator[None]:
        """Call ``callback`` with each ``param.progress`` while the block runs."""
        old = self._session.on_progress
        self._session.on_progress = callback
        try:
            yield
        finally:
            self._session.on_progress = old

    def manual(self, blimp: str, release_to: Union[Mode, str] = Mode.AUTO) -> "Manual":
        """Hold ``blimp`` in Manual for a ``with`` block; it is handed back to
        ``release_to`` when the block ends, also on an exception or Ctrl-C."""
        return Manual(self, blimp, release_to)


class Subscription(SubscriptionView):
    """The notifications of one subscription: iterate for :class:`~mochi_swarm.types.SwarmSnapshot`
    (and :class:`~mochi_swarm.types.Event` when subscribed with ``events=True``)."""

    def next(self) -> Item:
        """The next snapshot or event (waits for it)."""
        while True:
            item = self._buf.pop()
            if item is not None:
                return item
            if self._buf.closed:
                raise StopIteration
            self._station._read()

    def __iter__(self) -> "Subscription":
        return self

    def __next__(self) -> Item:
        return self.next()

    def close(self) -> None:
        """``swarm.unsubscribe`` (nothing more arrives)."""
        if not self._buf.closed and not self._station._session.closed:
            self._station.unsubscribe(self.id)
        self._station._session.close_subscription(self.id)

    def __enter__(self) -> "Subscription":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@contextlib.contextmanager
def deferred_sigint() -> Iterator[None]:
    """Hold Ctrl-C back while the block runs (main thread only); raise it after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    hits = []
    old = signal.signal(signal.SIGINT, lambda *_: hits.append(1))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
    if hits:
        raise KeyboardInterrupt


@contextlib.contextmanager
def _bounded_wait(station: Any, seconds: float) -> Iterator[None]:
    """Each wait of ``station`` for the block lasts at most ``seconds`` (or its own shorter
    timeout); its timeout is restored after."""
    sock = getattr(station, "_sock", None)
    if sock is None:
        yield
        return
    old = sock.gettimeout()
    if old is None or old > seconds:
        sock.settimeout(seconds)
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            sock.settimeout(old)


class Manual:
    """``with station.manual("mochi-01") as m: m.input(height=2.0)``: Manual for a block.

    Entering takes the blimp (``manual.take``, refused with
    :class:`~mochi_swarm.errors.LeaseHeld` naming the holder); leaving hands it back with
    ``manual.release`` whatever ended the block, Ctrl-C held back until the release is done.
    The release waits at most ``release_timeout`` seconds for the station (10 s, or the
    station's own ``timeout`` if shorter), so a Ctrl-C never leaves a script hanging: the
    lease then lapses with the connection. A release that fails while the block raised is
    attached to that exception as a note (``release_error``); otherwise it raises.
    """

    release_timeout: float = 10.0

    def __init__(self, station: Any, blimp: str, release_to: Union[Mode, str]) -> None:
        self.station = station
        self.blimp = blimp
        self.release_to = release_to
        self.taken: Optional[CommandResult] = None
        self.released: Optional[CommandResult] = None
        self._last = {"height": 0.0, "yaw": 0.0, "forward": 0.0, "aux": 0.0}

    def _seed_from(self, snap: Any) -> None:
        b = snap.blimp(self.blimp)
        t = b.telemetry if b is not None else None
        if t is not None:
            self._last.update(height=t.height, yaw=t.yaw)

    def input(
        self,
        height: Optional[float] = None,
        yaw: Optional[float] = None,
        forward: Optional[float] = None,
        aux: Optional[float] = None,
    ) -> Any:
        """``manual.input``; a setpoint left out keeps its last value (at the start: the
        blimp's height and yaw, no thrust)."""
        for k, v in (("height", height), ("yaw", yaw), ("forward", forward), ("aux", aux)):
            if v is not None:
                self._last[k] = float(v)
        return self.station.manual_input(self.blimp, **self._last)

    def __enter__(self) -> "Manual":
        self._seed_from(self.station.snapshot())
        self.taken = self.station.manual_take(self.blimp)
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        try:
            with deferred_sigint(), _bounded_wait(self.station, self.release_timeout):
                self.released = self.station.manual_release(self.blimp, self.release_to)
        except NotHolder:
            pass  # the lease is gone already: nothing to hand back
        except Exception as e:
            if exc is None:
                raise
            exc.release_error = e
