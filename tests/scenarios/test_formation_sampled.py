"""Cooperative tracking as the companions run it (docs/models.md 8.4), in process: formation5
at coarse steps with the sampled design, the margins the ground reports, and a formation
in the leader's frame through a 180 deg turn."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from comms.scenario import parse_scenario, read_raw, resolve_path
from controllers.formation import designed_graph, loop_margins
from ground.start import run_inprocess


def formation5(**changes) -> dict:
    raw = read_raw(resolve_path("formation5"))
    for section, values in changes.items():
        raw[section].update(values)
    return raw


def run(raw: dict, out: Path) -> tuple[dict, list[dict]]:
    metrics = run_inprocess(parse_scenario(raw), out)
    with (out / "formation.csv").open() as f:
        return metrics, list(csv.DictReader(f))


def worst(rows: list[dict], t0: float, t1: float) -> np.ndarray:
    return np.array([max(float(v) for k, v in r.items() if k.startswith("error_m_"))
                     for r in rows if t0 <= float(r["t_s"]) <= t1])


def test_formation5_at_half_a_second_passes_every_expectation_with_the_sampled_design(tmp_path):
    """At dt 0.5 s (seed 1) the continuous gains sampled missed two 3 m bounds (3.10 and
    3.68 m); the discrete design, the setpoint the own filter flies, the relayed Doppler
    velocity and the leader's shared turn rate give 1.69 m over 60-80 s. The ground
    reports the loop's sampled margins."""
    metrics, rows = run(formation5(run={"dt_s": 0.5}), tmp_path)
    assert all(o["passed"] for o in metrics["expectations"]), metrics["expectations"]
    scn = parse_scenario(formation5(run={"dt_s": 0.5}))
    want = loop_margins(scn.cooperative, designed_graph(scn.cooperative), 0.5)
    coop = metrics["cooperative"]
    assert coop["plant"] == "sampled"
    assert coop["designed"]["sampled"] == pytest.approx(json.loads(json.dumps(want.to_json())))
    assert 45.0 < want.phase_margin_deg < 60.0 and want.radius < 0.7  # 51.3 deg, 0.649
    whole = [r for r in rows if 20.0 <= float(r["t_s"]) <= 30.0]
    assert {float(r["sampled_phase_margin_deg"]) for r in whole} == {want.phase_margin_deg}
    blocked = [r for r in rows if 32.0 <= float(r["t_s"]) <= 39.0]  # 2 and 4 hear no one
    assert all(math.isnan(float(r["sampled_phase_margin_deg"])) for r in blocked)
    assert {float(r["sampled_radius"]) for r in blocked} == {1.0}
    events = [json.loads(x) for x in (tmp_path / "events.jsonl").read_text().splitlines()]
    lost = [e for e in events if e["kind"] == "graph_margin_lost"]
    assert len(lost) == 1 and lost[0]["sampled_phase_margin_deg"] is None


def test_formation5_at_one_second_passes_every_expectation_with_the_sampled_design(tmp_path):
    """At dt 1 s the continuous gains' loop has radius 1.30 and the formation diverged (15
    m over 60-80 s, never whole); the sampled design holds it, and with the leader's own
    turn rate shared over the air it passes every expectation (2.76 m over 60-80 s)."""
    metrics, rows = run(formation5(run={"dt_s": 1.0}), tmp_path)
    assert all(o["passed"] for o in metrics["expectations"]), metrics["expectations"]
    assert worst(rows, 60.0, 80.0).mean() < 3.0


def turn(frame: str) -> dict:
    """formation5's offsets without the block, every UAV starting in place and flying at 10
    m/s; the leader turns at 0.1 rad/s from the start (curvature 0.01 / m, fixed). The
    position error may ask for the whole acceleration limit (position_share 1: with the
    default half the turn's mean is 3.42 m)."""
    raw = formation5(run={"duration_s": 32.0},
                     cooperative={"frame": frame, "position_share": 1.0})
    del raw["script"], raw["expect"]
    offsets = {f["sysid"]: f["offset"] for f in raw["cooperative"]["follower"]}
    for v in raw["vehicle"]:
        v["mobility"] = {"model": "smooth_turn", "speed_min_mps": 10.0, "speed_max_mps": 10.0,
                         "curvature_sigma_per_m": 0.0, "curvature_mean_per_m": 0.01,
                         "mean_hold_s": 1e5}
        o = offsets.get(v["sysid"], {"x_m": 0.0, "y_m": 0.0})
        v["start"] = {"x_m": o["x_m"], "y_m": o["y_m"], "alt_m": 100.0, "heading_deg": 90.0}
    return raw


def test_a_formation_in_the_leaders_frame_turns_with_it(tmp_path):
    """Offsets 50-100 m from the leader; a 180 deg turn at 0.1 rad/s (31.4 s) entered from
    straight flight, so the outer follower must go from 10 to 17.9 m/s at once. Measured:
    the worst follower's error 2.81 m on average over the turn (peak 10 m at the entry, 1.8
    m from 5 s on). The leader shares its own heading and turn rate over the air, the
    first tier the frame it flies, which the second tier (hearing no leader) takes."""
    metrics, rows = run(turn("leader"), tmp_path / "leader")
    assert metrics["cooperative"]["frame"] == "leader"
    assert worst(rows, 0.0, math.pi / 0.1).mean() < 3.0
    assert worst(rows, 5.0, math.pi / 0.1).mean() < 2.0
    with (tmp_path / "leader" / "truth.csv").open() as f:
        truth = list(csv.DictReader(f))
    last = max(int(r["tick"]) for r in truth)
    end = {int(r["sysid"]): r for r in truth if int(r["tick"]) == last}
    lead = end[1]
    heading = float(lead["heading_rad"])
    assert abs(math.cos(heading) + 1.0) < 0.05  # turned about 180 deg
    for sysid, (cx, cy) in {2: (-40.0, 30.0), 5: (-80.0, -60.0)}.items():
        at = (float(end[sysid]["x_m"]) - float(lead["x_m"]),
              float(end[sysid]["y_m"]) - float(lead["y_m"]))
        c, s = math.cos(heading), math.sin(heading)
        assert math.dist(at, (c * cx - s * cy, s * cx + c * cy)) < 3.0  # the offset turned
