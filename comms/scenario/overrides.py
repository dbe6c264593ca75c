"""``--set key.path=value``: overrides applied to a decoded scenario before validation."""

from __future__ import annotations

import re
import tomllib
from typing import Any

from comms.scenario.errors import ScenarioError
from comms.scenario.schema import describe


def parse_override_value(text: str) -> Any:
    """A ``--set`` value: any TOML value (``20``, ``true``, ``[1, 2]``), else a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _vehicle_table(raw: dict[str, Any], path: str, sysid_text: str, source: str) -> dict:
    try:
        sysid = int(sysid_text)
    except ValueError:
        raise ScenarioError([f"{source}: {path}: expected a sysid after 'vehicle.', "
                             f"found {sysid_text!r}"]) from None
    vehicles = raw.get("vehicle", [])
    if not isinstance(vehicles, list) or not all(isinstance(v, dict) for v in vehicles):
        raise ScenarioError([f"{source}: {path}: expected the file's vehicle to be an array "
                             f"of tables ([[vehicle]]), found {describe(vehicles)}"])
    match = [v for v in vehicles if v.get("sysid") == sysid]
    if not match:
        raise ScenarioError([f"{source}: {path}: expected the sysid of a vehicle, "
                             f"found {sysid}"])
    return match[0]


_SEGMENT = re.compile(r'"([^"]*)"|([^."]+)')


def _segments(path: str) -> list[str] | None:
    """A dotted key path's segments, a segment in double quotes as TOML writes a key with
    dots in it (``onboard.params."mypkg.ctl:Steer".gain``); None if the quotes do not
    close."""
    parts, pos = [], 0
    while pos <= len(path):
        m = _SEGMENT.match(path, pos)
        if m is None:
            return None if '"' in path[pos:] else parts + [""]
        parts.append(m.group(1) if m.group(1) is not None else m.group(2))
        pos = m.end()
        if pos == len(path):
            return parts
        if path[pos] != ".":
            return None
        pos += 1
    return parts + [""]


def apply_override(raw: dict[str, Any], assignment: str, source: str = "--set") -> None:
    """Apply ``key.path=value`` to a decoded scenario in place.

    In ``vehicle.N.…`` the segment N is the vehicle's sysid; a segment in double quotes
    may hold dots (an app's ``package.module:attr``).
    """
    if "=" not in assignment:
        raise ScenarioError([f"{source}: {assignment}: expected key.path=value, found no '='"])
    path, value_text = assignment.split("=", 1)
    parts = _segments(path.strip())
    if parts is None or not all(parts):
        raise ScenarioError([f"{source}: {path}: expected a dotted key path, found empty parts"])
    node: Any = raw
    walk = parts[:-1]
    if parts[0] == "vehicle":
        if len(parts) < 3:
            raise ScenarioError([f"{source}: {path}: expected vehicle.<sysid>.<key>, "
                                 f"found {len(parts)} parts"])
        node, walk = _vehicle_table(raw, path, parts[1], source), parts[2:-1]
    done = len(parts) - 1 - len(walk)
    for i, part in enumerate(walk):
        nxt = node.setdefault(part, {})
        if not isinstance(nxt, dict):
            raise ScenarioError([f"{source}: {path}: expected "
                                 f"{'.'.join(parts[:done + i + 1])} to be a table, "
                                 f"found {describe(nxt)}"])
        node = nxt
    node[parts[-1]] = parse_override_value(value_text)
