"""The estimators one companion computer runs, as a pure object: values in, values out.

Per tick k the companion knows (and nothing else: never truth):

* from its own flight controller, at t_k: the GPS fix (if any), the compass
  heading, the maneuver it will fly to t_k+1 (speed and turn rate), and each
  plate's yaw relative to the body;
* from the channel, at t_k: the RSSI of each linked neighbour, and the frames
  that neighbour transmitted at tick k-1, among them its GPS fix of t_k-1.

So the own-state filter runs at t_k, and each neighbour filter runs one tick
behind, at t_k-1, where its relayed GPS belongs; the RSSI of t_k-1 (kept from
the previous tick with the own geometry of that moment) is fused there too.

Each neighbour filter gets its MPCM points from its intention estimator once
that has seen enough segments, and from the scenario's declared mobility
model until then.

The neighbour filters are the UKF + MPCM IMM (`estimators.neighbour`) in the ``gps``
mode; in the ``rssi`` mode, where the readings are the only measurement, a particle filter
of the same model (`estimators.neighbour_particles`), which takes both directions'
readings (LINK_RSSI and the neighbour's LINK_REMOTE_RSSI, with the own antenna's heading
of the tick) and is consistent on its model where the UKF's one Gaussian is not
(docs/models.md 5.4); in the ``fusion`` mode the UKF while the neighbour's fixes arrive and
the particles through a gap in them (`estimators.neighbour_fusion`, 5.5). What the
neighbour shares of its antenna (its heading; in fusion its learned shift) goes with each
reading, the heading carried to the reading's time.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

from comms import random_streams
from comms.angles import compass_deg_to_enu_rad, wrap_angle
from comms.geometry import torus_delta
from comms.scenario import Scenario
from estimators import neighbour_compiled
from estimators.intention import IntentionEstimate, IntentionEstimator
from estimators.neighbour import ManeuverPrior, NeighbourUkf, RssiMeasurement, StepResult
from estimators.neighbour_fusion import LATE_FIX_S, NeighbourFusion
from estimators.neighbour_particles import ANTENNA_NAME, SHIFT_NAME, NeighbourParticles
from estimators.own_filter_compiled import OwnStateFilter
from estimators.rssi_model import RssiModel

log = logging.getLogger(__name__)

ESTIMATOR_CODES = {"own": 0, "gps": 1, "rssi": 2, "fusion": 3}
#: GPS_RAW_INT carries 1e-7 degree (about 1.1 cm): a "perfect" GPS is still this good, and a
#: zero measurement noise would make the filters' innovation covariance singular
GPS_SIGMA_FLOOR_M = 0.011


@dataclass(frozen=True)
class OwnInputs:
    """What the own flight controller reported at tick k."""

    t_s: float
    gps_xy: tuple[float, float] | None
    heading_rad: float | None
    speed_mps: float  # flown from t_k to t_k+1
    turn_rate_rps: float
    plate_yaw_rad: dict[int, float] = field(default_factory=dict)  # peer -> yaw rel. body, CCW
    altitude_m: float | None = None
    # the velocity setpoint (east, north) this companion sent at t_k-1: the flight controller
    # takes one at once, so it, not the maneuver reported at t_k-1, was flown since
    flown_xy: tuple[float, float] | None = None


@dataclass(frozen=True)
class NeighbourInputs:
    """What arrived from one neighbour at a tick (None: nothing of that kind); what
    `OnboardEstimators.neighbours_step` reads (the companion passes its
    ``controllers.companion_wire.Heard``, which has the same fields)."""

    gps_xy: tuple[float, float] | None = None
    gps_time_s: float | None = None
    rssi_dbm: float | None = None
    altitude_m: float | None = None
    remote_rssi_dbm: float | None = None  # the neighbour's reading of us (LINK_REMOTE_RSSI)
    # what the neighbour's apps shared over the air: name -> (value, its time); the rssi
    # mode reads the neighbour's antenna heading serving us (`neighbour_particles`)
    named: dict[str, tuple[float, float]] = field(default_factory=dict)


@dataclass
class NeighbourTrack:
    peer: int
    filter: NeighbourUkf | NeighbourParticles | NeighbourFusion  # by the mode
    intention: IntentionEstimator
    t_s: float  # time of the filter's state
    pending_rssi: RssiMeasurement | None = None  # taken at the previous tick, used now
    pending_remote: RssiMeasurement | None = None  # the neighbour's reading, the same tick
    pending_t_s: float | None = None  # the time both were taken
    last: StepResult | None = None
    last_gps: tuple[float, float] | None = None
    peer_altitude_m: float | None = None
    # the neighbour's last two shared antenna headings (value, its time), to carry the
    # latest to the time of a reading
    peer_antenna: tuple[tuple[float, float], ...] = ()
    peer_shift_rad: float | None = None  # the shift the neighbour last shared


class OnboardEstimators:
    """``compiled``: the own-state filter compiled (`OwnStateFilter`, the default); False:
    filterpy's (`OwnStateUkf`, the reference companion's)."""

    def __init__(self, scn: Scenario, sysid: int, compiled: bool = True) -> None:
        self.scn = scn
        self.sysid = sysid
        self.dt_s = scn.run.dt_s
        self.mode = scn.onboard.estimator
        self.rssi_model = RssiModel.datasheet(scn)  # the learned model replaces this
        start = scn.vehicle(sysid).start
        gps_sigma = max(scn.gps.sigma_m, GPS_SIGMA_FLOOR_M)
        airspace = scn.world.airspace
        self.torus_m = airspace.torus_m
        if compiled:
            own_filter = OwnStateFilter
        else:  # imported here: filterpy brings scipy.stats, which companions need not load
            from estimators.own_filter import OwnStateUkf as own_filter
        self.own = own_filter((start.x_m, start.y_m, compass_deg_to_enu_rad(start.heading_deg)),
                              self.dt_s, gps_sigma)
        self.own_t_s: float | None = None
        self._own_maneuver = (0.0, 0.0)
        self.own_gps: tuple[float, float] | None = None
        self.own_altitude_m = start.alt_m
        self.own_antenna: dict[int, float] = {}  # peer -> world heading at t_k
        self.tracks: dict[int, NeighbourTrack] = {}
        for peer in scn.peers_of(sysid):
            v = scn.vehicle(peer)
            prior = ManeuverPrior.from_mobility(v.mobility)
            if prior is None:
                log.info("UAV %d: neighbour %d flies %r, which has no switching prior: "
                         "not estimated", sysid, peer, v.mobility.model)
                continue
            phi0 = compass_deg_to_enu_rad(v.start.heading_deg)
            # the filter starts one step before t=0 so that its first step lands on the
            # first relayed fix (t=0); the launch plan is the only prior knowledge
            x0 = (v.start.x_m - prior.speed_mean * math.cos(phi0) * self.dt_s,
                  v.start.y_m - prior.speed_mean * math.sin(phi0) * self.dt_s, phi0)
            rng = random_streams.peer_stream(scn.run.seed, sysid, random_streams.PARTICLES,
                                             peer)
            if self.mode == "rssi":
                filt = NeighbourParticles(x0, prior, self.dt_s, self.rssi_model, rng)
            else:
                filt = NeighbourUkf(x0, prior, self.dt_s, self.mode, gps_sigma, self.rssi_model)
                if self.mode == "fusion":
                    filt = NeighbourFusion(filt, rng)
            self.tracks[peer] = NeighbourTrack(peer, filt, IntentionEstimator(prior, self.dt_s),
                                               -self.dt_s, peer_altitude_m=v.start.alt_m)

    # ------------------------------------------------------------------ own
    def own_step(self, inputs: OwnInputs) -> None:
        if self.own_t_s is not None:
            if inputs.flown_xy is not None:
                vx, vy = inputs.flown_xy
                speed = math.hypot(vx, vy)
                self.own.predict(speed, 0.0, math.atan2(vy, vx) if speed > 0.0 else None)
            else:
                self.own.predict(*self._own_maneuver)
        self.own.update(self._nearest_image(inputs.gps_xy, self.own.x), inputs.heading_rad)
        self._wrap_into_torus(self.own.x)
        self.own_t_s = inputs.t_s
        self._own_maneuver = (inputs.speed_mps, inputs.turn_rate_rps)
        self.own_gps = inputs.gps_xy
        if inputs.altitude_m is not None:
            self.own_altitude_m = inputs.altitude_m
        heading = float(self.own.x[2]) if inputs.heading_rad is None else inputs.heading_rad
        self.own_antenna = {peer: wrap_angle(heading + yaw)
                            for peer, yaw in inputs.plate_yaw_rad.items()}

    # ------------------------------------------------------------ neighbours
    def set_rssi_model(self, model: RssiModel, peer: int | None = None) -> None:
        """Plug in a (learned) model: the RSSI-only and fusion filters use it from now on.

        ``peer``: only for the antenna serving that neighbour (each antenna learns its own).
        """
        if peer is None:
            self.rssi_model = model
        for p, tr in self.tracks.items():
            if peer is None or p == peer:
                tr.filter.rssi_model = model

    def neighbour_step(self, peer: int, t_s: float, gps_xy: tuple[float, float] | None,
                       gps_time_s: float | None, rssi_dbm: float | None,
                       peer_altitude_m: float | None = None,
                       remote_rssi_dbm: float | None = None,
                       named: Mapping[str, tuple[float, float]] | None = None
                       ) -> StepResult | None:
        """Advance neighbour ``peer``'s filter to t_s - dt with what arrived at tick t_s.

        ``gps_xy`` counts only if it was taken at t_s - dt (a stale or future fix
        is not a measurement of that state); ``rssi_dbm`` was measured at t_s
        and is fused at the next step, with the own geometry of now.
        """
        tr = self.tracks.get(peer)
        if tr is None:
            return None
        if self._due(tr, t_s, peer_altitude_m):
            gps = self._fix(t_s, gps_xy, gps_time_s)
            self._settle_peer_antenna(tr, named)
            self._advance(tr, t_s, self._step_one(tr, gps, self._late(t_s, gps_time_s)), gps)
        self._keep_rssi(tr, t_s, rssi_dbm, remote_rssi_dbm, named)
        return tr.last

    def _shared(self, named: Mapping[str, tuple[float, float]] | None,
                name: str) -> tuple[float, float] | None:
        """What the neighbour shared about its antenna serving this UAV (``ANTENNA_NAME``,
        ``SHIFT_NAME``), if it did: its latest value and time (a tick old, as everything it
        sends)."""
        return (named or {}).get(name % self.sysid)

    def _step_one(self, tr: NeighbourTrack, gps, late: bool = False) -> StepResult:
        f = tr.filter
        readings = tr.pending_rssi if isinstance(f, NeighbourUkf) \
            else [tr.pending_rssi, tr.pending_remote]
        if isinstance(f, NeighbourFusion):
            return f.step(self._nearest_image(gps, f.x), readings,
                          tr.intention.current_prior(), late)
        return f.step(self._nearest_image(gps, f.x), readings, tr.intention.current_prior())

    def neighbours_step(self, t_s: float, heard: Mapping[int, NeighbourInputs]
                        ) -> dict[int, StepResult | None]:
        """`neighbour_step` for every track, with all due filters in one batched step
        (`estimators.neighbour_compiled`); a track missing from ``heard`` heard nothing."""
        due, particles = [], []  # (track, fix, the UKF to batch); (track, fix)
        for peer, tr in sorted(self.tracks.items()):
            h = heard.get(peer, NeighbourInputs())
            if self._due(tr, t_s, h.altitude_m):
                gps = self._fix(t_s, h.gps_xy, h.gps_time_s)
                self._settle_peer_antenna(tr, h.named)
                f = tr.filter
                routed = None
                if isinstance(f, NeighbourUkf):
                    routed = f, tr.pending_rssi
                elif isinstance(f, NeighbourFusion):
                    routed = f.route(self._nearest_image(gps, f.x), tr.pending_rssi,
                                     self._late(t_s, h.gps_time_s))
                if routed is None:
                    particles.append((tr, gps))
                else:
                    due.append((tr, gps, *routed))
        steps = neighbour_compiled.step_all(
            [u for _, _, u, _ in due], [self._nearest_image(g, u.x) for _, g, u, _ in due],
            [r for *_, r in due], [tr.intention.current_prior() for tr, *_ in due])
        for (tr, gps, *_), res in zip(due, steps, strict=True):
            if isinstance(tr.filter, NeighbourFusion):
                tr.filter.after_ukf([tr.pending_rssi, tr.pending_remote])
            self._advance(tr, t_s, res, gps)
        for tr, gps in particles:  # numpy across the particles already
            f = tr.filter
            res = f.particles.step(None, [tr.pending_rssi, tr.pending_remote],
                                   tr.intention.current_prior()) \
                if isinstance(f, NeighbourFusion) else self._step_one(tr, gps)
            self._advance(tr, t_s, res, gps)
        for peer, tr in self.tracks.items():
            h = heard.get(peer, NeighbourInputs())
            self._keep_rssi(tr, t_s, h.rssi_dbm, h.remote_rssi_dbm, h.named)
        return {peer: tr.last for peer, tr in self.tracks.items()}

    def _due(self, tr: NeighbourTrack, t_s: float, peer_altitude_m: float | None) -> bool:
        """Whether the track's filter steps at tick t_s (to t_s - dt)."""
        if peer_altitude_m is not None:
            tr.peer_altitude_m = peer_altitude_m
        return t_s - self.dt_s >= tr.t_s + 0.5 * self.dt_s

    def _fix(self, t_s: float, gps_xy, gps_time_s):
        """The relayed fix, if it was taken at t_s - dt (the state the filter steps to)."""
        target_s = t_s - self.dt_s
        fresh = gps_time_s is not None and abs(gps_time_s - target_s) < 0.5 * self.dt_s
        return gps_xy if fresh else None

    def _late(self, t_s: float, gps_time_s: float | None) -> bool:
        """Whether a relayed fix came that was taken before t_s - dt, by up to
        `neighbour_fusion.LATE_FIX_S`: the neighbour's GPS is up, its relay late."""
        if gps_time_s is None:
            return False
        age = t_s - self.dt_s - gps_time_s
        return 0.5 * self.dt_s <= age <= LATE_FIX_S

    def _advance(self, tr: NeighbourTrack, t_s: float, res: StepResult, gps) -> None:
        tr.last = res
        self._wrap_into_torus(tr.filter.x)
        tr.last_gps = gps if res.used_gps else None
        tr.t_s = t_s - self.dt_s
        tr.intention.update(tr.t_s, float(res.keep[3]), float(res.keep[4]))

    def _keep_rssi(self, tr: NeighbourTrack, t_s: float, rssi_dbm: float | None,
                   remote_rssi_dbm: float | None = None,
                   named: Mapping[str, tuple[float, float]] | None = None) -> None:
        """This tick's readings (own and the neighbour's of us), with the own geometry of
        now and what the neighbour shared of its antenna, for the track's next step."""
        # sent when it changes and once a second: kept until then. Not in the rssi mode: a
        # neighbour's fit there is in the frame of its RSSI-only estimates of us, which our
        # readings already are (its learner uses it: `controllers.antenna`)
        shift = self._shared(named, SHIFT_NAME) if self.mode == "fusion" else None
        if shift is not None:
            tr.peer_shift_rad = shift[0]
        peer = self._peer_antenna_at(tr, t_s, self._shared(named, ANTENNA_NAME)), \
            tr.peer_shift_rad
        tr.pending_rssi = self._reading(tr, rssi_dbm, *peer)
        tr.pending_remote = self._reading(tr, remote_rssi_dbm, *peer)
        tr.pending_t_s = t_s

    def _settle_peer_antenna(self, tr: NeighbourTrack,
                             named: Mapping[str, tuple[float, float]] | None) -> None:
        """The pending readings' neighbour antenna heading, now that the one of their tick may
        have come: the neighbour shares each tick's heading a tick later, and the readings
        are fused a tick after they were taken, so the heading they were taken at is there
        when they are fused (unless its frame was lost: then the heading carried on stays).
        At dt 1 s a loitering pair's antennas turn 9 deg a tick and more with the dither: the
        carried heading was off by 12.7 deg on average (p90 24 deg), a gain error of several
        dB on the pattern's flank."""
        shared = self._shared(named, ANTENNA_NAME)
        if shared is None or tr.pending_t_s is None \
                or abs(shared[1] - tr.pending_t_s) >= 0.5 * self.dt_s:
            return
        for name in ("pending_rssi", "pending_remote"):
            r = getattr(tr, name)
            if r is not None and r.peer_antenna_rad is not None:
                setattr(tr, name, replace(r, peer_antenna_rad=shared[0]))

    def _peer_antenna_at(self, tr: NeighbourTrack, t_s: float,
                         shared: tuple[float, float] | None) -> float | None:
        """The neighbour's antenna heading at ``t_s``, the time of this tick's readings: its
        latest shared heading (sent a tick before) carried on at the rate of its last two,
        if they are at most two ticks apart (the plate and the airframe both turn: at dt
        1 s a loitering pair's antennas turn 9 deg a tick, a gain error of half a dB near
        the peak)."""
        if shared is None:
            return None
        if not tr.peer_antenna or tr.peer_antenna[-1][1] != shared[1]:
            tr.peer_antenna = (*tr.peer_antenna[-1:], shared)
        (value, at) = tr.peer_antenna[-1]
        if len(tr.peer_antenna) < 2 or at - tr.peer_antenna[0][1] > 2.5 * self.dt_s:
            return value
        before, at_before = tr.peer_antenna[0]
        rate = wrap_angle(value - before) / (at - at_before)
        return float(wrap_angle(value + rate * (t_s - at)))

    def _reading(self, tr: NeighbourTrack, rssi_dbm: float | None,
                 peer_antenna_rad: float | None, peer_shift_rad: float | None
                 ) -> RssiMeasurement | None:
        antenna = self.own_antenna.get(tr.peer)
        if rssi_dbm is None or antenna is None or rssi_dbm < self.scn.radio.sensitivity_dbm:
            return None
        own = self.own.x
        dz = (tr.peer_altitude_m or 0.0) - self.own_altitude_m
        return RssiMeasurement(rssi_dbm, (float(own[0]), float(own[1])), antenna, dz,
                               peer_antenna_rad, peer_shift_rad)

    def _nearest_image(self, xy: tuple[float, float] | None,
                       estimate) -> tuple[float, float] | None:
        """In a wrap-around airspace: the copy of a fix nearest to the estimate."""
        if xy is None or self.torus_m is None:
            return xy
        b = self.torus_m
        return tuple(float(e + torus_delta(float(z - e), b)) for z, e in zip(xy, estimate[:2],
                                                                             strict=False))

    def _wrap_into_torus(self, x) -> None:
        if self.torus_m is not None:
            x[0] %= self.torus_m
            x[1] %= self.torus_m

    def intention(self, peer: int) -> IntentionEstimate | None:
        tr = self.tracks.get(peer)
        return None if tr is None else tr.intention.estimate()
