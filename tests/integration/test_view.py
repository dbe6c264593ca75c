"""`swarmlink view --screenshot`: the headless Rerun viewer renders a run (make test-view)."""

from __future__ import annotations

import glob

import numpy as np
import pytest

from comms.scenario import load_scenario
from ground.cli import main as cli
from ground.rerun.style import uav_colour
from ground.start import launch

ICDS = glob.glob("/usr/share/vulkan/icd.d/*.json") + glob.glob("/etc/vulkan/icd.d/*.json")
pytestmark = [
    pytest.mark.integration, pytest.mark.slow,
    pytest.mark.skipif(not ICDS, reason="no Vulkan driver (make test-view installs Mesa's "
                                        "lavapipe: apt-get install mesa-vulkan-drivers)"),
]


def _png(path) -> np.ndarray:
    import matplotlib.image

    return (matplotlib.image.imread(path)[..., :3] * 255).round().astype(int)


@pytest.mark.parametrize("name", ["acda_pair", "airspace_rd"])
def test_screenshots_show_the_swarm(tmp_path, name):
    """Two times of a built-in: every PNG has content (not one flat colour), and the swarm
    view shows each UAV's own colour (its marker and trail) where the camera frames them."""
    out = tmp_path / name
    res = launch(load_scenario(name, ("run.duration_s=20",)), out, show_progress=False)
    assert res.exit_code == 0
    shots = tmp_path / "shots"
    assert cli.main(["view", str(out), "--screenshot", str(shots), "--at", "5,15"]) == 0
    for t in ("5", "15"):
        window = _png(shots / f"{name}_{t}s.png")
        assert window.shape[0] > 400 and window.std() > 10.0  # not blank
        swarm = _png(shots / f"{name}_{t}s_swarm.png")
        for sysid in load_scenario(name).sysids:
            own = np.all(np.abs(swarm - np.array(uav_colour(sysid))) <= 30, axis=-1)
            assert own.sum() >= 10, f"UAV {sysid}'s colour not in the swarm view at {t} s"

