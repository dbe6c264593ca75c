"""ground.rerun.scene: what the recorder draws from the payloads of a real run, and when.

The payloads are a short in-process run's own (the channel's inputs and outputs, so the
truth frames and link tables are the ones a live recorder gets); the rows the scene
hands to its column batcher are caught by a stand-in batcher.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
import rerun as rr

from comms.codec import Encoder
from comms.dialect import swarmlink as mav
from comms.keys import COMMS_NODE, Keys
from comms.node import CommsNode
from comms.scenario import load_scenario
from comms.truth import decode_truth
from ground.rerun.scene import RerunRecorder
from ground.rerun.style import LINK_DOWN
from ground.run.inprocess import PREFIX
from ground.run.replay import record_inputs, replay

# its tests share one module fixture: on one worker, so that it is made once
pytestmark = pytest.mark.xdist_group("rerun_scene")


@dataclass
class Row:
    entity: str
    tick: int
    components: dict


class Rows:
    """The column batcher's interface, keeping the rows it is given."""

    def __init__(self) -> None:
        self.rows: list[Row] = []
        self.flushed = 0

    def add(self, entity, _archetype, tick, _primary, **components) -> None:
        self.rows.append(Row(entity, tick, components))

    def tick_done(self, _tick) -> None:
        pass

    def flush(self) -> None:
        self.flushed += 1

    def of(self, entity: str) -> list[Row]:
        return [r for r in self.rows if r.entity == entity]


class Logged:
    """A recording stream that keeps what was logged outside the batcher."""

    def __init__(self) -> None:
        self.logged: list[tuple[str, object]] = []

    def log(self, entity, *archetypes, static=False) -> None:
        self.logged.append((entity, archetypes))

    def set_time(self, *_args, **_kwargs) -> None:
        pass

@pytest.fixture(scope="module")
def payloads():
    """Per tick of acda_network5 (five vehicles): the truth payloads and the link table."""
    scn = load_scenario("acda_network5", ("run.duration_s=1",))
    steps = record_inputs(scn, [COMMS_NODE], ticks=4)[COMMS_NODE]
    node = CommsNode(scn, Keys(PREFIX))
    out = []
    for s, outputs in zip(steps, replay(node, steps), strict=True):
        truths = {v: s.inputs[node.keys.truth(v)] for v in scn.sysids}
        out.append((s.tick, truths, outputs[node.keys.links]))
    return scn, out


def scene(scn) -> tuple[RerunRecorder, Rows, Logged]:
    rec = Logged()
    recorder = RerunRecorder(rr, rec, scn)
    rows = Rows()
    recorder.columns = rows
    return recorder, rows, rec


def position(payload: bytes) -> tuple[float, float, float]:
    body, _ = decode_truth(payload)
    return (body.x_m, body.y_m, body.z_m)


def test_a_ticks_link_strips_wait_for_every_vehicles_position_then_join_them(payloads):
    scn, ticks = payloads
    recorder, rows, _ = scene(scn)
    tick, truths, table = ticks[0]
    recorder.link_table(tick, table)
    assert any(r.entity.startswith("plots/links/rssi_dbm") for r in rows.rows)  # at once
    assert not rows.of("world/links")
    *first, last = scn.sysids
    for s in first:
        recorder.truth(s, tick, truths[s])
    assert not rows.of("world/links")  # one position still missing
    recorder.truth(last, tick, truths[last])
    (drawn,) = rows.of("world/links")
    strips = drawn.components["strips"]
    pairs = {tuple(sorted((a, b))) for a, b in scn.links()}
    assert strips.shape == (len(pairs), 2, 3)
    ends = {position(truths[s]) for s in scn.sysids}
    assert {tuple(p) for strip in strips for p in strip} == ends


def test_a_lost_vehicle_stops_the_strips_waiting_and_its_pairs_are_left_out(payloads):
    scn, ticks = payloads
    recorder, rows, _ = scene(scn)
    lost = scn.sysids[-1]
    recorder.event({"kind": "vehicle_lost", "sysid": lost, "t_s": 0.0})
    tick, truths, table = ticks[1]
    for s in scn.sysids[:-1]:
        recorder.truth(s, tick, truths[s])
    recorder.link_table(tick, table)
    (drawn,) = rows.of("world/links")
    pairs = {tuple(sorted((a, b))) for a, b in scn.links()}
    assert len(drawn.components["strips"]) == sum(lost not in p for p in pairs)


def test_a_table_without_its_positions_is_drawn_once_it_lags_or_at_the_end(payloads):
    scn, ticks = payloads
    recorder, rows, _ = scene(scn)
    tick, _truths, table = ticks[0]
    recorder.link_table(tick, table)
    recorder.link_table(tick + recorder.link_lag_ticks + 1, ticks[1][2])  # much later
    (drawn,) = [r for r in rows.of("world/links") if r.tick == tick]
    assert len(drawn.components["strips"]) == 0  # no positions came: no strip, but drawn
    recorder2, rows2, _ = scene(scn)
    recorder2.link_table(tick, table)
    recorder2.finish()
    assert [r.tick for r in rows2.of("world/links")] == [tick] and rows2.flushed == 1


def test_pairs_below_the_sensitivity_are_grey(payloads):
    scn, ticks = payloads
    scn_deaf = load_scenario("acda_network5", ("run.duration_s=1", "radio.sensitivity_dbm=0"))
    recorder, rows, _ = scene(scn_deaf)
    tick, truths, table = ticks[0]
    for s in scn.sysids:
        recorder.truth(s, tick, truths[s])
    recorder.link_table(tick, table)
    (drawn,) = rows.of("world/links")
    colours = drawn.components["colors"]
    assert len(colours) and (colours == np.array(LINK_DOWN, dtype=np.uint8)).all()


def test_an_estimate_is_drawn_at_its_own_tick_with_its_two_sigma_ellipse(payloads):
    scn, ticks = payloads
    recorder, rows, _ = scene(scn)
    enc = Encoder(1, mav.MAV_COMP_ID_ONBOARD_COMPUTER)
    cov = [9.0, 0.0, 0.0, 4.0, 0.0, 0.0]  # upper triangle of (x, y, heading): sd 3 m, 2 m
    frame = enc.pack(mav.MAVLink_swarm_estimate_message(
        time_usec=2_300_000, x_m=10.0, y_m=-5.0, heading_rad=0.0, speed_mps=0.0,
        turn_rate_rps=0.0, covariance=cov, gps_x_m=0.0, gps_y_m=0.0, switch_probability=0.0,
        target_sysid=2, estimator=0, flags=0))
    recorder.onboard(1, frame)
    tick = round(2.3 / scn.run.dt_s)
    (point,) = rows.of("world/uav/1/estimate/2")
    assert point.tick == tick and point.components["positions"][0][:2] == (10.0, -5.0)
    (ring,) = rows.of("world/uav/1/estimate/2/ellipse")
    xy = np.asarray(ring.components["strips"][0])[:, :2] - (10.0, -5.0)
    # the 2-sigma ellipse of an axis-aligned covariance: (x/6)^2 + (y/4)^2 = 1
    assert np.allclose((xy[:, 0] / 6.0) ** 2 + (xy[:, 1] / 4.0) ** 2, 1.0)
    (sd,) = rows.of("plots/estimation/1/2/position_sd_m")
    assert math.isclose(sd.components["scalars"][0], math.sqrt(13.0))
