"""The lockstep protocol's pieces without a bus: clock messages, the inbox, awaited stamps."""

from __future__ import annotations

import threading

from comms.keys import Keys
from comms.lockstep import ClockMessage, Inbox, Mode, Phase, encode_stamp
from comms.shell import NodeShell

NEVER = threading.Event()


def test_clock_messages_round_trip_with_and_without_lost_nodes_and_loose_payloads():
    plain = ClockMessage(7, Phase.CHANNEL, 0.7, Mode.REALTIME)
    full = ClockMessage(8, Phase.DECIDE, 0.8, Mode.LOCKSTEP, stop=True, lost=("uav-3",),
                        loose=(("p/uav/1/fc/rx", 2),))
    for msg in (plain, full):
        got = ClockMessage.decode(msg.encode())
        assert got == msg
        assert type(got.phase) is Phase and type(got.mode) is Mode and type(got.stop) is bool


def test_take_waits_for_a_stamped_input_sent_from_another_thread():
    inbox = Inbox()
    wanted = {"a": (3, Phase.SENSE)}
    assert not inbox.has(wanted)
    later = threading.Timer(0.05, inbox.add, ("a", b"late", encode_stamp(3, Phase.SENSE)))
    later.start()
    inputs, absent = inbox.take(wanted, 60.0, True, NEVER)  # absent would name "a" on timeout
    assert (inputs, absent) == ({"a": b"late"}, [])


def test_an_input_that_never_comes_is_reported_after_the_timeout():
    inbox = Inbox()
    inbox.add("a", b"old", encode_stamp(2, Phase.SENSE))  # the wrong tick
    inputs, absent = inbox.take({"a": (3, Phase.SENSE), "b": None}, 0.05, True, NEVER)
    assert inputs == {"a": b"", "b": b""}
    assert absent == ["a"]


def test_unstamped_payloads_are_appended_and_counted_when_the_clock_says_how_many():
    inbox = Inbox()
    inbox.add("a", b"stamped", encode_stamp(1, Phase.SENSE))
    inbox.add("a", b"+one", None)
    assert not inbox.has({"a": (1, Phase.SENSE)}, {"a": 2})
    assert inbox.has({"a": (1, Phase.SENSE)}, {"a": 1})
    threading.Timer(0.05, inbox.add, ("a", b"+two", None)).start()
    inputs, absent = inbox.take({"a": (1, Phase.SENSE)}, 5.0, True, NEVER, {"a": 2})
    assert (inputs, absent) == ({"a": b"stamped+one+two"}, [])


def test_keys_taken_as_they_come_are_never_awaited():
    inbox = Inbox()
    assert inbox.has({"cmd": None})
    assert inbox.take({"cmd": None}, 5.0, True, NEVER) == ({"cmd": b""}, [])
    inbox.add("cmd", b"x", None)
    inbox.add("cmd", b"y", None)
    assert inbox.take({"cmd": None}, 5.0, True, NEVER) == ({"cmd": b"xy"}, [])


def test_inputs_of_ticks_already_handled_are_forgotten():
    inbox = Inbox()
    for tick in (1, 2, 5):
        inbox.add("a", b"%d" % tick, encode_stamp(tick, Phase.SENSE))
    assert inbox.take({"a": (5, Phase.SENSE)}, 1.0, True, NEVER) == ({"a": b"5"}, [])
    inputs, absent = inbox.take({"a": (2, Phase.SENSE)}, 0.01, True, NEVER)
    assert (inputs, absent) == ({"a": b""}, ["a"])  # tick 2 was older than tick 5


def test_realtime_takes_everything_that_arrived_in_stamp_order_without_waiting():
    inbox = Inbox()
    inbox.add("a", b"4", encode_stamp(4, Phase.SENSE))
    inbox.add("a", b"3", encode_stamp(3, Phase.SENSE))
    inbox.add("b", b"other", encode_stamp(3, Phase.SENSE))
    inputs, absent = inbox.take({"a": (9, Phase.SENSE)}, 5.0, False, NEVER)
    assert (inputs, absent) == ({"a": b"34"}, [])


def test_realtime_leaves_a_later_ticks_inputs_for_its_own_step():
    """A participant behind the clock (its queue holds ticks 3, 4, 5) finds its producer's
    frames of ticks 3 to 5 already there: each step takes its own tick's (and any late
    ones'), so no step goes without while another takes three."""
    inbox = Inbox()
    for tick in (2, 3, 4, 5):
        inbox.add("a", b"%d" % tick, encode_stamp(tick, Phase.SENSE))
    steps = [inbox.take({"a": (tick, Phase.SENSE)}, 5.0, False, NEVER)[0]["a"]
             for tick in (3, 4, 5, 6)]
    assert steps == [b"23", b"4", b"5", b""]


class Consumer:
    name = "c"
    phases = frozenset({Phase.CHANNEL})
    outputs: dict = {}

    def __init__(self, keys: Keys) -> None:
        self.inputs = {"early": ("p1", Phase.SENSE), "late": ("p3", Phase.DECIDE),
                       "gcs": ("g", None)}

    def step(self, tick, phase, t_s, inputs):
        return {}


def test_the_stamps_awaited_follow_the_producers_phase_and_skip_lost_producers():
    shell = NodeShell(None, Keys("t"), Consumer(Keys("t")))
    at = ClockMessage(4, Phase.CHANNEL, 0.4)
    assert shell._wanted(at) == {"early": (4, Phase.SENSE), "late": (3, Phase.DECIDE),
                                 "gcs": None}
    assert shell._wanted(at._replace(tick=0)) == {"early": (0, Phase.SENSE), "late": None,
                                                  "gcs": None}
    assert shell._wanted(at._replace(lost=("p1",))) == {"early": None,
                                                        "late": (3, Phase.DECIDE), "gcs": None}
    assert shell._loose(at._replace(loose=(("gcs", 2), ("elsewhere", 1)))) == {"gcs": 2}


def test_a_pods_ack_names_each_member_it_stepped_with_its_step_time():
    from comms.lockstep import decode_acks, encode_ack, encode_pod_ack

    payload = encode_pod_ack(7, Phase.DECIDE, [("companion-1", 900), ("companion-3", 1200)])
    assert decode_acks("pod-companion-1-3", payload) == (
        7, Phase.DECIDE, [("companion-1", 900), ("companion-3", 1200)])
    assert decode_acks("vehicle-2", encode_ack(7, Phase.SENSE, 55)) == (
        7, Phase.SENSE, [("vehicle-2", 55)])  # a node's own ack: itself
    assert decode_acks("pod-x", encode_ack(7, Phase.SENSE, 0) + b"\xff\xfe") is None
    assert decode_acks("pod-x", encode_ack(7, Phase.SENSE, 0) + b"a=b") is None
    assert decode_acks("x", b"\x01") is None
