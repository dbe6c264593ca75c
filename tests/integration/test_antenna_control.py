"""The antenna loop closed in a 5-UAV network of processes (MPCM policy iteration against GPS
alignment over seeds, in process: tests/scenarios/test_antenna_comparison.py)."""

from __future__ import annotations

import re

import pytest

from comms.scenario import load_scenario
from ground.start import launch

pytestmark = pytest.mark.integration


def test_network5_keeps_every_directed_link_up_and_acks_every_plate_command(tmp_path):
    scn = load_scenario("acda_network5", ("run.duration_s=30",))
    res = launch(scn, tmp_path, show_progress=False)
    links = res.metrics["links"]
    expected = {f"{a}->{b}" for a, b in scn.links()}
    assert set(links) == expected and len(expected) == 14
    for name, m in links.items():
        assert m["up_ratio"] >= 0.9, (name, m)
        assert m["delivered_ratio"] >= 0.9, (name, m)
    for sysid in scn.sysids:
        log = (tmp_path / "logs" / f"companion-{sysid}.log").read_text()
        sent, acked, refused = map(int, re.search(
            r"gimbal commands sent (\d+), acked (\d+), refused (\d+)", log).groups())
        antennas = len(scn.vehicle(sysid).antennas)
        # one per antenna per tick from tick 1 (the first relayed fix arrives then)
        assert sent == 299 * antennas
        # the last tick's commands are answered after the run ends
        assert acked >= sent - antennas and refused == 0
