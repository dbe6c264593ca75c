"""An external companion: a UAV's onboard computer replaced by the user's own program, in any
language, over MAVLink v2 on UDP (``[[vehicle]] companion = { external = "udp:HOST:PORT" }``).

The participant binds ``HOST:PORT`` (loopback unless the scenario allows plain traffic
off it) and waits, before it joins, for the program's first datagram (a HEARTBEAT, say);
then every DECIDE phase of tick k it

1. relays the UAV's own position reports (GPS_RAW_INT, GLOBAL_POSITION_INT) and, once a
   second, a companion HEARTBEAT over the air, as the built-in companion's radio does;
2. sends the program, one frame a datagram, exactly what a built-in companion reads: its
   flight controller's telemetry of the tick (``fc/tx``) and what its radio delivered
   (``radio/rx``: LINK_RSSI, the neighbours' frames, LINK_REMOTE_RSSI, ADSB_VEHICLE);
3. sends TIMESYNC with ``tc1 = 0`` and ``ts1`` = the tick's time in nanoseconds: the
   per-tick handshake. In lockstep it then waits for the program's TIMESYNC with
   ``tc1 != 0`` and the same ``ts1`` (the program is done with the tick); what the
   program sent before it is the tick's answer. In realtime it does not wait: whatever
   has arrived is used.
4. routes the program's frames: those addressed to the UAV (a ``target_system`` of its
   sysid) go to its flight controller (``fc/rx``; signed, when the scenario signs, as a
   built-in companion's are); HEARTBEAT and TIMESYNC stay here; every other valid frame
   goes over the air (``radio/tx``). Bytes that are not valid MAVLink v2 are dropped and
   counted.

A program that goes silent holds the tick: the clock drops the companion after its ack
timeout, like any node, and the log names the endpoint that did not answer (the reason
the launcher reports). The wait for one tick's answer gives up after the ack timeout
and a second, so that the process itself never hangs.
"""

from __future__ import annotations

import logging
import socket
import time
from collections.abc import Mapping

from comms.codec import MAV_COMP_ID_ONBOARD_COMPUTER, DecodeStats, Encoder, views
from comms.dialect import swarmlink as mav
from comms.keys import COMMS_NODE, Keys, companion_node, vehicle_node
from comms.lockstep import Phase
from comms.scenario import Scenario
from comms.signing import Signer, parse_key
from comms.timebase import ticks_in
from comms.units import nsec
from controllers import companion_wire as wire

log = logging.getLogger(__name__)
STAYS = frozenset((mav.MAVLINK_MSG_ID_HEARTBEAT, mav.MAVLINK_MSG_ID_TIMESYNC))
DATAGRAM = 65535


def parse_endpoint(text: str) -> tuple[str, int]:
    """``udp:HOST:PORT`` as (host, port); ValueError with what is wrong."""
    kind, _, rest = text.partition(":")
    host, _, port = rest.rpartition(":")
    if kind != "udp" or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ValueError(f"expected udp:HOST:PORT with a port in 1-65535, found {text!r}")
    return host, int(port)


class NoProgram(Exception):
    """The program never sent a datagram within the join timeout."""


def connect(scn: Scenario, sysid: int, keys: Keys, endpoint: str) -> ExternalCompanion:
    """The participant, once the program has answered within the join timeout (both
    runners start it this way); `NoProgram` naming the endpoint otherwise."""
    node = ExternalCompanion(scn, sysid, keys, endpoint)
    log.info("%s: waiting for the external companion at %s", node.name, endpoint)
    if not node.wait_for_program(scn.run.join_timeout_s):
        node.sock.close()
        raise NoProgram(f"{node.name}: no datagram from the external companion at {endpoint} "
                        f"within {scn.run.join_timeout_s:g} s")
    return node


class ExternalCompanion:
    """The lockstep participant that stands for the program (see the module docstring)."""

    phases = frozenset({Phase.DECIDE})

    def __init__(self, scn: Scenario, sysid: int, keys: Keys, endpoint: str) -> None:
        self.scn, self.sysid, self.keys, self.endpoint = scn, sysid, keys, endpoint
        self.name = companion_node(sysid)
        self.inputs = {keys.fc_tx(sysid): (vehicle_node(sysid), Phase.SENSE),
                       keys.radio_rx(sysid): (COMMS_NODE, Phase.CHANNEL)}
        self.outputs = {Phase.DECIDE: (keys.fc_rx(sysid), keys.radio_tx(sysid),
                                       keys.onboard(sysid))}
        self.encoder = Encoder(sysid, MAV_COMP_ID_ONBOARD_COMPUTER)
        self.signer = Signer(parse_key(scn.gcs.signing_key), link_id=1) \
            if scn.gcs.signing_key else None
        self.lockstep = scn.run.mode == "lockstep"
        self.answer_s = scn.run.ack_timeout_s + 1.0
        self.heartbeat_every = ticks_in(1.0, scn.run.dt_s)
        self.stats = DecodeStats()  # what the program sent that was not MAVLink v2
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(parse_endpoint(endpoint))
        self.program: tuple[str, int] | None = None
        self.pending: list[bytes] = []  # datagrams of the program not yet routed
        self.frames_to_program = 0

    def wait_for_program(self, timeout_s: float) -> bool:
        """Until the program's first datagram (its address is where the frames go)."""
        self.sock.settimeout(timeout_s)
        try:
            data, self.program = self.sock.recvfrom(DATAGRAM)
        except TimeoutError:
            return False
        self.pending.append(data)
        log.info("%s: the external companion at %s answered from %s:%d", self.name,
                 self.endpoint, *self.program)
        return True

    def step(self, tick: int, phase: Phase, t_s: float,
             inputs: Mapping[str, bytes]) -> dict[str, bytes]:
        own = inputs.get(self.keys.fc_tx(self.sysid), b"")
        radio = inputs.get(self.keys.radio_rx(self.sysid), b"")
        own_frames = views(own, None, ())  # delimited and checked; no fields unpacked
        relay = [f.raw for f in own_frames if f.src == self.sysid and f.msgid in wire.RELAYED]
        if tick % self.heartbeat_every == 0:
            relay.insert(0, self.encoder.pack(wire.heartbeat()))
        stamp = nsec(t_s)
        for f in own_frames + views(radio, None, ()):
            self.sock.sendto(f.raw, self.program)
            self.frames_to_program += 1
        self.sock.sendto(self.encoder.pack(mav.MAVLink_timesync_message(0, stamp)), self.program)
        commands, air = self._answer(stamp, tick)
        if self.signer is not None:
            commands = [self.signer.sign(f) for f in commands]
        return {self.keys.fc_rx(self.sysid): b"".join(commands),
                self.keys.radio_tx(self.sysid): b"".join(relay + air),
                self.keys.onboard(self.sysid): b""}

    def _answer(self, stamp: int, tick: int) -> tuple[list[bytes], list[bytes]]:
        """The program's frames for this tick: (to the flight controller, over the air)."""
        commands: list[bytes] = []
        air: list[bytes] = []
        if not self.lockstep:  # realtime: whatever has arrived, without waiting
            self._drain()
            self._route(commands, air, stamp)
            return commands, air
        deadline = time.monotonic() + self.answer_s
        said = False
        while not self._route(commands, air, stamp):
            left = deadline - time.monotonic()
            if left <= 0:
                log.error("external companion %s gave no answer to tick %d in %g s",
                          self.endpoint, tick, self.answer_s)
                break
            if not said and self.answer_s - left > 1.0:
                # the line the launcher adds to the loss reason (`ground.live.launcher`)
                log.warning("external companion %s has been in its step for %.1f s (tick "
                            "%d): no TIMESYNC answer", self.endpoint, self.answer_s - left, tick)
                said = True
            self._receive(min(left, 0.5))
        return commands, air

    def _route(self, commands: list[bytes], air: list[bytes], stamp: int) -> bool:
        """The pending datagrams' frames into ``commands`` and ``air``; True once the
        program's TIMESYNC answer for ``stamp`` is among them."""
        done = False
        for data in self.pending:
            for f in views(data, self.stats):
                if f.msgid == mav.MAVLINK_MSG_ID_TIMESYNC:
                    done = done or (f.fields.tc1 != 0 and f.fields.ts1 == stamp)
                elif f.msgid in STAYS:
                    continue
                elif getattr(f.fields, "target_system", None) == self.sysid:
                    commands.append(f.raw)
                else:
                    air.append(f.raw)
        self.pending = []
        return done

    def _drain(self) -> None:
        while self._receive(0.0):
            pass

    def _receive(self, timeout_s: float) -> bool:
        """One datagram into `pending` if it is the program's, waiting up to ``timeout_s``
        (0: only one already there); False if none came."""
        self.sock.settimeout(timeout_s)  # 0.0 is non-blocking
        try:
            data, addr = self.sock.recvfrom(DATAGRAM)
        except (TimeoutError, BlockingIOError):
            return False
        if addr == self.program:
            self.pending.append(data)
        return True

    def summary(self) -> str:
        return (f"{self.name} (external, {self.endpoint}): {self.frames_to_program} frames "
                f"sent to the program, {self.stats.frames} valid frames and "
                f"{self.stats.bad_bytes} bytes of no frame received from it")
