"""Which processes a scenario needs, how to start each, and how to build its logic in-process.

One list serves both runners: the launcher spawns ``python -m <module> <args>``
for each `NodeSpec`; the in-process runner calls ``build(keys)`` to get the
same participant object the process would run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from comms.keys import Keys, vehicle_node
from comms.lockstep import Participant
from comms.scenario import Scenario


@dataclass(frozen=True)
class NodeSpec:
    name: str
    module: str
    args: tuple[str, ...]
    build: Callable[[Keys], Participant]
    sysid: int | None = None  # the vehicle this node belongs to, if any


def node_specs(scn: Scenario) -> list[NodeSpec]:
    from vehicles.node import VehicleNode

    specs = []
    for sysid in scn.sysids:
        specs.append(NodeSpec(
            name=vehicle_node(sysid), module="vehicles.node", args=("--sysid", str(sysid)),
            build=lambda keys, s=sysid: VehicleNode(scn, s, keys), sysid=sysid))
    return specs
