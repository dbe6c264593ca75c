"""The fully resolved scenario back to TOML (``parse_scenario`` inverts it)."""

from __future__ import annotations

from dataclasses import asdict, fields
from typing import Any

from comms.scenario.records import MOBILITY_KEYS, Scenario


def _clean(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items() if v is not None}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value


def _params(params) -> dict[str, dict[str, Any]]:
    return {app: dict(values) for app, values in params}


def to_toml_dict(s: Scenario) -> dict[str, Any]:
    """The fully resolved scenario as a TOML-ready dict."""
    out: dict[str, Any] = {}
    for f in fields(s):
        if f.name in ("source", "vehicles", "telemetry", "script", "expect", "cooperative",
                      "game", "hosts"):
            continue
        out[f.name] = _clean(asdict(getattr(s, f.name)))
    out["onboard"]["params"] = _params(s.onboard.params)
    out["script"] = [a.to_toml() for a in s.script]
    out["expect"] = [e.to_toml() for e in s.expect]
    out["telemetry"] = {"rates_hz": dict(s.telemetry.rates_hz)}
    out["vehicle"] = []
    for v in s.vehicles:
        d = _clean(asdict(v))
        model = v.mobility.model
        d["mobility"] = {"model": model,
                         **{k: getattr(v.mobility, k) for k in MOBILITY_KEYS[model]}}
        del d["onboard"], d["apps"], d["params"], d["external_companion"], d["dynamics"]
        if v.dynamics.enabled:
            d["dynamics"] = v.dynamics.to_toml()
        if v.external_companion:
            d["companion"] = {"external": v.external_companion}
        if v.onboard or v.apps or v.params:
            d["onboard"] = {**dict(v.onboard), **({"apps": list(v.apps)} if v.apps else {}),
                            **({"params": _params(v.params)} if v.params else {})}
        out["vehicle"].append(d)
    if s.hosts:
        out["hosts"] = {h.name: {"sysids": list(h.sysids), "channel": h.channel}
                        for h in s.hosts}
    if s.cooperative.enabled:
        coop = _clean(asdict(s.cooperative))
        coop["follower"] = coop.pop("followers")
        out["cooperative"] = coop
    if s.game.enabled:
        out["game"] = asdict(s.game)
    if s.world.airspace.kind == "open":
        out["world"]["airspace"] = {"kind": "open"}
    return out


def dump_scenario(s: Scenario) -> str:
    import tomli_w

    return tomli_w.dumps(to_toml_dict(s))
