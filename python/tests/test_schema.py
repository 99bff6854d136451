"""The package against the station's machine-readable method table, ``docs/api.schema.json``.

Methods, parameters, result fields (deeply, through every nested object) and enum values
must match, so the package cannot drift from the daemon.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import os
import typing
from typing import Any, Dict, List, Optional

import pytest

from mochi_swarm._methods import METHODS, NOTIFICATIONS
from mochi_swarm.types import EventNote, PushProgress, SnapshotNote, WireEnum, _hints, wire_fields

from conftest import REPO

NOTE_TYPES = {"swarm.snapshot": SnapshotNote, "swarm.event": EventNote, "param.progress": PushProgress}
SCHEMA_FILE = REPO / "docs" / "api.schema.json"


@pytest.fixture(scope="module")
def schema() -> Dict[str, Any]:
    if not SCHEMA_FILE.exists():
        if os.environ.get("MOCHI_CI") == "1":
            pytest.fail(f"{SCHEMA_FILE} is missing")
        pytest.skip(f"{SCHEMA_FILE} is missing")
    return json.loads(SCHEMA_FILE.read_text())


class Resolver:
    def __init__(self, root: Dict[str, Any]) -> None:
        self.root = root

    def resolve(self, s: Any, local: Any) -> Any:
        seen = 0
        while isinstance(s, dict) and "$ref" in s:
            ref = s["$ref"]
            assert ref.startswith("#/"), f"only local $ref are followed: {ref}"
            s = self._pointer(local, ref) or self._pointer(self.root, ref)
            assert s is not None, f"unresolved $ref {ref}"
            seen += 1
            assert seen < 50, f"$ref loop at {ref}"
        return s

    @staticmethod
    def _pointer(doc: Any, ref: str) -> Any:
        cur = doc
        for part in ref[2:].split("/"):
            part = part.replace("~1", "/").replace("~0", "~")
            if not isinstance(cur, dict) or part not in cur:
                return None
            cur = cur[part]
        return cur

    def alternatives(self, s: Any, local: Any) -> List[Any]:
        """The non-null alternatives of a schema (anyOf / oneOf / type lists flattened)."""
        s = self.resolve(s, local)
        if not isinstance(s, dict):
            return [s]
        for key in ("anyOf", "oneOf", "allOf"):
            if key in s:
                out = []
                for a in s[key]:
                    out += self.alternatives(a, local)
                return [a for a in out if not (isinstance(a, dict) and a.get("type") == "null")]
        return [s]

    def properties(self, s: Any, local: Any) -> Optional[Dict[str, Any]]:
        for a in self.alternatives(s, local):
            if isinstance(a, dict) and "properties" in a:
                return a["properties"]
        return None

    def items(self, s: Any, local: Any) -> Optional[Any]:
        for a in self.alternatives(s, local):
            if isinstance(a, dict) and "items" in a and isinstance(a["items"], dict):
                return a["items"]
        return None

    def enum(self, s: Any, local: Any) -> Optional[List[str]]:
        for a in self.alternatives(s, local):
            if isinstance(a, dict) and "enum" in a:
                return [v for v in a["enum"] if isinstance(v, str)]
            if isinstance(a, dict) and "const" in a and isinstance(a["const"], str):
                vals = [a["const"]]
                return vals
        return None


def _strip(tp: Any) -> Any:
    """``Optional[X]`` → X."""
    if typing.get_origin(tp) is typing.Union:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return args[0] if len(args) == 1 else tp
    return tp


def compare(tp: Any, s: Any, local: Any, r: Resolver, where: str, problems: List[str]) -> None:
    """Collect every difference between Python type ``tp`` and JSON Schema ``s``."""
    tp = _strip(tp)
    origin = typing.get_origin(tp)
    if origin in (list, List):
        items = r.items(s, local)
        (item_tp,) = typing.get_args(tp) or (Any,)
        if items is None:
            if dataclasses.is_dataclass(_strip(item_tp)):
                problems.append(f"{where}: a list of {item_tp} here, the schema has no items")
            return
        compare(item_tp, items, local, r, f"{where}[]", problems)
        return
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        values = r.enum(s, local)
        if values is not None and issubclass(tp, WireEnum):
            ours = {m.value for m in tp}
            missing = sorted(set(values) - ours)
            if missing:
                problems.append(f"{where}: {tp.__name__} lacks wire values {missing}")
        return
    if dataclasses.is_dataclass(tp):
        props = r.properties(s, local)
        if props is None:
            problems.append(f"{where}: {tp.__name__} here, the schema has no object properties")
            return
        fields = set(wire_fields(tp))
        for name in sorted(set(props) - fields):
            problems.append(f"{where}.{name}: in the schema, not in {tp.__name__}")
        for name in sorted(fields - set(props)):
            problems.append(f"{where}.{name}: in {tp.__name__}, not in the schema")
        hints = _hints(tp)
        for name in sorted(fields & set(props)):
            compare(hints[name], props[name], local, r, f"{where}.{name}", problems)


def test_the_method_list_is_the_stations(schema):
    assert sorted(schema["methods"]) == sorted(METHODS)


def test_every_method_takes_the_stations_parameters(schema):
    r = Resolver(schema)
    problems = []
    for name, spec in METHODS.items():
        m = schema["methods"][name]
        props = r.properties(m.get("params", {}), m) or {}
        if set(props) != set(spec.params):
            problems.append(f"{name}: params {sorted(props)} in the schema, {sorted(spec.params)} here")
    assert not problems, "\n".join(problems)


def test_every_result_has_the_stations_fields_and_enum_values(schema):
    r = Resolver(schema)
    problems: List[str] = []
    for name, spec in METHODS.items():
        m = schema["methods"][name]
        compare(spec.result, m.get("result", {}), m, r, name, problems)
    assert not problems, "\n".join(problems)


def test_notifications_match(schema):
    r = Resolver(schema)
    notes = schema.get("notifications", {})
    assert sorted(notes) == sorted(NOTIFICATIONS)
    problems = []
    for name, fields in NOTIFICATIONS.items():
        props = r.properties(notes[name].get("params", {}), notes[name]) or {}
        if set(props) != set(fields):
            problems.append(f"{name}: {sorted(props)} in the schema, {sorted(fields)} here")
        compare(NOTE_TYPES[name], notes[name].get("params", {}), notes[name], r, name, problems)
    assert not problems, "\n".join(problems)
