"""The fully resolved scenario back to TOML (``parse_scenario`` inverts it)."""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, fields
from typing import Any

from comms.scenario.records import MOBILITY_KEYS, Scenario


def _clean(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items() if v is not None}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value


def _non_default(obj: Any) -> dict[str, Any]:
    """The fields of a dataclass that differ from their defaults (required ones always)."""
    out = {}
    for f in fields(obj):
        value = getattr(obj, f.name)
        if f.default is dataclasses.MISSING or value != f.default:
            out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


def to_toml_dict(s: Scenario) -> dict[str, Any]:
    """The fully resolved scenario as a TOML-ready dict."""
    out: dict[str, Any] = {}
    for f in fields(s):
        if f.name in ("source", "vehicles", "telemetry", "script", "expect"):
            continue
        out[f.name] = _clean(asdict(getattr(s, f.name)))
    out["script"] = [_non_default(a) for a in s.script]
    out["expect"] = [_non_default(e) for e in s.expect]
    out["telemetry"] = {"rates_hz": dict(s.telemetry.rates_hz)}
    out["vehicle"] = []
    for v in s.vehicles:
        d = _clean(asdict(v))
        model = v.mobility.model
        d["mobility"] = {"model": model,
                         **{k: getattr(v.mobility, k) for k in MOBILITY_KEYS[model]}}
        out["vehicle"].append(d)
    if s.world.airspace.kind == "open":
        out["world"]["airspace"] = {"kind": "open"}
    return out


def dump_scenario(s: Scenario) -> str:
    import tomli_w

    return tomli_w.dumps(to_toml_dict(s))
