"""MAVLink v2 codec on the project dialect (common.xml plus swarmlink messages).

One Zenoh payload holds whole MAVLink frames concatenated. Decoding keeps no
state between payloads, so garbage in one payload never corrupts the next,
and never raises: bad bytes are counted and skipped. Framing and decoding
follow pymavlink's generated dialect exactly (the message classes, their
struct layouts and CRC extras) without its per-message bookkeeping; tests
check the bytes and objects against pymavlink's own for every message.
"""

from __future__ import annotations

import collections
import functools
import operator
import struct
from collections.abc import Callable, Collection, Iterable
from dataclasses import dataclass, field
from typing import NamedTuple

from comms.dialect import swarmlink as mavlink

MAV_COMP_ID_AUTOPILOT1 = mavlink.MAV_COMP_ID_AUTOPILOT1
MAV_COMP_ID_ONBOARD_COMPUTER = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER


STX_V2 = 0xFD
_HEADER_LEN = 10
_CRC_LEN = 2
_SIGNATURE_LEN = 13
_SIGNED = 0x01
_HEADER_START = struct.Struct("<BBBBB")  # magic, length, flags, sequence; then ids
_mcrf4xx = mavlink.mcrf4xx  # fastcrc's C implementation when installed (pymavlink uses it too)
#: message id -> its CRC extra byte, for every message of the dialect
_CRC_EXTRA = {msgid: bytes((cls.crc_extra,)) for msgid, cls in mavlink.mavlink_map.items()}


def _payload(msg: mavlink.MAVLink_message) -> bytes:
    """The payload bytes exactly as the message's generated ``pack`` builds them.

    The generated ``pack`` serialises the fields and hands them to the
    instance's ``_pack`` for framing; an instance attribute of that name takes
    the bytes instead, so the fields are never serialised by code of ours.
    """
    got: list[bytes] = []
    msg._pack = lambda _mav, _crc_extra, payload, force_mavlink1=False: got.append(payload)
    try:
        msg.pack(None)
    finally:
        del msg._pack
    return got[0]


class Encoder:
    """Packs messages as one MAVLink v2 source (system id, component id, sequence).

    Framing is done here rather than by pymavlink's ``MAVLink_message._pack``:
    the same bytes (a test checks every message type the simulator sends) at a
    third of the cost, which matters since every vehicle frames several
    messages per tick. Outgoing signing is not supported by this encoder.
    """

    def __init__(self, sysid: int, compid: int) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self._framers: dict[type, Callable[[tuple], bytes]] = {}
        self._finishers: dict[int, Callable[[bytes], bytes]] = {}

    @property
    def sysid(self) -> int:
        return self.mav.srcSystem

    def pack(self, msg: mavlink.MAVLink_message) -> bytes:
        return self._finisher(type(msg).id)(_payload(msg))  # type(msg): RAW_IMU has an "id"

    def frame(self, cls: type[mavlink.MAVLink_message], *values) -> bytes:
        """``pack(cls(*values))`` without building the message object: the same bytes (a
        test checks every dialect message) for a third of the cost, for the messages a
        vehicle sends every tick. ``values`` come in the constructor's order."""
        framer = self._framers.get(cls)
        if framer is None:
            framer = self._framers[cls] = self._framer(cls)
        return framer(values)

    def _framer(self, cls: type[mavlink.MAVLink_message]) -> Callable[[tuple], bytes]:
        """values -> frame for one message type (struct and field order bound once)."""
        msgid, pack, wire_values = _packing(cls)
        n = len(cls.fieldnames)
        finish = self._finisher(msgid)

        def framer(values: tuple) -> bytes:
            if len(values) != n:
                raise TypeError(f"{cls.msgname}: expected {n} values "
                                f"({', '.join(cls.fieldnames)}), found {len(values)}")
            return finish(pack(*wire_values(values)))

        return framer

    def _finisher(self, msgid: int) -> Callable[[bytes], bytes]:
        """payload -> frame for one message id: the header's ids and the CRC extra are
        fixed per encoder and message, so they are bound once."""
        finish = self._finishers.get(msgid)
        if finish is not None:
            return finish
        mav = self.mav
        tail = bytes((mav.srcSystem, mav.srcComponent)) + msgid.to_bytes(3, "little")
        extra = _CRC_EXTRA[msgid]

        def finish(payload: bytes) -> bytes:
            body = payload.rstrip(b"\x00") or payload[:1]  # MAVLink 2 trims trailing zeros
            seq = mav.seq
            frame = _HEADER_START.pack(STX_V2, len(body), 0, 0, seq) + tail + body
            mav.seq = (seq + 1) & 0xFF
            return frame + _crc(frame, len(frame), extra).to_bytes(2, "little")

        self._finishers[msgid] = finish
        return finish

    def pack_all(self, msgs: Iterable[mavlink.MAVLink_message]) -> bytes:
        return b"".join(self.pack(msg) for msg in msgs)


@functools.cache
def _packing(cls: type) -> tuple[int, Callable[..., bytes], Callable[[tuple], tuple]]:
    """(message id, wire struct's pack, constructor values -> wire values) of ``cls``.

    The wire order is pymavlink's ``ordered_fieldnames`` (largest types first);
    numeric arrays are spread element by element, as the generated ``pack``
    does, while char arrays stay one bytes value.
    """
    order = [cls.fieldnames.index(name) for name in cls.ordered_fieldnames]
    wire = (lambda values: (values[order[0]],)) if len(order) == 1 else \
        operator.itemgetter(*order)
    arrays = [(pos, n) for pos, (n, kind) in enumerate(zip(cls.array_lengths,
                                                           cls.native_format[1:], strict=True))
              if n and kind != ord("c")][::-1]  # from the end: positions stay valid
    if not arrays:
        return cls.id, cls.unpacker.pack, wire

    def wire_values(values: tuple) -> list:
        out = list(wire(values))
        for pos, n in arrays:
            out[pos:pos + 1] = out[pos][:n]
        return out

    return cls.id, cls.unpacker.pack, wire_values


@dataclass
class DecodeStats:
    frames: int = 0
    bad_frames: int = 0
    bad_bytes: int = 0
    errors: list[str] = field(default_factory=list)


def decode(payload: bytes, stats: DecodeStats | None = None) -> list[mavlink.MAVLink_message]:
    """Decode every valid MAVLink v2 frame in ``payload``; never raises on bad input."""
    return [msg for msg, _raw in frames(payload, stats)]


def _crc(frame: bytes, end: int, crc_extra: bytes, start: int = 0) -> int:
    """X.25 (CRC-16/MCRF4XX) of frame[start + 1:end] (after the magic byte), then the CRC
    extra byte."""
    if _mcrf4xx is not None:
        return _mcrf4xx(crc_extra, _mcrf4xx(frame[start + 1:end], 0xFFFF))
    acc = mavlink.x25crc(frame[start + 1:end])
    acc.accumulate(crc_extra)
    return acc.crc


def scan(payload: bytes, stats: DecodeStats | None = None) -> list[tuple[int, bytes]]:
    """(message id, raw bytes) of every valid MAVLink v2 frame in ``payload``; never raises.

    Valid means what pymavlink's parser accepts: a known message id, a length
    that fits, and a good checksum (signatures are not checked, as pymavlink's
    parser does not without a key). It costs a fraction of a full decode, for
    readers that only count or route frames. Resynchronises byte by byte: a
    bogus start byte inside garbage costs one byte, not the real frames behind
    it (pymavlink's parser skips a whole claimed frame length when a CRC fails).
    """
    stats = stats if stats is not None else DecodeStats()
    out: list[tuple[int, bytes]] = []
    n = len(payload)
    i = 0
    extras = _CRC_EXTRA
    while i < n:
        j = payload.find(STX_V2, i) if payload[i] != STX_V2 else i
        if j < 0:
            stats.bad_bytes += n - i
            break
        if j != i:
            stats.bad_bytes += j - i
        if j + _HEADER_LEN > n:
            stats.bad_bytes += n - j
            break
        end = _HEADER_LEN + payload[j + 1]  # offset of the CRC within the frame
        length = end + _CRC_LEN + (_SIGNATURE_LEN if payload[j + 2] & _SIGNED else 0)
        msgid = payload[j + 7] | (payload[j + 8] << 8) | (payload[j + 9] << 16)
        extra = extras.get(msgid)
        problem = None
        if j + length > n:
            problem = "truncated frame"
        elif extra is None:
            problem = f"unknown message id {msgid}: CRC not checkable"
        elif _crc(payload, j + end, extra, j) != payload[j + end] | (payload[j + end + 1] << 8):
            problem = f"invalid MAVLink CRC in msgID {msgid}"
        if problem is not None:  # resync on the next byte
            stats.bad_frames += 1
            stats.bad_bytes += 1
            if len(stats.errors) < 20:
                stats.errors.append(problem)
            i = j + 1
            continue
        out.append((msgid, payload[j:j + length]))
        i = j + length
    stats.frames += len(out)
    return out


@functools.cache
def _layout(cls: type) -> tuple[tuple[int, int], ...]:
    """Per constructor argument: (index of its first value in the unpacked wire tuple, count),
    the bookkeeping pymavlink's ``MAVLink.decode`` redoes for every message it decodes."""
    lengths = cls.lengths
    return tuple((sum(lengths[:order]), lengths[order]) for order in cls.orders)


@functools.cache
def _fields_type(cls: type) -> type:
    return collections.namedtuple(cls.msgname.title().replace("_", ""), cls.fieldnames)


def unpack(msgid: int, raw: bytes) -> tuple:
    """The field values of a frame `scan` validated, as a named tuple in the constructor's
    order (numeric arrays as lists, char arrays as bytes without trailing NULs): what
    `decode` passes to the message class, for readers that want values, not objects."""
    cls = mavlink.mavlink_map[msgid]
    end = _HEADER_LEN + raw[1]
    size = cls.unpacker.size
    body = raw[_HEADER_LEN:end]
    body = body + bytes(size - len(body)) if len(body) < size else body[:size]
    t = cls.unpacker.unpack(body)
    args = []
    for tip, count in _layout(cls):
        field = t[tip]
        if count == 1 or isinstance(field, bytes):
            args.append(field.rstrip(b"\x00") if isinstance(field, bytes) else field)
        else:
            args.append(list(t[tip:tip + count]))
    return _fields_type(cls)._make(args)


class Frame(NamedTuple):
    """One valid frame of a payload, as `views` gives it."""

    msgid: int
    src: int  # the sender's system id (the header's)
    raw: bytes
    fields: tuple | None  # `unpack`'s values, for the message ids asked for; else None


def views(payload: bytes, stats: DecodeStats | None = None,
          ids: Collection[int] | None = None) -> list[Frame]:
    """Every valid frame in ``payload`` with its header's sender and raw bytes, and the
    field values of those whose id is in ``ids`` (None: all); never raises. It counts as
    `frames` does, except that a frame whose fields it does not unpack counts as valid
    on its checksum alone. For readers that want a few message types' values, not
    pymavlink objects (the companion's decode: 0.135 -> 0.091 ms a tick, replayed)."""
    stats = stats if stats is not None else DecodeStats()
    out: list[Frame] = []
    for msgid, raw in scan(payload, stats):
        fields = None
        if ids is None or msgid in ids:
            try:
                fields = unpack(msgid, raw)
            except Exception as exc:  # a checksummed frame whose fields still do not unpack
                _bad_fields(stats, exc)
                continue
        out.append(Frame(msgid, raw[5], raw, fields))
    return out


def values(payload: bytes, stats: DecodeStats | None = None,
           ids: Collection[int] | None = None) -> list[tuple[int, tuple]]:
    """(message id, field values) of the frames of `views` whose id is in ``ids``."""
    return [(f.msgid, f.fields) for f in views(payload, stats, ids) if f.fields is not None]


def _bad_fields(stats: DecodeStats, exc: Exception) -> None:
    """A frame `scan` counted as valid whose fields do not decode: a bad frame after all."""
    stats.frames -= 1
    stats.bad_frames += 1
    if len(stats.errors) < 20:
        stats.errors.append(f"{type(exc).__name__}: {exc}")


def _decode_frame(msgid: int, raw: bytes) -> mavlink.MAVLink_message:
    """pymavlink's ``MAVLink.decode`` for a frame `scan` already validated (the CRC is not
    checked again); the same message object, attribute for attribute (a test checks
    every dialect message), at under half the cost."""
    cls = mavlink.mavlink_map[msgid]
    end = _HEADER_LEN + raw[1]
    sig_len = _SIGNATURE_LEN if raw[2] & _SIGNED else 0
    args = unpack(msgid, raw)
    msg = cls(*args)
    msg._signed = False  # as pymavlink without a key: signatures are checked by comms.signing
    buf = bytearray(raw)
    msg._msgbuf = buf
    msg._payload = buf[6:len(buf) - 2 - sig_len]
    msg._crc = raw[end] | (raw[end + 1] << 8)
    msg._header = mavlink.MAVLink_header(msgid, raw[2], raw[3], raw[1], raw[4], raw[5], raw[6])
    return msg


def frames(payload: bytes, stats: DecodeStats | None = None
           ) -> list[tuple[mavlink.MAVLink_message, bytes]]:
    """Every valid MAVLink v2 frame in ``payload``, decoded, with its raw bytes; never raises."""
    stats = stats if stats is not None else DecodeStats()
    out: list[tuple[mavlink.MAVLink_message, bytes]] = []
    for msgid, raw in scan(payload, stats):
        try:
            msg = _decode_frame(msgid, raw)
        except Exception as exc:  # a checksummed frame whose fields still do not decode
            _bad_fields(stats, exc)
            continue
        out.append((msg, raw))
    return out
