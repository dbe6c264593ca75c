"""The onboard app API: what code on a companion computer receives each tick and returns.

A companion runs a list of apps, one per slot (``estimator``, ``avoidance``,
``formation``, ``antenna_controller``, in that order) and then any number of extra
ones. Each tick every app is given an `AppInput` and returns an `AppOutput`; what an
app returns is what the apps after it see (the estimator's estimates, whether avoidance
steers, the learned RSSI models) and what the companion sends (plate headings as
gimbal-manager commands, a velocity setpoint, an avoidance command) or records (named
values, text, MAVLink messages for the recording). The built-in algorithms are apps of
this same API (`controllers.builtin_apps`); how an app is named and loaded is
`controllers.app_loading`.

An app is a class (or any callable) taking an `AppContext` and returning an object with
``step(AppInput) -> AppOutput``. It may declare ``Params``, a dataclass whose fields are
its parameters with their defaults: ``[onboard.params.<name>]`` (and a vehicle's own)
are checked against it, and the app gets an instance as ``ctx.params``. It may declare
``slot`` (the slot it is written for). Everything it is given is what the UAV itself has:
its own telemetry and navigation, what its radio delivered, the mission plan without
the environment truth (`onboard_plan`), its parameters and a seeded random stream of its
own. Truth never reaches an app.

Units: SI and radians; positions in the scenario's local ENU frame (east, north);
headings ENU (counter-clockwise from east); plate headings in the world frame.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from comms.dialect import swarmlink as mav
from comms.scenario import Scenario
from controllers.companion_wire import Heard, OwnTelemetry
from controllers.sense_avoid import Command
from estimators.neighbour import ManeuverPrior
from estimators.rssi_model import RssiModel

SLOTS = ("estimator", "avoidance", "formation", "antenna_controller")


class AppError(Exception):
    """An app that cannot be loaded, built or stepped: one line naming the app."""


@dataclass(frozen=True)
class Navigation:
    """The UAV's own navigation estimate (the estimator's): state ``x`` = (x, y, heading)
    and its covariance ``P`` at the tick's time; altitude; each antenna's world-frame
    heading by the peer it serves (from the plates' reported yaw and the heading)."""

    x: np.ndarray
    P: np.ndarray  # noqa: N815
    altitude_m: float
    antenna_headings: Mapping[int, float]
    gps_xy: tuple[float, float] | None = None  # this tick's own fix, if any


@dataclass(frozen=True)
class NeighbourEstimate:
    """One neighbour as the estimator sees it: the state (x, y, heading, speed, turn rate)
    at ``t_s`` (one step behind the tick: the relayed fix it used was taken then), wrapped
    into a torus airspace (``x_reported``: before wrapping, as SWARM_ESTIMATE carries it),
    its covariance, the learned maneuver prior, its altitude, and what this step used."""

    x: np.ndarray
    x_reported: np.ndarray
    P: np.ndarray  # noqa: N815
    t_s: float
    intention: ManeuverPrior
    altitude_m: float | None
    switch_probability: float
    used_gps: bool
    used_rssi: bool
    last_gps: tuple[float, float] | None


@dataclass(frozen=True)
class AppContext:
    """What an app is built with: its UAV, the step, the mission plan, its parameters, its
    random stream, and its plates (plate id -> the peer that plate's antenna serves)."""

    sysid: int
    dt_s: float
    plan: Scenario
    params: Any
    rng: np.random.Generator
    plates: Mapping[int, int]
    name: str = ""
    batched: bool = True  # the built-ins' compiled kernels (False: their reference form)


@dataclass(slots=True)
class AppInput:
    """One tick, as an app sees it (treat it as read-only: the mappings are read-only views,
    the arrays the apps' shared copies)."""

    tick: int
    t_s: float
    own: OwnTelemetry  # the own flight controller's telemetry of this tick
    heard: Mapping[int, Heard]  # per neighbour: relayed GPS fix, LINK_RSSI, remote RSSI
    traffic: Mapping[int, tuple[float, float]]  # ADS-B: ICAO address -> (x, y)
    navigation: Navigation | None  # the estimator's, this tick (None before it ran)
    neighbours: Mapping[int, NeighbourEstimate]  # the estimator's, this tick
    rssi_models: Mapping[int, RssiModel]  # learned per antenna (peer), latest
    avoiding: bool  # the avoidance app is steering this tick (it has the right of way)
    # the velocity setpoint (east, north) this companion sent at the previous tick, if any:
    # the flight controller flew it since (it takes a setpoint at once)
    commanded_velocity: tuple[float, float] | None = None


@dataclass(slots=True)
class AppOutput:
    """What an app returns (every field optional).

    ``plate_headings``: plate id -> world heading for the next tick (gimbal-manager
    commands); ``velocity_setpoint``: (east, north) m/s; ``acceleration_setpoint``:
    (east, north) m/s^2, for a vehicle with ``[[vehicle]] dynamics``; ``avoidance``: a
    hold, resume or velocity `controllers.sense_avoid.Command` and ``avoiding`` (whether it steers);
    ``navigation``/``neighbours``: an estimator's estimates for the apps after it;
    ``rssi_models``: learned models by peer, for the estimator's next step; ``values``:
    named numbers for the recording (NAMED_VALUE_FLOAT, names up to 10 characters);
    ``text``: lines for the recording (STATUSTEXT); ``messages``: MAVLink messages of the
    dialect for the recording; ``over_air``: MAVLink messages sent over the radio to
    whichever neighbours receive them (through the directional channel, like every other
    frame): a NAMED_VALUE_FLOAT reaches their apps as ``heard[sysid].named``."""

    plate_headings: dict[int, float] = field(default_factory=dict)
    velocity_setpoint: tuple[float, float] | None = None
    acceleration_setpoint: tuple[float, float] | None = None
    avoidance: Command | None = None
    avoiding: bool | None = None
    navigation: Navigation | None = None
    neighbours: dict[int, NeighbourEstimate] | None = None
    rssi_models: dict[int, RssiModel] = field(default_factory=dict)
    values: dict[str, float] = field(default_factory=dict)
    text: list[str] = field(default_factory=list)
    messages: list[Any] = field(default_factory=list)
    over_air: list[Any] = field(default_factory=list)


class App(Protocol):
    def step(self, inp: AppInput) -> AppOutput: ...


def onboard_plan(scn: Scenario) -> Scenario:
    """The scenario as the UAVs know it before flight: every vehicle's true antenna
    environment (gains and shift, which only the channel reads) reset to the antenna's
    datasheet, so no app can read it."""
    blank = [dataclasses.replace(v, environment=type(v.environment)()) for v in scn.vehicles]
    return dataclasses.replace(scn, vehicles=tuple(blank))


def check_output(name: str, out: Any, plates: Mapping[int, int]) -> AppOutput:
    """``out`` if it is an `AppOutput` of the right types, else an `AppError` saying which
    field is wrong (a wrong value would otherwise fail far from the app)."""
    if not isinstance(out, AppOutput):
        raise AppError(f"app {name}: step returned {type(out).__name__}, expected AppOutput")
    for plate, heading in out.plate_headings.items():
        if plate not in plates or not _finite(heading):
            raise AppError(f"app {name}: plate_headings: expected plate ids of "
                           f"{sorted(plates)} with finite headings, found {plate!r}: "
                           f"{heading!r}")
    for what, sp, unit in (("velocity_setpoint", out.velocity_setpoint, "m/s"),
                           ("acceleration_setpoint", out.acceleration_setpoint, "m/s^2")):
        if sp is not None and not (isinstance(sp, tuple | list) and len(sp) == 2
                                   and all(_finite(v) for v in sp)):
            raise AppError(f"app {name}: {what}: expected (east, north) {unit}, found "
                           f"{sp!r}")
    if out.avoidance is not None and not isinstance(out.avoidance, Command):
        raise AppError(f"app {name}: avoidance: expected a Command, found "
                       f"{type(out.avoidance).__name__}")
    for key, value in out.values.items():
        if not (isinstance(key, str) and 0 < len(key.encode()) <= 10 and _finite(value)):
            raise AppError(f"app {name}: values: expected names of 1-10 bytes with finite "
                           f"numbers, found {key!r}: {value!r}")
    for m in out.over_air:
        if not isinstance(m, mav.MAVLink_message):
            raise AppError(f"app {name}: over_air: expected MAVLink messages, found "
                           f"{type(m).__name__}")
    if not all(isinstance(t, str) for t in out.text):
        raise AppError(f"app {name}: text: expected strings, found {out.text!r:.60}")
    return out


def _finite(v: Any) -> bool:
    return isinstance(v, int | float | np.floating | np.integer) and not isinstance(v, bool) \
        and bool(np.isfinite(v))
