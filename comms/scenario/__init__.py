"""The scenario file (docs/interfaces.md): TOML into frozen dataclasses, validated at once.

Every process of a run reads the same resolved scenario, so the schema lives in
the base package. `load_scenario` reads a file or a built-in name, applies
``--set`` overrides, and either returns a `Scenario` or raises `ScenarioError`
listing every problem (file, key path, expected, found).

Modules: `records` (the dataclasses, each default and bound once), `actions`
(script actions and expectations), `schema` (the typed reader), `parse` and
`items` (validation), `overrides` (``--set``), `files` (lookup and reading; the
built-ins live in ``builtins/``), `dump` (back to TOML).
"""

from comms.scenario.actions import (
    OPS,
    SCRIPT_ACTIONS,
    SCRIPT_COMMANDS,
    SERIES_STATS,
    SET_KEY,
    Expect,
    ScriptAction,
)
from comms.scenario.dump import dump_scenario, to_toml_dict
from comms.scenario.dynamics import Dynamics, Pdf, RandomParameter
from comms.scenario.errors import ScenarioError
from comms.scenario.files import builtin_dir, builtin_names, load_scenario, read_raw, resolve_path
from comms.scenario.overrides import apply_override, parse_override_value
from comms.scenario.parse import parse_scenario
from comms.scenario.records import (
    ANTENNA_CONTROLLERS,
    AVOIDANCE,
    DEFAULT_RATES_HZ,
    ESTIMATORS,
    MAX_TICKS,
    MOBILITY_KEYS,
    MOBILITY_MODELS,
    MODES,
    Airspace,
    AntennaConfig,
    AntennaMount,
    Blockage,
    BusSection,
    CooperativeConfig,
    DenialWindow,
    Environment,
    Follower,
    GameConfig,
    GcsConfig,
    GpsConfig,
    HostConfig,
    Mobility,
    OnboardConfig,
    RadioConfig,
    RunConfig,
    Scenario,
    Start,
    TelemetryConfig,
    VehicleConfig,
    WorldConfig,
)

__all__ = [
    "ANTENNA_CONTROLLERS", "AVOIDANCE", "DEFAULT_RATES_HZ", "ESTIMATORS", "MAX_TICKS",
    "MOBILITY_KEYS", "MOBILITY_MODELS", "MODES", "OPS", "SCRIPT_ACTIONS", "SCRIPT_COMMANDS",
    "SERIES_STATS", "SET_KEY", "Airspace", "AntennaConfig", "AntennaMount", "Blockage",
    "BusSection", "CooperativeConfig", "DenialWindow", "Dynamics", "Environment", "Expect",
    "Follower", "GameConfig", "GcsConfig", "HostConfig", "GpsConfig", "Mobility", "OnboardConfig",
    "Pdf", "RadioConfig", "RandomParameter", "RunConfig", "Scenario", "ScenarioError",
    "ScriptAction", "Start", "TelemetryConfig", "VehicleConfig", "WorldConfig", "apply_override",
    "builtin_dir", "builtin_names", "dump_scenario", "load_scenario", "parse_override_value",
    "parse_scenario", "read_raw", "resolve_path", "to_toml_dict",
]
