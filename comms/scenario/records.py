"""The scenario's records: frozen dataclasses, each field's default and physical range in one place.

A field written ``bounded(default, minimum, maximum)`` states the range a
scenario may give it; `comms.scenario.schema.Reader` reads both, so the parsers
never repeat a default or a bound. The ranges are physical sanity (a UAV, a
local tangent plane, a radio), wide enough for any study this simulator is
meant for and narrow enough that no process meets a number it cannot encode.
Units: metres, seconds; angles in the file are compass/body degrees and are
converted to model radians by the packages that use them.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

from comms.scenario.actions import Expect, ScriptAction
from comms.scenario.dynamics import Dynamics
from comms.scenario.schema import bounded
from comms.timebase import tick_at

MOBILITY_MODELS = ("smooth_turn", "random_direction", "hold")
# the built-in onboard apps by slot (`controllers.builtin_apps`); a slot also takes a
# package.module:attr or an installed app's entry-point name (`controllers.app_loading`)
ESTIMATORS = ("gps", "rssi", "fusion")
ANTENNA_CONTROLLERS = ("mpcm_pi", "gps_align", "fixed")
AVOIDANCE = ("none", "stop", "turn", "reverse")
FORMATION_LAWS = ("cooperative", "none")
APP_SLOTS = ("estimator", "avoidance", "formation", "antenna_controller")
MODES = ("lockstep", "realtime")
COOPERATIVE_DESIGNS = ("lqr", "graphical_game")
COOPERATIVE_PLANTS = ("sampled", "continuous")  # what the gains are designed for
COOPERATIVE_FRAMES = ("world", "leader")  # the frame the offsets are given in
MAX_TICKS = 10_000_000  # a run's tick count (10^6 s at 0.1 s steps): outputs stay plottable
MAX_VEHICLES = 255  # MAVLink system ids 1-255
POSITION_LIMIT_M = 100_000.0  # |x_m|, |y_m| in the local tangent plane (the plane's validity)
SPEED_LIMIT_MPS = 100.0  # any small UAV

#: telemetry every vehicle emits, with its default rate
DEFAULT_RATES_HZ = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 1.0,
    "GPS_RAW_INT": 10.0,
    "GLOBAL_POSITION_INT": 10.0,
    "LOCAL_POSITION_NED": 10.0,
    "ATTITUDE": 10.0,
    "GIMBAL_DEVICE_ATTITUDE_STATUS": 10.0,
}
RATE_LIMIT_HZ = 1000.0


@dataclass(frozen=True)
class RunConfig:
    name: str
    seed: int = bounded(1, 0, 2**63 - 1)
    dt_s: float = bounded(0.1, 0.001, 10.0)
    duration_s: float = bounded(60.0, 0.0, 1e7, exclusive_minimum=True)
    mode: str = "lockstep"
    ack_timeout_s: float = bounded(5.0, 0.5, 3600.0)  # a silent participant is lost after it
    join_timeout_s: float = bounded(60.0, 1.0, 3600.0)
    record: bool = True  # write run.rrd (the Rerun recorder process)
    pack: int = bounded(1, 1, 256)  # UAVs per process (a pod: `comms.shell`); 1: one each

    @property
    def ticks(self) -> int:
        return tick_at(self.duration_s, self.dt_s)


@dataclass(frozen=True)
class Airspace:
    kind: str = "open"
    size_m: float = bounded(0.0, 0.0, 1e6)

    @property
    def torus_m(self) -> float | None:
        """The side of the torus the vehicles wrap around in; None for open airspace (what
        `comms.geometry.torus_delta` and every pairwise distance take)."""
        return self.size_m if self.kind == "torus" else None


@dataclass(frozen=True)
class WorldConfig:
    home_lat_deg: float = bounded(32.7357, -90.0, 90.0)
    home_lon_deg: float = bounded(-97.1081, -180.0, 180.0)
    home_alt_m: float = bounded(180.0, -500.0, 10_000.0)
    airspace: Airspace = Airspace()


@dataclass(frozen=True)
class DenialWindow:
    start_s: float = bounded(minimum=0.0, maximum=1e7)
    end_s: float = bounded(minimum=0.0, maximum=1e7)
    sysids: tuple[int, ...] = ()  # empty: every vehicle

    def covers(self, t_s: float, sysid: int) -> bool:
        return self.start_s <= t_s < self.end_s and (not self.sysids or sysid in self.sysids)


@dataclass(frozen=True)
class GpsConfig:
    sigma_m: float = bounded(1.0, 0.0, 1000.0)
    rate_hz: float = bounded(10.0, 0.0, RATE_LIMIT_HZ, exclusive_minimum=True)
    velocity_sigma_mps: float = bounded(0.1, 0.0, 100.0)  # Doppler velocity, per axis
    denied: tuple[DenialWindow, ...] = ()


@dataclass(frozen=True)
class Blockage:
    polygon: tuple[tuple[float, float], ...]  # (x_m, y_m) vertices
    loss_db: float = bounded(20.0, 0.0, 300.0)


@dataclass(frozen=True)
class RadioConfig:
    frequency_hz: float = bounded(5.8e9, 1e6, 1e12)
    tx_power_dbm: float = bounded(20.0, -50.0, 60.0)
    sensitivity_dbm: float = bounded(-90.0, -200.0, 0.0)
    noise_sigma_db: float = bounded(1.0, 0.0, 30.0)
    topology: str | tuple[tuple[int, int], ...] = "all"
    per_midpoint_db: float = bounded(3.0, 0.0, 60.0)  # margin at which half the frames pass
    per_slope_db: float = bounded(1.0, 0.0, 30.0, exclusive_minimum=True)  # logistic scale
    shadowing_sigma_db: float = bounded(0.0, 0.0, 30.0)  # log-normal shadowing (0: off)
    shadowing_corr_m: float = bounded(50.0, 0.0, 1e5, exclusive_minimum=True)
    blockage: tuple[Blockage, ...] = ()
    link_up_margin_db: float = bounded(3.0, 0.0, 60.0)  # hysteresis: up at sensitivity + this
    link_hold_ticks: int = bounded(5, 1, 100_000)  # ticks a new state persists before an event


@dataclass(frozen=True)
class AntennaConfig:
    elements: int = bounded(8, 1, 64)
    spacing_wavelengths: float = bounded(0.1, 0.0, 10.0, exclusive_minimum=True)
    gain_max_dbi: float = bounded(13.0, -60.0, 60.0)
    gain_min_dbi: float = bounded(-10.0, -60.0, 60.0)
    plate_rate_max_dps: float = bounded(90.0, 0.0, 3600.0, exclusive_minimum=True)


@dataclass(frozen=True)
class OnboardConfig:
    companions: bool = True  # one companion computer process per UAV (and the channel)
    estimator: str = "fusion"
    antenna_controller: str = "mpcm_pi"
    avoidance: str = "none"
    formation: str = "cooperative"  # a follower's law of [cooperative]
    apps: tuple[str, ...] = ()  # extra apps after the four slots, in this order
    #: ``[onboard.params.<app>]``: (app, ((key, value), ...)) per app
    params: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = ()
    sense_m: float = bounded(10.0, 0.0, 1e5, exclusive_minimum=True)
    collide_m: float = bounded(1.0, 0.0, 1e5)

    def slots(self) -> tuple[tuple[str, str], ...]:
        return tuple((slot, getattr(self, slot)) for slot in APP_SLOTS)

    def params_for(self, app: str) -> dict[str, Any]:
        return dict(dict(self.params).get(app, ()))


@dataclass(frozen=True)
class TelemetryConfig:
    rates_hz: tuple[tuple[str, float], ...] = tuple(sorted(DEFAULT_RATES_HZ.items()))

    def rate_hz(self, name: str) -> float:
        return dict(self.rates_hz)[name]


@dataclass(frozen=True)
class GcsConfig:
    failsafe: str = "continue"  # on ground-station heartbeat loss: "continue" or "hold"
    heartbeat_timeout_s: float = bounded(5.0, 0.0, 3600.0, exclusive_minimum=True)  # sim time
    signing_key: str = ""  # 64 hex digits: vehicles then accept only signed commands


@dataclass(frozen=True)
class TlsFiles:
    """PEM files for Zenoh TLS: the CA that signs every party, this party's certificate and
    key (the launcher's router; each agent has its own, mutual TLS)."""

    ca: str = ""
    cert: str = ""
    key: str = ""

    @property
    def given(self) -> bool:
        return bool(self.ca or self.cert or self.key)


@dataclass(frozen=True)
class BusSection:
    zenoh_connect: tuple[str, ...] = ()
    lease_s: float = bounded(10.0, 0.5, 3600.0)
    listen: tuple[str, ...] = ()  # extra router endpoints (agents connect here); loopback else
    insecure: bool = False  # allow plain tcp/udp off loopback (swarmlink check warns)
    tls: TlsFiles = TlsFiles()


@dataclass(frozen=True)
class HostConfig:
    """``[hosts] <name> = { sysids = "17-32", channel = false }``: what agent ``name`` runs
    (those vehicles and their companions; the channel if ``channel``)."""

    name: str
    sysids: tuple[int, ...] = ()
    channel: bool = False


@dataclass(frozen=True)
class Start:
    x_m: float = bounded(0.0, -POSITION_LIMIT_M, POSITION_LIMIT_M)
    y_m: float = bounded(0.0, -POSITION_LIMIT_M, POSITION_LIMIT_M)
    alt_m: float = bounded(100.0, -500.0, 20_000.0)
    heading_deg: float = bounded(0.0, -360.0, 360.0)


@dataclass(frozen=True)
class Mobility:
    model: str = "hold"
    speed_min_mps: float = bounded(10.0, 0.0, SPEED_LIMIT_MPS)  # smooth_turn
    speed_max_mps: float = bounded(15.0, 0.0, SPEED_LIMIT_MPS)  # smooth_turn
    curvature_sigma_per_m: float = bounded(0.01, 0.0, 10.0)  # smooth_turn
    curvature_mean_per_m: float = bounded(0.0, -10.0, 10.0)  # smooth_turn (left positive)
    mean_hold_s: float = bounded(20.0, 0.0, 1e6, exclusive_minimum=True)  # smooth_turn
    switch: str = "exact"  # smooth_turn: "exact" 1 - exp(-dt/mean) or "first_order" dt/mean
    speed_mps: float = bounded(1.0, 0.0, SPEED_LIMIT_MPS)  # random_direction
    travel_steps: int = bounded(1, 1, 1_000_000)  # random_direction


#: the keys each mobility model reads (the others keep their defaults)
MOBILITY_KEYS = {
    "smooth_turn": ("speed_min_mps", "speed_max_mps", "curvature_sigma_per_m",
                    "curvature_mean_per_m", "mean_hold_s", "switch"),
    "random_direction": ("speed_mps", "travel_steps"),
    "hold": (),
}


@dataclass(frozen=True)
class AntennaMount:
    peer: int = bounded(minimum=1, maximum=MAX_VEHICLES)
    yaw_deg: float = bounded(0.0, -360.0, 360.0)


@dataclass(frozen=True)
class Environment:
    gain_max_dbi: float | None = bounded(None, -60.0, 60.0)  # None: the datasheet value
    gain_min_dbi: float | None = bounded(None, -60.0, 60.0)
    shift_deg: float = bounded(0.0, -90.0, 90.0)


@dataclass(frozen=True)
class VehicleConfig:
    sysid: int = bounded(minimum=1, maximum=MAX_VEHICLES)
    start: Start = Start()
    mobility: Mobility = Mobility()
    antennas: tuple[AntennaMount, ...] = ()
    environment: Environment = Environment()
    #: ``onboard = { antenna_controller = "...", apps = [...], params = { app = {...} } }``:
    #: this vehicle's slots over ``[onboard]``'s, its extra apps, its apps' parameters
    onboard: tuple[tuple[str, str], ...] = ()
    apps: tuple[str, ...] = ()
    params: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = ()
    #: ``companion = { external = "udp:127.0.0.1:14600" }``: the user's own program stands
    #: for this UAV's companion, over MAVLink on UDP (`controllers.external`); "" built in
    external_companion: str = ""
    dynamics: Dynamics = Dynamics()

    def params_for(self, app: str) -> dict[str, Any]:
        return dict(dict(self.params).get(app, ()))


@dataclass(frozen=True)
class Offset:
    """A follower's place in the formation relative to the leader (world frame, metres)."""

    x_m: float = bounded(0.0, -10_000.0, 10_000.0)
    y_m: float = bounded(0.0, -10_000.0, 10_000.0)


@dataclass(frozen=True)
class Follower:
    sysid: int = bounded(minimum=1, maximum=MAX_VEHICLES)
    hears: tuple[int, ...] = ()  # whose states it tracks (edges j -> i); the leader: pinned
    offset: Offset = Offset()


@dataclass(frozen=True)
class Perturbation:
    """What is injected on every follower's input: u -> gain * R(phase) u, delay_s late.

    In the plane, with identical axes, a rotation of the acceleration vector by phase is
    exactly the complex phase e^{j phase} of the margin theorem (docs/models.md 8.1).
    """

    gain: float = bounded(1.0, 0.0, 100.0)
    phase_deg: float = bounded(0.0, -180.0, 180.0)
    delay_s: float = bounded(0.0, 0.0, 10.0)


@dataclass(frozen=True)
class CooperativeConfig:
    """Cooperative tracking (docs/models.md 8): followers track the leader over the live graph."""

    leader: int = bounded(0, 0, MAX_VEHICLES)  # 0 (and no followers): no cooperative tracking
    design: str = "lqr"
    plant: str = "sampled"  # gains for the plant sampled at run.dt_s, or the continuous one
    frame: str = "world"  # offsets in the world frame, or rotating with the leader's heading
    feedforward: bool = True  # add the neighbours' estimated turn accelerations to u
    # the share of accel_max_mps2 the position error alone may ask for (beyond: clipped)
    position_share: float = bounded(0.5, 0.0, 1.0, exclusive_minimum=True)
    q_position: float = bounded(1.0, 0.0, 1e6, exclusive_minimum=True)  # Q = diag(qp, qp, qv, qv)
    q_velocity: float = bounded(1.0, 0.0, 1e6, exclusive_minimum=True)
    r: float = bounded(1.0, 0.0, 1e6, exclusive_minimum=True)  # R = r I
    delivery_threshold: float = bounded(0.5, 0.0, 1.0, exclusive_minimum=True)
    window_s: float = bounded(1.0, 0.0, 60.0, exclusive_minimum=True)  # of the delivered ratio
    accel_max_mps2: float = bounded(5.0, 0.0, 100.0, exclusive_minimum=True)
    speed_max_mps: float = bounded(20.0, 0.0, SPEED_LIMIT_MPS, exclusive_minimum=True)
    perturbation: Perturbation = Perturbation()
    followers: tuple[Follower, ...] = ()  # [[cooperative.follower]]

    @property
    def enabled(self) -> bool:
        return bool(self.followers)

    def follower(self, sysid: int) -> Follower | None:
        return next((f for f in self.followers if f.sysid == sysid), None)


@dataclass(frozen=True)
class GameConfig:
    """``[game]``: a pursuit-evasion game between two dynamics vehicles (docs/models.md 9).
    Per axis, x = (p_evader - p_pursuer, v_pursuer, v_evader) with each UAV's
    v' = -K v + a; the pursuer's acceleration u minimises and the evader's d maximises
    J = int (q_position p^2 + q_velocity (v_P^2 + v_E^2) + r u^2 - gamma^2 d^2) dt. The
    companions' ``game`` app learns the policies (integral RL, the drags' pdfs at
    ``points`` MPCM points each, intervals of ``horizon_s``) and flies them; a capture is
    a true distance of at most ``capture_m``."""

    pursuer: int = bounded(0, 0, MAX_VEHICLES)  # 0: no game
    evader: int = bounded(0, 0, MAX_VEHICLES)
    q_position: float = bounded(1.0, 0.0, 1e6, exclusive_minimum=True)
    q_velocity: float = bounded(0.1, 0.0, 1e6)
    r: float = bounded(1.0, 0.0, 1e6, exclusive_minimum=True)
    gamma: float = bounded(4.0, 0.0, 1e6, exclusive_minimum=True)
    horizon_s: float = bounded(0.5, 0.0, 100.0, exclusive_minimum=True)
    points: int = bounded(3, 1, 10)
    capture_m: float = bounded(5.0, 0.0, 1e5, exclusive_minimum=True)

    @property
    def enabled(self) -> bool:
        return self.pursuer > 0


@dataclass(frozen=True)
class Scenario:
    run: RunConfig
    vehicles: tuple[VehicleConfig, ...]
    world: WorldConfig = WorldConfig()
    gps: GpsConfig = GpsConfig()
    radio: RadioConfig = RadioConfig()
    antenna: AntennaConfig = AntennaConfig()
    onboard: OnboardConfig = OnboardConfig()
    telemetry: TelemetryConfig = TelemetryConfig()
    bus: BusSection = BusSection()
    gcs: GcsConfig = GcsConfig()
    cooperative: CooperativeConfig = CooperativeConfig()
    game: GameConfig = GameConfig()
    hosts: tuple[HostConfig, ...] = ()  # agents on other hosts; empty: everything local
    script: tuple[ScriptAction, ...] = ()
    expect: tuple[Expect, ...] = ()
    source: str = field(default="<scenario>", compare=False)

    @property
    def sysids(self) -> tuple[int, ...]:
        return tuple(v.sysid for v in self.vehicles)

    @functools.cached_property
    def _by_sysid(self) -> dict[int, VehicleConfig]:  # vehicles look themselves up every tick
        return {v.sysid: v for v in self.vehicles}

    def vehicle(self, sysid: int) -> VehicleConfig:
        try:
            return self._by_sysid[sysid]
        except KeyError:
            raise KeyError(f"no vehicle with sysid {sysid} in {self.source}") from None

    def host_of(self, node: str) -> str | None:
        """The agent that runs ``node`` (``vehicle-3``, ``companion-3``, ``comms``), or None
        for the launcher's own host."""
        kind, _, who = node.partition("-")
        for h in self.hosts:
            if (node == "comms" and h.channel) or (who.isdigit() and int(who) in h.sysids
                                                    and kind in ("vehicle", "companion")):
                return h.name
        return None

    def links(self) -> tuple[tuple[int, int], ...]:
        """Directed links (transmitter, receiver) of the radio topology, sorted."""
        ids = self.sysids
        if self.radio.topology == "all":
            pairs = {(a, b) for a in ids for b in ids if a != b}
        else:
            pairs = {p for a, b in self.radio.topology for p in ((a, b), (b, a))}
        return tuple(sorted(pairs))

    def peers_of(self, sysid: int) -> tuple[int, ...]:
        """The neighbours ``sysid`` hears over the radio topology, sorted."""
        return tuple(t for t, r in self.links() if r == sysid)
