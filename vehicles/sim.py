"""One simulated vehicle as a pure state machine: values in, values out.

`VehicleState` holds everything that evolves; `advance` moves it from tick k-1
to tick k; the ``command_*`` functions apply what the flight controller was
asked over MAVLink. The flight controller's own navigation solution (what it
reports in GLOBAL_POSITION_INT) is its last GPS fix, dead-reckoned with the
commanded motion while GPS is denied: the companion never sees truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from comms.angles import body_cw_deg_to_ccw_rad, compass_deg_to_enu_rad
from comms.scenario import Scenario, VehicleConfig
from comms.timebase import interval_ticks
from vehicles import mobility, plates
from vehicles.gps import GpsFix, sample
from vehicles.kinematics import Pose, apply_heading, integrate
from vehicles.mobility import Maneuver, MobilityState
from vehicles.plates import Plate

MODE_MOBILITY = 0
MODE_HOLD = 1
MODE_VELOCITY = 2


class VelocityOverride(NamedTuple):
    speed_mps: float
    heading_rad: float
    until_s: float


class NavSolution(NamedTuple):
    """What the flight controller believes: position, velocity, and whether GPS backs it."""

    x_m: float
    y_m: float
    z_m: float
    vx_mps: float  # east
    vy_mps: float  # north
    gps_ok: bool


class VehicleState(NamedTuple):
    """Everything of one vehicle that evolves (a NamedTuple: `_replace` runs several times
    per tick and costs a tenth of `dataclasses.replace`)."""

    sysid: int
    tick: int
    t_s: float
    pose: Pose
    mobility: MobilityState
    intent: Maneuver  # what the mobility model asks for from t_s to t_s + dt
    maneuver: Maneuver  # what is flown from t_s to t_s + dt (intent or a command)
    plates: tuple[Plate, ...]
    hold: bool = False
    velocity: VelocityOverride | None = None
    fix: GpsFix | None = None  # the fix taken at this tick, if any
    nav: NavSolution | None = None  # set from the start; None only before initial_state

    @property
    def control_mode(self) -> int:
        if self.hold:
            return MODE_HOLD
        if self.velocity is not None:
            return MODE_VELOCITY
        return MODE_MOBILITY


@dataclass(frozen=True)
class Streams:
    mobility: np.random.Generator
    gps: np.random.Generator
    gps_velocity: np.random.Generator | None = None  # None: the velocity reported exactly


def _flown(hold: bool, velocity: VelocityOverride | None, intent: Maneuver) -> Maneuver:
    """The maneuver actually flown: the mobility intent unless a command overrides it."""
    if hold:
        return Maneuver(0.0)
    if velocity is not None:
        return Maneuver(velocity.speed_mps, 0.0, velocity.heading_rad)
    return intent


def _unexpired(state: VehicleState) -> VelocityOverride | None:
    v = state.velocity
    return v if v is not None and state.t_s < v.until_s else None  # expired: intent resumes


def refresh(state: VehicleState) -> VehicleState:
    """Re-evaluate the flown maneuver after commands applied at this tick."""
    velocity = _unexpired(state)
    maneuver = _flown(state.hold, velocity, state.intent)
    return state._replace(velocity=velocity, maneuver=maneuver,
                          pose=apply_heading(state.pose, maneuver))


def _sense(scn: Scenario, state: VehicleState, streams: Streams) -> VehicleState:
    """Draw the intent for the next step, take the GPS sample, update the nav solution."""
    mob_state, intent = mobility.step(vehicle_cfg(scn, state.sysid).mobility, state.mobility,
                                      streams.mobility, scn.run.dt_s)
    velocity = _unexpired(state)
    maneuver = _flown(state.hold, velocity, intent)
    pose = apply_heading(state.pose, maneuver)
    vx = maneuver.speed_mps * math.cos(pose.heading_rad)
    vy = maneuver.speed_mps * math.sin(pose.heading_rad)
    every = interval_ticks(scn.gps.rate_hz, scn.run.dt_s)
    fix = sample(scn.gps, pose, state.t_s, state.sysid, streams.gps, (vx, vy),
                 streams.gps_velocity) if every and state.tick % every == 0 else None
    nav = state.nav
    denied = fix is None and (every == 0 or state.tick % every == 0)
    if fix is not None:
        nav = NavSolution(fix.x_m, fix.y_m, fix.z_m, vx, vy, True)
    elif nav is not None:  # between fixes or denied: dead reckoning
        dt = scn.run.dt_s if state.tick > 0 else 0.0
        nav = NavSolution(nav.x_m + nav.vx_mps * dt, nav.y_m + nav.vy_mps * dt, nav.z_m,
                          vx, vy, nav.gps_ok and not denied)
    return state._replace(mobility=mob_state, intent=intent, velocity=velocity,
                          maneuver=maneuver, pose=pose, fix=fix, nav=nav)


def vehicle_cfg(scn: Scenario, sysid: int) -> VehicleConfig:
    return scn.vehicle(sysid)


def initial_state(scn: Scenario, sysid: int, streams: Streams) -> VehicleState:
    """The state at tick 0, sensed (maneuver drawn, GPS sampled)."""
    cfg = vehicle_cfg(scn, sysid)
    pose = Pose(cfg.start.x_m, cfg.start.y_m, cfg.start.alt_m,
                compass_deg_to_enu_rad(cfg.start.heading_deg))
    mounts = tuple(Plate(i + 1, m.peer, body_cw_deg_to_ccw_rad(m.yaw_deg))
                   for i, m in enumerate(cfg.antennas))
    # the flight controller starts from the configured launch point, without a GPS fix yet
    nav = NavSolution(pose.x_m, pose.y_m, pose.z_m, 0.0, 0.0, False)
    state = VehicleState(sysid, 0, 0.0, pose, mobility.initial(cfg.mobility, streams.mobility),
                         Maneuver(0.0), Maneuver(0.0), mounts, nav=nav)
    return _sense(scn, state, streams)


def advance(scn: Scenario, state: VehicleState, streams: Streams) -> VehicleState:
    """Integrate from tick k-1 to tick k, then sense at tick k.

    Commands computed at tick k-1 are applied (and `refresh` called) before this.
    """
    dt = scn.run.dt_s
    rate_max = math.radians(scn.antenna.plate_rate_max_dps)
    moved = tuple(plates.advance(p, state.pose.heading_rad, state.maneuver.turn_rate_rps, dt,
                                 rate_max) for p in state.plates)
    pose = integrate(state.pose, state.maneuver, dt, scn.world.airspace)
    tick = state.tick + 1
    nxt = state._replace(tick=tick, t_s=tick * dt, pose=pose, plates=moved)
    return _sense(scn, nxt, streams)


# --------------------------------------------------------------------------- commands


def command_hold(state: VehicleState, hold: bool) -> VehicleState:
    """Hold (hover) or resume: either way any velocity override ends."""
    return state._replace(hold=hold, velocity=None)


def command_velocity(state: VehicleState, vx_east_mps: float, vy_north_mps: float,
                     duration_s: float) -> VehicleState:
    """Fly a velocity for ``duration_s`` of sim time (refreshed by each new setpoint)."""
    speed = math.hypot(vx_east_mps, vy_north_mps)
    heading = math.atan2(vy_north_mps, vx_east_mps) if speed > 0 else state.pose.heading_rad
    return state._replace(hold=False,
                          velocity=VelocityOverride(speed, heading, state.t_s + duration_s))


def command_plate(state: VehicleState, plate_id: int, new: Plate) -> VehicleState:
    return state._replace(plates=tuple(new if p.plate_id == plate_id else p
                                       for p in state.plates))
