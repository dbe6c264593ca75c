"""The directional channel in the loop: real processes, acda_pair hovering, fixed plates."""

from __future__ import annotations

import json
import math

import pytest

from comms.radio import free_space_dbm
from comms.scenario import load_scenario
from ground.start import launch, run_inprocess

pytestmark = pytest.mark.integration

# vehicle 1 at (0, 0), vehicle 2 at (300, 0), both nose North and hovering; a perfect
# environment (datasheet gains, no shift) so the closed form is plain Friis + 2 G_max
HOLD_PAIR = (
    "run.duration_s=30",
    "vehicle.1.start={x_m=0.0, y_m=0.0, alt_m=100.0, heading_deg=0.0}",
    "vehicle.2.start={x_m=300.0, y_m=0.0, alt_m=100.0, heading_deg=0.0}",
    "vehicle.1.mobility={model='hold'}",
    "vehicle.2.mobility={model='hold'}",
    "vehicle.1.environment={shift_deg=0.0}",
    "vehicle.2.environment={shift_deg=0.0}",
    "onboard.antenna_controller=fixed",
)


def pair(yaw1: float, yaw2: float):
    return load_scenario("acda_pair", HOLD_PAIR + (
        f"vehicle.1.antennas=[{{peer=2, yaw_deg={yaw1}}}]",
        f"vehicle.2.antennas=[{{peer=1, yaw_deg={yaw2}}}]"))


def events(out_dir):
    return [json.loads(line) for line in (out_dir / "events.jsonl").read_text().splitlines()]


def test_plates_facing_each_other_deliver_and_match_the_closed_form(tmp_path):
    scn = pair(90.0, 270.0)  # east from 1, west from 2: both on the line of sight
    res = launch(scn, tmp_path, show_progress=False)
    closed = float(free_space_dbm(scn.radio.tx_power_dbm, 5.8e9, 300.0)) + 2 * 13.0
    for link in ("1->2", "2->1"):
        m = res.metrics["links"][link]
        assert m["delivered_ratio"] >= 0.99
        # noise sigma 1 dB over 300 samples: the mean is good to 0.06 dB (1 sigma)
        assert abs(m["mean_rssi_dbm"] - closed) < 0.5
        assert m["mean_abs_pointing_error_rad"] < 1e-9
        assert m["frames_sent"] > 300
    kinds = [(e["kind"], e["link"]) for e in events(tmp_path) if e["kind"].startswith("link")]
    assert sorted(kinds) == [("link_up", "1->2"), ("link_up", "2->1")]
    # the in-process runner gives the same channel
    ip = run_inprocess(scn)
    assert ip["links"] == res.metrics["links"]


def test_plates_facing_away_cut_the_link_and_record_link_down(tmp_path):
    scn = pair(270.0, 90.0)
    res = launch(scn, tmp_path, show_progress=False)
    for link in ("1->2", "2->1"):
        m = res.metrics["links"][link]
        assert m["delivered_ratio"] <= 0.01
        assert m["mean_abs_pointing_error_rad"] == pytest.approx(math.pi)
    kinds = [(e["kind"], e["link"]) for e in events(tmp_path) if e["kind"].startswith("link")]
    assert ("link_down", "1->2") in kinds and ("link_down", "2->1") in kinds
    assert not any(k == "link_up" for k, _ in kinds)


def test_smooth_turn_pair_is_deterministic_across_runners(tmp_path):
    scn = load_scenario("acda_pair", ("run.duration_s=20", "onboard.antenna_controller=fixed"))
    res = launch(scn, tmp_path / "mp", show_progress=False)
    ip = run_inprocess(scn, tmp_path / "ip")
    assert (tmp_path / "mp" / "truth.csv").read_bytes() == \
        (tmp_path / "ip" / "truth.csv").read_bytes()
    assert (tmp_path / "mp" / "events.jsonl").read_bytes() == \
        (tmp_path / "ip" / "events.jsonl").read_bytes()
    assert ip["links"] == res.metrics["links"]
