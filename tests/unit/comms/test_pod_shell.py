"""A pod's shell (`comms.shell.NodeShell` with members) on the in-memory bus, driven by the
clock master: the outputs of one shell per node, and each member supervised on its own
(`ground.live.pods`: a kill ends one member, a freeze stops one, a failing step ends one).
"""

from __future__ import annotations

import json
import signal

from comms.bus import MemoryBus
from comms.keys import Keys, companion_node, vehicle_node
from comms.lockstep import Mode, decode_stamp
from comms.scenario import load_scenario
from comms.shell import NodeShell
from ground.live.clock import Master
from ground.live.pods import PodLink, PodMember
from ground.run.node_specs import node_specs, pods

KEYS = Keys("mem")


class Running:
    """A pod process that has not exited (what `PodLink` polls)."""

    def poll(self):
        return None


def run(scn, grouped: bool, before_tick=lambda tick, bus: None):
    """The scenario's nodes on a memory bus, in pods (vehicles, companions) or one shell each;
    what they published by (key, tick), the master, the shells."""
    bus = MemoryBus()
    participants = {spec.name: spec.build(KEYS) for spec in node_specs(scn)}
    published: dict[tuple[str, int], bytes] = {}
    for p in participants.values():
        for keys_of_phase in p.outputs.values():
            for key in keys_of_phase:
                bus.subscribe(key, lambda k, payload, att: published.__setitem__(
                    (k, decode_stamp(att)[0]), payload))
    groups = [[n] for n in participants]
    names = [None] * len(groups)
    if grouped:
        specs = pods(scn, node_specs(scn))
        groups = [list(s.members) or [s.name] for s in specs]
        names = [s.name if s.members else None for s in specs]
    shells = [NodeShell(bus, KEYS, [participants[n] for n in g], input_timeout_s=5.0, pod=pod)
              for g, pod in zip(groups, names, strict=True)]
    master = Master(bus, KEYS, {p.name: p.phases for p in participants.values()},
                    dt_s=scn.run.dt_s, ticks=scn.run.ticks, mode=Mode.LOCKSTEP,
                    ack_timeout_s=0.5, before_tick=lambda tick: before_tick(tick, bus) or {})
    for shell in shells:
        shell.join()
    master.run()
    return published, master, {s.name: s for s in shells}


def test_pods_publish_what_one_shell_per_node_does():
    scn = load_scenario("acda_network5", ("run.duration_s=1.5", "run.pack=2"))
    assert [s.name for s in pods(scn, node_specs(scn)) if s.members] == [
        "pod-vehicle-1-2", "pod-vehicle-3-4", "pod-companion-1-2", "pod-companion-3-4"]
    alone, _, _ = run(scn, grouped=False)
    packed, master, shells = run(scn, grouped=True)
    assert packed == alone and len(packed) > 0 and not master.lost
    assert set(shells) == {"pod-vehicle-1-2", "pod-vehicle-3-4", "pod-companion-1-2",
                           "pod-companion-3-4", "vehicle-5", "companion-5", "comms"}


def test_a_killed_member_ends_alone_and_a_frozen_one_stops_acking():
    scn = load_scenario("acda_network5", ("run.duration_s=1.0", "run.pack=2"))
    status: list[dict] = []
    members = {}

    def before_tick(tick, bus):
        if tick == 0:
            bus.subscribe(KEYS.pod_status("pod-vehicle-1-2"),
                          lambda k, payload, att: status.append(json.loads(payload)))
            for pod in ("pod-vehicle-1-2", "pod-companion-3-4"):
                link = PodLink(bus, KEYS, pod, Running())
                for m in pods_members[pod]:
                    members[m] = PodMember(link, m)
        if tick == 3:
            members[vehicle_node(2)].send_signal(signal.SIGKILL)  # confirmed on return
            assert members[vehicle_node(2)].poll() == -signal.SIGKILL
            assert members[vehicle_node(1)].poll() is None
        if tick == 5:
            members[companion_node(4)].freeze()

    pods_members = {s.name: s.members for s in pods(scn, node_specs(scn)) if s.members}
    published, master, shells = run(scn, grouped=True, before_tick=before_tick)
    assert master.lost == [vehicle_node(2), companion_node(4)]
    ticks = {k: max(t for key, t in published if key == k) for k, _ in published}
    assert ticks[KEYS.truth(2)] == 2  # nothing from tick 3 on
    assert ticks[KEYS.truth(1)] == ticks[KEYS.fc_rx(3)] == scn.run.ticks - 1  # the others
    assert ticks[KEYS.fc_rx(4)] == 4  # frozen before tick 5
    assert status[-1] == {"ended": {vehicle_node(2): -signal.SIGKILL}, "frozen": []}
    assert shells["pod-vehicle-1-2"].ended == {vehicle_node(2): -signal.SIGKILL}
    assert shells["pod-companion-3-4"].frozen == {companion_node(4)}


class Fails:
    """A participant whose step raises at tick 2."""

    def __init__(self, inner):
        self.inner, self.name = inner, inner.name
        self.phases, self.inputs, self.outputs = inner.phases, inner.inputs, inner.outputs

    def step(self, tick, phase, t_s, inputs):
        if tick == 2:
            raise ValueError("bad tick")
        return self.inner.step(tick, phase, t_s, inputs)


def test_a_member_whose_step_raises_ends_with_code_1_and_the_pod_goes_on():
    scn = load_scenario("swarm_small", ("run.duration_s=0.6", "onboard.companions=false"))
    bus = MemoryBus()
    a, b = (spec.build(KEYS) for spec in node_specs(scn)[:2])
    shell = NodeShell(bus, KEYS, [Fails(a), b], input_timeout_s=1.0, pod="pod-vehicle-1-2")
    status: list[dict] = []
    bus.subscribe(KEYS.pod_status("pod-vehicle-1-2"),
                  lambda k, payload, att: status.append(json.loads(payload)))
    master = Master(bus, KEYS, {a.name: a.phases, b.name: b.phases}, dt_s=scn.run.dt_s,
                    ticks=scn.run.ticks, mode=Mode.LOCKSTEP, ack_timeout_s=0.5)
    shell.join()
    master.run()
    assert master.lost == [a.name] and not shell.stop.is_set()
    assert status == [{"ended": {a.name: 1}, "frozen": []}]
    assert shell.failures == {a.name: "builtins.ValueError: bad tick"}
    assert KEYS.alive(a.name) not in bus.tokens and KEYS.alive(b.name) in bus.tokens
    assert shell.steps == scn.run.ticks  # the other member stepped every tick


def test_a_step_that_fails_once_the_node_is_stopping_is_abandoned_not_failed(caplog):
    """The launcher gone, the session closes under a step still running on Zenoh's thread:
    its put raises. That is the stop, not a failure: the exit code stays 0 (a step that
    fails before the stop is a failure, as above)."""
    scn = load_scenario("swarm_small", ("run.duration_s=0.6", "onboard.companions=false"))
    shell = NodeShell(MemoryBus(), KEYS, node_specs(scn)[0].build(KEYS), input_timeout_s=1.0)
    caplog.set_level("INFO")
    shell.stop.set()
    shell._fail(shell.name, RuntimeError("session closed"))
    assert shell.failures == {}
    assert "vehicle-1: step abandoned at stop (RuntimeError: session closed)" in caplog.text
    shell.stop.clear()
    shell._fail(shell.name, RuntimeError("bad"))
    assert shell.failures == {shell.name: "builtins.RuntimeError: bad"} and shell.stop.is_set()


def test_a_signal_a_stopped_pod_never_confirms_is_logged_and_the_run_goes_on(caplog):
    """A pod process stopped as a whole (SIGSTOP from outside) cannot confirm a member's kill:
    the launcher says so and goes on (the clock loses the members by their ack timeout)."""
    link = PodLink(MemoryBus(), KEYS, "pod-vehicle-1-2", Running())  # nobody answers
    link.confirm_s = 0.05
    PodMember(link, vehicle_node(1)).send_signal(signal.SIGKILL)
    assert "pod pod-vehicle-1-2 did not confirm kill of vehicle-1 within 0.05 s" in caplog.text
    assert PodMember(link, vehicle_node(1)).poll() is None


class Between(Fails):
    """A participant that records each ``between_ticks`` call after the step of its tick,
    and whose ``between_ticks`` raises after ``fail_at`` (None: never)."""

    def __init__(self, inner, acks: list, fail_at: int | None = None):
        super().__init__(inner)
        self.acks, self.fail_at, self.calls, self.tick = acks, fail_at, [], None

    def step(self, tick, phase, t_s, inputs):
        self.tick = tick
        return self.inner.step(tick, phase, t_s, inputs)

    def between_ticks(self):
        self.calls.append((self.tick, len(self.acks)))  # with how many acks were out by then
        if self.tick == self.fail_at:
            raise ValueError("bad fit")


def test_between_ticks_runs_after_each_step_s_ack_and_a_failure_there_ends_its_member():
    scn = load_scenario("swarm_small", ("run.duration_s=0.6", "onboard.companions=false"))
    bus = MemoryBus()
    acks: list = []
    bus.subscribe(KEYS.ack_all, lambda k, payload, att: acks.append(payload))
    a, b = (spec.build(KEYS) for spec in node_specs(scn)[:2])
    a, b = Between(a, acks), Between(b, acks, fail_at=2)
    shell = NodeShell(bus, KEYS, [a, b], input_timeout_s=1.0, pod="pod-vehicle-1-2")
    master = Master(bus, KEYS, {a.name: a.phases, b.name: b.phases}, dt_s=scn.run.dt_s,
                    ticks=scn.run.ticks, mode=Mode.LOCKSTEP, ack_timeout_s=0.5)
    shell.join()
    master.run()
    # every tick's call came once its ack was out (the pod's one ack per phase it stepped)
    assert [t for t, _ in a.calls] == list(range(scn.run.ticks))
    assert all(n >= 1 + t for t, n in a.calls)
    assert [t for t, _ in b.calls] == [0, 1, 2]  # its own failure ended it, after tick 2
    assert master.lost == [b.name] and shell.failures == {b.name: "builtins.ValueError: bad fit"}
