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

from comms.angles import body_cw_deg_to_ccw_rad, compass_deg_to_enu_rad, wrap_angle
from comms.scenario import Scenario, VehicleConfig
from comms.timebase import interval_ticks
from vehicles import dynamics, mobility, plates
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


class AccelOverride(NamedTuple):
    ax_east_mps2: float
    ay_north_mps2: float
    until_s: float


class Flight(NamedTuple):
    """A dynamics vehicle's velocity state and what it flew over the last step (docs/models.md
    9: `vehicles.dynamics`); kinematic vehicles have none."""

    vx_mps: float
    vy_mps: float
    drag: dynamics.DragState  # the drag of the coming step
    turn_rate_rps: float = 0.0  # over the last step
    accel: tuple[float, float] = (0.0, 0.0)  # flown over the last step
    drag_flown_per_s: float = 0.0  # the drag of the last step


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
    flight: Flight | None = None  # a dynamics vehicle's ([[vehicle]] dynamics)
    accel: AccelOverride | None = None  # an acceleration setpoint (dynamics vehicles)

    @property
    def control_mode(self) -> int:
        if self.hold:
            return MODE_HOLD
        if self.velocity is not None or self.accel is not None:
            return MODE_VELOCITY
        return MODE_MOBILITY


@dataclass(frozen=True)
class Streams:
    mobility: np.random.Generator
    gps: np.random.Generator
    gps_velocity: np.random.Generator | None = None  # None: the velocity reported exactly
    dynamics: np.random.Generator | None = None  # the drag process (dynamics vehicles)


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


def _accel_unexpired(state: VehicleState) -> AccelOverride | None:
    a = state.accel
    return a if a is not None and state.t_s < a.until_s else None


def _reported(state: VehicleState, target: Maneuver) -> tuple[Maneuver, Pose]:
    """The maneuver reported and the pose: a kinematic vehicle flies ``target`` (and takes
    its heading); a dynamics vehicle reports its speed and last turn rate and keeps the
    heading of its velocity."""
    if state.flight is None:
        return target, apply_heading(state.pose, target)
    f = state.flight
    return Maneuver(math.hypot(f.vx_mps, f.vy_mps), f.turn_rate_rps), state.pose


def refresh(state: VehicleState) -> VehicleState:
    """Re-evaluate the flown maneuver after commands applied at this tick."""
    velocity = _unexpired(state)
    maneuver, pose = _reported(state, _flown(state.hold, velocity, state.intent))
    return state._replace(velocity=velocity, accel=_accel_unexpired(state), maneuver=maneuver,
                          pose=pose)


def _sense(scn: Scenario, state: VehicleState, streams: Streams) -> VehicleState:
    """Draw the intent for the next step, take the GPS sample, update the nav solution."""
    mob_state, intent = mobility.step(vehicle_cfg(scn, state.sysid).mobility, state.mobility,
                                      streams.mobility, scn.run.dt_s)
    velocity = _unexpired(state)
    maneuver, pose = _reported(state._replace(intent=intent), _flown(state.hold, velocity,
                                                                     intent))
    if state.flight is not None:
        vx, vy = state.flight.vx_mps, state.flight.vy_mps
    else:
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
                          accel=_accel_unexpired(state), maneuver=maneuver, pose=pose, fix=fix,
                          nav=nav)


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
    if cfg.dynamics.enabled:  # at rest, with the first drag drawn
        state = state._replace(flight=Flight(0.0, 0.0, dynamics.initial(cfg.dynamics,
                                                                         streams.dynamics)))
    return _sense(scn, state, streams)


def _fly_dynamics(scn: Scenario, state: VehicleState, streams: Streams
                  ) -> tuple[Pose, Flight]:
    """One step of a dynamics vehicle: the acceleration (a setpoint, or the velocity hold
    toward the flown maneuver), the exact step under the step's drag, the next drag."""
    cfg = vehicle_cfg(scn, state.sysid).dynamics
    f, dt = state.flight, scn.run.dt_s
    v = (f.vx_mps, f.vy_mps)
    accel = _accel_unexpired(state)
    if accel is not None:
        a = (accel.ax_east_mps2, accel.ay_north_mps2)
    else:
        target = _flown(state.hold, _unexpired(state), state.intent)
        heading = target.heading_rad if target.heading_rad is not None \
            else state.pose.heading_rad + target.turn_rate_rps * dt
        a = dynamics.velocity_hold(cfg, v, (target.speed_mps * math.cos(heading),
                                            target.speed_mps * math.sin(heading)))
    a = dynamics.clip(a[0], a[1], cfg.accel_max_mps2)
    k = f.drag.value_per_s
    x, y, v_next = dynamics.fly(state.pose.x_m, state.pose.y_m, v, a, k, dt)
    if scn.world.airspace.kind == "torus":
        x %= scn.world.airspace.size_m
        y %= scn.world.airspace.size_m
    heading = math.atan2(v_next[1], v_next[0]) if math.hypot(*v_next) > 1e-9 \
        else state.pose.heading_rad
    turn = wrap_angle(heading - state.pose.heading_rad) / dt
    nxt = Flight(v_next[0], v_next[1], dynamics.step(cfg, f.drag, streams.dynamics, dt), turn,
                 a, k)
    return Pose(x, y, state.pose.z_m, heading), nxt


def advance(scn: Scenario, state: VehicleState, streams: Streams) -> VehicleState:
    """Integrate from tick k-1 to tick k, then sense at tick k.

    Commands computed at tick k-1 are applied (and `refresh` called) before this.
    """
    dt = scn.run.dt_s
    rate_max = math.radians(scn.antenna.plate_rate_max_dps)
    flight = state.flight
    if flight is None:
        turn = state.maneuver.turn_rate_rps
        pose = integrate(state.pose, state.maneuver, dt, scn.world.airspace)
    else:
        pose, flight = _fly_dynamics(scn, state, streams)
        turn = flight.turn_rate_rps
    moved = tuple(plates.advance(p, state.pose.heading_rad, turn, dt, rate_max)
                  for p in state.plates)
    tick = state.tick + 1
    nxt = state._replace(tick=tick, t_s=tick * dt, pose=pose, plates=moved, flight=flight)
    return _sense(scn, nxt, streams)


# --------------------------------------------------------------------------- commands


def command_hold(state: VehicleState, hold: bool) -> VehicleState:
    """Hold (hover) or resume: either way any velocity or acceleration override ends."""
    return state._replace(hold=hold, velocity=None, accel=None)


def command_velocity(state: VehicleState, vx_east_mps: float, vy_north_mps: float,
                     duration_s: float) -> VehicleState:
    """Fly a velocity for ``duration_s`` of sim time (refreshed by each new setpoint)."""
    speed = math.hypot(vx_east_mps, vy_north_mps)
    heading = math.atan2(vy_north_mps, vx_east_mps) if speed > 0 else state.pose.heading_rad
    return state._replace(hold=False, accel=None,
                          velocity=VelocityOverride(speed, heading, state.t_s + duration_s))


def command_acceleration(state: VehicleState, ax_east_mps2: float, ay_north_mps2: float,
                         duration_s: float) -> VehicleState:
    """Fly an acceleration for ``duration_s`` of sim time (a dynamics vehicle; it replaces
    a velocity override, and the mobility intent resumes when it expires)."""
    return state._replace(hold=False, velocity=None,
                          accel=AccelOverride(ax_east_mps2, ay_north_mps2,
                                              state.t_s + duration_s))


def command_plate(state: VehicleState, plate_id: int, new: Plate) -> VehicleState:
    return state._replace(plates=tuple(new if p.plate_id == plate_id else p
                                       for p in state.plates))
