"""MAVLink 2 message signing, with the signature checked before the timestamp is trusted.

A signed frame ends with 13 bytes: link id (1), timestamp (6, 10 us units since
2015-01-01), signature (6) = the first 6 bytes of
``sha256(secret_key + frame[:-6])``. pymavlink 2.4.50 records a stream's
timestamp before it checks the signature, so one forged frame with a future
timestamp locks the real sender out; here a frame's timestamp is looked at
only once its signature is good, and then it must be newer than the last one
of its stream (system, component, link) to count: replays are refused.

`Verifier.accept` decides per frame; `Signer` signs outgoing frames.
"""

from __future__ import annotations

import hashlib
import struct
from dataclasses import dataclass, field

from comms.dialect import swarmlink as mav

SIGNED_FLAG = 0x01
SIGNATURE_LEN = 13
#: what may pass unsigned when signing is on (the documented policy)
UNSIGNED_ALLOWED = frozenset({"HEARTBEAT", "RADIO_STATUS"})


def parse_key(text: str) -> bytes:
    """A 32-byte secret key given as 64 hex digits."""
    try:
        key = bytes.fromhex(text)
    except ValueError:
        raise ValueError(f"signing key: expected 64 hex digits, found {text!r}") from None
    if len(key) != 32:
        raise ValueError(f"signing key: expected 32 bytes (64 hex digits), found {len(key)}")
    return key


def signature(key: bytes, frame_without_signature: bytes) -> bytes:
    return hashlib.sha256(key + frame_without_signature).digest()[:6]


@dataclass
class Verifier:
    key: bytes
    last: dict[tuple[int, int, int], int] = field(default_factory=dict)
    rejected: dict[str, int] = field(default_factory=lambda: {"unsigned": 0, "bad_signature": 0,
                                                              "replay": 0})

    def accept(self, msg, raw: bytes) -> bool:
        """True if ``msg`` (its raw frame ``raw``) may be acted on."""
        if len(raw) < 10 or not raw[2] & SIGNED_FLAG:
            if msg.get_type() in UNSIGNED_ALLOWED:
                return True
            self.rejected["unsigned"] += 1
            return False
        if signature(self.key, raw[:-6]) != raw[-6:]:
            self.rejected["bad_signature"] += 1  # its timestamp is not even looked at
            return False
        link_id = raw[-13]
        timestamp = int.from_bytes(raw[-12:-6], "little")
        stream = (raw[5], raw[6], link_id)
        if timestamp <= self.last.get(stream, -1):
            self.rejected["replay"] += 1
            return False
        self.last[stream] = timestamp
        return True

    @property
    def total_rejected(self) -> int:
        return sum(self.rejected.values())


class Signer:
    """Signs MAVLink 2 frames packed by a `comms.codec.Encoder` (timestamps strictly rise)."""

    def __init__(self, key: bytes, link_id: int = 0, start_timestamp: int = 1) -> None:
        self.key, self.link_id, self.timestamp = key, link_id, start_timestamp

    def sign(self, frame: bytes) -> bytes:
        """Re-pack an unsigned frame as a signed one (sets the incompat flag, adds 13 bytes)."""
        if frame[2] & SIGNED_FLAG:
            raise ValueError("frame is signed already")
        header = bytearray(frame[:-2])
        header[2] |= SIGNED_FLAG
        # the CRC covers bytes 1..end of payload and the message's CRC extra; the incompat
        # flags byte is part of it, so recompute it
        msgid = int.from_bytes(frame[7:10], "little")
        crc = mav.x25crc(bytes(header[1:]))
        crc.accumulate(struct.pack("B", mav.mavlink_map[msgid].crc_extra))
        body = bytes(header) + struct.pack("<H", crc.crc)
        self.timestamp += 1
        tail = bytes([self.link_id]) + self.timestamp.to_bytes(6, "little")
        return body + tail + signature(self.key, body + tail)

    def sign_all(self, frames: list[bytes]) -> bytes:
        return b"".join(self.sign(f) for f in frames)
