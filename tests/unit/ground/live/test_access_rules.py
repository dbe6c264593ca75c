"""The router's access rules for pods on agents (`ground.live.access`): each agent's
certificate may publish the status and acks of its own pods, and of no other (a forged
status would end another host's UAVs, a forged ack hide a frozen one). The rules at work
over TLS: tests/integration/test_access.py.
"""

from __future__ import annotations

from comms.keys import Keys
from comms.scenario import load_scenario
from ground.live.access import access_control, host_pods


def test_each_agent_may_publish_its_own_pods_status_only():
    scn = load_scenario("swarm_small", (
        'bus.listen=["tcp/127.0.0.1:7447"]', "run.pack=2", 'hosts.b.sysids="3-4"',
        'hosts.c.sysids="1-2"'))
    keys = Keys("p")
    assert host_pods(scn, "b") == ["pod-vehicle-3-4", "pod-companion-3-4"]
    assert host_pods(scn, "c") == ["pod-vehicle-1-2", "pod-companion-1-2"]
    rules = {r["id"]: r["key_exprs"] for r in access_control(scn, keys)["rules"]}
    assert keys.pod_status("pod-vehicle-3-4") in rules["b-publish"]
    assert keys.pod_status("pod-companion-3-4") in rules["b-publish"]
    assert keys.ack("pod-companion-3-4") in rules["b-publish"]  # its one ack for the members
    assert not any("/pod/" in k and "-1-2" in k for k in rules["b-publish"])
    assert keys.pod_status("pod-vehicle-1-2") in rules["c-publish"]
    unpacked = load_scenario("swarm_small", ('bus.listen=["tcp/127.0.0.1:7447"]',
                                             'hosts.b.sysids="3-4"'))
    assert host_pods(unpacked, "b") == []
