"""The router's access control on loopback (`ground.live.access`): a client with a valid
certificate can publish only under its own agent's keys and its nodes' keys, and read only
its own assignment; the plain loopback link of the launcher's own nodes is not limited.

No sleeps: what must not arrive is checked by ordering. Samples and declarations from one
session reach the router in the order they were sent, so once a later, allowed message
from the same client has arrived, an earlier one that was let through would have too.
"""

from __future__ import annotations

import json
import threading

import pytest

from comms.bus import BusConfig, ZenohBus, free_port
from comms.keys import AGENTS_ROOT, Keys, agent_alive, agent_assign
from comms.scenario import load_scenario
from ground.live.access import host_nodes, node_output_keys, router_access
from ground.live.certs import make_certs

pytestmark = pytest.mark.integration
WAIT_S = 20.0  # generous: a busy machine; the waits end as soon as the message is in


class Inbox:
    def __init__(self) -> None:
        self.keys: list[str] = []
        self.changed = threading.Condition()

    def __call__(self, key: str, _payload: bytes, _att=None) -> None:
        with self.changed:
            self.keys.append(key)
            self.changed.notify_all()

    def alive(self, key: str, alive: bool) -> None:
        if alive:
            self(key, b"")

    def wait_for(self, key: str) -> list[str]:
        with self.changed:
            assert self.changed.wait_for(lambda: key in self.keys, WAIT_S), (key, self.keys)
            return list(self.keys)


@pytest.fixture
def run(tmp_path):
    """swarm_small with agent b running vehicle 3 and agent c vehicle 4, over mutual TLS on
    loopback; its router as the launcher makes it, with a loopback TCP endpoint too."""
    certs = tmp_path / "certs"
    make_certs(certs, [], ["b", "c", "d"])  # d: a valid certificate, but no agent of the run
    tls_port, tcp_port = free_port(), free_port()
    scn = load_scenario("swarm_small", (
        f'bus.listen=["tls/127.0.0.1:{tls_port}"]', f'bus.tls.ca="{certs / "ca.pem"}"',
        f'bus.tls.cert="{certs / "router.pem"}"', f'bus.tls.key="{certs / "router.key"}"',
        'hosts.b.sysids="3"', 'hosts.c.sysids="4"'))
    keys = Keys("swarmlink/test-access")
    router = BusConfig(keys.prefix, mode="router",
                       listen=(f"tcp/127.0.0.1:{tcp_port}", f"tls/127.0.0.1:{tls_port}"),
                       tls=(scn.bus.tls.ca, scn.bus.tls.cert, scn.bus.tls.key),
                       access_control=router_access(scn, keys))

    def client(name: str | None) -> ZenohBus:
        if name is None:  # a node of the launcher's host
            return ZenohBus(BusConfig(keys.prefix, mode="client",
                                      connect=(f"tcp/127.0.0.1:{tcp_port}",)))
        tls = (str(certs / "ca.pem"), str(certs / f"{name}.pem"), str(certs / f"{name}.key"))
        return ZenohBus(BusConfig(keys.prefix, mode="client",
                                  connect=(f"tls/127.0.0.1:{tls_port}",), tls=tls))

    with ZenohBus(router) as bus:
        yield scn, keys, bus, client


def test_a_certificate_publishes_only_its_own_agents_and_nodes_keys(run):
    scn, keys, router, client = run
    heard = Inbox()
    router.subscribe(f"{keys.prefix}/**", heard)
    router.subscribe(f"{AGENTS_ROOT}/**", heard)
    with client("c") as c, client("b") as b, client("d") as d, client(None) as local:
        c_put = {k: c.publisher(k) for k in (keys.truth(3), keys.agent_status("b"),
                                             keys.truth(4), keys.ack("vehicle-3"))}
        c_put[keys.truth(3)].put(b"forged by c")  # b's vehicle
        c_put[keys.agent_status("b")].put(b"forged by c")  # b's agent status
        c_put[keys.ack("vehicle-3")].put(b"forged by c")  # b's node's ack
        c_put[keys.truth(4)].put(b"c's own vehicle")
        got = heard.wait_for(keys.truth(4))
        assert keys.truth(3) not in got and keys.agent_status("b") not in got
        assert keys.ack("vehicle-3") not in got
        b.publisher(keys.truth(3)).put(b"b's own vehicle")
        heard.wait_for(keys.truth(3))
        d.publisher(keys.truth(1)).put(b"d is no agent")
        local.publisher(keys.truth(2)).put(b"the launcher's host")  # plain loopback: allowed
        d.publisher(keys.truth(1)).put(b"d is no agent, again")
        got = heard.wait_for(keys.truth(2))
        assert keys.truth(1) not in got


def test_a_certificate_cannot_take_or_claim_another_agents_assignment(run):
    _scn, _keys, router, client = run
    tokens = Inbox()
    router.subscribe_liveliness(f"{AGENTS_ROOT}/*/alive", tokens.alive)
    with client("c") as c:
        c_heard = Inbox()
        c.subscribe(agent_assign("b"), c_heard)  # c listens for b's assignment
        c.subscribe(agent_assign("c"), c_heard)
        c.declare_token(agent_alive("b"))  # and claims to be b
        c.declare_token(agent_alive("c"))
        tokens.wait_for(agent_alive("c"))  # c's declarations are in, in the order sent
        assert agent_alive("b") not in tokens.keys
        router.publisher(agent_assign("b")).put(json.dumps({"prefix": "x"}).encode())
        router.publisher(agent_assign("c")).put(json.dumps({"prefix": "y"}).encode())
        assert c_heard.wait_for(agent_assign("c")) == [agent_assign("c")]


def test_the_allowed_keys_cover_every_key_the_agents_nodes_publish():
    """Built nodes' own output keys (not the table in `ground.live.access`), so a node
    that starts publishing on a new key fails here rather than silently on a host."""
    from comms.node import CommsNode
    from controllers.node import CompanionNode
    from vehicles.node import VehicleNode

    scn = load_scenario("acda_pair", ('bus.listen=["tcp/127.0.0.1:7447"]', 'hosts.b.sysids="2"',
                                      "hosts.b.channel=true"))
    keys = Keys("p")
    built = {"vehicle-2": VehicleNode(scn, 2, keys), "companion-2": CompanionNode(scn, 2, keys),
             "comms": CommsNode(scn, keys)}
    assert sorted(host_nodes(scn, "b")) == sorted(built)
    import zenoh

    for name, node in built.items():
        allowed = [zenoh.KeyExpr(k) for k in node_output_keys(keys, name)]
        for out in (k for ks in node.outputs.values() for k in ks):
            assert any(a.includes(zenoh.KeyExpr(out)) for a in allowed), (name, out)
