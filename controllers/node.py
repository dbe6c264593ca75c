"""Process shell of one companion computer (``python -m controllers.node``).

It sees only what a real UAV would (its own flight controller's telemetry on
``fc/tx`` and what the channel delivered on ``radio/rx``), relays its own GPS
report and heartbeat over the air every tick, runs the onboard estimators
(`estimators.onboard`: own-state UKF, one UKF+MPCM and intention estimator per
neighbour) and publishes their estimates on its ``onboard`` key as
SWARM_ESTIMATE / SWARM_INTENTION, points its antennas (`controllers.antenna`:
mpcm_pi, gps_align or fixed) over the gimbal protocol and counts the ACKs, and
runs sense-and-avoid when the scenario asks for it, and, on a follower of the
scenario's ``[cooperative]`` section, the formation law (`controllers.formation`) on
the neighbours' estimates, as velocity setpoints to its flight controller.
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Mapping

from comms import streams
from comms.codec import MAV_COMP_ID_ONBOARD_COMPUTER, DecodeStats, Encoder, views
from comms.dialect import swarmlink as mav
from comms.geo import home_of
from comms.keys import COMMS_NODE, Keys, companion_node, vehicle_node
from comms.lockstep import Phase
from comms.scenario import Scenario
from comms.shell import node_main
from comms.signing import Signer, parse_key
from comms.stages import Stages
from comms.timebase import ticks_in
from controllers import pointing_bank, wire
from controllers.antenna import AntennaControl
from controllers.formation import AgentState, FollowerControl
from controllers.implementation import batched_by_default
from controllers.sense_avoid import SenseAndAvoid
from controllers.wire import Acks, Heard, Neighbour, OwnTelemetry
from estimators import neighbour_bank, own_filter
from estimators.onboard import ESTIMATOR_CODES, OnboardEstimators

log = logging.getLogger(__name__)

class CompanionNode:
    phases = frozenset({Phase.DECIDE})

    def __init__(self, scn: Scenario, sysid: int, keys: Keys, batched: bool | None = None) -> None:
        self.scn = scn
        # all neighbours' filters and all antennas' pointing in one step each; the reference
        # (one neighbour, one antenna at a time) is kept for the replay test and the bench
        self.batched = batched_by_default() if batched is None else batched
        self.sysid = sysid
        self.keys = keys
        self.name = companion_node(sysid)
        self.inputs = {keys.fc_tx(sysid): (vehicle_node(sysid), Phase.SENSE),
                       keys.radio_rx(sysid): (COMMS_NODE, Phase.CHANNEL)}
        self.outputs = {Phase.DECIDE: (keys.fc_rx(sysid), keys.radio_tx(sysid),
                                       keys.onboard(sysid))}
        self.encoder = Encoder(sysid, MAV_COMP_ID_ONBOARD_COMPUTER)
        self.stats = DecodeStats()
        self.ticks = 0
        self.neighbours: dict[int, Neighbour] = {}
        self.acks = Acks()
        self.heartbeat_every = ticks_in(1.0, scn.run.dt_s)
        self.home = home_of(scn.world)
        self.rng = streams.stream(scn.run.seed, sysid, streams.ONBOARD)
        self.own_xy: tuple[float, float] | None = None  # the last navigation solution
        # the companion holds the key too: its commands must pass the vehicle's check
        self.signer = Signer(parse_key(scn.gcs.signing_key), link_id=1) \
            if scn.gcs.signing_key else None
        self.avoid = None
        if scn.onboard.avoidance != "none":
            mob = scn.vehicle(sysid).mobility
            speed = mob.speed_mps if mob.model == "random_direction" else mob.speed_max_mps
            box = scn.world.airspace.torus_m
            self.avoid = SenseAndAvoid(scn.onboard.avoidance, scn.onboard.sense_m, speed, box)
        self.formation = FollowerControl(scn, sysid) \
            if scn.cooperative.follower(sysid) is not None else None
        self.own_velocity: tuple[float, float] | None = None  # the FC's, east and north
        self.estimators = OnboardEstimators(scn, sysid, compiled=self.batched)
        self.antennas = AntennaControl(scn, sysid, self.estimators, batched=self.batched)
        self._unacked_warned = False
        self.plate_peer = {i + 1: m.peer for i, m in enumerate(scn.vehicle(sysid).antennas)}
        self.stages = Stages()

    def step(self, tick: int, phase: Phase, t_s: float,
             inputs: Mapping[str, bytes]) -> dict[str, bytes]:
        stage = self.stages
        with stage("decode"):
            own, relay = self._read_own(inputs.get(self.keys.fc_tx(self.sysid), b""))
            radio = wire.read_radio(views(inputs.get(self.keys.radio_rx(self.sysid), b""),
                                          self.stats, wire.READ_IDS),
                                    self.sysid, self.home, self.neighbours)
        with stage("own filter"):
            self.estimators.own_step(own.inputs(t_s))
        if tick % self.heartbeat_every == 0:
            relay.insert(0, self.encoder.pack(wire.heartbeat()))
        with stage("neighbours and intention"):
            onboard = self._estimate(t_s, radio.heard)
        with stage("avoidance"):
            commands, avoid_report = self._avoidance(t_s, radio.traffic)
        onboard += avoid_report
        with stage("formation"):
            commands += self._formation(t_s, radio.heard)
        with stage("learning and pointing"):
            commands += self._point(t_s, own, radio.heard)
        with stage("learned-model report"):
            onboard += self._learning_report(t_s)
        self.ticks += 1
        stage.steps += 1
        return {self.keys.fc_rx(self.sysid): b"".join(commands),
                self.keys.radio_tx(self.sysid): b"".join(relay),
                self.keys.onboard(self.sysid): b"".join(onboard)}

    def _read_own(self, payload: bytes) -> tuple[OwnTelemetry, list[bytes]]:
        """The own flight controller's telemetry, and the frames relayed over the air."""
        own, relay = OwnTelemetry(), []
        for frame in views(payload, self.stats, wire.READ_IDS):
            if frame.src != self.sysid:
                continue
            if frame.msgid in wire.RELAYED:
                relay.append(frame.raw)
            own.add(frame, self.home, self.plate_peer)
            if frame.msgid == mav.MAVLINK_MSG_ID_COMMAND_ACK and not self.acks.add(frame.fields):
                log.warning("command %d refused by the flight controller: result %d",
                            frame.fields.command, frame.fields.result)
        if own.position_xy is not None:
            self.own_xy = own.position_xy
        if own.velocity_xy is not None:
            self.own_velocity = own.velocity_xy
        return own, relay

    def _estimate(self, t_s: float, heard: dict[int, Heard]) -> list[bytes]:
        """Step every estimator; their SWARM_ESTIMATE / SWARM_INTENTION frames."""
        est = self.estimators
        out = [self.encoder.pack(wire.estimate_message(
            t_s, self.sysid, est.own.x, est.own.P, est.own_gps, 0.0, ESTIMATOR_CODES["own"]))]
        code = ESTIMATOR_CODES[est.mode]
        if self.batched:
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
            out.append(self.encoder.pack(wire.estimate_message(
                tr.t_s, peer, res.x, res.P, tr.last_gps, res.switch_probability, code, flags)))
            intent = est.intention(peer)
            if intent is not None:
                out.append(self.encoder.pack(wire.intention_message(t_s, peer, intent)))
        return out

    def _signed(self, frames_out: list[bytes]) -> list[bytes]:
        return frames_out if self.signer is None else [self.signer.sign(f) for f in frames_out]

    def _point(self, t_s: float, own: OwnTelemetry, heard: dict[int, Heard]) -> list[bytes]:
        """The antenna controller's plate headings, as gimbal-manager commands."""
        rssi = {p: h.rssi_dbm for p, h in heard.items() if h.rssi_dbm is not None}
        remote = {p: h.remote_rssi_dbm for p, h in heard.items()
                  if h.remote_rssi_dbm is not None}
        gps = {p: h.gps_xy for p, h in heard.items() if h.gps_xy is not None}
        out = [self.encoder.pack(wire.plate_command(self.sysid, cmd.plate_id, cmd.heading_rad))
               for cmd in self.antennas.decide(t_s, own.speed_mps, own.turn_rate_rps, rssi, gps,
                                               remote)]
        self.acks.gimbal_sent += len(out)
        if self.acks.gimbal_unacked > 3 * max(1, len(self.plate_peer)) \
                and not self._unacked_warned:
            # each command is answered by the next tick: more outstanding means a lost link
            log.warning("%d gimbal commands without an ACK from the flight controller",
                        self.acks.gimbal_unacked)
            self._unacked_warned = True
        return self._signed(out)

    def _learning_report(self, t_s: float) -> list[bytes]:
        """The learned RSSI model of each antenna (SWARM_LEARNED_MODEL, for the recorder)."""
        return [self.encoder.pack(wire.learned_model_message(t_s, peer, learner.model,
                                                             learner.converged))
                for peer, learner in sorted(self.antennas.learners.items())
                if learner.diagnostics is not None]

    def _formation(self, t_s: float, heard: dict[int, Heard]) -> list[bytes]:
        """A follower's velocity setpoint from its own and its neighbours' estimates (none
        while sense-and-avoid is steering, which has the right of way)."""
        if self.formation is None or self.own_velocity is None \
                or (self.avoid is not None and self.avoid.action != 0):
            return []
        est = self.estimators
        x = est.own.x
        own = AgentState(float(x[0]), float(x[1]), *self.own_velocity)
        states = {peer: AgentState.from_estimate(tr.last.x, t_s - tr.t_s)
                  for peer in self.formation.hears
                  if (tr := est.tracks.get(peer)) is not None and tr.last is not None}
        reports = {p for p, h in heard.items() if h.gps_xy is not None}
        sp = self.formation.step(own, reports, states)
        return self._signed([self.encoder.pack(wire.velocity_setpoint(
            self.sysid, sp.vx_mps, sp.vy_mps, t_s))])

    def _avoidance(self, t_s: float, traffic) -> tuple[list[bytes], list[bytes]]:
        """Run the sense-and-avoid protocol; the commands for the FC and the onboard report."""
        if self.avoid is None or self.own_xy is None:
            return [], []
        cmd, _event = self.avoid.update(self.own_xy, traffic, self.rng)
        out = [] if cmd is None else [self.encoder.pack(wire.avoidance_command(self.sysid, cmd,
                                                                               t_s))]
        return self._signed(out), [self.encoder.pack(wire.avoidance_report(t_s,
                                                                           self.avoid.action))]

    def summary(self) -> str:
        parts = [f"{peer}: {nb.gps_reports} GPS reports, {nb.frames} frames, last RSSI "
                 f"{nb.rssi_dbm if nb.rssi_dbm is None else round(nb.rssi_dbm, 1)} dBm"
                 for peer, nb in sorted(self.neighbours.items())]
        a = self.acks
        return (f"{self.name} after {self.ticks} ticks: " + ("; ".join(parts) or "none")
                + f"; commands acked {a.accepted}, refused {a.refused}"
                + f"; gimbal commands sent {a.gimbal_sent}, acked {a.gimbal_accepted}, "
                f"refused {a.gimbal_refused}")


def warm_up() -> None:
    """Compile the batched companion's kernels (or load them from numba's cache). The fork
    server calls this once before it forks the companions; a companion started on its own
    calls it before it joins (in a fork it returns at once)."""
    pointing_bank.warm_up()
    neighbour_bank.warm_up()
    own_filter.warm_up()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="swarmlink companion computer")
    parser.add_argument("--scenario", required=True)
    parser.add_argument("--sysid", type=int, required=True)
    parser.add_argument("--bus", required=True)
    args = parser.parse_args(argv)
    warm_up()  # before joining: a first step that compiled would miss its ack deadline
    return node_main(args.scenario, args.bus,
                 lambda scn, keys: CompanionNode(scn, args.sysid, keys),
                 after=lambda node: log.info("%s; %s", node.summary(), node.stages.summary()))


if __name__ == "__main__":
    raise SystemExit(main())
