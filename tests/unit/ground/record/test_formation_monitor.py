"""The ground's live graph (ground.record.formation_monitor): edges from the link table's
delivered ratio, lambda_R and the margins per tick, the margin events, and formation errors
from truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from comms.channel import LINK_DTYPE
from comms.scenario import load_scenario
from controllers.cooperative import Graph, margins
from ground.record.formation_monitor import FormationMonitor, columns, row


def table(scn, down=(), half=()):
    """One tick's link table: 2 frames per link, none delivered on ``down``, one on
    ``half``."""
    links = scn.links()
    t = np.zeros(len(links), dtype=LINK_DTYPE)
    for k, (a, b) in enumerate(links):
        t[k]["tx"], t[k]["rx"], t[k]["active"] = a, b, 1
        got = 0 if (a, b) in down else 1 if (a, b) in half else 2
        t[k]["delivered"], t[k]["dropped"] = got, 2 - got
    return t


def in_formation(scn, lead=(100.0, 20.0), shift=None):
    xy = {1: lead}
    for f in scn.cooperative.followers:
        xy[f.sysid] = (lead[0] + f.offset.x_m, lead[1] + f.offset.y_m)
    for sysid, (dx, dy) in (shift or {}).items():
        xy[sysid] = (xy[sysid][0] + dx, xy[sysid][1] + dy)
    return xy


def test_margins_are_judged_after_a_whole_window_and_lost_and_restored_with_the_edge():
    scn = load_scenario("formation5")  # window 1 s = 10 ticks; tree 1->2, 1->3, 2->4, 3->5
    mon = FormationMonitor(scn)
    events, views = [], []
    for tick in range(60):
        down = {(1, 2)} if 20 <= tick < 40 else set()
        view, ev = mon.step(tick, table(scn, down=down), in_formation(scn))
        views.append(view)
        events += [(tick, e) for e in ev]
    assert all(v.margins is None for v in views[:9]) and views[9].margins is not None
    assert views[19].margins.lambda_r == pytest.approx(1.0)
    # 1->2 counts while its ratio over the last 10 ticks is >= 0.5: lost on the 6th tick
    # without it (4 of 10), back on the 5th with it (5 of 10)
    assert [(t, e["kind"]) for t, e in events] == [(25, "graph_margin_lost"),
                                                   (44, "graph_margin_restored")]
    lost = events[0][1]
    assert lost["edges_down"] == ["1->2"] and lost["spanning_tree"] is False
    assert lost["t_s"] == pytest.approx(2.5)
    assert (1, 2) not in views[25].edges and len(views[25].edges) == 3
    m = mon.metrics()
    assert m["judged_s"] == pytest.approx(5.1)
    assert m["no_spanning_tree_s"] == pytest.approx(1.9)
    assert m["margin_guaranteed_ratio"] == pytest.approx(32 / 51)
    assert m["lambda_r"]["min"] == pytest.approx(0.0, abs=1e-12)
    assert m["designed"]["phase_margin_deg"] == pytest.approx(60.0)


def test_a_second_pinned_edge_changes_lambda_r_as_an_eigenvalue_computation_says():
    scn = load_scenario("formation5")
    mon = FormationMonitor(scn)
    for tick in range(10):
        view, _ = mon.step(tick, table(scn, down={(2, 4)}), in_formation(scn))
    edges = sorted(view.edges)
    assert edges == [(1, 2), (1, 3), (3, 5)]
    ref = margins(Graph.from_edges([(3, 5)], [2, 3], agents=[2, 3, 4, 5]))
    assert view.margins.lambda_r == pytest.approx(ref.lambda_r)
    assert view.margins.gain_margin_low is None  # 4 hears nobody: no tree


def test_formation_errors_come_from_truth_against_the_leader_and_offsets():
    scn = load_scenario("formation5")
    mon = FormationMonitor(scn)
    view, _ = mon.step(0, table(scn), in_formation(scn, shift={2: (3.0, 4.0), 5: (-1.0, 0.0)}))
    assert view.errors == pytest.approx({2: 5.0, 3: 0.0, 4: 0.0, 5: 1.0}, abs=1e-12)
    view, _ = mon.step(1, None, {2: (0.0, 0.0)})  # no leader truth: nothing to judge
    assert view.errors == {}
    f2 = mon.metrics()["followers"]["2"]
    assert (f2["mean_error_m"], f2["max_error_m"], f2["final_error_m"], f2["samples"]) == \
        pytest.approx((5.0, 5.0, 5.0, 1))
    r = row(0, 0.1, mon.step(2, table(scn), in_formation(scn))[0], [2, 3, 4, 5])
    assert len(r) == len(columns([2, 3, 4, 5])) and r[3] == -1 and math.isnan(r[2])
