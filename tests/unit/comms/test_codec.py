"""MAVLink codec round trips, robust parsing, and the generated dialect being up to date."""

from __future__ import annotations

import filecmp

import numpy as np

from comms.codec import DecodeStats, Encoder, decode
from comms.dialect import generate
from comms.dialect import swarmlink as mav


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


def test_empty_payload_decodes_to_nothing():
    assert decode(b"") == []


def test_committed_dialect_module_is_what_mavgen_generates(tmp_path):
    out = generate.generate(tmp_path / "swarmlink.py")
    assert filecmp.cmp(out, generate.OUTPUT, shallow=False), "run `make dialect`"
