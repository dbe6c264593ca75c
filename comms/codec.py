"""MAVLink v2 codec on the project dialect (common.xml plus swarmlink messages).

One Zenoh payload holds whole MAVLink frames concatenated. Decoding uses a
fresh robust parser per payload, so garbage in one payload never corrupts the
next and never raises: bad bytes are counted and skipped.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

from comms.dialect import swarmlink as mavlink

MAV_COMP_ID_AUTOPILOT1 = mavlink.MAV_COMP_ID_AUTOPILOT1
MAV_COMP_ID_ONBOARD_COMPUTER = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER


class Encoder:
    """Packs messages as one MAVLink v2 source (system id, component id, sequence)."""

    def __init__(self, sysid: int, compid: int) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True

    @property
    def sysid(self) -> int:
        return self.mav.srcSystem

    def pack(self, msg: mavlink.MAVLink_message) -> bytes:
        return bytes(msg.pack(self.mav))

    def pack_all(self, msgs: Iterable[mavlink.MAVLink_message]) -> bytes:
        return b"".join(msg.pack(self.mav) for msg in msgs)


@dataclass
class DecodeStats:
    frames: int = 0
    bad_frames: int = 0
    bad_bytes: int = 0
    errors: list[str] = field(default_factory=list)


def decode(payload: bytes, stats: DecodeStats | None = None) -> list[mavlink.MAVLink_message]:
    """Decode every whole MAVLink frame in ``payload``; never raises on bad input."""
    if not payload:
        return []
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    out: list[mavlink.MAVLink_message] = []
    try:
        msgs = parser.parse_buffer(payload) or []
    except Exception as exc:  # pymavlink raises on some malformed frames even when robust
        msgs = []
        if stats is not None:
            stats.bad_frames += 1
            stats.bad_bytes += len(payload)
            if len(stats.errors) < 20:
                stats.errors.append(f"{type(exc).__name__}: {exc}")
    for msg in msgs:
        if isinstance(msg, mavlink.MAVLink_bad_data):
            if stats is not None:
                stats.bad_frames += 1
                stats.bad_bytes += len(msg.data)
            continue
        out.append(msg)
    if stats is not None:
        stats.frames += len(out)
    return out
