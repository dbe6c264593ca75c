"""Process shell of one simulated flight controller (``python -m vehicles.node``).

`VehicleNode` is the participant logic, free of any bus: at each SENSE phase
it decodes the commands that reached ``fc/rx``, applies them, integrates one
step, and returns its telemetry (``fc/tx``) and truth (``truth``). The same
object runs inside the process (through `comms.shell.NodeShell`) and in the
in-process runner, which is why both give the same truth.
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Mapping

from comms import random_streams
from comms.codec import MAV_COMP_ID_AUTOPILOT1, DecodeStats, Encoder, frames
from comms.keys import Keys, companion_node, vehicle_node
from comms.lockstep import Phase
from comms.process import node_main
from comms.scenario import Scenario
from comms.signing import Verifier, parse_key
from comms.timebase import interval_ticks, ticks_in
from vehicles import fc_wire as wire
from vehicles import params, sim
from vehicles.failsafe import GcsFailsafe

log = logging.getLogger(__name__)


class VehicleNode:
    phases = frozenset({Phase.SENSE})

    def __init__(self, scn: Scenario, sysid: int, keys: Keys, has_companion: bool = False):
        self.scn = scn
        self.sysid = sysid
        self.name = vehicle_node(sysid)
        self.keys = keys
        # commands: stamped from the companion, or unstamped only (ground stations, scripts)
        self.inputs = {keys.fc_rx(sysid): (companion_node(sysid),
                                           Phase.DECIDE if has_companion else None)}
        self.rx_key, self.tx_key, self.truth_key = keys.fc_rx(sysid), keys.fc_tx(sysid), \
            keys.truth(sysid)
        self.outputs = {Phase.SENSE: (self.tx_key, self.truth_key)}
        self.encoder = Encoder(sysid, MAV_COMP_ID_AUTOPILOT1)
        self.truth_encoder = Encoder(sysid, MAV_COMP_ID_AUTOPILOT1)
        self.rx_stats = DecodeStats()
        seed = scn.run.seed
        self.streams = sim.Streams(
            random_streams.stream(seed, sysid, random_streams.MOBILITY),
            random_streams.stream(seed, sysid, random_streams.GPS),
            random_streams.stream(seed, sysid, random_streams.GPS_VELOCITY),
            random_streams.stream(seed, sysid, random_streams.DYNAMICS))
        self.intervals = {name: interval_ticks(rate, scn.run.dt_s)
                          for name, rate in scn.telemetry.rates_hz}
        self.params = params.defaults(scn)
        self.sim_scn = params.effective(scn, sysid, self.params)  # the scenario as params make it
        self.state: sim.VehicleState | None = None
        self.verifier = Verifier(parse_key(scn.gcs.signing_key)) if scn.gcs.signing_key else None
        self.failsafe = GcsFailsafe(scn.gcs.heartbeat_timeout_s, scn.gcs.failsafe == "hold")

    def external_input_key(self) -> str:
        """Where ground stations and scripts send commands (unstamped frames are accepted)."""
        return self.rx_key

    def step(self, tick: int, phase: Phase, t_s: float,
             inputs: Mapping[str, bytes]) -> dict[str, bytes]:
        received = inputs.get(self.rx_key, b"")
        msgs = [m for m, raw in frames(received, self.rx_stats)
                if self.verifier is None or self.verifier.accept(m, raw)] if received else []
        first = self.state is None
        if first:
            self.state = sim.initial_state(self.sim_scn, self.sysid, self.streams)
        res = wire.handle(self.scn, self.state, msgs, self.params)
        if self.failsafe.step(t_s, wire.gcs_heartbeat_in(msgs)):
            res.replies.append(wire.failsafe_text())
            res.state = sim.command_hold(res.state, True)
        if res.params:
            self.params.update(res.params)
            self.sim_scn = params.effective(self.scn, self.sysid, self.params)
        # refresh only what commands changed: an unchanged state is already its own refresh
        state = sim.refresh(res.state) if first or res.state is not self.state else res.state
        self.state = state if first else sim.advance(self.sim_scn, state, self.streams)
        for name, rate in res.intervals.items():
            self.intervals[name] = interval_ticks(rate, self.scn.run.dt_s)
        enc = self.encoder
        out = [enc.pack(msg) for msg in res.replies]
        if res.param_reads:
            names = [p.name for p in params.SPECS]
            out += [enc.pack(wire.param_value(n, self.params[n], names.index(n), len(names)))
                    for n in res.param_reads]
        for name in res.requested:
            out.append(wire.telemetry(self.sim_scn, self.state, name, enc))
        for name, every in self.intervals.items():
            if every and tick % every == 0:
                out.append(wire.telemetry(self.sim_scn, self.state, name, enc))
        # the refused-frame count goes out with the heartbeat, or once a second without one
        report_every = self.intervals.get("HEARTBEAT") or ticks_in(1.0, self.scn.run.dt_s)
        if self.verifier is not None and tick % report_every == 0:
            out.append(enc.pack(wire.signing_report(t_s, self.verifier.total_rejected)))
        return {self.tx_key: b"".join(out),
                self.truth_key: wire.truth(self.state, self.truth_encoder)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="swarmlink simulated flight controller(s)")
    parser.add_argument("--scenario", required=True, help="resolved scenario TOML")
    parser.add_argument("--sysid", type=int, action="append", required=True,
                        help="once per vehicle; several: a pod (with --pod)")
    parser.add_argument("--pod", help="the pod's name (`comms.keys.pod_node`)")
    parser.add_argument("--bus", required=True, help="bus configuration (JSON)")
    parser.add_argument("--companion", action="store_true", help="a companion commands it")
    args = parser.parse_args(argv)

    def build(sysid: int):
        return lambda scn, keys: VehicleNode(scn, sysid, keys, args.companion)

    if args.pod is None:
        return node_main(args.scenario, args.bus, build(args.sysid[0]))
    return node_main(args.scenario, args.bus, [(vehicle_node(s), build(s)) for s in args.sysid],
                     pod=args.pod)


if __name__ == "__main__":
    raise SystemExit(main())
