"""What one companion does with its antennas each tick, as a pure object.

`onboard.antenna_controller` picks one of:

* ``mpcm_pi``: per antenna, the RSSI model of that antenna is learned online
  (`controllers.rssi_learning`, with its dither while uncertain) and the
  MPCM policy-iteration controller (`controllers.pointing`) points it, using
  the neighbour filter's estimate (so it keeps pointing through a GPS denial,
  on the RSSI-only or fusion filter and the learned model). The learned model
  replaces the datasheet one in that neighbour's filter;
* ``gps_align``: point at the neighbour's last relayed GPS report;
* ``fixed``: leave the plates where the scenario put them (no commands).

`decide` returns the world-frame heading each plate should reach by the next
tick, from the estimator's navigation and neighbour estimates of this tick
(`controllers.apps`); the companion turns them into gimbal-protocol commands. Each
learned model that changed is kept in `changed_models` for the estimator's next step.
It is the built-in ``antenna_controller`` app's core (`controllers.builtin_apps`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

from comms.scenario import Scenario
from controllers import pointing_compiled
from controllers.apps import Navigation, NeighbourEstimate
from controllers.dither import dither_slots
from controllers.pointing import NeighbourBelief, OwnPath, PointingController, gps_align_heading
from controllers.rssi_learning import RssiLearner, Sample
from estimators.neighbour_particles import ANTENNA_NAME, SHIFT_NAME
from estimators.rssi_model import RssiModel
from estimators.ukf import unicycle

CONTROLLERS = ("mpcm_pi", "gps_align", "fixed")
BLIND_AFTER_S = 1.0  # no relayed fix from the neighbour for this long: probe with the beam
PROBE_RAD = math.radians(10.0)
# learn only from samples whose geometry is known: an uncertain bearing would be learned as
# shift (measured: a GPS-denied neighbour's drift turned a -17 deg shift into +20)
LEARN_BEARING_SD_RAD = math.radians(1.0)


@dataclass(frozen=True)
class PlateCommand:
    plate_id: int
    peer: int
    heading_rad: float  # world frame, ENU


def antenna_learner(scn: Scenario, sysid: int, plate: int = 1) -> RssiLearner:
    """The RSSI learner of ``sysid``'s antenna on ``plate`` (1-based): its dither slot (no
    two UAVs with a link between them at once), no samples before the longest slew (180 deg
    at the plate's rate), the radio's noise, and its index among the scenario's antennas
    (the fits of a slot's antennas, due at one tick, then run spread over the next ones:
    at N = 64 a slot's 64 fits of 2-3 ms each otherwise fall in one tick a second)."""
    slots, count = dither_slots(scn.sysids, scn.links())
    rate = math.radians(scn.antenna.plate_rate_max_dps)
    index = sum(len(scn.vehicle(s).antennas) for s in scn.sysids if s < sysid) + plate - 1
    return RssiLearner(RssiModel.datasheet(scn), scn.run.dt_s, slot=slots[sysid], slots=count,
                       settle_s=math.pi / rate, noise_db=scn.radio.noise_sigma_db,
                       stagger=index)


class AntennaControl:
    def __init__(self, scn: Scenario, sysid: int, kind: str, batched: bool = True) -> None:
        self.batched = batched  # all antennas' pointing in one step; False: the reference
        self.kind = kind
        self.sysid = sysid
        self.dt = scn.run.dt_s
        self.sensitivity_dbm = scn.radio.sensitivity_dbm
        self.changed_models: dict[int, RssiModel] = {}  # learned this tick, by peer
        self.plates = {m.peer: i + 1 for i, m in enumerate(scn.vehicle(sysid).antennas)}
        rate = math.radians(scn.antenna.plate_rate_max_dps)
        self.learners: dict[int, RssiLearner] = {}
        # each learner's sample of the last tick, waiting for the neighbour's antenna heading
        # at it (shared over the air a tick later): (t_s, sample, remote reading)
        self._pending: dict[int, tuple[float, Sample, float | None]] = {}
        self.controllers: dict[int, PointingController] = {}
        if self.kind == "mpcm_pi":
            for peer, plate in self.plates.items():
                self.learners[peer] = antenna_learner(scn, sysid, plate)
                self.controllers[peer] = PointingController(self.dt, rate)
        # the launch plan is every neighbour's first fix (t = 0): where to look before any
        # frame has arrived, and no reason to probe for it yet
        starts = {peer: scn.vehicle(peer).start for peer in self.plates}
        self.last_gps: dict[int, tuple[float, float]] = {
            peer: (s.x_m, s.y_m) for peer, s in starts.items()}
        self.gps_time: dict[int, float] = {peer: 0.0 for peer in self.plates}

    def prepare(self) -> None:
        """Solve each antenna's RSSI fit that waits for a later tick
        (`controllers.rssi_learning.RssiLearner.prepare`: the same model, at the same tick).
        Called once a tick's commands are out: a staggered fit then costs the next tick's
        deadline nothing."""
        for learner in self.learners.values():
            learner.prepare()

    def decide(self, t_s: float, own_speed_mps: float, own_turn_rate_rps: float,
               rssi_dbm: dict[int, float], gps_xy: dict[int, tuple[float, float]],
               remote_rssi_dbm: dict[int, float] | None, navigation: Navigation,
               neighbours: Mapping[int, NeighbourEstimate],
               named: Mapping[int, Mapping[str, tuple[float, float]]] | None = None
               ) -> list[PlateCommand]:
        """Plate headings for the next tick from this tick's estimates and measurements
        (``remote_rssi_dbm``: at which each neighbour received us this tick, its radio's;
        ``named``: what each neighbour's apps shared, (value, its time) by name)."""
        self.changed_models = {}
        self.last_gps.update(gps_xy)
        self.gps_time.update({p: t_s for p in gps_xy})
        if self.kind == "fixed":
            return []
        own_x = navigation.x
        own_xy = (float(own_x[0]), float(own_x[1]))
        out, plans = [], []
        for peer, plate in sorted(self.plates.items()):
            theta0 = navigation.antenna_headings.get(peer)
            if theta0 is None:
                continue
            if self.kind == "gps_align":
                if peer in self.last_gps:
                    out.append(PlateCommand(plate, peer, gps_align_heading(
                        own_xy, self.last_gps[peer])))
                continue
            plan = self._plan(t_s, peer, theta0, own_xy, rssi_dbm.get(peer),
                              (remote_rssi_dbm or {}).get(peer), neighbours.get(peer),
                              navigation.altitude_m, (named or {}).get(peer, {}))
            if plan is not None:
                plans.append((plate, peer, plan))
        if not plans:
            return out
        own = OwnPath(own_xy, float(own_x[2]), own_speed_mps, own_turn_rate_rps)
        ctrls = [self.controllers[peer] for _, peer, _ in plans]
        if self.batched:
            theta0, belief, model, dither, dz = zip(*(plan for *_, plan in plans), strict=True)
            headings = pointing_compiled.step_all(ctrls, theta0, own, belief, model, dither, dz)
        else:  # the reference: one antenna at a time
            headings = [c.step(plan[0], own, *plan[1:]) for c, (*_, plan) in zip(ctrls, plans,
                                                                                  strict=True)]
        return out + [PlateCommand(plate, peer, h)
                      for (plate, peer, _), h in zip(plans, headings, strict=True)]

    @staticmethod
    def _bearing_sd(own_xy, nb: NeighbourEstimate) -> float:
        """How well the neighbour's bearing is known (its position sd over the range)."""
        x, p = nb.x, nb.P
        rng = math.hypot(x[0] - own_xy[0], x[1] - own_xy[1])
        return math.sqrt(max(p[0, 0] + p[1, 1], 0.0)) / max(rng, 1.0)

    def _learn(self, t_s: float, peer: int, shared: Mapping[str, tuple[float, float]]) -> None:
        """Give the learner the last tick's sample with the neighbour's antenna heading at it
        (NAMED_VALUE_FLOAT ``ant``: its plate when the reading was taken, sent at that tick,
        heard at this one; None if that frame was lost: its gain is then taken at its peak),
        and the shift it learned (``shf``: kept until it changes)."""
        learner = self.learners[peer]
        if learner.poll():  # a fit that fell due at an earlier tick
            self.changed_models[peer] = learner.model
        shift = shared.get(SHIFT_NAME % self.sysid)
        if shift is not None:
            learner.peer_shift_rad = shift[0]
        pending = self._pending.pop(peer, None)
        if pending is None:
            return
        taken_s, sample, remote = pending
        heading = shared.get(ANTENNA_NAME % self.sysid)
        at = heading[0] if heading is not None and abs(heading[1] - taken_s) < 0.5 * self.dt \
            else None
        if learner.add(replace(sample, peer_antenna_rad=at), taken_s, remote):
            self.changed_models[peer] = learner.model

    def _plan(self, t_s, peer, theta0, own_xy, rssi, remote_rssi,
              nb: NeighbourEstimate | None, own_altitude_m: float,
              shared: Mapping[str, tuple[float, float]]):
        """Learn from the last tick's RSSI (`_learn`) and keep this tick's, with the
        neighbour's reading of ours (the channel is reciprocal: the same two gains and path,
        an independent noise draw, so a second sample of the same geometry); what the
        antenna's pointing step takes, after ``theta0``: the belief, the learned model, the
        dither and the altitude difference (None before the neighbour's filter has run)."""
        self._learn(t_s, peer, shared)
        if nb is None:
            return None
        learner = self.learners[peer]
        state = nb.x
        dz = (nb.altitude_m or 0.0) - own_altitude_m
        if rssi is not None and rssi >= self.sensitivity_dbm \
                and self._bearing_sd(own_xy, nb) < LEARN_BEARING_SD_RAD:
            now = unicycle(state[None, :3], state[3], state[4], self.dt)[0]  # t_k - dt -> t_k
            sample = Sample(rssi, own_xy, theta0, (float(now[0]), float(now[1])), dz)
            if remote_rssi is not None and remote_rssi < self.sensitivity_dbm:
                remote_rssi = None
            self._pending[peer] = (t_s, sample, remote_rssi)
        belief = NeighbourBelief(tuple(float(v) for v in state), nb.intention, lag_steps=1)
        # without the neighbour's GPS only RSSI locates it, and a symmetric beam gives no
        # bearing unless the pointing varies: keep probing while its fixes are missing
        blind = t_s - self.gps_time.get(peer, -math.inf) > BLIND_AFTER_S
        # the command takes the plate there by the next tick: the dither of that tick's slot
        dither = learner.dither_rad(t_s + self.dt, PROBE_RAD if blind else 0.0)
        return theta0, belief, learner.model, dither, dz
