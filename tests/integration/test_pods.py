"""Pods (``[run] pack``): several UAVs' nodes in one process give the run of one process each.

Parity is byte for byte (truth.csv) against the in-process runner (which the unpacked run
equals), with a scripted kill of a vehicle and a freeze of a companion inside pods; supervision is
per UAV: a pod process killed loses each of its members with its own event, and a member
whose step raises ends alone while the pod's others fly on.
"""

from __future__ import annotations

import json
import signal

import pytest

from comms.scenario import load_scenario
from ground.live.launcher import LiveRun
from ground.start import launch, run_inprocess

pytestmark = pytest.mark.integration

SCRIPT = ("run.duration_s=5", "run.ack_timeout_s=1.0", "run.record=false",
          "script=[{at_s=2.0, action='kill', sysids=[3]}, "
          "{at_s=3.0, action='freeze', node='companion-4'}]", "expect=[]")


def events(out) -> list[dict]:
    return [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]


def lost(out) -> list[tuple]:
    return [(e["kind"], e.get("node", e.get("sysid")), e["t_s"], e.get("reason"))
            for e in events(out) if e["kind"] in ("vehicle_lost", "node_lost", "node_crashed")]


def test_packed_runs_give_the_unpacked_truth_with_a_kill_and_a_freeze_inside_pods(tmp_path):
    """acda_network5 (five UAVs with companions): pack 3 puts vehicles 1-3 and 4-5 in two
    pods, and so the companions; vehicle 3 (in the first) is killed at 2 s, companion 4
    (in the second) frozen at 3 s. The same truth and the same losses (times and
    reasons) as the in-process runner, which the unpacked run equals (test_scripted, the
    digests); the pods' other members go on to the end."""
    res = launch(load_scenario("acda_network5", (*SCRIPT, "run.pack=3")), tmp_path / "pack3",
                 show_progress=False)
    assert res.exit_code == 0, res.metrics
    run_inprocess(load_scenario("acda_network5", SCRIPT), tmp_path / "inprocess")
    assert (tmp_path / "pack3" / "truth.csv").read_bytes() == \
        (tmp_path / "inprocess" / "truth.csv").read_bytes()
    assert lost(tmp_path / "pack3") == lost(tmp_path / "inprocess") == [
        ("vehicle_lost", 3, 2.0, "process ended"),
        ("node_lost", "companion-4", 3.0, "no ack within 1 s")]
    assert sorted(res.lost) == ["companion-4", "vehicle-3"]
    logs = tmp_path / "pack3" / "logs"
    assert (logs / "pod-vehicle-1-3.log").exists() and (logs / "pod-companion-4-5.log").exists()
    assert "vehicle-3 joined, in pod pod-vehicle-1-3" in (logs / "vehicle-3.log").read_text()
    assert "signal kill" in (logs / "vehicle-3.log").read_text()  # in its own log only
    assert "signal kill" not in (logs / "vehicle-1.log").read_text()
    after = (logs / "companion-5.log").read_text()  # its pod's frozen member did not hold it
    assert "companion-5 after 50 ticks" in after


def test_a_killed_pod_process_loses_each_of_its_uavs_with_its_own_event(tmp_path):
    scn = load_scenario("swarm_small", ("run.duration_s=4", "run.record=false", "expect=[]",
                                        "run.pack=2"))
    killed = {}

    def on_tick(tick, children):
        if tick == 10 and not killed:
            pod = next(n for n in children.pods if n.startswith("pod-vehicle-1-"))
            killed[pod] = children.pods[pod]
            children.pods[pod].send_signal(signal.SIGKILL)

    with LiveRun(scn, tmp_path / "o", show_progress=False, on_tick=on_tick) as run:
        run.run_all()
    (pod,) = killed
    members = [f"vehicle-{s}" for s in (1, 2)]
    assert pod == "pod-vehicle-1-2"
    assert sorted(run.result.lost) == members
    lost_events = [e for e in events(tmp_path / "o") if e["kind"] == "vehicle_lost"]
    assert sorted(e["sysid"] for e in lost_events) == [1, 2]
    assert all(e["t_s"] == pytest.approx(1.1) for e in lost_events)  # the next tick's
    others = {s: m for s, m in run.result.metrics["vehicles"].items() if s not in ("1", "2")}
    assert others and not any(m["lost"] for m in others.values())


def test_a_member_whose_step_raises_ends_alone_and_the_run_names_it(tmp_path):
    scn = load_scenario("acda_pair", (
        "run.duration_s=3", "run.pack=2", "run.record=false", "expect=[]",
        'vehicle.1.onboard.apps=["tests.helpers.apps:RaisesInStep"]'))
    result = launch(scn, tmp_path / "o", show_progress=False)
    assert result.exit_code == 1  # a crash fails the run, packed or not
    crashed = [e for e in events(tmp_path / "o") if e["kind"] == "node_crashed"]
    assert [e["node"] for e in crashed] == ["companion-1"]
    assert "app tests.helpers.apps:RaisesInStep (app): step raised ZeroDivisionError" \
        in crashed[0]["error"]
    logs = tmp_path / "o" / "logs"
    assert "companion-2 after 30 ticks" in (logs / "companion-2.log").read_text()
    assert "ZeroDivisionError" not in (logs / "companion-2.log").read_text()


def test_a_pods_one_ack_gives_each_member_its_step_time_plot(tmp_path):
    """A pod acks once a phase for its members (`comms.lockstep.encode_pod_ack`); the
    recording still plots each member's step time, every tick."""
    from tests.integration.test_recording import read_by_tick

    res = launch(load_scenario("acda_pair", ("run.duration_s=2", "run.pack=2", "expect=[]")),
                 tmp_path / "o", show_progress=False)
    assert res.exit_code == 0, res.metrics
    table = read_by_tick(tmp_path / "o" / "run.rrd")
    for node in ("vehicle-1", "vehicle-2", "companion-1", "companion-2"):
        column = table.column(f"/plots/nodes/{node}/step_ms:Scalars:scalars")
        assert column.null_count == 0 and len(column) == res.metrics["ticks"], node


@pytest.mark.slow  # four runs of 32 UAVs: 27 s (make test-slow)
def test_the_32_uav_ring_gives_one_truth_at_pack_1_4_and_16_and_in_process(tmp_path):
    """The issue's parity case: the 32-UAV ring (two mpcm_pi antennas per UAV, fusion),
    UAV 7 killed at 2 s, recording on."""
    import tomli_w

    from comms.scenario.generate import ring

    doc = ring(32, duration_s=5.0)
    doc["script"] = [{"at_s": 2.0, "action": "kill", "sysids": [7]}]
    path = tmp_path / "ring32.toml"
    path.write_text(tomli_w.dumps(doc))
    for pack in (1, 4, 16):
        res = launch(load_scenario(str(path), (f"run.pack={pack}",)), tmp_path / f"p{pack}",
                     show_progress=False)
        assert res.exit_code == 0 and res.lost == ["vehicle-7"], res.metrics
    run_inprocess(load_scenario(str(path)), tmp_path / "inprocess")
    truth = {d: (tmp_path / d / "truth.csv").read_bytes() for d in ("p1", "p4", "p16",
                                                                    "inprocess")}
    assert len(set(truth.values())) == 1
    assert lost(tmp_path / "p16") == lost(tmp_path / "p1")
