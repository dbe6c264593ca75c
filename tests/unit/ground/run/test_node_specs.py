"""Every node kind's shell on the in-memory bus: vehicles, companions and the channel under
`NodeShell`s, driven by the clock master, publish exactly what the in-process runner's
participants publish (the thin shells add nothing and lose nothing)."""

from __future__ import annotations

import pytest

from comms.bus import MemoryBus
from comms.keys import Keys
from comms.lockstep import Mode, decode_stamp
from comms.scenario import load_scenario
from comms.shell import NodeShell
from ground.live.clock import Master
from ground.run.inprocess import PREFIX, InProcessRun
from ground.run.node_specs import node_specs


@pytest.mark.parametrize("name", ["acda_pair", "airspace_rd"])  # antennas; sense-and-avoid
def test_shells_on_the_memory_bus_publish_what_the_in_process_run_does(name):
    scn = load_scenario(name, ("run.duration_s=2",))
    keys = Keys("mem")
    bus = MemoryBus()
    participants = [spec.build(keys) for spec in node_specs(scn)]
    assert {p.name.split("-")[0] for p in participants} >= {"vehicle", "comms"} | (
        {"companion"} if scn.onboard.companions else set())
    on_bus: dict[tuple[str, int], bytes] = {}

    def record(key: str, payload: bytes, att: bytes | None) -> None:
        on_bus[(key.removeprefix("mem/"), decode_stamp(att)[0])] = payload

    for p in participants:
        for keys_of_phase in p.outputs.values():
            for key in keys_of_phase:
                bus.subscribe(key, record)
    master = Master(bus, keys, {p.name: p.phases for p in participants}, dt_s=scn.run.dt_s,
                    ticks=scn.run.ticks, mode=Mode.LOCKSTEP, ack_timeout_s=5.0)
    shells = [NodeShell(bus, keys, p, input_timeout_s=5.0) for p in participants]
    for shell in shells:
        shell.join()
    stats = master.run()
    assert stats.ticks == scn.run.ticks and not master.lost
    assert sum(s.missing_inputs for s in shells) == 0

    in_process: dict[tuple[str, int], bytes] = {}
    run = InProcessRun(scn)
    run.listen(lambda key, tick, payload: in_process.__setitem__(
        (key.removeprefix(PREFIX + "/"), tick), payload))
    run.run_all()
    assert len(on_bus) == len(in_process) > 0
    assert on_bus == in_process


def test_pods_group_vehicles_and_companions_per_host_and_leave_the_rest_alone():
    """pack 3 over acda_network5 with UAVs 4-5 on host b and UAV 2's companion external:
    vehicles 1-3 and 4-5 (per host), companions 1, 3 (2 is the user's program) and 4-5;
    the channel alone; pack 1 changes nothing."""
    from ground.run.node_specs import pods

    scn = load_scenario("acda_network5", (
        "run.pack=3", 'bus.listen=["tcp/127.0.0.1:7447"]', 'hosts.b.sysids="4-5"',
        'vehicle.2.companion.external="udp:127.0.0.1:14600"'))
    got = {s.name: s.members for s in pods(scn, node_specs(scn))}
    assert got == {"comms": (), "companion-2": (),
                   "pod-vehicle-1-3": ("vehicle-1", "vehicle-2", "vehicle-3"),
                   "pod-vehicle-4-5": ("vehicle-4", "vehicle-5"),
                   "pod-companion-1-3": ("companion-1", "companion-3"),
                   "pod-companion-4-5": ("companion-4", "companion-5")}
    spec = next(s for s in pods(scn, node_specs(scn)) if s.name == "pod-vehicle-1-3")
    assert spec.args == ("--sysid", "1", "--sysid", "2", "--sysid", "3", "--pod",
                         "pod-vehicle-1-3", "--companion")
    one = load_scenario("acda_network5")
    specs = node_specs(one)
    assert pods(one, specs) is specs
