"""A real MAVLink client (pymavlink's mavutil) on UDP, through the bridge, in realtime mode."""

from __future__ import annotations

import math
import socket
import threading
import time

import pytest

from comms.scenario import load_scenario
from ground.start import launch

pytestmark = pytest.mark.integration


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_mavutil_sees_every_vehicle_lists_and_sets_parameters_and_gets_acks(tmp_path):
    from pymavlink import mavutil

    port = free_udp_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="common",
                                     source_system=255, source_component=190)
    scn = load_scenario("swarm_small", ("run.duration_s=60", "run.mode=realtime", "expect=[]",
                                        "run.record=false"))
    stop = threading.Event()
    result = {}
    runner = threading.Thread(target=lambda: result.update(res=launch(
        scn, tmp_path, show_progress=False, stop=stop, gcs=("127.0.0.1", port))), daemon=True)
    runner.start()
    try:
        seen, deadline = set(), time.monotonic() + 40
        while seen != set(scn.sysids) and time.monotonic() < deadline:
            msg = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
            if msg is not None:
                seen.add(msg.get_srcSystem())
        assert seen == set(scn.sysids)

        def wait(kind, sysid, pred=lambda m: True, timeout=10):
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                m = gcs.recv_match(type=kind, blocking=True, timeout=1)
                if m is not None and m.get_srcSystem() == sysid and pred(m):
                    return m
            raise AssertionError(f"no {kind} from {sysid}")

        gcs.mav.param_request_list_send(2, 1)
        names = {wait("PARAM_VALUE", 2).param_id for _ in range(3)}
        assert names == {"SIM_GPS_DISABLE", "SIM_GPS_SIGMA", "PLATE_RATE_MAX"}
        gcs.mav.param_set_send(2, 1, b"SIM_GPS_DISABLE", 1.0,
                               mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        echo = wait("PARAM_VALUE", 2, lambda m: m.param_id == "SIM_GPS_DISABLE")
        assert echo.param_value == 1.0
        assert wait("GPS_RAW_INT", 2, lambda m: m.fix_type == 0).fix_type == 0  # it changed
        gcs.mav.command_long_send(3, 1, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                  mavutil.mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                  0, 0, 0, 0, 0, 0)
        ack = wait("COMMAND_ACK", 3)
        assert ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED
        assert wait("AUTOPILOT_VERSION", 3).uid == 3
    finally:
        stop.set()
        runner.join(15)
        gcs.close()
    assert result["res"].metrics["vehicles"]["2"]["gps_fix_ratio"] < 1.0


def test_gcs_heartbeat_loss_failsafe_holds_in_sim_time():
    from comms.codec import Encoder, decode
    from comms.dialect import swarmlink as mav
    from comms.keys import Keys
    from comms.lockstep import Phase
    from tests.conftest import make_scenario
    from vehicles.node import VehicleNode

    scn = make_scenario(gcs={"failsafe": "hold", "heartbeat_timeout_s": 1.0})
    keys = Keys("t")
    node = VehicleNode(scn, 1, keys, has_companion=False)
    hb = Encoder(255, 190).pack(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, 8, 0, 0, 4, 3))
    texts = []
    for tick in range(40):
        rx = hb if tick < 5 else b""  # the ground station goes quiet after 0.4 s
        out = node.step(tick, Phase.SENSE, tick * 0.1, {keys.fc_rx(1): rx})
        texts += [m.text for m in decode(out[keys.fc_tx(1)]) if m.get_type() == "STATUSTEXT"]
        if tick == 14:
            assert not node.state.hold  # 1.0 s without heartbeat is not yet lost
    assert node.state.hold and node.failsafe.active
    assert any("GCS heartbeat lost" in t for t in texts)


def test_mavsdk_sees_every_vehicle_as_an_autopilot_and_reads_position_and_attitude(tmp_path):
    mavsdk = pytest.importorskip("mavsdk")  # a dev dependency; the C library ships in its wheel
    from mavsdk.plugins.telemetry import Telemetry

    port = free_udp_port()
    cfg = mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
    client = mavsdk.Mavsdk(cfg)
    client.add_any_connection(f"udpin://127.0.0.1:{port}")
    scn = load_scenario("swarm_small", ("run.duration_s=60", "run.mode=realtime", "expect=[]",
                                        "run.record=false"))
    stop = threading.Event()
    runner = threading.Thread(target=lambda: launch(
        scn, tmp_path, show_progress=False, stop=stop, gcs=("127.0.0.1", port)), daemon=True)
    runner.start()
    try:
        # MAVSDK calls back on each new system, and on each position and attitude: the test
        # waits on those events (an autopilot is known once its component 1 has sent a
        # HEARTBEAT, which may come after the system's first message: re-checked per call)
        changed = threading.Event()
        client.subscribe_on_new_system(lambda *_: changed.set())
        deadline = time.monotonic() + 40

        def autopilots() -> dict:
            return {s.get_system_id(): s for s in client.get_systems() if s.has_autopilot()}

        while len(autopilots()) < len(scn.sysids) and time.monotonic() < deadline:
            changed.wait(1.0)  # woken by a new system; else re-check (no has_autopilot event)
            changed.clear()
        found = autopilots()
        assert sorted(found) == list(scn.sysids)
        tel = Telemetry(found[1])
        got = {"pos": threading.Event(), "att": threading.Event()}
        seen = {}

        def on(kind, test):
            def callback(value, *_):
                if test(value):
                    seen[kind] = value
                    got[kind].set()
            return callback

        tel.subscribe_position(on("pos", lambda p: math.isfinite(p.latitude_deg)))
        tel.subscribe_attitude_euler(on("att", lambda a: math.isfinite(a.yaw_deg)))
        assert got["pos"].wait(30) and got["att"].wait(30)
        pos, att = seen["pos"], seen["att"]
        assert abs(pos.latitude_deg - scn.world.home_lat_deg) < 0.01
        assert abs(pos.longitude_deg - scn.world.home_lon_deg) < 0.01
        assert math.isfinite(att.yaw_deg)
    finally:
        stop.set()
        runner.join(15)
        client.destroy()


def test_standalone_bridge_joins_a_running_swarm(tmp_path):
    import subprocess
    import sys

    from pymavlink import mavutil

    port = free_udp_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="common")
    scn = load_scenario("acda_pair", ("run.duration_s=60", "run.mode=realtime", "expect=[]",
                                      "run.record=false"))
    stop, ticking = threading.Event(), threading.Event()
    runner = threading.Thread(target=lambda: launch(
        scn, tmp_path, show_progress=False, stop=stop,
        on_tick=lambda tick, _children: ticking.set()), daemon=True)
    runner.start()
    bridge = None
    try:
        deadline = time.monotonic() + 30
        assert ticking.wait(30)  # running: bus.json was written before the first tick
        bridge = subprocess.Popen([sys.executable, "-m", "ground.cli.main", "bridge", str(tmp_path),
                                   "--gcs", f"udp:127.0.0.1:{port}", "--per-vehicle"],
                                  stdout=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
        assert "bridging" in bridge.stdout.readline()
        seen = set()
        while seen != {1, 2} and time.monotonic() < deadline:
            msg = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
            if msg is not None:
                seen.add(msg.get_srcSystem())
        assert seen == {1, 2}
    finally:
        if bridge is not None:
            bridge.terminate()
            bridge.wait(10)
        stop.set()
        runner.join(15)
        gcs.close()


def test_mavproxy_connects_non_interactively(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    mavproxy = Path(sys.executable).with_name("mavproxy.py")
    if not mavproxy.exists():
        pytest.skip("MAVProxy is not installed")  # it is in the dev extra
    port = free_udp_port()
    scn = load_scenario("acda_pair", ("run.duration_s=60", "run.mode=realtime", "expect=[]",
                                      "run.record=false"))
    stop = threading.Event()
    runner = threading.Thread(target=lambda: launch(scn, tmp_path / "run", show_progress=False,
                                                    stop=stop, gcs=("127.0.0.1", port)),
                              daemon=True)
    proc = subprocess.Popen(
        [sys.executable, str(mavproxy), f"--master=udpin:127.0.0.1:{port}", "--non-interactive",
         "--default-modules=", f"--state-basedir={tmp_path}"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True,
        cwd=tmp_path)
    runner.start()
    lines: list[str] = []
    detected = threading.Event()

    def read():
        for line in proc.stdout:
            lines.append(line)
            if "Detected vehicle" in line:
                detected.set()

    threading.Thread(target=read, daemon=True).start()
    try:
        assert detected.wait(40), "".join(lines[-20:])
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
        stop.set()
        runner.join(15)
