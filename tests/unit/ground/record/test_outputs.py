"""Streamed CSVs: the same bytes as sorting every row at the end, with bounded memory."""

from __future__ import annotations

import numpy as np

from ground.record.outputs import csv_stream, format_row


def sorted_at_the_end(columns, rows) -> str:
    lines = [",".join(columns), *map(format_row, sorted(rows, key=lambda r: r[:4]))]
    return "\n".join(lines) + "\n"


def test_rows_arriving_within_the_window_give_the_sorted_file(tmp_path):
    rng = np.random.default_rng(5)
    window, rows, held = 8, [], []
    stream = csv_stream(tmp_path / "e.csv", ("tick", "t_s", "a", "b"), window=window)
    for tick in range(200):
        # rows of this tick and of up to `window` ticks back, in a shuffled order
        for _ in range(3):
            t = int(tick - rng.integers(0, window + 1))
            if t >= 0:
                row = (t, t * 0.1, int(rng.integers(1, 5)), float(rng.normal()))
                rows.append(row)
                stream.add(row)
        stream.closed(tick)
        held.append(sum(map(len, stream._held.values())))  # rows held, over their times
    stream.close()
    assert (tmp_path / "e.csv").read_text() == sorted_at_the_end(("tick", "t_s", "a", "b"), rows)
    assert max(held) <= 3 * (window + 1)  # memory bounded by the window, not the run


def test_final_rows_are_on_disk_before_the_close(tmp_path):
    stream = csv_stream(tmp_path / "t.csv", ("tick", "t_s", "sysid", "x"))
    for tick in range(3):
        stream.add((tick, tick * 0.1, 1, 0.5))
        stream.closed(tick)
    assert (tmp_path / "t.csv").read_text().count("\n") == 4  # header and three ticks
    stream.close()
    stream.close()  # idempotent


def test_events_streamed_in_the_order_a_stable_sort_by_time_gives(tmp_path):
    import json

    from ground.record.outputs import events_stream

    rng = np.random.default_rng(9)
    stream, events = events_stream(tmp_path / "events.jsonl", window_s=1.0), []
    for tick in range(100):
        t = tick * 0.1
        for _ in range(int(rng.integers(0, 3))):  # up to a tick behind, ties kept in order
            e = {"t_s": round(max(0.0, t - 0.1 * int(rng.integers(0, 2))), 9), "kind": "k",
                 "n": len(events)}
            events.append(e)
            stream.add(e)
        stream.closed(t)
    stream.close()
    lines = (tmp_path / "events.jsonl").read_text().splitlines()
    assert [json.loads(line) for line in lines] == sorted(events, key=lambda e: e["t_s"])
