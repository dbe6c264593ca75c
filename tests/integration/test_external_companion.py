"""An external companion (`controllers.external`): vehicle 2's onboard computer of acda_pair
is a pymavlink program (`tests.helpers.external_companion`, the gps_align law written from
what the radio delivers), in lockstep over UDP on loopback."""

from __future__ import annotations

import csv
import json
import math
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from comms.scenario import load_scenario
from ground.live.launcher import LaunchError
from ground.start import launch, run_inprocess

pytestmark = pytest.mark.integration


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_with_program(tmp_path: Path, name: str, *flags: str, duration_s: float = 12.0):
    port = free_udp_port()
    scn = load_scenario("acda_pair", (f"run.duration_s={duration_s}",
                                      "onboard.antenna_controller=gps_align",
                                      f'vehicle.2.companion.external="udp:127.0.0.1:{port}"'))
    program = subprocess.Popen(
        [sys.executable, "-m", "tests.helpers.external_companion", "--connect",
         f"127.0.0.1:{port}", "--sysid", "2", "--peer", "1", "--idle-s", "5", *flags],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        result = launch(scn, tmp_path / name, show_progress=False)
        said = program.communicate(timeout=60)[0]
    finally:
        program.kill()
    return result, said


def plate_headings(folder: Path, sysid: int) -> dict[int, float]:
    with (folder / "plates.csv").open() as f:
        return {int(r["tick"]): float(r["heading_rad"]) for r in csv.DictReader(f)
                if int(r["sysid"]) == sysid}


def test_a_pymavlink_program_as_a_companion_in_lockstep(tmp_path):
    first, said = run_with_program(tmp_path, "a")
    assert first.exit_code == 0 and "120 ticks, 119 plate commands" in said, said
    second, _ = run_with_program(tmp_path, "b")
    assert (tmp_path / "a" / "truth.csv").read_bytes() == \
        (tmp_path / "b" / "truth.csv").read_bytes()  # a program in lockstep: deterministic
    # the built-in in process: its plates are its multi-process run's (the parity tests)
    run_inprocess(load_scenario("acda_pair", ("run.duration_s=12",
                                              "onboard.antenna_controller=gps_align")),
                  tmp_path / "builtin")
    ours, theirs = plate_headings(tmp_path / "a", 2), plate_headings(tmp_path / "builtin", 2)
    same = [abs(math.remainder(ours[k] - theirs[k], 2 * math.pi)) < math.radians(1.0)
            for k in theirs]
    # the program points from the flight controller's navigation solution, the built-in
    # from its own filter's estimate: the same plate within 1 degree nearly every tick
    assert sum(same) / len(same) >= 0.99, sum(same) / len(same)


def test_a_program_that_sends_garbage_is_counted_and_the_run_goes_on(tmp_path):
    result, said = run_with_program(tmp_path, "g", "--garbage", duration_s=5.0)
    assert result.exit_code == 0, said
    log = (tmp_path / "g" / "logs" / "companion-2.log").read_text()
    assert "bytes of no frame received from it" in log and " 0 bytes of no frame" not in log


def test_a_program_that_never_connects_is_named_and_the_run_fails(tmp_path):
    port = free_udp_port()
    scn = load_scenario("acda_pair", ("run.join_timeout_s=2",
                                      f'vehicle.2.companion.external="udp:127.0.0.1:{port}"'))
    with pytest.raises(LaunchError) as err:
        launch(scn, tmp_path / "n", show_progress=False)
    assert str(err.value).startswith("companion-2 did not join within 2 s")
    assert f"no datagram from the external companion at udp:127.0.0.1:{port} within 2 s" in \
        str(err.value)
    assert json.loads((tmp_path / "n" / "metrics.json").read_text())["start_failed"]


def test_a_mavsdk_client_as_an_external_companion_reads_the_delivered_telemetry(tmp_path):
    """In realtime no handshake is waited for: MAVSDK (sending to swarmlink's port, as a
    program that connects does) sees UAV 2's autopilot through it and reads its position."""
    import threading
    import time

    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.plugins.telemetry import Telemetry

    port = free_udp_port()
    cfg = mavsdk.Configuration.create_with_component_type(
        mavsdk.ComponentType.COMPANION_COMPUTER)
    client = mavsdk.Mavsdk(cfg)
    client.add_any_connection(f"udpout://127.0.0.1:{port}")
    scn = load_scenario("acda_pair", ("run.duration_s=40", "run.mode=realtime",
                                      "run.record=false", "expect=[]",
                                      f'vehicle.2.companion.external="udp:127.0.0.1:{port}"'))
    stop = threading.Event()
    out: dict = {}
    runner = threading.Thread(target=lambda: out.update(result=launch(
        scn, tmp_path / "m", show_progress=False, stop=stop)), daemon=True)
    runner.start()
    try:
        changed = threading.Event()
        client.subscribe_on_new_system(lambda *_: changed.set())
        deadline = time.monotonic() + 30
        while not any(s.get_system_id() == 2 and s.has_autopilot()
                      for s in client.get_systems()) and time.monotonic() < deadline:
            changed.wait(1.0)  # woken by a new system; else re-check
            changed.clear()
        uav = next(s for s in client.get_systems() if s.get_system_id() == 2)
        got = threading.Event()
        seen = {}

        def on_position(p, *_):
            if math.isfinite(p.latitude_deg):
                seen["position"] = p
                got.set()

        telemetry = Telemetry(uav)  # kept: the subscription lives as long as the plugin
        telemetry.subscribe_position(on_position)
        assert got.wait(20)
        home = scn.world
        assert abs(seen["position"].latitude_deg - home.home_lat_deg) < 0.01
    finally:
        stop.set()
        runner.join(timeout=60)
    assert out["result"].metrics["vehicles"]["2"]["lost"] is False
