"""The built-in onboard algorithms as apps of `controllers.apps`, registered by name in
`controllers.app_loading` like any user's app (no private path: each sees an `AppInput`
and returns an `AppOutput`).

* ``estimator``: ``gps``, ``rssi``, ``fusion`` (`Estimator`: the own-state filter and
  every neighbour's UKF + MPCM and intention estimator, `estimators.onboard`);
* ``avoidance``: ``stop``, ``turn``, ``reverse`` (`SenseAvoid`, `controllers.sense_avoid`;
  ``none`` leaves the slot empty);
* ``formation``: ``cooperative`` (`Formation`: a follower's law of the scenario's
  ``[cooperative]`` section, `controllers.formation`; nothing for other UAVs);
* ``antenna_controller``: ``mpcm_pi``, ``gps_align``, ``fixed`` (`AntennaController`,
  `controllers.antenna`);
* extra apps (``[onboard] apps``): ``game`` (`GamePlayer`: the pursuer's or the evader's
  learned policy of the scenario's ``[game]``, `controllers.pursuit`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping

from comms.dialect import swarmlink as mav
from comms.scenario import ANTENNA_CONTROLLERS, AVOIDANCE, ESTIMATORS
from comms.timebase import interval_ticks, tick_at
from comms.units import msec32, usec
from controllers import companion_wire as wire
from controllers import pursuit
from controllers.antenna import AntennaControl
from controllers.apps import (
    AppContext,
    AppError,
    AppInput,
    AppOutput,
    Navigation,
    NeighbourEstimate,
)
from controllers.formation import FRAME_HEADING, FRAME_RATE, AgentState, FollowerControl
from controllers.sense_avoid import SenseAndAvoid
from estimators.neighbour_fusion import NeighbourFusion
from estimators.neighbour_particles import ANTENNA_NAME, SHIFT_NAME
from estimators.onboard import ESTIMATOR_CODES, OnboardEstimators


def navigation_of(est: OnboardEstimators) -> Navigation:
    """The own-state filter's estimate as the apps see it (copies: apps cannot change it)."""
    return Navigation(est.own.x.copy(), est.own.P.copy(), est.own_altitude_m,
                      dict(est.own_antenna), est.own_gps)


def neighbours_of(est: OnboardEstimators) -> dict[int, NeighbourEstimate]:
    """Every neighbour the filter has stepped at least once, as the apps see it."""
    out = {}
    for peer, tr in sorted(est.tracks.items()):
        res = tr.last
        if res is None:
            continue
        out[peer] = NeighbourEstimate(tr.filter.x.copy(), res.x, res.P, tr.t_s,
                                      tr.intention.current_prior(), tr.peer_altitude_m,
                                      res.switch_probability, res.used_gps, res.used_rssi,
                                      tr.last_gps)
    return out


class Estimator:
    """The own-state filter, then every neighbour's filter and intention estimator; their
    SWARM_ESTIMATE and SWARM_INTENTION reports. The learned RSSI models the antenna
    controller returns (``inp.rssi_models``) go into each neighbour's filter first."""

    slot = "estimator"

    def __init__(self, ctx: AppContext, mode: str) -> None:
        plan = dataclasses.replace(ctx.plan, onboard=dataclasses.replace(ctx.plan.onboard,
                                                                        estimator=mode))
        self.sysid, self.batched = ctx.sysid, ctx.batched
        self.estimators = OnboardEstimators(plan, ctx.sysid, compiled=ctx.batched)
        self.code = ESTIMATOR_CODES[mode]
        # what the neighbours model our gain with: their rssi and fusion filters and their
        # RSSI learners (mpcm_pi) our antennas' headings and the shifts we learned
        self.share_antenna = mode in ("rssi", "fusion") \
            or ctx.plan.onboard.antenna_controller == "mpcm_pi"
        self._models: dict[int, object] = {}  # the model each peer's filter has now
        self._shift_sent: dict[int, object] = {}  # the model whose shift each peer last got

    def step(self, inp: AppInput) -> AppOutput:
        est, t_s, heard = self.estimators, inp.t_s, inp.heard
        for peer, model in inp.rssi_models.items():
            if self._models.get(peer) is not model:
                est.set_rssi_model(model, peer)
                self._models[peer] = model
        est.own_step(dataclasses.replace(inp.own.inputs(t_s), flown_xy=inp.commanded_velocity))
        out = [wire.estimate_message(t_s, self.sysid, est.own.x, est.own.P, est.own_gps, 0.0,
                                     ESTIMATOR_CODES["own"])]
        if self.batched:
            steps = est.neighbours_step(t_s, heard)
        else:  # the reference: one neighbour at a time
            steps = {}
            for peer in sorted(est.tracks):
                h = heard.get(peer, wire.Heard())
                steps[peer] = est.neighbour_step(peer, t_s, h.gps_xy, h.gps_time_s, h.rssi_dbm,
                                                 h.altitude_m, h.remote_rssi_dbm, h.named)
        for peer in sorted(est.tracks):
            res = steps[peer]
            if res is None:
                continue
            tr = est.tracks[peer]
            flags = (1 if res.used_gps else 0) | (2 if res.used_rssi else 0)
            out.append(wire.estimate_message(tr.t_s, peer, res.x, res.P, tr.last_gps,
                                             res.switch_probability, self.code, flags))
            intent = est.intention(peer)
            if intent is not None:
                out.append(wire.intention_message(t_s, peer, intent))
        return AppOutput(navigation=navigation_of(est), neighbours=neighbours_of(est),
                         messages=out, over_air=self._shared(t_s))

    def summary(self) -> str:
        """For the companion's end-of-run log line: how often each `fusion` filter handed
        over to its particles, how many steps they took, and how many steps had only a
        late fix (a realtime run behind the clock)."""
        parts = [f"{peer}: {f.handovers} handovers, {f.particle_steps} particle steps, "
                 f"{f.late_fix_steps} on a late fix"
                 for peer, tr in sorted(self.estimators.tracks.items())
                 if isinstance(f := tr.filter, NeighbourFusion)]
        return "fusion filters: " + "; ".join(parts) if parts else ""

    def _shared(self, t_s: float) -> list:
        """What the neighbours' filters (`estimators.neighbour_particles`) and learners
        (`controllers.antenna`) model our gain with: each antenna's world heading every
        tick, and the shift learned for it, once learned, when it changes and once a
        second (``share_antenna``)."""
        est = self.estimators
        if not self.share_antenna:
            return []
        ms = msec32(t_s)
        second = tick_at(t_s, est.dt_s) % interval_ticks(1.0, est.dt_s) == 0
        air = []
        for peer, heading in sorted(est.own_antenna.items()):
            air.append(mav.MAVLink_named_value_float_message(
                ms, (ANTENNA_NAME % peer).encode(), heading))
            model = self._models.get(peer)
            if model is not None and model.source == "learned" \
                    and (second or self._shift_sent.get(peer) is not model):
                self._shift_sent[peer] = model
                air.append(mav.MAVLink_named_value_float_message(
                    ms, (SHIFT_NAME % peer).encode(), model.shift_rad))
        return air


class SenseAvoid:
    """The sense-and-avoid protocol on the sensed traffic: its command and its report."""

    slot = "avoidance"

    def __init__(self, ctx: AppContext, protocol: str) -> None:
        plan = ctx.plan
        mob = plan.vehicle(ctx.sysid).mobility
        speed = mob.speed_mps if mob.model == "random_direction" else mob.speed_max_mps
        self.avoid = SenseAndAvoid(protocol, plan.onboard.sense_m, speed,
                                   plan.world.airspace.torus_m)
        self.rng = ctx.rng
        self.own_xy: tuple[float, float] | None = None  # the last navigation solution

    def step(self, inp: AppInput) -> AppOutput:
        if inp.own.position_xy is not None:
            self.own_xy = inp.own.position_xy
        if self.own_xy is None:
            return AppOutput()
        cmd, _event = self.avoid.update(self.own_xy, dict(inp.traffic), self.rng)
        return AppOutput(avoidance=cmd, avoiding=self.avoid.action != 0,
                         messages=[wire.avoidance_report(inp.t_s, self.avoid.action)])


class Formation:
    """A follower's velocity setpoint from its own and its neighbours' estimates (none while
    avoidance steers, which has the right of way); nothing for a UAV that follows no one.
    The leader shares its own heading and turn rate (its flight controller's) over the
    air: its followers fly its turn rate (exact, where their filter's lags a jump) in its
    predicted motion and the feedforward; with ``frame = "leader"`` its heading is the
    frame's, and each follower shares the frame it flies."""

    slot = "formation"

    def __init__(self, ctx: AppContext) -> None:
        coop = ctx.plan.cooperative
        follows = coop.follower(ctx.sysid) is not None
        self.law = FollowerControl(ctx.plan, ctx.sysid) if follows else None
        self.leads = coop.enabled and ctx.sysid == coop.leader
        self.leader = coop.leader
        self.own_velocity: tuple[float, float] | None = None  # the FC's, east and north

    def step(self, inp: AppInput) -> AppOutput:
        if inp.own.velocity_xy is not None:
            self.own_velocity = inp.own.velocity_xy
        if self.leads and inp.own.heading_rad is not None:
            return AppOutput(over_air=_frame_messages(inp.t_s, inp.own.heading_rad,
                                                      inp.own.turn_rate_rps))
        if self.law is None or self.own_velocity is None or inp.avoiding \
                or inp.navigation is None:
            return AppOutput()
        x = inp.navigation.x
        own = AgentState(float(x[0]), float(x[1]), *self.own_velocity)
        shared = {}
        for peer, h in inp.heard.items():
            if FRAME_HEADING in h.named and FRAME_RATE in h.named:
                (heading, t_frame), (rate, _) = h.named[FRAME_HEADING], h.named[FRAME_RATE]
                shared[peer] = (heading, rate, inp.t_s - t_frame)
        states = {}
        for peer in self.law.hears:
            nb = inp.neighbours.get(peer)
            if nb is None:
                continue
            x = nb.x_reported
            h = inp.heard.get(peer)
            if h is not None and h.gps_velocity_xy is not None and h.gps_time_s == nb.t_s:
                # the relayed fix's Doppler velocity, at the estimate's time: measured, where
                # the filter's is inferred from positions (a follower flies what it is told)
                vx, vy = h.gps_velocity_xy
                x = (x[0], x[1], math.atan2(vy, vx), math.hypot(vx, vy), x[4])
            if peer == self.leader and peer in shared:  # the leader's own turn rate
                x = (x[0], x[1], x[2], x[3], shared[peer][1])
            states[peer] = AgentState.from_estimate(x, inp.t_s - nb.t_s)
        reports = {p for p, h in inp.heard.items() if h.gps_xy is not None}
        sp = self.law.step(own, reports, states, shared)
        # the frame, for the followers that hear this one
        air = _frame_messages(inp.t_s, *self.law.frame) if self.law.leader_frame else []
        return AppOutput(velocity_setpoint=(sp.vx_mps, sp.vy_mps), over_air=air)


def _frame_messages(t_s: float, heading_rad: float, rate_rps: float) -> list:
    """The formation frame at ``t_s``, as the NAMED_VALUE_FLOATs a follower reads."""
    ms = msec32(t_s)
    return [mav.MAVLink_named_value_float_message(ms, FRAME_HEADING.encode(), heading_rad),
            mav.MAVLink_named_value_float_message(ms, FRAME_RATE.encode(), rate_rps)]


class AntennaController:
    """The plate headings of `controllers.antenna` (``mpcm_pi``, ``gps_align``, ``fixed``),
    the models it learned, and each antenna's learned model (SWARM_LEARNED_MODEL)."""

    slot = "antenna_controller"

    def __init__(self, ctx: AppContext, kind: str) -> None:
        self.control = AntennaControl(ctx.plan, ctx.sysid, kind, batched=ctx.batched)
        self.plate_of = {peer: plate for plate, peer in ctx.plates.items()}

    def between_ticks(self) -> None:
        """The RSSI fits that wait for a later tick, solved now (`AntennaControl.prepare`)."""
        self.control.prepare()

    def step(self, inp: AppInput) -> AppOutput:
        if inp.navigation is None:
            raise RuntimeError("antenna controller: no navigation estimate (an estimator "
                               "app must run in the estimator slot)")
        heard, own = inp.heard, inp.own
        rssi = {p: h.rssi_dbm for p, h in heard.items() if h.rssi_dbm is not None}
        remote = {p: h.remote_rssi_dbm for p, h in heard.items()
                  if h.remote_rssi_dbm is not None}
        gps = {p: h.gps_xy for p, h in heard.items() if h.gps_xy is not None}
        commands = self.control.decide(inp.t_s, own.speed_mps, own.turn_rate_rps, rssi, gps,
                                       remote, inp.navigation, inp.neighbours,
                                       {p: h.named for p, h in heard.items()})
        learned = [wire.learned_model_message(inp.t_s, peer, learner.model, learner.converged,
                                              learner.diagnostics.shift_sd_rad,
                                              learner.diagnostics.at_bound)
                   for peer, learner in sorted(self.control.learners.items())
                   if learner.diagnostics is not None]
        return AppOutput(plate_headings={c.plate_id: c.heading_rad for c in commands},
                         rssi_models=dict(self.control.changed_models), messages=learned)


class GamePlayer:
    """The pursuer's or the evader's side of the scenario's ``[game]``: at start it learns
    the game by integral RL with the drags' pdfs at MPCM points (`controllers.pursuit`),
    and reports the learned value beside the expected-value reference (SWARM_GAME); each
    tick it flies its policy's acceleration from its own navigation and its estimate of
    the other player (what the directional link delivered, the estimate predicted to now,
    with the relayed Doppler velocity where it is fresh). Nothing while the other player
    is not yet estimated, or while avoidance steers."""

    def __init__(self, ctx: AppContext) -> None:
        cfg = ctx.plan.game
        if not cfg.enabled or ctx.sysid not in (cfg.pursuer, cfg.evader):
            raise AppError(f"app game: expected the sysid of [game]'s pursuer or evader, "
                           f"found {ctx.sysid} (pursuer {cfg.pursuer}, evader {cfg.evader})")
        self.role = pursuit.PURSUER if ctx.sysid == cfg.pursuer else pursuit.EVADER
        self.opponent = cfg.evader if self.role == pursuit.PURSUER else cfg.pursuer
        dyn = {v.sysid: v.dynamics for v in ctx.plan.vehicles}
        self.policy = pursuit.learn_policy(cfg, dyn[cfg.pursuer], dyn[cfg.evader], self.role,
                                           int(ctx.rng.integers(2**32)))
        self.limit = dyn[ctx.sysid].accel_max_mps2
        self.reported = False

    def _report(self, t_s: float) -> list:
        p = self.policy
        return [mav.MAVLink_swarm_game_message(
            usec(t_s), p.learned.cost.intervals, p.relative_error,
            pursuit.upper(p.learned.values[0]), pursuit.upper(p.reference.values[0]),
            [float(k) for k in p.gain], p.learned.iterations,
            p.learned.cost.points_per_interval, self.opponent, self.role,
            int(p.learned.converged))]

    def step(self, inp: AppInput) -> AppOutput:
        messages = [] if self.reported else self._report(inp.t_s)
        self.reported = True
        own_xy, own_v = inp.own.position_xy, inp.own.velocity_xy
        nb = inp.neighbours.get(self.opponent)
        if own_xy is None or own_v is None or nb is None or inp.avoiding:
            return AppOutput(messages=messages)
        x = nb.x_reported
        h = inp.heard.get(self.opponent)
        if h is not None and h.gps_velocity_xy is not None and h.gps_time_s == nb.t_s:
            vx, vy = h.gps_velocity_xy  # measured, where the filter's velocity is inferred
            x = (x[0], x[1], math.atan2(vy, vx), math.hypot(vx, vy), x[4])
        other = AgentState.from_estimate(x, inp.t_s - nb.t_s)
        me = (*own_xy, *own_v)
        them = (other.x_m, other.y_m, other.vx_mps, other.vy_mps)
        pair = (me, them) if self.role == pursuit.PURSUER else (them, me)
        xe, xn = pursuit.axis_states(*pair)
        accel = self.policy.accel(xe, xn, self.limit)
        return AppOutput(acceleration_setpoint=accel, messages=messages,
                         values={"g_range": math.hypot(float(xe[0]), float(xn[0]))})


def builtins() -> Mapping[str, Mapping[str, object]]:
    """Slot -> built-in name -> factory(ctx): what `controllers.app_loading` registers
    (the names are the scenario's, `comms.scenario.records`; "none" is an empty slot)."""
    return {
        "estimator": {m: functools.partial(Estimator, mode=m) for m in ESTIMATORS},
        "avoidance": {p: functools.partial(SenseAvoid, protocol=p) for p in AVOIDANCE
                      if p != "none"},
        "formation": {"cooperative": Formation},
        "antenna_controller": {k: functools.partial(AntennaController, kind=k)
                               for k in ANTENNA_CONTROLLERS},
        "app": {"game": GamePlayer},
    }
