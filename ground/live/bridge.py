"""The ground-station bridge: every vehicle's MAVLink on UDP, and commands back onto the bus.

Like a SITL's ``--out udp:HOST:PORT``: each telemetry frame of every vehicle
(``fc/tx``) goes to the ground station's address as one datagram, from one
local socket bound to 127.0.0.1 (or, with ``per_vehicle``, one socket per
vehicle, so a ground station can tell them apart by port). Frames that come
back are routed by MAVLink's rules: a frame with a target system goes to that
vehicle's ``fc/rx`` (target 0: to all), a frame without one (HEARTBEAT) to all.
Nothing is signed or re-signed here: frames pass as they came.
"""

from __future__ import annotations

import logging
import socket
import threading
from collections.abc import Callable

from comms.codec import DecodeStats, frames
from comms.keys import Keys, uav_of

log = logging.getLogger(__name__)


class Bridge:
    def __init__(self, keys: Keys, sysids: tuple[int, ...], gcs: tuple[str, int],
                 send: Callable[[str, bytes], None], *, per_vehicle: bool = False,
                 bind_host: str = "127.0.0.1") -> None:
        self.keys, self.sysids, self.gcs, self.send = keys, sysids, gcs, send
        self.stats = DecodeStats()
        self.sent = 0
        self.received = 0
        self._stop = threading.Event()
        count = len(sysids) if per_vehicle else 1
        self.sockets = []
        for _ in range(count):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind((bind_host, 0))
            s.settimeout(0.2)
            self.sockets.append(s)
        self.socket_of = {sysid: self.sockets[i if per_vehicle else 0]
                          for i, sysid in enumerate(sysids)}
        self.threads = [threading.Thread(target=self._receive, args=(s,), daemon=True,
                                         name="gcs-bridge") for s in self.sockets]
        for t in self.threads:
            t.start()

    @property
    def ports(self) -> list[int]:
        return [s.getsockname()[1] for s in self.sockets]

    def telemetry(self, key: str, _tick: int, payload: bytes) -> None:
        """A listener for stamped payloads: forwards fc/tx frames to the ground station."""
        if not key.endswith("/fc/tx"):
            return
        sysid = uav_of(key)[0]
        sock = self.socket_of.get(sysid)
        if sock is None:
            return
        for _msg, raw in frames(payload, self.stats):
            try:
                sock.sendto(raw, self.gcs)
                self.sent += 1
            except OSError as exc:  # nobody listening yet: ICMP refusals are normal
                log.debug("gcs send failed: %s", exc)

    def _receive(self, sock: socket.socket) -> None:
        while not self._stop.is_set():
            try:
                data, _addr = sock.recvfrom(65535)
            except (TimeoutError, OSError):
                continue
            routed: dict[int, list[bytes]] = {}  # one put per vehicle per datagram
            for msg, raw in frames(data, self.stats):
                self.received += 1
                target = getattr(msg, "target_system", 0)
                for sysid in self.sysids if target == 0 else (target,):
                    if sysid in self.sysids:
                        routed.setdefault(sysid, []).append(raw)
            for sysid, raws in routed.items():
                self.send(self.keys.fc_rx(sysid), b"".join(raws))

    def serve(self, bus, stop) -> None:
        """Standalone: feed the bridge from ``bus`` until ``stop`` is set (or the run ends)."""
        from comms.lockstep import MASTER_NODE, decode_stamp

        def on_fc_tx(key: str, payload: bytes, att: bytes | None) -> None:
            stamp = decode_stamp(att)
            if stamp is not None:
                self.telemetry(key, stamp[0], payload)

        bus.subscribe(self.keys.uav_all("fc/tx"), on_fc_tx)
        bus.subscribe_liveliness(self.keys.alive(MASTER_NODE),
                                 lambda _k, alive: None if alive else stop.set())
        while not stop.wait(0.2):
            pass

    def close(self) -> None:
        self._stop.set()
        for t in self.threads:
            t.join(timeout=1.0)
        for s in self.sockets:
            s.close()
