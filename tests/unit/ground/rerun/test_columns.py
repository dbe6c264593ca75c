"""The Rerun recorder's column batches: packed strips and array times are the same data
rerun makes of the per-row lists they replace."""

from __future__ import annotations

import numpy as np
import rerun as rr

from ground.rerun.columns import ColumnBatcher, packed, sim_time


def test_sim_times_round_as_reruns_own_conversion_of_float_seconds():
    ticks = list(range(0, 40_000, 7))
    for dt in (0.1, 0.05, 0.2, 1.0 / 3.0):
        ours = rr.TimeColumn("sim_time", duration=sim_time(ticks, dt)).times
        theirs = rr.TimeColumn("sim_time", duration=[t * dt for t in ticks]).times
        assert ours.equals(theirs), dt


def test_equal_strips_are_packed_into_one_array_of_the_same_data():
    rng = np.random.default_rng(2)
    strips = [rng.normal(size=(33, 3)) for _ in range(12)]
    block = packed(strips)
    assert isinstance(block, np.ndarray) and block.shape == (12, 33, 3)
    lengths = [2, 1, 3, 6]  # rows of 2, 1, 3 and 6 strips
    as_list = rr.LineStrips3D.columns(strips=strips).partition(lengths)
    as_block = rr.LineStrips3D.columns(strips=block).partition(lengths)
    for a, b in zip(as_list, as_block, strict=True):
        assert a.as_arrow_array().equals(b.as_arrow_array())


def test_strips_of_different_lengths_and_other_instances_stay_as_they_are():
    ragged = [np.zeros((4, 3)), np.zeros((5, 3))]
    assert packed(ragged) is ragged
    points = [(1.0, 2.0, 3.0), (4.0, 5.0, 6.0)]
    assert packed(points) is points
    assert packed([]) == []


class Sent:
    """A recording stream that keeps what `send_columns` was given."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, list[int]]] = []

    def send_columns(self, entity, indexes, columns) -> None:
        self.calls.append((entity, indexes[0].times.to_pylist()))


def test_entities_take_turns_and_every_row_is_sent_once_in_order():
    """Each entity is sent every flush_ticks ticks, the entities spread over the ticks (at
    most ceil(entities / flush_ticks) a tick, not all in one), and every row is sent once,
    in tick order, by the end."""
    rec = Sent()
    batcher = ColumnBatcher(rr, rec, 0.1, flush_s=0.5)  # 5 ticks
    entities = [f"plots/e{i}" for i in range(12)]
    per_tick = []
    for tick in range(23):
        for e in entities:
            batcher.add(e, rr.Scalars, tick, "scalars", scalars=[float(tick)])
        before = len(rec.calls)
        batcher.tick_done(tick)
        per_tick.append(len(rec.calls) - before)
    assert max(per_tick) == 3 and min(per_tick[5:]) == 2  # 12 entities over 5 slots
    batcher.flush()
    for e in entities:
        sent = [t for entity, ticks in rec.calls if entity == e for t in ticks]
        assert sent == list(range(23)), e
        gaps = [len(ticks) for entity, ticks in rec.calls if entity == e][1:-1]
        assert all(g == 5 for g in gaps), (e, gaps)  # a batch every 5 ticks between the ends


class FakeArchetype:
    """Records what `ColumnBatcher` hands to ``columns(...).partition(lengths)``."""

    sent: list = []

    @classmethod
    def columns(cls, **components):
        class Partition:
            def partition(self, lengths):
                cls.sent.append((components, list(lengths)))
                return components
        return Partition()


def test_a_batch_holds_every_rows_instances_end_to_end_and_few_objects():
    """Rows come out as the columns they make (a one-value component repeated for each of
    the row's instances), and holding 200 rows takes a handful of objects for Python's
    collector, not several per row."""
    import gc

    FakeArchetype.sent = []
    batcher = ColumnBatcher(rr, Sent(), 0.1, flush_s=100.0)  # no batch before the flush
    gc.collect()
    before = len(gc.get_objects())
    for tick in range(200):
        n = 1 + tick % 3
        batcher.add("world/e", FakeArchetype, tick, "positions",
                    positions=[(float(tick), float(i), 0.0) for i in range(n)],
                    colors=[(tick % 256, 0, 0)])
    gc.collect()  # tuples of numbers leave the collector's sight once it has seen them
    assert len(gc.get_objects()) - before < 20
    batcher.flush()
    [(columns, lengths)] = FakeArchetype.sent
    assert lengths == [1 + t % 3 for t in range(200)]
    assert columns["positions"] == [(float(t), float(i), 0.0)
                                    for t in range(200) for i in range(1 + t % 3)]
    assert columns["colors"] == [(t % 256, 0, 0) for t in range(200) for _ in range(1 + t % 3)]
