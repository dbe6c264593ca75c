"""Which processes a scenario needs, how to start each, and how to build its logic in-process.

One list serves both runners: the launcher spawns ``python -m <module> <args>``
for each `NodeSpec`; the in-process runner calls ``build(keys)`` to get the
same participant object the process would run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from comms.keys import COMMS_NODE, Keys, companion_node, pod_node, vehicle_node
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
    build: Callable[[Keys], Participant] | None  # None: not a lockstep participant (or a pod)
    phases: frozenset[Phase] = frozenset()  # the phases it acts in (read without building)
    members: tuple[str, ...] = ()  # a pod's: the nodes it hosts (`pods`)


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


def pods(scn: Scenario, specs: list[NodeSpec]) -> list[NodeSpec]:
    """The processes to start for ``specs``: with ``[run] pack = K`` > 1, the vehicles in pods
    of up to K, and so the companions (not an external one), per host, in sysid order; the
    channel (and external companions) a process each. K = 1: ``specs`` as they are."""
    if scn.run.pack == 1:
        return specs
    out: list[NodeSpec] = []
    groups: dict[tuple[str, str | None], list[NodeSpec]] = {}
    for spec in specs:
        packable = spec.module in ("vehicles.node", "controllers.node") \
            and "--external" not in spec.args
        if packable:
            groups.setdefault((spec.module, scn.host_of(spec.name)), []).append(spec)
        else:
            out.append(spec)
    for (module, _host), members in groups.items():
        for i in range(0, len(members), scn.run.pack):
            chunk = members[i:i + scn.run.pack]
            if len(chunk) == 1:
                out.append(chunk[0])
                continue
            sysids = [int(m.args[m.args.index("--sysid") + 1]) for m in chunk]
            name = pod_node(chunk[0].name.split("-")[0], sysids)
            flags = chunk[0].args[2:]  # what follows "--sysid N": the same for every member
            args = (*(a for s in sysids for a in ("--sysid", str(s))), "--pod", name, *flags)
            out.append(NodeSpec(name=name, module=module, args=args, build=None,
                                phases=chunk[0].phases, members=tuple(m.name for m in chunk)))
    return out


def host_of(scn: Scenario, spec: NodeSpec) -> str | None:
    """The ``[hosts]`` entry that runs ``spec`` (a pod: its members'), None for this host."""
    return scn.host_of(spec.members[0] if spec.members else spec.name)


def external_companion(scn: Scenario, sysid: int, keys: Keys, endpoint: str):
    """The participant that stands for the user's program, once the program has answered
    (within the join timeout: else a `ground.GroundError` naming the endpoint)."""
    from controllers.external import NoProgram, connect
    from ground import GroundError

    try:
        return connect(scn, sysid, keys, endpoint)
    except NoProgram as exc:
        raise GroundError(str(exc)) from None
