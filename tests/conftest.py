"""Shared test helpers: small scenarios built in code."""

from __future__ import annotations

import copy
from typing import Any

import pytest

from comms.scenario import Scenario, parse_scenario

BASE: dict[str, Any] = {
    "run": {"name": "t", "seed": 7, "dt_s": 0.1, "duration_s": 10.0},
    "vehicle": [
        {"sysid": 1, "start": {"x_m": 0.0, "y_m": 0.0, "alt_m": 100.0},
         "mobility": {"model": "smooth_turn"}, "antennas": [{"peer": 2, "yaw_deg": 0.0}]},
        {"sysid": 2, "start": {"x_m": 300.0, "y_m": 0.0, "alt_m": 100.0},
         "mobility": {"model": "hold"}},
    ],
}


def make_scenario(**sections: Any) -> Scenario:
    """BASE with top-level sections replaced or merged (``run=...`` merges into [run])."""
    raw = copy.deepcopy(BASE)
    for key, value in sections.items():
        if isinstance(value, dict) and isinstance(raw.get(key), dict):
            raw[key].update(value)
        else:
            raw[key] = value
    return parse_scenario(raw, "<test>")


@pytest.fixture
def base_raw() -> dict[str, Any]:
    return copy.deepcopy(BASE)
