"""The recorder on hand-made truth: rows, collisions, losses and the metrics they give."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from comms.codec import Encoder
from comms.dialect import swarmlink as mav
from comms.keys import Keys
from ground.record.recorder import Recorder
from tests.conftest import make_scenario

KEYS = Keys("t")


def truth(sysid: int, tick: int, x: float, y: float, dt_s: float = 0.1) -> bytes:
    enc = Encoder(sysid, 1)
    return enc.pack(mav.MAVLink_swarm_truth_message(int(round(tick * dt_s * 1e6)), x, y, 100.0,
                                                    0.0, 10.0, 0.0, sysid, 0, 0, 1))


def test_rows_collisions_losses_and_metrics_from_truth_alone(tmp_path):
    scn = make_scenario(run={"duration_s": 2.0}, onboard={"collide_m": 1.0, "sense_m": 10.0})
    a, b = scn.sysids[:2]
    rec = Recorder(scn, tmp_path)
    for tick in range(10):
        rec.add(KEYS.truth(a), tick, truth(a, tick, float(tick), 0.0))
        # b closes in: 0.5 m away from tick 5 on (a collision), then the run loses it at 8
        if tick < 8:
            rec.add(KEYS.truth(b), tick, truth(b, tick, float(tick), 5.0 if tick < 5 else 0.5))
        if tick == 8:
            rec.vehicle_lost(b, tick * scn.run.dt_s, "process ended")
        rec.close_tick(tick)
    metrics = rec.metrics(mode="inprocess", wall_s=1.0)
    rec.write(metrics)
    with (tmp_path / "truth.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [(int(r["tick"]), int(r["sysid"])) for r in rows] == sorted(
        [(t, a) for t in range(10)] + [(t, b) for t in range(8)])
    events = [json.loads(line) for line in (tmp_path / "events.jsonl").open()]
    kinds = [(e["kind"], e["t_s"]) for e in events]
    assert ("collision", 0.5) in kinds and ("vehicle_lost", 0.8) in kinds
    assert metrics["vehicles"][str(a)]["distance_m"] == pytest.approx(9.0)  # 1 m a tick
    assert metrics["vehicles"][str(b)]["lost"] is True
    assert metrics["airspace"]["collision_steps"] == 3  # ticks 5, 6 and 7


def test_nees_of_a_batch_equals_each_alone_and_a_solve_and_a_singular_covariance_is_inf():
    from ground.record.tracks import nees_of

    rng = np.random.default_rng(9)
    errors, covs, expected = [], [], []
    for _ in range(7):
        a = rng.normal(size=(3, 3))
        cov = a @ a.T + 0.1 * np.eye(3)
        e = rng.normal(size=3)
        errors.append(tuple(e))
        covs.append([cov[0, 0], cov[0, 1], cov[0, 2], cov[1, 1], cov[1, 2], cov[2, 2]])
        expected.append(float(e @ np.linalg.solve(cov, e)))
    batch = nees_of(errors, covs)
    assert batch == [nees_of([e], [c])[0] for e, c in zip(errors, covs, strict=True)]  # bits
    assert batch == pytest.approx(expected, rel=1e-10)  # LAPACK's solve, to rounding
    expected = batch
    covs[3] = [0.0] * 6
    out = nees_of(errors, covs)
    assert out[3] == math.inf and out[:3] + out[4:] == expected[:3] + expected[4:]
    assert nees_of([], []) == []
