"""Scripted scenario tests: actions, expectations, `swarmlink test`, and the pytest fixture."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import pytest

from comms.dialect import swarmlink as mav
from comms.keys import Keys
from comms.scenario import load_scenario
from ground.cli.main import main
from ground.run.inprocess import InProcessRun
from ground.run.script import schedule

pytestmark = pytest.mark.integration

DENY = ("run.duration_s=8", "script=[{at_s=3.0, action='gps_deny', sysids=[2]}]")


def test_an_expectation_that_must_fail_fails_with_what_it_found(tmp_path, capsys):
    f = tmp_path / "failing.toml"
    f.write_text(
        '[run]\nname = "failing"\nduration_s = 5.0\n'
        '[[vehicle]]\nsysid = 1\nmobility = { model = "hold" }\n'
        '[[expect]]\nmetric = "vehicles.1.distance_m"\nop = ">"\nvalue = 10.0\n'
        '[[expect]]\nevent = "vehicle_lost"\ncount = 0\n')
    assert main(["run", str(f), "--out", str(tmp_path / "run"), "--quiet"]) == 1
    out = capsys.readouterr().out
    assert "FAIL vehicles.1.distance_m > 10.0: found 0.0" in out
    assert "ok   event vehicle_lost count 0: found 0" in out
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert [e["passed"] for e in metrics["expectations"]] == [False, True]
    assert main(["test", str(f), "--inprocess", "--out", str(tmp_path / "t")]) == 1


def test_gps_denial_action_shows_as_event_and_fix_type_zero(swarm):
    s = swarm("swarm_small", overrides=DENY)
    s.run_until(2.9)
    s.telemetry(2)
    assert s.latest(2, "GPS_RAW_INT").fix_type == 3
    s.step()  # tick 30: the denial takes effect at exactly 3.0 s
    assert s.t_s == pytest.approx(3.0)
    raw = [m for m in s.telemetry(2) if m.get_type() == "GPS_RAW_INT"]
    assert raw and all(m.fix_type == 0 for m in raw)
    assert any(e["kind"] == "gps_denied" and e["sysid"] == 2 and e["t_s"] == 3.0
               for e in s.events())
    assert s.latest(1, "GPS_RAW_INT").fix_type == 3  # the others keep their GPS


@pytest.mark.parametrize("mode", ["inprocess", "multiprocess"])
def test_fixture_steps_commands_and_reads_telemetry(swarm, mode):
    s = swarm("swarm_small", mode=mode, overrides=("run.duration_s=10",))
    s.run_until(1.0)
    ack = s.command(1, mav.MAV_CMD_DO_PAUSE_CONTINUE, 0)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    s.step(5)
    pos = s.latest(1, "GLOBAL_POSITION_INT")
    assert pos.vx == 0 and pos.vy == 0  # holding
    ack = s.command(1, mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    assert s.latest(1, "AUTOPILOT_VERSION") is not None
    metrics = s.metrics()
    assert metrics["vehicles"]["1"]["samples"] == s.tick


def test_two_fixtures_with_the_same_seed_read_the_same_telemetry(swarm):
    seen = []
    for mode in ("inprocess", "multiprocess"):
        s = swarm("acda_pair", mode=mode, overrides=("run.duration_s=5",), seed=4)
        s.run_until(3.0)
        seen.append([(m.get_type(), m.to_dict()) for m in s.telemetry(2)
                     if m.get_type() in ("GLOBAL_POSITION_INT", "GPS_RAW_INT", "ATTITUDE")])
    assert seen[0] == seen[1] and len(seen[0]) == 3 * 31


def test_scripted_environment_change_moves_the_rssi_in_process():
    scn = load_scenario("acda_pair", (
        "run.duration_s=20", "onboard.antenna_controller=fixed", "radio.tx_power_dbm=20.0",
        "vehicle.1.mobility={model='hold'}", "vehicle.2.mobility={model='hold'}",
        "vehicle.1.start={x_m=0.0, y_m=0.0}", "vehicle.2.start={x_m=300.0, y_m=0.0}",
        "vehicle.1.antennas=[{peer=2, yaw_deg=90.0}]",
        "vehicle.2.antennas=[{peer=1, yaw_deg=270.0}]",
        "vehicle.1.environment={shift_deg=0.0}", "vehicle.2.environment={shift_deg=0.0}",
        "script=[{at_s=10.0, action='set', key='vehicle.2.environment.shift_deg', value=60.0}]",
        "expect=[{series='links.1->2.rssi_dbm', between_s=[0.0, 9.9], stat='mean', op='>', "
        "value=-53.0}, {series='links.1->2.rssi_dbm', between_s=[10.0, 20.0], stat='mean', "
        "op='<', value=-60.0}]"))
    res = InProcessRun(scn).run_all()
    assert res.passed, res.outcomes


def test_swarmlink_test_of_a_builtin_passes_and_writes_junit(tmp_path, capsys):
    xml = tmp_path / "junit.xml"
    assert main(["test", "scripted_swarm", "--junit", str(xml),
                 "--out", str(tmp_path / "o")]) == 0
    assert "1 passed, 0 failed" in capsys.readouterr().out
    suite = ET.parse(xml).getroot()
    assert suite.tag == "testsuite" and suite.get("tests") == "1"
    assert suite.get("failures") == "0" and suite.get("errors") == "0"


@pytest.mark.slow  # every built-in scenario in full: about 2 minutes
def test_swarmlink_test_over_the_builtins_passes_and_writes_junit(tmp_path, capsys):
    xml = tmp_path / "junit.xml"
    assert main(["test", "builtins", "--junit", str(xml), "--out", str(tmp_path / "o")]) == 0
    assert "8 passed, 0 failed" in capsys.readouterr().out
    suite = ET.parse(xml).getroot()
    assert suite.tag == "testsuite" and suite.get("tests") == "8"
    assert suite.get("failures") == "0" and suite.get("errors") == "0"
    names = {c.get("name") for c in suite.iter("testcase")}
    assert names == {"acda_network5", "acda_pair", "airspace_rd", "formation5", "gps_denied_pair",
                     "pursuit_pair", "scripted_swarm", "swarm_small"}  # those with [[expect]]


def test_freeze_and_pause_actions_in_both_runners(tmp_path):
    from ground.start import launch

    scn = load_scenario("swarm_small", (
        "run.duration_s=6", "run.ack_timeout_s=1.0",
        "script=[{at_s=2.0, action='freeze', sysids=[2]}, "
        "{at_s=3.0, action='pause', duration_s=1.0}]",
        "expect=[{event='vehicle_lost', sysid=2, between_s=[2.0, 2.0]}, "
        "{event='vehicle_lost', count=1}]"))
    res = launch(scn, tmp_path / "mp", show_progress=False)
    assert res.exit_code == 0, res.metrics["expectations"]
    assert res.lost == ["vehicle-2"]
    # the pause is in the script the run followed (how long it took is the wall clock's,
    # which the default suite never asserts)
    steps = schedule(scn, Keys("swarmlink"))
    assert [(k, s.pause_s, s.freeze) for k, s in sorted(steps.items())] == [
        (20, 0.0, ("vehicle-2",)), (30, 1.0, ())]
    ip = InProcessRun(scn)
    assert ip.run_all().passed
    lost = [e for e in ip.recorder.events if e["kind"] == "vehicle_lost"]
    mp = [json.loads(line) for line in (tmp_path / "mp" / "events.jsonl").read_text().splitlines()
          if '"vehicle_lost"' in line]
    assert lost == mp  # the same time and reason in both runners
