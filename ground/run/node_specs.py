"""Which processes a scenario needs, how to start each, and how to build its logic in-process.

One list serves both runners: the launcher spawns ``python -m <module> <args>``
for each `NodeSpec`; the in-process runner calls ``build(keys)`` to get the
same participant object the process would run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from comms.keys import COMMS_NODE, Keys, companion_node, vehicle_node
from comms.lockstep import Participant, Phase
from comms.scenario import Scenario

#: the node modules the fork server imports once, before any fork; the Rerun recorder's
#: rerun stays out (only it needs it)
PRELOAD = ("vehicles.node", "controllers.node", "comms.node")


@dataclass(frozen=True)
class NodeSpec:
    name: str
    module: str
    args: tuple[str, ...]
    build: Callable[[Keys], Participant] | None  # None: not a lockstep participant
    phases: frozenset[Phase] = frozenset()  # the phases it acts in (read without building)


def node_specs(scn: Scenario) -> list[NodeSpec]:
    """Vehicles always; with ``onboard.companions``, one companion per UAV and the channel."""
    from vehicles.node import VehicleNode  # the others only when needed (the companion
    #                                        imports numba and its kernels)

    onboard = scn.onboard.companions
    specs = []
    for sysid in scn.sysids:
        specs.append(NodeSpec(
            name=vehicle_node(sysid), module="vehicles.node",
            args=("--sysid", str(sysid), *(("--companion",) if onboard else ())),
            build=lambda keys, s=sysid: VehicleNode(scn, s, keys, has_companion=onboard),
            phases=VehicleNode.phases))
    if onboard:
        from comms.node import CommsNode
        from controllers.node import CompanionNode

        specs.append(NodeSpec(name=COMMS_NODE, module="comms.node", args=(),
                              build=lambda keys: CommsNode(scn, keys), phases=CommsNode.phases))
        for sysid in scn.sysids:
            external = scn.vehicle(sysid).external_companion
            if external:  # the user's program over MAVLink (`controllers.external`)
                specs.append(NodeSpec(
                    name=companion_node(sysid), module="controllers.node",
                    args=("--sysid", str(sysid), "--external", external),
                    build=lambda keys, s=sysid, e=external: external_companion(scn, s, keys, e),
                    phases=CompanionNode.phases))
                continue
            specs.append(NodeSpec(
                name=companion_node(sysid), module="controllers.node",
                args=("--sysid", str(sysid)),
                build=lambda keys, s=sysid: CompanionNode(scn, s, keys),
                phases=CompanionNode.phases))
    return specs


def external_companion(scn: Scenario, sysid: int, keys: Keys, endpoint: str):
    """The participant that stands for the user's program, once the program has answered
    (within the join timeout: else a `ground.GroundError` naming the endpoint)."""
    from controllers.external import NoProgram, connect
    from ground import GroundError

    try:
        return connect(scn, sysid, keys, endpoint)
    except NoProgram as exc:
        raise GroundError(str(exc)) from None
