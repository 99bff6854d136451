"""mochi_swarm: scripts and analysis for the mochi ground station.

- :class:`Station` (blocking) and :class:`AsyncStation` (asyncio) speak the station's local
  API (docs/api.md: JSON-RPC 2.0 on a Unix socket) over one sans-IO core; every method has
  keyword arguments and a typed result (:mod:`mochi_swarm.types`), errors are
  :class:`RpcError` subclasses carrying ``code``, ``message`` and ``data``.
- Helpers: :meth:`Station.push_profile`, :meth:`Station.manual` (a block of code in Manual
  that always hands the blimp back), :func:`estop`.
- :mod:`mochi_swarm.analysis` (``pip install mochi-swarm[analysis]``) opens MCAP recordings
  as pandas DataFrames.

The API part needs nothing beyond the standard library.
"""

from __future__ import annotations

from ._session import socket_path
from .aio import AsyncStation, AsyncSubscription
from .client import Manual, Station, Subscription
from .errors import (
    BadProfile,
    Busy,
    ConnectError,
    ConnectionClosed,
    DecodeError,
    InternalError,
    InvalidParams,
    InvalidRequest,
    LeaseHeld,
    LinkDown,
    MethodNotFound,
    MochiError,
    NeedsConfirm,
    NotHolder,
    ParseError,
    ProtocolError,
    RpcError,
    Timeout,
    UnknownBlimp,
    Unsupported,
)
from .types import *  # noqa: F401,F403  (the result types and enums)
from .types import EstopReport

__version__ = "0.1.0"


def estop(path: "str | None" = None, *, timeout: float = 10.0) -> EstopReport:
    """E-stop every blimp of the station at ``path`` (default: the CLI's socket) and answer
    once each confirmed or timed out: ``python -c 'import mochi_swarm; mochi_swarm.estop()'``."""
    with Station(path, name="mochi_swarm.estop", timeout=timeout) as st:
        return st.estop_all()


__all__ = [
    "AsyncStation",
    "AsyncSubscription",
    "BadProfile",
    "Busy",
    "ConnectError",
    "ConnectionClosed",
    "DecodeError",
    "InternalError",
    "InvalidParams",
    "InvalidRequest",
    "LeaseHeld",
    "LinkDown",
    "Manual",
    "MethodNotFound",
    "MochiError",
    "NeedsConfirm",
    "NotHolder",
    "ParseError",
    "ProtocolError",
    "RpcError",
    "Station",
    "Subscription",
    "Timeout",
    "UnknownBlimp",
    "Unsupported",
    "estop",
    "socket_path",
]
