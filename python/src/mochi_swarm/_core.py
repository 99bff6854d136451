"""The sans-IO core of both clients: line framing, request ids, and what each line means.

Nothing here touches a socket. :class:`Protocol` turns calls into bytes to send and bytes
received into :class:`Response` / :class:`Note` events; the synchronous and the asyncio
client only move those bytes, so the two cannot differ in how they speak JSON-RPC.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Union

from .errors import ProtocolError, RpcError

#: The protocol tag of every envelope.
JSONRPC = "2.0"
#: The longest line the station accepts (newline excluded); it refuses longer requests.
MAX_LINE = 1 << 20
#: The longest line this client buffers from the station before it gives up on the stream.
MAX_INBOUND_LINE = 64 << 20


@dataclass
class Response:
    """The station's answer to request ``id``: ``result`` or ``error``."""

    id: Any
    result: Any = None
    error: Optional[RpcError] = None


@dataclass
class Note:
    """A notification from the station (``swarm.snapshot``, ``swarm.event``, ``param.progress``)."""

    method: str
    params: Any


Event = Union[Response, Note]


class Protocol:
    """JSON-RPC 2.0 over newline-delimited JSON, without I/O.

    ``request()`` gives the id and the bytes to write; ``feed()`` takes whatever bytes were
    read and yields each complete line as a :class:`Response` or :class:`Note`. A line that
    is not a JSON object of either kind raises :class:`ProtocolError` naming the line.
    """

    def __init__(self) -> None:
        self._next_id = 1
        self._buf = bytearray()

    def request(self, method: str, params: Optional[Dict[str, Any]] = None) -> "tuple[int, bytes]":
        """A request line for ``method`` and its id."""
        rid = self._next_id
        self._next_id += 1
        msg: Dict[str, Any] = {"jsonrpc": JSONRPC, "id": rid, "method": method}
        if params is not None:
            msg["params"] = params
        line = json.dumps(msg, separators=(",", ":"), allow_nan=False).encode("utf-8") + b"\n"
        if len(line) - 1 > MAX_LINE:
            raise ValueError(
                f"{method}: request of {len(line) - 1} bytes is longer than the station accepts ({MAX_LINE})"
            )
        return rid, line

    def feed(self, data: bytes) -> List[Event]:
        """Take bytes read from the station; return the events of every complete line."""
        self._buf += data
        events: List[Event] = []
        while True:
            nl = self._buf.find(b"\n")
            if nl < 0:
                if len(self._buf) > MAX_INBOUND_LINE:
                    size = len(self._buf)
                    self._buf.clear()
                    raise ProtocolError(f"a line from the station exceeds {MAX_INBOUND_LINE} bytes ({size} so far)")
                return events
            line = bytes(self._buf[:nl])
            del self._buf[: nl + 1]
            if line.strip():
                events.append(parse_line(line))

    def pending_bytes(self) -> int:
        """Bytes of an incomplete line held back until its newline arrives."""
        return len(self._buf)


def parse_line(line: bytes) -> Event:
    """One line from the station as a :class:`Response` or a :class:`Note`."""
    try:
        msg = json.loads(line.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as e:
        raise ProtocolError(f"not JSON from the station: {e}: {_clip(line)}") from None
    if not isinstance(msg, dict):
        raise ProtocolError(f"not a JSON object from the station: {_clip(line)}")
    if "id" in msg and ("result" in msg or "error" in msg):
        err = msg.get("error")
        if err is not None:
            if not isinstance(err, dict) or not isinstance(err.get("code"), int):
                raise ProtocolError(f"malformed error object: {_clip(line)}")
            return Response(id=msg["id"], error=RpcError.from_wire(err))
        return Response(id=msg["id"], result=msg.get("result"))
    if "id" not in msg and isinstance(msg.get("method"), str):
        return Note(method=msg["method"], params=msg.get("params"))
    raise ProtocolError(f"neither a response nor a notification: {_clip(line)}")


def _clip(line: bytes, n: int = 200) -> str:
    text = line.decode("utf-8", "replace")
    return text if len(text) <= n else text[:n] + "…"
