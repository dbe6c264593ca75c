"""The batched companion (all neighbours' filters, all antennas' pointing in one step each)
against the per-neighbour reference code, replayed on the same recorded inputs (issue 17).

Tolerance 1e-9 (absolute, on states in metres, radians, m/s and dBm, and their
covariances): the batched code does the same operations on the same numbers; what
differs is only how numpy groups a few reductions. The outputs (MAVLink frames,
float32 fields) must be byte-identical.
"""

from __future__ import annotations

import numpy as np
import pytest
import tomli_w

from comms.keys import Keys, companion_node
from comms.scenario import load_scenario
from comms.scenario.generate import ring
from controllers.node import CompanionNode
from ground.inprocess import PREFIX
from ground.replay import record_inputs, replay

TOL = 1e-9


def _ring(tmp_path, n=4, duration_s=40.0):
    path = tmp_path / "ring.toml"
    path.write_text(tomli_w.dumps(ring(n, duration_s=duration_s)))
    return load_scenario(str(path))


def _state(node: CompanionNode) -> dict[str, np.ndarray]:
    """Everything the companion estimates and decides, as arrays by name."""
    est = node.estimators
    out = {"own.x": est.own.x, "own.P": est.own.P}
    for peer, tr in est.tracks.items():
        f = tr.ukf
        out |= {f"{peer}.x": f.x, f"{peer}.P": f.P, f"{peer}.means": f.means,
                f"{peer}.covs": f.covs, f"{peer}.mu": f.mu}
    for peer, c in node.antennas.controllers.items():
        out |= {f"{peer}.policy": c.policy, f"{peer}.value": np.array([c.value]),
                f"{peer}.sweeps": np.array([c.sweeps], dtype=float)}
    for peer, learner in node.antennas.learners.items():
        m = learner.model
        out[f"{peer}.model"] = np.array([m.gain_max_dbi, m.gain_min_dbi, m.shift_rad,
                                         m.sigma_db])
    return out


def _compare(scn, sysids) -> tuple[int, float]:
    names = {companion_node(s): s for s in sysids}
    recorded = record_inputs(scn, names)
    worst, steps = 0.0, 0
    for name, sysid in names.items():
        keys = Keys(PREFIX)
        ref = CompanionNode(scn, sysid, keys, batched=False)
        new = CompanionNode(scn, sysid, keys, batched=True)
        for out_ref, out_new in zip(replay(ref, recorded[name]), replay(new, recorded[name]),
                                    strict=True):
            assert out_new == out_ref, f"{name}: outputs differ at step {steps}"
            a, b = _state(ref), _state(new)
            assert a.keys() == b.keys()
            for key in a:
                same_nan = np.isnan(a[key]) & np.isnan(b[key])  # a value not computed yet
                err = float(np.max(np.where(same_nan, 0.0, np.abs(a[key] - b[key])),
                                   initial=0.0))
                worst = max(worst, err)
                assert err <= TOL, f"{name} {key}: |batched - reference| = {err:g} at step {steps}"
            steps += 1
    return steps, worst


def test_ring_companions_batched_equal_the_reference(tmp_path):
    # two neighbours and two antennas each, fusion + mpcm_pi (the defaults)
    steps, _ = _compare(_ring(tmp_path), (1, 3))
    assert steps == 2 * 400


@pytest.mark.slow
def test_acda_network5_batched_equals_the_reference():
    # three antennas on UAV 1: the learner and the dither are active in the first minute
    scn = load_scenario("acda_network5", ("run.duration_s=60",))
    steps, _ = _compare(scn, scn.sysids)
    assert steps == len(scn.sysids) * scn.run.ticks
