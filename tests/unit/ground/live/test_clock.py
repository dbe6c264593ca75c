"""The clock master and node shells over the in-memory bus: order, stamps, lost nodes."""

from __future__ import annotations

from comms.bus import MemoryBus
from comms.keys import Keys
from comms.lockstep import Mode, Phase
from comms.shell import NodeShell

KEYS = Keys("t")


class Producer:
    """Publishes its tick on a key in DECIDE."""

    phases = frozenset({Phase.DECIDE})
    inputs: dict = {}

    def __init__(self):
        self.name = "companion-1"
        self.outputs = {Phase.DECIDE: (KEYS.fc_rx(1),)}

    def step(self, tick, phase, t_s, inputs):
        return {KEYS.fc_rx(1): f"cmd{tick}".encode()}


class Consumer:
    """Records what it got at SENSE: the producer's output of the previous tick."""

    phases = frozenset({Phase.SENSE})

    def __init__(self):
        self.name = "vehicle-1"
        self.inputs = {KEYS.fc_rx(1): ("companion-1", Phase.DECIDE)}
        self.outputs = {Phase.SENSE: (KEYS.fc_tx(1),)}
        self.seen = []

    def step(self, tick, phase, t_s, inputs):
        self.seen.append((tick, inputs[KEYS.fc_rx(1)]))
        return {KEYS.fc_tx(1): b"tm"}


def make_master(bus, participants, ticks, **kw):
    from ground.live.clock import Master

    return Master(bus, KEYS, {p.name: p.phases for p in participants}, dt_s=0.1, ticks=ticks,
                  mode=kw.pop("mode", Mode.LOCKSTEP), ack_timeout_s=kw.pop("ack_timeout_s", 1.0),
                  **kw)


def serve(bus, participant):
    shell = NodeShell(bus, KEYS, participant, input_timeout_s=1.0)
    shell.join()  # what NodeShell.run does before its loop, without blocking this thread
    return shell


def test_each_consumer_gets_the_previous_ticks_output_in_lockstep():
    bus = MemoryBus()
    prod, cons = Producer(), Consumer()
    master = make_master(bus, [prod, cons], ticks=5)
    serve(bus, prod)
    serve(bus, cons)
    assert master.wait_joined(1.0, lambda: None) == []
    stats = master.run()
    assert stats.ticks == 5 and stats.phases == 10 and master.lost == []
    assert cons.seen == [(0, b""), (1, b"cmd0"), (2, b"cmd1"), (3, b"cmd2"), (4, b"cmd3")]


def test_a_silent_participant_is_dropped_and_the_run_goes_on():
    bus = MemoryBus()
    cons = Consumer()
    silent = Producer()  # registered with the master but never served
    lost = []
    master = make_master(bus, [silent, cons], ticks=3, ack_timeout_s=0.2,
                         on_lost=lambda name, tick, why: lost.append((name, tick)))
    serve(bus, cons)
    stats = master.run()
    assert stats.ticks == 3
    assert lost == [("companion-1", 0)]
    # the consumer was told in the clock message and stopped waiting for that input
    assert [t for t, _ in cons.seen] == [0, 1, 2]


def test_a_participant_whose_token_goes_is_dropped_at_once():
    bus = MemoryBus()
    prod, cons = Producer(), Consumer()
    lost = []
    ticks_seen = []

    def on_tick(tick):
        ticks_seen.append(tick)
        if tick == 1:  # the producer's process dies: no more clock, token gone
            bus.subscribers[:] = [s for s in bus.subscribers if s[1] != shell._on_clock]
            bus.drop_token(KEYS.alive(prod.name))

    master = make_master(bus, [prod, cons], ticks=4, ack_timeout_s=30.0, on_tick=on_tick,
                         on_lost=lambda name, tick, why: lost.append((name, tick, why)))
    shell = serve(bus, prod)
    serve(bus, cons)
    master.run()
    assert ticks_seen == [0, 1, 2, 3]
    assert lost == [("companion-1", 2, "process ended")]


def test_realtime_counts_late_acks_per_node_and_the_ticks_they_fell_in():
    """A node that misses tick 1's phase deadline (it never acks it) is counted late once,
    in tick 1; its acks of ticks 0 and 2 are in time."""
    from comms.lockstep import ClockMessage, encode_ack

    bus = MemoryBus()
    ack = bus.publisher(KEYS.ack("vehicle-1")).put

    def on_clock(_key, payload, _att):  # synchronous on the in-memory bus: in time
        msg = ClockMessage.decode(payload)
        if not msg.stop and msg.tick != 1:
            ack(encode_ack(msg.tick, msg.phase, 0))

    bus.subscribe(KEYS.clock_phase(Phase.SENSE.name), on_clock)
    bus.declare_token(KEYS.alive("vehicle-1"))
    master = make_master(bus, [Consumer()], ticks=3, mode=Mode.REALTIME, ack_timeout_s=5.0)
    stats = master.run()
    assert stats.ticks == 3 and master.lost == []
    assert dict(stats.late) == {"vehicle-1": 1}
    assert stats.late_ticks == {1}
