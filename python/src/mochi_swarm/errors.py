"""Errors: the station's JSON-RPC errors as exceptions carrying ``code``, ``message``, ``data``.

Each code of docs/api.md has its own subclass of :class:`RpcError`, so a script can write
``except LeaseHeld as e: print(e.holder)``; codes this package does not know arrive as a plain
:class:`RpcError` with the code kept.
"""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Type


class MochiError(Exception):
    """Base class of every error of this package."""


class ConnectError(MochiError):
    """The station's socket could not be opened."""

    def __init__(self, path: str, cause: OSError) -> None:
        super().__init__(f"cannot connect to the station at {path}: {cause} (is `mochi station` running?)")
        self.path = path
        self.cause = cause


class ConnectionClosed(MochiError):
    """The station closed the connection (or it broke) before the answer came."""


class ProtocolError(MochiError):
    """The station sent a line that is not JSON-RPC 2.0 (the message names it)."""


class DecodeError(MochiError):
    """A result did not have the shape this package expects; names the field."""


class RpcError(MochiError):
    """An error answer of the station: ``code``, ``message`` and, where useful, ``data``."""

    #: The code this class stands for (``None``: any).
    CODE: Optional[int] = None

    def __init__(self, code: int, message: str, data: Any = None) -> None:
        super().__init__(f"{message} (code {code})")
        self.code = code
        self.message = message
        self.data = data

    @staticmethod
    def from_wire(obj: Dict[str, Any]) -> "RpcError":
        """The exception for a JSON-RPC error object (the subclass of its code)."""
        code = int(obj.get("code", INTERNAL_ERROR))
        cls = _BY_CODE.get(code, RpcError)
        return cls(code, str(obj.get("message", "")), obj.get("data"))


PARSE_ERROR = -32700
INVALID_REQUEST = -32600
METHOD_NOT_FOUND = -32601
INVALID_PARAMS = -32602
INTERNAL_ERROR = -32603
UNKNOWN_BLIMP = -32001
LEASE_HELD = -32002
NOT_HOLDER = -32003
LINK_DOWN = -32004
TIMEOUT = -32005
UNSUPPORTED = -32006
BAD_PROFILE = -32007
NEEDS_CONFIRM = -32008
BUSY = -32009


class ParseError(RpcError):
    """-32700: the line was not JSON."""

    CODE = PARSE_ERROR


class InvalidRequest(RpcError):
    """-32600: not a valid request object, or a line longer than 1 MiB."""

    CODE = INVALID_REQUEST


class MethodNotFound(RpcError):
    """-32601: no such method."""

    CODE = METHOD_NOT_FOUND


class InvalidParams(RpcError):
    """-32602: bad or missing parameters."""

    CODE = INVALID_PARAMS


class InternalError(RpcError):
    """-32603: internal error of the station."""

    CODE = INTERNAL_ERROR


class UnknownBlimp(RpcError):
    """-32001: not a roster name, radio id or heard MAC."""

    CODE = UNKNOWN_BLIMP


class LeaseHeld(RpcError):
    """-32002: another client holds this blimp in Manual; :attr:`holder` names it."""

    CODE = LEASE_HELD

    @property
    def holder(self) -> Optional[str]:
        """The client holding the blimp, as the station names it."""
        return self.data.get("holder") if isinstance(self.data, dict) else None


class NotHolder(RpcError):
    """-32003: this client does not hold the blimp (manual.input / manual.release)."""

    CODE = NOT_HOLDER


class LinkDown(RpcError):
    """-32004: no dongle link is up."""

    CODE = LINK_DOWN


class Timeout(RpcError):
    """-32005: the blimp did not answer in time."""

    CODE = TIMEOUT


class Unsupported(RpcError):
    """-32006: this link cannot do it (a replay cannot transmit; replay.* on a live link)."""

    CODE = UNSUPPORTED


class BadProfile(RpcError):
    """-32007: invalid parameter profile or value; nothing was sent. :attr:`errors` lists them."""

    CODE = BAD_PROFILE

    @property
    def errors(self) -> List[str]:
        """The ``file:line: message`` entries of ``data.errors``."""
        if isinstance(self.data, dict) and isinstance(self.data.get("errors"), list):
            return [str(e) for e in self.data["errors"]]
        return []


class NeedsConfirm(RpcError):
    """-32008: the command needs ``confirm=True``."""

    CODE = NEEDS_CONFIRM


class Busy(RpcError):
    """-32009: busy or refused by state (e.g. the e-stop is latched)."""

    CODE = BUSY


_BY_CODE: Dict[int, Type[RpcError]] = {
    c.CODE: c
    for c in (
        ParseError,
        InvalidRequest,
        MethodNotFound,
        InvalidParams,
        InternalError,
        UnknownBlimp,
        LeaseHeld,
        NotHolder,
        LinkDown,
        Timeout,
        Unsupported,
        BadProfile,
        NeedsConfirm,
        Busy,
    )
    if c.CODE is not None
}
