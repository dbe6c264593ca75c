"""The batched companion (every neighbour filter in one compiled step, every antenna's
policy iteration in another) against the per-neighbour reference code, replayed on the
same recorded inputs for whole runs (issue 17).

Per step the two implementations agree to 1e-9 (`tests/unit/estimators/
test_neighbour_compiled.py`, `test_pointing_compiled.py`: the same operations, sums in
another order). Over a run the differences do not stay at rounding: the RSSI
learner's least-squares fit (scipy's trust region, stopping at its own
tolerances) moves by about 1e-6 when its samples move by 1e-10, and the learned
model feeds the filters and the pointing. Measured (ring 40 s / acda_network5 60 s):
estimates and covariances within 1.1e-8 / 2.2e-7, plans within 2.4e-6 / 4.5e-5,
values within 8.5e-7 / 1.7e-4, learned G_max and shift within 2.4e-7 / 2.6e-5, G_min
within 4.1e-5 / 2.9e-4 (weakly observable, its sd several dB: the fit's stopping
point moves most along it), the frames' float fields within 1.1e-5 / 2.6e-4
(relative); sweeps identical. The spread grew about a hundredfold
when the learner began to keep what its samples said (a prior from the samples that
left its window) and to take the neighbour's reading of each link: a learner with
more memory and more samples responds to a difference for longer. The tolerances
below keep a margin of about 20 over the larger figures, and every discrete decision
(sweeps, frames sent, message types and integer fields) must be the same.
"""

from __future__ import annotations

import numpy as np
import pytest
import tomli_w

from comms.codec import frames
from comms.keys import Keys, companion_node
from comms.scenario import load_scenario
from comms.scenario.generate import ring
from controllers.node import CompanionNode
from estimators.neighbour_fusion import NeighbourFusion
from ground.run.inprocess import PREFIX
from ground.run.replay import record_inputs, replay

TOL = {"x": 5e-6, "P": 5e-6, "means": 5e-6, "covs": 5e-6, "mu": 5e-6, "policy": 1e-3,
       "value": 3e-3, "sweeps": 0.0, "model": 5e-3, "level": 5e-3}
FIELD_TOL = 5e-3  # float fields of the frames (float32 on the wire, from the values above)


def _ring(tmp_path, n=4, duration_s=40.0):
    path = tmp_path / "ring.toml"
    path.write_text(tomli_w.dumps(ring(n, duration_s=duration_s)))
    return load_scenario(str(path))


def _state(node: CompanionNode) -> dict[str, np.ndarray]:
    """Everything the companion estimates and decides, as arrays by (peer, kind)."""
    est = node.estimators
    out = {("own", "x"): est.own.x, ("own", "P"): est.own.P}
    for peer, tr in est.tracks.items():
        f = tr.filter
        bank = f.ukf if isinstance(f, NeighbourFusion) else f  # fusion: its UKF's bank
        out |= {(peer, "x"): f.x, (peer, "P"): f.P, (peer, "means"): bank.means,
                (peer, "covs"): bank.covs, (peer, "mu"): bank.mu}
        if isinstance(f, NeighbourFusion):
            out[(peer, "level")] = np.array([f.level.mean, f.level.var])
    for peer, c in node.antennas.controllers.items():
        out |= {(peer, "policy"): c.policy, (peer, "value"): np.array([c.value]),
                (peer, "sweeps"): np.array([c.sweeps], dtype=float)}
    for peer, learner in node.antennas.learners.items():
        m = learner.model
        out[(peer, "model")] = np.array([m.gain_max_dbi, m.gain_min_dbi, m.shift_rad,
                                         m.sigma_db])
    return out


def _same_frames(a: bytes, b: bytes, where: str) -> None:
    fa, fb = frames(a), frames(b)
    assert [m.get_type() for m, _ in fa] == [m.get_type() for m, _ in fb], where
    for (ma, _), (mb, _) in zip(fa, fb, strict=True):
        for name, va in ma.to_dict().items():
            vb = mb.to_dict()[name]
            if isinstance(va, float) or isinstance(va, list) and va \
                    and isinstance(va[0], float):
                x, y = np.atleast_1d(va), np.atleast_1d(vb)
                bound = FIELD_TOL * np.maximum(1.0, np.nan_to_num(np.abs(x)))
                # NaN: a field not estimated, by the protocol; it must be so in both
                assert np.array_equal(np.isnan(x), np.isnan(y)), (where, name, va, vb)
                assert np.all(np.nan_to_num(np.abs(x - y)) <= bound), (where, name, va, vb)
            else:
                assert va == vb, (where, name, va, vb)


def _compare(scn, sysids) -> int:
    names = {companion_node(s): s for s in sysids}
    recorded = record_inputs(scn, names)
    steps = 0
    for name, sysid in names.items():
        keys = Keys(PREFIX)
        ref = CompanionNode(scn, sysid, keys, batched=False)
        new = CompanionNode(scn, sysid, keys, batched=True)
        for out_ref, out_new in zip(replay(ref, recorded[name]), replay(new, recorded[name]),
                                    strict=True):
            assert out_new.keys() == out_ref.keys()
            for key in out_ref:
                _same_frames(out_ref[key], out_new[key], f"{name} step {steps} {key}")
            a, b = _state(ref), _state(new)
            assert a.keys() == b.keys()
            for key in a:
                same_nan = np.isnan(a[key]) & np.isnan(b[key])  # a value not computed yet
                err = float(np.max(np.where(same_nan, 0.0, np.abs(a[key] - b[key])),
                                   initial=0.0))
                assert err <= TOL[key[1]], f"{name} {key}: |batched - reference| = {err:g} " \
                    f"at step {steps}"
            steps += 1
    return steps


def test_ring_companions_batched_equal_the_reference(tmp_path):
    # two neighbours and two antennas each, fusion + mpcm_pi (the defaults)
    assert _compare(_ring(tmp_path), (1, 3)) == 2 * 400


@pytest.mark.slow
def test_acda_network5_batched_equals_the_reference():
    # three antennas on UAV 1: the learner and the dither are active in the first minute
    scn = load_scenario("acda_network5", ("run.duration_s=60",))
    assert _compare(scn, scn.sysids) == len(scn.sysids) * scn.run.ticks
