"""The antenna loop closed: MPCM policy iteration against GPS alignment on acda_pair over ten
seeds, in process (the batch runner); the same loop in a network of processes:
tests/integration/test_antenna_control.py."""

from __future__ import annotations

import pytest

from comms.scenario import load_scenario
from ground.studies.batch import run_batch

# its tests share one module fixture: on one worker, so that it is made once
pytestmark = pytest.mark.xdist_group("antenna_comparison")


@pytest.fixture(scope="module")
def comparison():
    """acda_pair over 10 seeds (1..10) with each controller, in-process, one worker (the
    suite runs this phase two at a time)."""
    out = {}
    for ctl in ("mpcm_pi", "gps_align"):
        scn = load_scenario("acda_pair", (f"onboard.antenna_controller={ctl}",))
        out[ctl] = run_batch(scn, 10, jobs=1)
    return out


def _ci(summary, key):
    return summary.metrics[key]["ci95"]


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
