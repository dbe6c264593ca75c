"""The lockstep protocol: phases, clock messages, stamps, and which inputs a step waits for.

`comms.shell.NodeShell` runs a participant over a bus by these rules.

Each tick k has up to three phases, run in order; only phases with
participants are run:

1. ``SENSE``: vehicles apply the commands of tick k-1, integrate from t_{k-1}
   to t_k (nothing to integrate at k = 0) and publish telemetry and truth for
   t_k;
2. ``CHANNEL``: the comms model delivers frames and RSSI for t_k;
3. ``DECIDE``: companions publish commands computed from data of t_k.

(The "act" and "sense" phases of docs/architecture.md are one phase here: acting on tick
k-1's commands and sensing at t_k have no participant in between.)

The master publishes a `ClockMessage` for each phase and waits for one ack per
participant of that phase. Every stamped payload carries ``(tick, phase)`` in
its attachment. A participant acting at ``(k, p)`` expects, for each input key,
the payload produced at ``expected_stamp``: tick k when the producer's phase
comes before p, else tick k-1. It waits for all of them (lockstep) and
processes them sorted by key, so runs are deterministic under any load.
"""

from __future__ import annotations

import enum
import json
import logging
import struct
import threading
import time
from collections.abc import Iterable, Mapping
from typing import NamedTuple, Protocol

log = logging.getLogger(__name__)


MASTER_NODE = "ground"  # the launcher's node name on the bus


class Phase(enum.IntEnum):
    SENSE = 0
    CHANNEL = 1
    DECIDE = 2


class Mode(enum.IntEnum):
    LOCKSTEP = 0
    REALTIME = 1


#: by value: indexing is ten times cheaper than calling the enum, and it runs per message
_PHASES = tuple(Phase)
_MODES = tuple(Mode)

_CLOCK = struct.Struct("<IBBBd")  # tick, phase, mode, stop, t_s
_STAMP = struct.Struct("<IB")


class ClockMessage(NamedTuple):
    """One phase start, or the stop signal. ``lost`` names the nodes dropped so far;
    ``loose`` counts the unstamped payloads (scripted commands) the launcher sent
    to a key just before this tick, which its subscriber must have before it steps.

    A NamedTuple rather than a frozen dataclass: every node decodes one per phase.
    """

    tick: int
    phase: Phase
    t_s: float
    mode: Mode = Mode.LOCKSTEP
    stop: bool = False
    lost: tuple[str, ...] = ()
    loose: tuple[tuple[str, int], ...] = ()

    def encode(self) -> bytes:
        head = _CLOCK.pack(self.tick, int(self.phase), int(self.mode), int(self.stop), self.t_s)
        if not self.lost and not self.loose:
            return head
        return head + json.dumps([list(self.lost), [list(kv) for kv in self.loose]]).encode()

    @staticmethod
    def decode(payload: bytes) -> ClockMessage:
        tick, phase, mode, stop, t_s = _CLOCK.unpack_from(payload)
        if len(payload) == _CLOCK.size:  # the usual case: nobody lost, no loose payloads
            # tuple.__new__ is what the NamedTuple's own (Python-level) __new__ calls
            return tuple.__new__(ClockMessage, (tick, _PHASES[phase], t_s, _MODES[mode],
                                                stop != 0, (), ()))
        lost, loose = json.loads(payload[_CLOCK.size:])
        return ClockMessage(tick, _PHASES[phase], t_s, _MODES[mode], stop != 0, tuple(lost),
                            tuple((k, int(n)) for k, n in loose))


def encode_stamp(tick: int, phase: Phase) -> bytes:
    return _STAMP.pack(tick, phase)  # an IntEnum packs as its value


_ACK = struct.Struct("<IBI")  # tick, phase, step time (us): what a node acks


def encode_ack(tick: int, phase: Phase, step_us: int) -> bytes:
    return _ACK.pack(tick, phase, step_us)


def encode_pod_ack(tick: int, phase: Phase, steps: list[tuple[str, int]]) -> bytes:
    """A pod's one ack for the members it stepped: the node ack (its step time the sum),
    then ``member=step_us`` for each, ``;``-separated (node names hold no ``;`` or ``=``)."""
    return _ACK.pack(tick, phase, min(2**32 - 1, sum(us for _, us in steps))) + \
        ";".join(f"{name}={us}" for name, us in steps).encode()


def decode_ack(payload: bytes) -> tuple[int, Phase, int] | None:
    """(tick, phase, step_us) of an ack; a bare stamp (no step time) gives step_us 0."""
    if len(payload) >= _ACK.size:
        tick, phase, step_us = _ACK.unpack_from(payload)
        return tick, _PHASES[phase], step_us
    stamp = decode_stamp(payload)
    return None if stamp is None else (stamp[0], stamp[1], 0)


def decode_acks(node: str, payload: bytes) -> tuple[int, Phase, list[tuple[str, int]]] | None:
    """(tick, phase, [(node, step_us), ...]) of an ack on ``<prefix>/ack/<node>``: the node
    itself, or a pod's members (`encode_pod_ack`); None for a payload that is neither."""
    ack = decode_ack(payload)
    if ack is None:
        return None
    if len(payload) <= _ACK.size:
        return ack[0], ack[1], [(node, ack[2])]
    try:
        steps = [(name, int(us)) for name, _, us in (
            item.partition("=") for item in payload[_ACK.size:].decode().split(";"))]
    except (UnicodeDecodeError, ValueError):
        return None
    return ack[0], ack[1], steps


def decode_stamp(attachment: bytes | None) -> tuple[int, Phase] | None:
    if attachment is None or len(attachment) != _STAMP.size:
        return None
    tick, phase = _STAMP.unpack(attachment)
    return tick, _PHASES[phase]


def expected_stamp(tick: int, phase: Phase, producer_phase: Phase) -> tuple[int, Phase] | None:
    """The stamp of the input a participant acting at (tick, phase) waits for, or None."""
    source_tick = tick if producer_phase < phase else tick - 1
    if source_tick < 0:
        return None
    return source_tick, producer_phase


NO_LOOSE: Mapping[str, int] = {}  # shared, never written: no loose payloads awaited


class InputPlan:
    """Which stamped payload a participant waits for on each input key, at a (tick, phase).

    The one rule both runners follow (a `NodeShell` over the bus, the in-process
    runner over a dictionary): an input produced in an earlier phase of the same
    tick is that tick's; one from a later phase is the previous tick's; a lost
    producer's, or an unstamped key's (phase None), is not awaited (None).
    """

    def __init__(self, inputs: Mapping[str, tuple[str, Phase | None]]) -> None:
        # split once: taken as they come, and awaited (key, producer, its phase)
        self._unawaited = {k: None for k, (_, ph) in inputs.items() if ph is None}
        self._awaited = [(k, prod, ph) for k, (prod, ph) in inputs.items() if ph is not None]

    def wanted(self, tick: int, phase: Phase,
               lost: Iterable[str] = ()) -> dict[str, tuple[int, Phase] | None]:
        """The stamp awaited per input key; None: take only what came unstamped."""
        if not self._awaited:
            return self._unawaited  # shared: readers never write to it
        wanted = dict(self._unawaited)
        for key, producer, producer_phase in self._awaited:
            wanted[key] = None if producer in lost else \
                expected_stamp(tick, phase, producer_phase)
        return wanted


class Participant(Protocol):
    """The logic of one node, free of any bus: what a `NodeShell` or the in-process runner drive.

    ``inputs`` maps each subscribed key to the node that produces it and its
    phase (phase None: nobody publishes it stamped; unstamped frames from a
    ground station or a script are taken at the next step, never awaited);
    ``outputs`` lists the keys published in each phase the node acts in.
    ``step`` gets, for each input key, the concatenated frames due at this
    phase (b"" when the producer sent nothing) and returns a payload for each
    of its output keys of that phase. A participant may also have
    ``between_ticks()``: called after each step once its outputs and ack are out,
    for work its later steps need (nothing waits on it; it must not change what
    they compute, only when the CPU is spent).
    """

    name: str
    phases: frozenset[Phase]
    inputs: Mapping[str, tuple[str, Phase | None]]
    outputs: Mapping[Phase, tuple[str, ...]]

    def step(self, tick: int, phase: Phase, t_s: float,
             inputs: Mapping[str, bytes]) -> Mapping[str, bytes]: ...


class Inbox:
    """Thread-safe store of stamped inputs, fed by subscriber callbacks.

    ``wanted`` maps each input key to the stamp awaited, or None for a key
    whose payloads are only taken as they come (unstamped); ``loose`` maps a
    key to the number of unstamped payloads that must have arrived.
    """

    def __init__(self) -> None:
        # a plain lock: `with` on it runs no Python code (a Condition's does), and these
        # run for every message; the condition shares it for the rare waits
        self._lock = threading.Lock()
        self._cv = threading.Condition(self._lock)
        # per key, its stamped payloads by stamp (tick, phase): a step looks at its own
        # keys' only (one dict over every key made a pod's realtime step scan all of them,
        # once per key, and a backlog made that scan longer at every step)
        self._stamped: dict[str, dict[tuple[int, int], bytes]] = {}
        self._loose: dict[str, list[bytes]] = {}

    def add(self, key: str, payload: bytes, attachment: bytes | None) -> None:
        stamp = decode_stamp(attachment)
        with self._lock:
            if stamp is None:
                self._loose.setdefault(key, []).append(payload)
            else:
                self._stamped.setdefault(key, {})[(stamp[0], stamp[1])] = payload
            self._cv.notify_all()

    def _absent(self, wanted: Mapping[str, tuple[int, Phase] | None],
                loose: Mapping[str, int]) -> list[str]:
        """The keys still awaited (the caller holds the lock)."""
        stamped, have = self._stamped, self._loose
        return [k for k, s in wanted.items()
                if s is not None and tuple(s) not in stamped.get(k, ())] + \
            [k for k, n in loose.items() if len(have.get(k, ())) < n]

    def has(self, wanted: Mapping[str, tuple[int, Phase] | None],
            loose: Mapping[str, int] = NO_LOOSE) -> bool:
        if not loose and not any(wanted.values()):  # nothing is awaited
            return True
        with self._lock:
            return not self._absent(wanted, loose)

    def take(self, wanted: Mapping[str, tuple[int, Phase] | None], timeout_s: float | None,
             wait: bool, stop: threading.Event, loose: Mapping[str, int] = NO_LOOSE
             ) -> tuple[dict[str, bytes], list[str]]:
        """Collect one payload per wanted key; loose (unstamped) payloads are appended.

        In lockstep (``wait``) it waits up to ``timeout_s`` for every stamped
        input; it returns the inputs and the keys that never came. In realtime it takes
        every stamped payload that arrived up to the wanted stamp's tick (late ones
        included), and leaves those of later ticks for their own steps: a participant
        working off a backlog then steps each tick on its inputs, not on the frames of
        ticks it has yet to step with nothing left for those.
        """
        if not wanted:
            return {}, []
        awaited = [s for s in wanted.values() if s is not None]
        with self._lock:
            absent = self._absent(wanted, loose) if wait and (awaited or loose) else []
            if absent:
                deadline = None if timeout_s is None else time.monotonic() + timeout_s
                while absent and not stop.is_set():
                    remaining = None if deadline is None else deadline - time.monotonic()
                    if remaining is not None and remaining <= 0:
                        break
                    self._cv.wait(0.2 if remaining is None else min(0.2, remaining))
                    absent = self._absent(wanted, loose)
            out: dict[str, bytes] = {}
            for key in sorted(wanted):
                stamp = wanted[key]
                parts = []
                mine = self._stamped.get(key)
                if stamp is not None and mine:
                    if wait:
                        parts.append(mine.pop(tuple(stamp), b""))
                    else:  # realtime: everything that arrived up to the stamp, in order
                        due = sorted(s for s in mine if s[0] <= stamp[0])
                        parts.extend(mine.pop(s) for s in due)
                parts.extend(self._loose.pop(key, ()))
                out[key] = b"".join(parts)
            if awaited and wait:  # forget stale stamped inputs (from ticks already handled)
                oldest = min(s[0] for s in awaited)
                for mine in self._stamped.values():
                    for s in [s for s in mine if s[0] < oldest]:
                        del mine[s]
        return out, absent
