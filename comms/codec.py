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
        frame = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        return frame

    def pack_all(self, msgs: Iterable[mavlink.MAVLink_message]) -> bytes:
        return b"".join(self.pack(msg) for msg in msgs)


@dataclass
class DecodeStats:
    frames: int = 0
    bad_frames: int = 0
    bad_bytes: int = 0
    errors: list[str] = field(default_factory=list)


STX_V2 = 0xFD
_HEADER_LEN = 10
_CRC_LEN = 2
_SIGNATURE_LEN = 13
_SIGNED = 0x01


def decode(payload: bytes, stats: DecodeStats | None = None) -> list[mavlink.MAVLink_message]:
    """Decode every valid MAVLink v2 frame in ``payload``; never raises on bad input."""
    return [msg for msg, _raw in frames(payload, stats)]


def frames(payload: bytes, stats: DecodeStats | None = None
           ) -> list[tuple[mavlink.MAVLink_message, bytes]]:
    """Every valid MAVLink v2 frame in ``payload`` with its raw bytes; never raises.

    Resynchronises byte by byte: a bogus start byte inside garbage costs one
    byte, not the real frames behind it (pymavlink's parser skips a whole
    claimed frame length when a CRC fails).
    """
    stats = stats if stats is not None else DecodeStats()
    out: list[tuple[mavlink.MAVLink_message, bytes]] = []
    if not payload:
        return out
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    n = len(payload)
    i = 0
    while i < n:
        j = payload.find(STX_V2, i)
        if j < 0:
            stats.bad_bytes += n - i
            break
        stats.bad_bytes += j - i
        if j + _HEADER_LEN > n:
            stats.bad_bytes += n - j
            break
        length = _HEADER_LEN + payload[j + 1] + _CRC_LEN
        if payload[j + 2] & _SIGNED:
            length += _SIGNATURE_LEN
        try:
            if j + length > n:
                raise ValueError("truncated frame")
            raw = payload[j:j + length]
            msg = parser.decode(bytearray(raw))
            if isinstance(msg, mavlink.MAVLink_unknown):
                raise ValueError(f"unknown message id {msg.get_msgId()}: CRC not checkable")
        except Exception as exc:  # bad CRC, unknown id, truncated: resync on the next byte
            stats.bad_frames += 1
            stats.bad_bytes += 1
            if len(stats.errors) < 20:
                stats.errors.append(f"{type(exc).__name__}: {exc}")
            i = j + 1
            continue
        out.append((msg, bytes(raw)))
        stats.frames += 1
        i = j + length
    return out
