"""MAVLink codec round trips, robust parsing, and the generated dialect being up to date."""

from __future__ import annotations

import filecmp
import struct

import numpy as np
import pytest

from comms.codec import DecodeStats, Encoder, decode, scan, unpack, values
from comms.dialect import generate
from comms.dialect import swarmlink as mav
from comms.signing import Signer


def sample_frames(enc: Encoder) -> list:
    return [
        mav.MAVLink_heartbeat_message(1, 0, 217, 0, 4, 3),
        mav.MAVLink_attitude_message(1234, 0.1, -0.2, 1.5, 0.0, 0.0, 0.01),
        mav.MAVLink_swarm_truth_message(10**6, 1.25, -3.5, 100.0, 0.7, 12.0, 0.05, 3, 0, 1, 1),
        mav.MAVLink_link_rssi_message(5, -61.5, 2, 1, 3, 0),
    ]


def test_round_trip_of_concatenated_frames_keeps_values_and_order():
    enc = Encoder(3, 1)
    msgs = sample_frames(enc)
    out = decode(enc.pack_all(msgs))
    assert [m.get_type() for m in out] == ["HEARTBEAT", "ATTITUDE", "SWARM_TRUTH", "LINK_RSSI"]
    truth = out[2]
    assert truth.x_m == 1.25 and truth.y_m == -3.5  # doubles survive exactly
    assert out[0].get_srcSystem() == 3
    assert [m.get_seq() for m in out] == [0, 1, 2, 3]


def test_corrupted_bytes_never_raise_and_valid_frames_still_decode():
    enc = Encoder(1, 1)
    good = enc.pack_all(sample_frames(enc))
    rng = np.random.default_rng(0)
    for trial in range(2000):
        buf = bytearray(good)
        kind = trial % 4
        if kind == 0:  # flip random bits
            for i in rng.integers(0, len(buf), size=3):
                buf[i] ^= 1 << int(rng.integers(0, 8))
        elif kind == 1:  # truncate
            buf = buf[: int(rng.integers(0, len(buf)))]
        elif kind == 2:  # random garbage between frames
            buf = bytes(rng.integers(0, 256, size=50, dtype=np.uint8)) + bytes(buf)
        else:  # random bytes only, with magic bytes sprinkled in
            buf = bytearray(rng.integers(0, 256, size=200, dtype=np.uint8))
            buf[::17] = b"\xfd" * len(buf[::17])
        stats = DecodeStats()
        msgs = decode(bytes(buf), stats)
        assert all(m.get_type() != "BAD_DATA" for m in msgs)
        if kind == 2:
            assert len(msgs) == 4  # the frames after the garbage are found
    stats = DecodeStats()
    decode(b"\x00garbage" + good, stats)
    assert stats.frames == 4 and stats.bad_bytes == len(b"\x00garbage")


def pymavlink_reference(payload: bytes) -> list[bytes]:
    """Frames pymavlink itself accepts, trying every start byte in turn."""
    parser = mav.MAVLink(None)
    parser.robust_parsing = True
    out, i = [], 0
    while (j := payload.find(0xFD, i)) >= 0:
        if j + 10 > len(payload):
            break
        length = 12 + payload[j + 1] + (13 if payload[j + 2] & 1 else 0)
        raw = payload[j:j + length]
        try:
            ok = len(raw) == length and not isinstance(parser.decode(bytearray(raw)),
                                                       mav.MAVLink_unknown)
        except Exception:
            ok = False
        if ok:
            out.append(raw)
            i = j + length
        else:
            i = j + 1
    return out


def test_scan_accepts_exactly_the_frames_pymavlink_accepts():
    enc = Encoder(1, 1)
    good = enc.pack_all(sample_frames(enc))
    unknown = bytearray(Encoder(1, 1).pack(sample_frames(enc)[1]))
    unknown[7:10] = (9999).to_bytes(3, "little")  # an id nobody knows, CRC left as is
    rng = np.random.default_rng(5)
    accepted = 0
    for trial in range(3000):
        buf = bytearray(good)
        for i in rng.integers(0, len(buf), size=int(rng.integers(0, 4))):
            buf[i] ^= 1 << int(rng.integers(0, 8))
        if trial % 3 == 0:
            buf = bytes(unknown) + bytes(rng.integers(0, 256, size=20, dtype=np.uint8)) + buf
        buf = bytes(buf[: len(buf) - int(rng.integers(0, 3)) * 7])
        got = scan(buf)
        assert [raw for _id, raw in got] == pymavlink_reference(buf)
        assert all(mid == raw[7] | raw[8] << 8 | raw[9] << 16 for mid, raw in got)
        accepted += len(got)
    assert accepted > 3000  # most trials keep some good frames


INT_RANGES = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-2**15, 2**15 - 1),
              "uint16_t": (0, 2**16 - 1), "int32_t": (-2**31, 2**31 - 1),
              "uint32_t": (0, 2**32 - 1), "int64_t": (-2**63, 2**63 - 1),
              "uint64_t": (0, 2**64 - 1)}


def random_message(cls, rng, zero: bool):
    """An instance of ``cls`` with random (or all-zero) values of the right types."""
    return cls(*random_values(cls, rng, zero))


def random_values(cls, rng, zero: bool) -> list:
    """Constructor arguments of ``cls``: random (or all-zero) values of the right types."""
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))

    def value(kind: str):
        if zero:
            return 0.0 if kind in ("float", "double") else 0
        if kind in ("float", "double"):
            return float(np.float32(rng.normal(0, 100)))
        lo, hi = INT_RANGES[kind]
        return int(rng.integers(lo, hi, endpoint=True, dtype=np.uint64 if lo == 0 else np.int64))

    args = []
    for name, kind in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        n = lengths[name]
        if kind == "char":
            size = int(rng.integers(0, max(n, 1) + 1)) if not zero else 0
            args.append(bytes(rng.integers(65, 91, size=size, dtype=np.uint8)))
        elif n:
            args.append([value(kind) for _ in range(n)])
        else:
            args.append(value(kind))
    return args


def test_encoder_frames_every_dialect_message_exactly_as_pymavlink():
    rng = np.random.default_rng(11)
    enc = Encoder(42, 191)
    reference = mav.MAVLink(None, srcSystem=42, srcComponent=191)
    for cls in sorted(mav.mavlink_map.values(), key=lambda c: c.id):
        for zero in (False, True):
            msg = random_message(cls, rng, zero)
            reference.seq = enc.mav.seq
            expected = bytes(msg.pack(reference))
            assert enc.pack(msg) == expected, cls.msgname
            assert decode(expected)[0].get_type() == cls.msgname


def test_frame_packs_every_dialect_message_as_pack_does_from_its_object():
    rng = np.random.default_rng(13)
    direct, via_object = Encoder(42, 191), Encoder(42, 191)
    for cls in sorted(mav.mavlink_map.values(), key=lambda c: c.id):
        for zero in (False, True):
            values = random_values(cls, rng, zero)
            assert direct.frame(cls, *values) == via_object.pack(cls(*values)), cls.msgname
    assert direct.mav.seq == via_object.mav.seq


def test_unpack_gives_the_decoded_message_s_field_values_for_every_dialect_message():
    rng = np.random.default_rng(14)
    enc = Encoder(7, 1)
    for cls in sorted(mav.mavlink_map.values(), key=lambda c: c.id):
        for zero in (False, True):
            frame = enc.pack(random_message(cls, rng, zero))
            ((msgid, raw),) = scan(frame)
            values = unpack(msgid, raw)
            (msg,) = decode(frame)
            assert values._fields == tuple(cls.fieldnames), cls.msgname
            for name, value in zip(cls.fieldnames, values, strict=True):
                expected = getattr(msg, "_" + name + "_raw", getattr(msg, name))
                assert repr(value) == repr(expected), (cls.msgname, name)


def test_values_are_unpacks_of_the_frames_asked_for_and_count_as_scan_does():
    rng = np.random.default_rng(15)
    enc = Encoder(3, 1)
    classes = [mav.mavlink_map[i] for i in (mav.MAVLINK_MSG_ID_SWARM_ESTIMATE,
                                           mav.MAVLINK_MSG_ID_NAMED_VALUE_INT,
                                           mav.MAVLINK_MSG_ID_HEARTBEAT)] * 3
    payload = b"junk" + b"".join(enc.pack(random_message(c, rng, False)) for c in classes)
    everything = [(msgid, unpack(msgid, raw)) for msgid, raw in scan(payload)]
    assert values(payload) == everything and len(everything) == 9
    wanted = {mav.MAVLINK_MSG_ID_SWARM_ESTIMATE, mav.MAVLINK_MSG_ID_HEARTBEAT}
    stats = DecodeStats()
    assert values(payload, stats, wanted) == [v for v in everything if v[0] in wanted]
    assert (stats.frames, stats.bad_bytes) == (9, 4)


def test_frame_rejects_values_of_the_wrong_shape():
    enc = Encoder(1, 1)
    with pytest.raises(TypeError, match="LOCAL_POSITION_NED: expected 7 values"):
        enc.frame(mav.MAVLink_local_position_ned_message, 0, 1.0, 2.0, 3.0, 4.0, 5.0)
    with pytest.raises(struct.error):  # a quaternion of three
        enc.frame(mav.MAVLink_gimbal_device_attitude_status_message, 0, 0, 0, 0,
                  [1.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0, 0.0, 0.0, 1)


def test_decode_gives_pymavlink_s_own_objects_for_every_dialect_message():
    rng = np.random.default_rng(12)
    enc = Encoder(7, 1)
    signer = Signer(bytes(range(32)))
    for cls in sorted(mav.mavlink_map.values(), key=lambda c: c.id):
        for zero, signed in ((False, False), (True, False), (False, True)):
            frame = enc.pack(random_message(cls, rng, zero))
            if signed:
                frame = signer.sign(frame)
            parser = mav.MAVLink(None)
            parser.robust_parsing = True
            expected = parser.decode(bytearray(frame))
            (got,) = decode(frame)
            assert type(got) is type(expected)
            assert repr(got.to_dict()) == repr(expected.to_dict()), cls.msgname
            for attr in ("_msgbuf", "_payload", "_crc", "_signed", "_fieldnames"):
                assert getattr(got, attr) == getattr(expected, attr), (cls.msgname, attr)
            assert vars(got.get_header()) == vars(expected.get_header()), cls.msgname
            assert (got.get_seq(), got.get_srcSystem(), got.get_srcComponent()) == (
                expected.get_seq(), 7, 1)


def test_empty_payload_decodes_to_nothing():
    assert decode(b"") == []


def test_committed_dialect_module_is_what_mavgen_generates(tmp_path):
    out = generate.generate(tmp_path / "swarmlink.py")
    assert filecmp.cmp(out, generate.OUTPUT, shallow=False), "run `make dialect`"
