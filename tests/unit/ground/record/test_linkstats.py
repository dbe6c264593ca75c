"""ground.record.linkstats: per-link statistics and link_up / link_down with hysteresis."""

from __future__ import annotations

import numpy as np
import pytest

from comms.channel import LINK_DTYPE
from ground.record.linkstats import LinkStats
from tests.conftest import make_scenario


def table(links, rssi, delivered=1, dropped=0):
    t = np.zeros(len(links), dtype=LINK_DTYPE)
    for k, (a, b) in enumerate(links):
        t[k] = (a, b, 1, rssi[k], rssi[k], 0.1, delivered, dropped)
    return t


def test_up_after_the_hold_above_the_margin_and_down_after_the_hold_below_sensitivity():
    scn = make_scenario(radio={"sensitivity_dbm": -90.0, "link_up_margin_db": 3.0,
                               "link_hold_ticks": 3})
    stats = LinkStats(scn)
    links = stats.links
    kinds = []
    # -88 dBm: above sensitivity but inside the margin: no event
    for tick, level in enumerate([-88.0] * 4 + [-80.0] * 3 + [-89.0] * 5 + [-95.0] * 3):
        kinds += [(tick, e["kind"], e["link"]) for e in stats.add(tick, table(links,
                                                                             [level] * len(links)))]
    first = f"{links[0][0]}->{links[0][1]}"
    assert [(t, k) for t, k, link in kinds if link == first] == [(6, "link_up"), (14, "link_down")]
    m = stats.metrics()[first]
    assert m["samples"] == 15 and m["frames_sent"] == 15 and m["delivered_ratio"] == 1.0
    assert m["up_ratio"] == pytest.approx(12 / 15)  # ticks at or above the sensitivity
    assert m["mean_abs_pointing_error_rad"] == pytest.approx(0.1)
