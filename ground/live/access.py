"""The launcher router's access control: each agent's certificate may publish only under its
own keys and its assigned nodes' keys (Zenoh ``access_control``, by certificate common
name).

With mutual TLS (``[bus] tls``) and ``[hosts]``, a client is who its certificate says
(`ground.live.certs` puts the agent's name in the common name), but nothing else ties
that name to what the client does: any holder of a certificate from the same CA could
declare ``swarmlink/agents/b/alive``, take ``b``'s assignment or publish ``b``'s
vehicles' truth. `access_control` closes that: by default the router denies every
message; it allows

* everything on the plain-TCP loopback link (the launcher's own nodes and tools, on
  this host);
* to a client whose certificate names agent ``a``: publishing (put, delete, liveliness
  tokens) only on ``a``'s agent keys, on the output, ack and alive keys of the nodes
  assigned to ``a`` and on the status and ack keys of its pods; subscribing and querying only
  within the run's prefix and ``a``'s own agent keys; and receiving what it subscribed to.

A certificate whose name is no agent of the run gets nothing: it connects, but its
declarations and samples are dropped by the router (the agent waits out its join
timeout). Zenoh applies the policy on the router's links (ingress: what a client sends;
egress: what the router forwards to it), so the launcher's own session is not filtered.
"""

from __future__ import annotations

import json

from comms.keys import AGENTS_ROOT, COMMS_NODE, Keys, companion_node, vehicle_node
from comms.scenario import Scenario

PUBLISH = ["put", "delete", "liveliness_token"]
READ = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query", "query",
        "reply", "declare_queryable"]
EVERYTHING = PUBLISH + READ


def node_output_keys(keys: Keys, node: str) -> list[str]:
    """The keys a node publishes on (besides its ack and alive keys), by `comms.keys`."""
    if node == COMMS_NODE:
        return [keys.uav_all("radio/rx"), keys.links]
    kind, _, sysid = node.partition("-")
    s = int(sysid)
    if kind == "vehicle":
        return [keys.fc_tx(s), keys.truth(s)]
    return [keys.fc_rx(s), keys.radio_tx(s), keys.onboard(s)]


def host_nodes(scn: Scenario, name: str) -> list[str]:
    """The nodes agent ``name`` runs (`comms.scenario.Scenario.host_of`)."""
    nodes = [n for s in scn.sysids for n in (vehicle_node(s), companion_node(s))]
    return [n for n in [*nodes, COMMS_NODE] if scn.host_of(n) == name]


def host_pods(scn: Scenario, name: str) -> list[str]:
    """The pods (``[run] pack``) agent ``name`` runs: each acks for its members and says
    which of them ended."""
    from ground.run.node_specs import host_of, node_specs, pods

    return [p.name for p in pods(scn, node_specs(scn)) if p.members and host_of(scn, p) == name]


def access_control(scn: Scenario, keys: Keys) -> dict:
    """The router's ``access_control`` section for this run (see the module docstring)."""
    rules = [{"id": "local", "permission": "allow", "flows": ["ingress", "egress"],
              "messages": EVERYTHING, "key_exprs": ["**"]}]
    subjects = [{"id": "local", "link_protocols": ["tcp"], "interfaces": ["lo"]}]
    policies = [{"rules": ["local"], "subjects": ["local"]}]
    for host in scn.hosts:
        a = host.name
        own = [f"{AGENTS_ROOT}/{a}/**", f"{keys.prefix}/agent/{a}/**"]
        publish = list(own)
        for node in host_nodes(scn, a):
            publish += [keys.ack(node), keys.alive(node), *node_output_keys(keys, node)]
        publish += [k for pod in host_pods(scn, a) for k in (keys.pod_status(pod), keys.ack(pod))]
        readable = [f"{keys.prefix}/**", f"{AGENTS_ROOT}/{a}/**"]
        rules += [{"id": f"{a}-publish", "permission": "allow", "flows": ["ingress"],
                   "messages": PUBLISH, "key_exprs": publish},
                  {"id": f"{a}-read", "permission": "allow", "flows": ["ingress", "egress"],
                   "messages": READ, "key_exprs": readable},
                  {"id": f"{a}-receive", "permission": "allow", "flows": ["egress"],
                   "messages": PUBLISH, "key_exprs": readable}]
        subjects.append({"id": f"agent-{a}", "cert_common_names": [a],
                         "link_protocols": ["tls", "quic"]})
        policies.append({"rules": [f"{a}-publish", f"{a}-read", f"{a}-receive"],
                         "subjects": [f"agent-{a}"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def router_access(scn: Scenario, keys: Keys) -> str:
    """`access_control` as the JSON `comms.bus.BusConfig` takes; "" where it does not apply
    (no mutual TLS or no agents: every client is on this host)."""
    if not (scn.bus.tls.given and scn.hosts):
        return ""
    return json.dumps(access_control(scn, keys))
