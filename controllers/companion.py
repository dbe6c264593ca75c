"""One companion computer's onboard software: a pipeline of stages, pure of any bus.

Each tick the process shell (`controllers.node`) decodes what arrived, the own
flight controller's telemetry (`controllers.companion_wire.OwnTelemetry`) and what the radio
delivered (`controllers.companion_wire.RadioTick`), and hands it to `Companion.step`, which
runs its stages in order on one `Tick` and collects what they emit:

1. ``estimator``: the own-state filter, then every neighbour's UKF + MPCM and
   intention estimator (`estimators.onboard`); SWARM_ESTIMATE / SWARM_INTENTION
   reports;
2. ``avoidance``: the sense-and-avoid protocol (`controllers.sense_avoid`), when the
   scenario asks for one: hold / resume or a velocity setpoint, and its report;
3. ``formation``: a follower's cooperative law (`controllers.formation`) on the
   neighbours' estimates, a velocity setpoint (none while avoidance steers: it has
   the right of way);
4. ``antenna_controller``: the RSSI learners and the pointing (`controllers.antenna`),
   gimbal-manager commands;
5. ``learned-model report``: each antenna's learned RSSI model (SWARM_LEARNED_MODEL).

A stage is any object with a ``name`` and ``step(companion, tick) -> Emitted``: the
commands it sends its flight controller and the reports it publishes for the
recorder, as packed MAVLink frames. The companion signs the commands (when the
scenario signs) in stage order. Truth never reaches a stage: a `Tick` holds only
what the UAV's own telemetry and radio brought.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Protocol

from comms import random_streams
from comms.codec import MAV_COMP_ID_ONBOARD_COMPUTER, Encoder
from comms.scenario import Scenario
from comms.signing import Signer, parse_key
from comms.stage_timing import Stages
from controllers import companion_wire as wire
from controllers.antenna import AntennaControl
from controllers.companion_wire import Acks, Heard, OwnTelemetry, RadioTick
from controllers.formation import AgentState, FollowerControl
from controllers.sense_avoid import SenseAndAvoid
from estimators.onboard import ESTIMATOR_CODES, OnboardEstimators

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Tick:
    """What one tick brings the onboard stages: the time, the own flight controller's
    telemetry, and what the radio delivered."""

    tick: int
    t_s: float
    own: OwnTelemetry
    radio: RadioTick


@dataclass
class Emitted:
    """What a stage sends: ``commands`` to its flight controller (``fc/rx``, signed by the
    companion), ``reports`` for the recorder (``onboard``); packed MAVLink frames."""

    commands: list[bytes] = field(default_factory=list)
    reports: list[bytes] = field(default_factory=list)


class Stage(Protocol):
    name: str

    def step(self, companion: Companion, tick: Tick) -> Emitted: ...


class Companion:
    """The onboard software of UAV ``sysid``: its estimators, controllers and stages."""

    def __init__(self, scn: Scenario, sysid: int, batched: bool) -> None:
        self.scn, self.sysid, self.batched = scn, sysid, batched
        self.encoder = Encoder(sysid, MAV_COMP_ID_ONBOARD_COMPUTER)
        self.rng = random_streams.stream(scn.run.seed, sysid, random_streams.ONBOARD)
        # the companion holds the key too: its commands must pass the vehicle's check
        self.signer = Signer(parse_key(scn.gcs.signing_key), link_id=1) \
            if scn.gcs.signing_key else None
        self.acks = Acks()
        self.plate_peer = {i + 1: m.peer for i, m in enumerate(scn.vehicle(sysid).antennas)}
        self.own_xy: tuple[float, float] | None = None  # the last navigation solution
        self.own_velocity: tuple[float, float] | None = None  # the FC's, east and north
        self.estimators = OnboardEstimators(scn, sysid, compiled=batched)
        self.antennas = AntennaControl(scn, sysid, self.estimators, batched=batched)
        self.avoid = None
        if scn.onboard.avoidance != "none":
            mob = scn.vehicle(sysid).mobility
            speed = mob.speed_mps if mob.model == "random_direction" else mob.speed_max_mps
            self.avoid = SenseAndAvoid(scn.onboard.avoidance, scn.onboard.sense_m, speed,
                                       scn.world.airspace.torus_m)
        self.formation = FollowerControl(scn, sysid) \
            if scn.cooperative.follower(sysid) is not None else None
        self.stages: list[Stage] = [EstimatorStage(), AvoidanceStage(), FormationStage(),
                                    PointingStage(), LearnedModelReport()]
        self.timing = Stages()

    def step(self, tick: Tick) -> Emitted:
        """Every stage on this tick, in order; the commands signed (if the scenario signs)."""
        if tick.own.position_xy is not None:
            self.own_xy = tick.own.position_xy
        if tick.own.velocity_xy is not None:
            self.own_velocity = tick.own.velocity_xy
        out = Emitted()
        for stage in self.stages:
            with self.timing(stage.name):
                emitted = stage.step(self, tick)
            out.commands += emitted.commands
            out.reports += emitted.reports
        if self.signer is not None:
            out.commands = [self.signer.sign(f) for f in out.commands]
        self.timing.steps += 1
        return out


class EstimatorStage:
    """The own-state filter, then every neighbour's filter and intention estimator."""

    name = "estimator"

    def step(self, c: Companion, tick: Tick) -> Emitted:
        t_s, heard, est = tick.t_s, tick.radio.heard, c.estimators
        est.own_step(tick.own.inputs(t_s))
        pack = c.encoder.pack
        out = [pack(wire.estimate_message(t_s, c.sysid, est.own.x, est.own.P, est.own_gps, 0.0,
                                          ESTIMATOR_CODES["own"]))]
        code = ESTIMATOR_CODES[est.mode]
        if c.batched:
            steps = est.neighbours_step(t_s, heard)
        else:  # the reference: one neighbour at a time
            steps = {}
            for peer in sorted(est.tracks):
                h = heard.get(peer, Heard())
                steps[peer] = est.neighbour_step(peer, t_s, h.gps_xy, h.gps_time_s, h.rssi_dbm,
                                                 h.altitude_m)
        for peer in sorted(est.tracks):
            res = steps[peer]
            if res is None:
                continue
            tr = est.tracks[peer]
            flags = (1 if res.used_gps else 0) | (2 if res.used_rssi else 0)
            out.append(pack(wire.estimate_message(tr.t_s, peer, res.x, res.P, tr.last_gps,
                                                  res.switch_probability, code, flags)))
            intent = est.intention(peer)
            if intent is not None:
                out.append(pack(wire.intention_message(t_s, peer, intent)))
        return Emitted(reports=out)


class AvoidanceStage:
    """The sense-and-avoid protocol on the sensed traffic: its command and its report."""

    name = "avoidance"

    def step(self, c: Companion, tick: Tick) -> Emitted:
        if c.avoid is None or c.own_xy is None:
            return Emitted()
        cmd, _event = c.avoid.update(c.own_xy, tick.radio.traffic, c.rng)
        commands = [] if cmd is None else [
            c.encoder.pack(wire.avoidance_command(c.sysid, cmd, tick.t_s))]
        return Emitted(commands, [c.encoder.pack(wire.avoidance_report(tick.t_s,
                                                                      c.avoid.action))])


class FormationStage:
    """A follower's velocity setpoint from its own and its neighbours' estimates (none while
    sense-and-avoid is steering, which has the right of way)."""

    name = "formation"

    def step(self, c: Companion, tick: Tick) -> Emitted:
        if c.formation is None or c.own_velocity is None \
                or (c.avoid is not None and c.avoid.action != 0):
            return Emitted()
        est, t_s = c.estimators, tick.t_s
        x = est.own.x
        own = AgentState(float(x[0]), float(x[1]), *c.own_velocity)
        states = {peer: AgentState.from_estimate(tr.last.x, t_s - tr.t_s)
                  for peer in c.formation.hears
                  if (tr := est.tracks.get(peer)) is not None and tr.last is not None}
        reports = {p for p, h in tick.radio.heard.items() if h.gps_xy is not None}
        sp = c.formation.step(own, reports, states)
        return Emitted([c.encoder.pack(wire.velocity_setpoint(c.sysid, sp.vx_mps, sp.vy_mps,
                                                              t_s))])


class PointingStage:
    """The antenna controller's plate headings, as gimbal-manager commands."""

    name = "antenna_controller"

    def __init__(self) -> None:
        self._unacked_warned = False

    def step(self, c: Companion, tick: Tick) -> Emitted:
        heard, own = tick.radio.heard, tick.own
        rssi = {p: h.rssi_dbm for p, h in heard.items() if h.rssi_dbm is not None}
        remote = {p: h.remote_rssi_dbm for p, h in heard.items()
                  if h.remote_rssi_dbm is not None}
        gps = {p: h.gps_xy for p, h in heard.items() if h.gps_xy is not None}
        out = [c.encoder.pack(wire.plate_command(c.sysid, cmd.plate_id, cmd.heading_rad))
               for cmd in c.antennas.decide(tick.t_s, own.speed_mps, own.turn_rate_rps, rssi,
                                            gps, remote)]
        c.acks.gimbal_sent += len(out)
        if c.acks.gimbal_unacked > 3 * max(1, len(c.plate_peer)) and not self._unacked_warned:
            # each command is answered by the next tick: more outstanding means a lost link
            log.warning("%d gimbal commands without an ACK from the flight controller",
                        c.acks.gimbal_unacked)
            self._unacked_warned = True
        return Emitted(commands=out)


class LearnedModelReport:
    """The learned RSSI model of each antenna (SWARM_LEARNED_MODEL, for the recorder)."""

    name = "learned-model report"

    def step(self, c: Companion, tick: Tick) -> Emitted:
        return Emitted(reports=[
            c.encoder.pack(wire.learned_model_message(tick.t_s, peer, learner.model,
                                                      learner.converged))
            for peer, learner in sorted(c.antennas.learners.items())
            if learner.diagnostics is not None])
