"""The asyncio client: :class:`AsyncStation`, the same methods as :class:`~mochi_swarm.Station`
awaited (``await st.snapshot()``), over the same sans-IO session.

Calls may overlap (answers come back by id); one reader task routes every line.
"""

from __future__ import annotations

import asyncio
import os
from typing import Any, Dict, Optional, Union

from ._methods import Methods
from ._session import Item, Session, SubscriptionView, socket_path
from .client import Manual
from .errors import ConnectError, ConnectionClosed, MochiError, NotHolder
from .types import Mode, decode

PathLike = Union[str, "os.PathLike[str]", None]


class AsyncStation(Methods):
    """``st = await AsyncStation.connect(name="my-script")``, or ``async with`` it."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter, path: str) -> None:
        self.path = path
        self._reader = reader
        self._writer = writer
        self._session = Session()
        self._pending: Dict[Any, "asyncio.Future[Any]"] = {}
        self._wake = asyncio.Event()
        self._error: Optional[BaseException] = None
        self._task = asyncio.get_running_loop().create_task(self._read_loop())

    @classmethod
    async def connect(cls, path: PathLike = None, *, name: Optional[str] = None) -> "AsyncStation":
        """Connect to the station (the socket found like the CLI finds it)."""
        p = socket_path(path)
        try:
            reader, writer = await asyncio.open_unix_connection(p, limit=1 << 20)
        except OSError as e:
            raise ConnectError(p, e) from None
        st = cls(reader, writer, p)
        if name is not None:
            await st.hello(name)
        return st

    async def _read_loop(self) -> None:
        try:
            while True:
                data = await self._reader.read(1 << 16)
                if not data:
                    raise ConnectionClosed(f"the station at {self.path} closed the connection")
                for r in self._session.feed(data):
                    fut = self._pending.pop(r.id, None)
                    if fut is not None and not fut.done():
                        fut.set_result(r)
                self._wake.set()
        except (OSError, MochiError) as e:
            self._error = e if isinstance(e, MochiError) else ConnectionClosed(f"the connection broke: {e}")
        finally:
            self._session.close()
            err = self._error or ConnectionClosed(f"the connection to {self.path} is closed")
            for fut in self._pending.values():
                if not fut.done():
                    fut.set_exception(err)
            self._pending.clear()
            self._wake.set()

    async def _call(self, method: str, params: Optional[Dict[str, Any]], result: Any) -> Any:
        if self._session.closed:
            raise self._error or ConnectionClosed(f"the connection to {self.path} is closed")
        rid, line = self._session.request(method, params)
        fut: "asyncio.Future[Any]" = asyncio.get_running_loop().create_future()
        self._pending[rid] = fut
        try:
            self._writer.write(line)
            await self._writer.drain()
            resp = await fut
        finally:
            self._pending.pop(rid, None)
        if resp.error is not None:
            raise resp.error
        return decode(result, resp.result, method)

    async def _wait_lines(self) -> None:
        self._wake.clear()
        await self._wake.wait()

    async def close(self) -> None:
        """Close the connection."""
        self._task.cancel()
        self._writer.close()
        try:
            await self._writer.wait_closed()
        except OSError:
            pass
        self._session.close()

    async def __aenter__(self) -> "AsyncStation":
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    async def subscribe(self, rate_hz: float = 5.0, events: bool = False) -> "AsyncSubscription":
        """``swarm.subscribe``; ``async for`` over the answer."""
        s = await self._subscribe(rate_hz, events)
        return AsyncSubscription(self, self._session.open_subscription(s.subscription))

    def manual(self, blimp: str, release_to: Union[Mode, str] = Mode.AUTO) -> "AsyncManual":
        """``async with st.manual("mochi-01") as m: await m.input(height=2)``."""
        return AsyncManual(self, blimp, release_to)


class AsyncSubscription(SubscriptionView):
    """``async for snap in sub``: snapshots (and events), with the drop counts."""

    def __aiter__(self) -> "AsyncSubscription":
        return self

    async def __anext__(self) -> Item:
        while True:
            item = self._buf.pop()
            if item is not None:
                return item
            if self._buf.closed:
                raise StopAsyncIteration
            await self._station._wait_lines()

    async def close(self) -> None:
        """``swarm.unsubscribe``."""
        if not self._buf.closed and not self._station._session.closed:
            await self._station.unsubscribe(self.id)
        self._station._session.close_subscription(self.id)

    async def __aenter__(self) -> "AsyncSubscription":
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()


class AsyncManual(Manual):
    """The asyncio form of :class:`~mochi_swarm.client.Manual`; the release is shielded from
    a second cancellation (Ctrl-C under ``asyncio.run`` cancels the main task) and bounded
    by ``release_timeout``."""

    async def _aseed(self) -> None:
        snap = await self.station.snapshot()
        self._seed_from(snap)

    async def __aenter__(self) -> "AsyncManual":
        await self._aseed()
        self.taken = await self.station.manual_take(self.blimp)
        return self

    async def __aexit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        release = asyncio.ensure_future(
            asyncio.wait_for(self.station.manual_release(self.blimp, self.release_to), self.release_timeout)
        )
        try:
            self.released = await asyncio.shield(release)
        except asyncio.CancelledError:
            try:
                self.released = await release
            except Exception:
                pass  # the lease lapses with the connection
            raise
        except NotHolder:
            pass
        except Exception as e:
            if exc is None:
                raise
            exc.release_error = e
