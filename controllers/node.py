"""Process shell of one companion computer (``python -m controllers.node``).

It sees only what a real UAV would: its own flight controller's telemetry on
``fc/tx`` and what the channel delivered on ``radio/rx``. Each tick it decodes
them (`controllers.companion_wire`), relays its own GPS report and heartbeat over the air
(``radio/tx``), and steps the onboard software (`controllers.companion`: the
estimators, sense-and-avoid, the formation law and the antenna control, as a
pipeline of stages), whose commands go to the flight controller (``fc/rx``) and
whose reports go to its ``onboard`` key for the recorder.
"""

from __future__ import annotations

import argparse
import logging
import threading
import time
from collections.abc import Mapping

from comms.codec import DecodeStats, views
from comms.dialect import swarmlink as mav
from comms.geo import home_of
from comms.keys import COMMS_NODE, Keys, companion_node, vehicle_node
from comms.lockstep import Phase
from comms.member_logs import member_log
from comms.process import node_main
from comms.scenario import Scenario
from comms.timebase import ticks_in
from controllers import companion_wire as wire
from controllers import pointing_compiled
from controllers.companion import Companion, Tick
from controllers.companion_wire import Neighbour, OwnTelemetry
from controllers.variant import batched_by_default
from estimators import (
    least_squares,
    neighbour_compiled,
    neighbour_particles,
    own_filter_compiled,
)

log = logging.getLogger(__name__)

class CompanionNode:
    """The companion's lockstep participant: decode this tick's inputs, step the onboard
    software (`controllers.companion.Companion`, its stages), encode what it emitted."""

    phases = frozenset({Phase.DECIDE})

    def __init__(self, scn: Scenario, sysid: int, keys: Keys, batched: bool | None = None) -> None:
        self.scn, self.sysid, self.keys = scn, sysid, keys
        self.name = companion_node(sysid)
        self.inputs = {keys.fc_tx(sysid): (vehicle_node(sysid), Phase.SENSE),
                       keys.radio_rx(sysid): (COMMS_NODE, Phase.CHANNEL)}
        self.outputs = {Phase.DECIDE: (keys.fc_rx(sysid), keys.radio_tx(sysid),
                                       keys.onboard(sysid))}
        # all neighbours' filters and all antennas' pointing in one step each; the reference
        # (one neighbour, one antenna at a time) is kept for the replay test and the bench
        self.batched = batched_by_default() if batched is None else batched
        self.onboard = Companion(scn, sysid, self.batched)
        self.estimators, self.antennas = self.onboard.estimators, self.onboard.antennas
        self.stats = DecodeStats()
        self.ticks = 0
        self.neighbours: dict[int, Neighbour] = {}
        self.heartbeat_every = ticks_in(1.0, scn.run.dt_s)
        self.home = home_of(scn.world)
        self.stages = self.onboard.timing

    def step(self, tick: int, phase: Phase, t_s: float,
             inputs: Mapping[str, bytes]) -> dict[str, bytes]:
        with self.stages("decode"):
            own, relay = self._read_own(inputs.get(self.keys.fc_tx(self.sysid), b""))
            radio = wire.read_radio(views(inputs.get(self.keys.radio_rx(self.sysid), b""),
                                          self.stats, wire.READ_IDS),
                                    self.sysid, self.home, self.neighbours)
        if tick % self.heartbeat_every == 0:
            relay.insert(0, self.onboard.encoder.pack(wire.heartbeat()))
        out = self.onboard.step(Tick(tick, t_s, own, radio))
        self.ticks += 1
        return {self.keys.fc_rx(self.sysid): b"".join(out.commands),
                self.keys.radio_tx(self.sysid): b"".join(relay + out.radio),
                self.keys.onboard(self.sysid): b"".join(out.reports)}

    def between_ticks(self) -> None:
        """Called by the shell once this tick's outputs and ack are out
        (`controllers.companion.Companion.between_ticks`)."""
        self.onboard.between_ticks()

    def _read_own(self, payload: bytes) -> tuple[OwnTelemetry, list[bytes]]:
        """The own flight controller's telemetry, and the frames relayed over the air."""
        own, relay = OwnTelemetry(), []
        acks = self.onboard.acks
        for frame in views(payload, self.stats, wire.READ_IDS):
            if frame.src != self.sysid:
                continue
            if frame.msgid in wire.RELAYED:
                relay.append(frame.raw)
            own.add(frame, self.home, self.onboard.plate_peer)
            if frame.msgid == mav.MAVLINK_MSG_ID_COMMAND_ACK and not acks.add(frame.fields):
                log.warning("command %d refused by the flight controller: result %d",
                            frame.fields.command, frame.fields.result)
        return own, relay

    def summary(self) -> str:
        parts = [f"{peer}: {nb.gps_reports} GPS reports, {nb.frames} frames, last RSSI "
                 f"{nb.rssi_dbm if nb.rssi_dbm is None else round(nb.rssi_dbm, 1)} dBm"
                 for peer, nb in sorted(self.neighbours.items())]
        a = self.onboard.acks
        # what a built-in app has to say of its run (the estimator: its filters' handovers)
        said = [text for placed, app in self.onboard.apps if placed.spec.builtin
                and callable(getattr(app, "summary", None)) and (text := app.summary())]
        return (f"{self.name} after {self.ticks} ticks: " + ("; ".join(parts) or "none")
                + f"; commands acked {a.accepted}, refused {a.refused}"
                + f"; gimbal commands sent {a.gimbal_sent}, acked {a.gimbal_accepted}, "
                f"refused {a.gimbal_refused}" + "".join(f"; {t}" for t in said))


def warm_up() -> None:
    """Compile the batched companion's kernels (or load them from numba's cache). The fork
    server calls this once before it forks the companions; a companion started on its own
    calls it before it joins (in a fork it returns at once)."""
    pointing_compiled.warm_up()
    neighbour_compiled.warm_up()
    own_filter_compiled.warm_up()
    least_squares.warm_up()  # the RSSI learner's box step
    neighbour_particles.warm_up()  # the fusion filter's scalar prediction


STUCK_AFTER_S = 1.0  # an app's step running this long (wall time) is logged, by name


_watched: list[CompanionNode] = []  # this process's companions (a pod has several)


def watch_steps(node: CompanionNode) -> CompanionNode:
    """One daemon thread per process logs (once per stuck step, in the companion's own log)
    an app whose step has run longer than `STUCK_AFTER_S`: the last line of the log then
    names the app that held the companion, which the launcher adds to the reason when the
    companion is lost."""
    def watch() -> None:
        said: dict[str, str] = {}
        while True:
            for n in list(_watched):
                line = n.onboard.stuck(STUCK_AFTER_S)
                if line is not None and line.rsplit("(", 1)[1] != said.get(n.name):
                    with member_log(n.name):
                        log.warning("%s", line)
                    said[n.name] = line.rsplit("(", 1)[1]
            time.sleep(STUCK_AFTER_S / 2)  # a watchdog's period: nothing to wait on

    if not _watched:
        threading.Thread(target=watch, name="app-watchdog", daemon=True).start()
    _watched.append(node)
    return node


def external(scn, sysid: int, keys: Keys, endpoint: str):
    """The stand-in for the user's program (`controllers.external`), once it has answered;
    exit 1 (before joining) if it does not within the join timeout."""
    from controllers.external import NoProgram, connect

    try:
        return connect(scn, sysid, keys, endpoint)
    except NoProgram as exc:
        log.error("%s", exc)
        raise SystemExit(1) from None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="swarmlink companion computer(s)")
    parser.add_argument("--scenario", required=True)
    parser.add_argument("--sysid", type=int, action="append", required=True,
                        help="once per companion; several: a pod (with --pod)")
    parser.add_argument("--pod", help="the pod's name (`comms.keys.pod_node`)")
    parser.add_argument("--bus", required=True)
    parser.add_argument("--external", help="udp:HOST:PORT: the user's program stands for "
                                           "this companion (controllers.external)")
    args = parser.parse_args(argv)
    if args.external:
        return node_main(args.scenario, args.bus,
                         lambda scn, keys: external(scn, args.sysid[0], keys, args.external),
                         after=lambda node: log.info("%s", node.summary()))
    warm_up()  # before joining: a first step that compiled would miss its ack deadline

    def build(sysid: int):
        return lambda scn, keys: watch_steps(CompanionNode(scn, sysid, keys))

    def after(node: CompanionNode) -> None:
        log.info("%s; %s", node.summary(), node.stages.summary())

    if args.pod is None:
        return node_main(args.scenario, args.bus, build(args.sysid[0]), after=after)
    return node_main(args.scenario, args.bus,
                     [(companion_node(s), build(s)) for s in args.sysid], after=after,
                     pod=args.pod)


if __name__ == "__main__":
    raise SystemExit(main())
