"""Every MAVLink input survives arbitrary bytes: random and mutated frames into a running swarm."""

from __future__ import annotations

import numpy as np
import pytest

from comms.codec import Encoder
from comms.dialect import swarmlink as mav

pytestmark = pytest.mark.integration


def fuzz_payloads(rng: np.random.Generator, count: int, per_payload: int = 500):
    """Random bytes, and valid frames (correct CRC) with random fields or mutated bytes."""
    enc = Encoder(255, mav.MAV_COMP_ID_MISSIONPLANNER)
    templates = [
        mav.MAVLink_command_long_message(1, 1, int(c), 0, *rng.normal(size=7))
        for c in (mav.MAV_CMD_DO_PAUSE_CONTINUE, mav.MAV_CMD_REQUEST_MESSAGE,
                  mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, 1)
    ] + [
        mav.MAVLink_param_set_message(1, 1, b"SIM_GPS_SIGMA", 1e30, 9),
        mav.MAVLink_param_request_read_message(1, 1, b"", 99),
        mav.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0, *[float("nan")] * 11),
        mav.MAVLink_param_set_message(250, 0, b"ENV9_SHIFT", 5.0, 9),
    ]
    sent = 0
    while sent < count:
        frames = []
        for _ in range(per_payload):
            kind = rng.integers(0, 3)
            if kind == 0:
                frames.append(bytes(rng.integers(0, 256, size=int(rng.integers(1, 300)),
                                                 dtype=np.uint8)))
            else:
                frame = bytearray(enc.pack(templates[int(rng.integers(0, len(templates)))]))
                if kind == 2:  # mutate a byte: most fail the CRC, some are headers gone wrong
                    frame[int(rng.integers(0, len(frame)))] = int(rng.integers(0, 256))
                frames.append(bytes(frame))
        sent += per_payload
        yield b"".join(frames)


@pytest.mark.parametrize("count", [
    100_000,
    pytest.param(1_000_000, marks=pytest.mark.slow),  # `make test-slow`
])
def test_random_and_mutated_frames_into_a_running_swarm(swarm, count):
    s = swarm("acda_pair", mode="multiprocess",
              overrides=(f"run.duration_s={30 if count <= 100_000 else 300}",))
    s.run_until(1.0)
    rng = np.random.default_rng(7)
    keys = s.keys
    for i, payload in enumerate(fuzz_payloads(rng, count)):
        s.send_raw(keys.fc_rx(1), payload)  # the flight controller
        s.send_raw(keys.radio_rx(2), payload)  # what a companion hears
        s.send_raw(keys.channel_rx, payload)  # the channel model's own input
        if i % 20 == 0:
            s.step()
    s.run_until(s.t_s + 2.0)
    ack = s.command(1, mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == mav.MAV_RESULT_ACCEPTED  # still answering commands
    metrics = s.metrics()
    assert not any(v["lost"] for v in metrics["vehicles"].values())  # nobody crashed
    assert metrics["vehicles"]["1"]["samples"] == s.tick  # and no tick was missed
    for proc in s._run.children.procs.values():
        assert proc.poll() is None


def fuzz_through_the_ground_station_port(tmp_path, fuzz_ticks: int):
    """A realtime swarm_small with 200 fuzzed frames a tick into the bridge's port."""
    import socket

    from comms.scenario import load_scenario
    from ground.live.launcher import LiveRun

    duration = fuzz_ticks * 0.1 + 5.0
    scn = load_scenario("swarm_small", (f"run.duration_s={duration}", "run.mode=realtime",
                                        "expect=[]", "run.record=false"))
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    payloads = fuzz_payloads(np.random.default_rng(11), 200 * fuzz_ticks, per_payload=50)
    with LiveRun(scn, tmp_path, show_progress=False, gcs=gcs.getsockname()) as run:
        target = ("127.0.0.1", run.bridge.ports[0])
        while run.step():
            if 20 <= run.tick < 20 + fuzz_ticks:
                for _ in range(4):  # 4 datagrams of 50 frames: 200 frames a tick
                    gcs.sendto(next(payloads), target)
        res = run.finish()
    gcs.close()
    return res, run.bridge


def test_fuzz_through_the_ground_station_port_in_realtime_loses_nothing(tmp_path):
    res, bridge = fuzz_through_the_ground_station_port(tmp_path, 50)  # 10,000 frames, 5 s
    m = res.metrics
    assert m["ticks"] == res.stats.ticks == round(m["duration_s"] / m["dt_s"]) and not res.lost
    assert bridge.received > 60 * 50  # valid frames decoded and routed


# measured here: 200 frames a tick (2,000 a second) into the ground-station port leave
# the tick rate alone; 500 a tick gave 17 late acks in 15 s and 1,000 a tick 328, so the
# flood is sized to what the bridge keeps up with. Timing claims: slow, idle machine only.
@pytest.mark.slow
@pytest.mark.parametrize("fuzz_ticks", [100, 500])  # 20,000 frames over 10 s; 100,000 over 50
def test_fuzz_through_the_ground_station_port_in_realtime_keeps_the_tick_rate(tmp_path,
                                                                            fuzz_ticks):
    res, bridge = fuzz_through_the_ground_station_port(tmp_path, fuzz_ticks)
    m = res.metrics
    assert sum(m.get("late_acks", {}).values()) == 0  # the tick rate held
    assert 0.95 <= m["real_time_factor"] <= 1.05
    assert bridge.received > 60 * fuzz_ticks
