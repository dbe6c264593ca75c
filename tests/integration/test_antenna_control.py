"""The antenna loop closed: MPCM policy iteration against GPS alignment, and a 5-UAV network."""

from __future__ import annotations

import re

import pytest

from comms.scenario import load_scenario
from ground.start import launch
from ground.studies.batch import run_batch

pytestmark = pytest.mark.integration


def _ci(summary, key):
    return summary.metrics[key]["ci95"]


@pytest.fixture(scope="module")
def comparison():
    """acda_pair over 10 seeds (1..10) with each controller, in-process, two workers."""
    out = {}
    for ctl in ("mpcm_pi", "gps_align"):
        scn = load_scenario("acda_pair", (f"onboard.antenna_controller={ctl}",))
        out[ctl] = run_batch(scn, 10, jobs=2)
    return out


@pytest.mark.parametrize("link", ["1->2", "2->1"])
def test_mpcm_pi_beats_gps_align_with_separate_95_percent_intervals(comparison, link):
    """Measured (seeds 1-10): mean RSSI -77.3 [-79.1, -75.5] dBm against -82.0 [-83.6, -80.4];
    pointing error 0.078-0.083 rad against 0.34-0.37 rad; delivered during the GPS denial
    0.99 against 0.78-0.79."""
    mpcm, gps = comparison["mpcm_pi"], comparison["gps_align"]
    rssi = f"links.{link}.mean_rssi_dbm"
    assert _ci(mpcm, rssi)[0] > _ci(gps, rssi)[1]
    err = f"links.{link}.mean_abs_pointing_error_rad"
    assert _ci(mpcm, err)[1] < _ci(gps, err)[0]
    denied = f"links.{link}.gps_denied.delivered_ratio"
    assert mpcm.metrics[denied]["mean"] > gps.metrics[denied]["mean"] + 0.05


def test_the_learned_shift_is_close_to_the_environment(comparison):
    """The shift each antenna learned, against the scenario's truth (18 and -20 deg).

    Median over the 10 seeds within 3 deg: the fit's own standard deviation is
    about 1 deg, and the learned G_max absorbs the neighbour's pointing loss, so
    the shift carries a little of it too.
    """
    mpcm = comparison["mpcm_pi"]
    for pair, truth in (("1/2", 18.0), ("2/1", -20.0)):
        values = sorted(mpcm.metrics[f"learning.{pair}.shift_deg"]["values"])
        median = 0.5 * (values[4] + values[5])
        assert abs(median - truth) < 3.0, values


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
