"""controllers.companion: the onboard software as a pipeline of apps, without a bus."""

from __future__ import annotations

import logging

import pytest

from comms.codec import decode
from comms.dialect import swarmlink as mav
from comms.scenario import load_scenario
from controllers.apps import AppError
from controllers.companion import Companion, Tick
from controllers.companion_wire import OwnTelemetry, RadioTick


def ids(frames: list[bytes]) -> list[int]:
    return [m.get_msgId() for f in frames for m in decode(f)]


def tick(k: int) -> Tick:
    return Tick(k, k * 0.1, OwnTelemetry(), RadioTick())


def test_the_built_in_apps_run_in_slot_order():
    c = Companion(load_scenario("acda_pair"), 1, batched=True)
    assert [(p.spec.slot, p.spec.name) for p, _ in c.apps] == [
        ("estimator", "fusion"), ("antenna_controller", "mpcm_pi")]  # no avoidance, no formation
    out = c.step(tick(0))
    # the own estimate and the neighbour's; no command before a plan (no own telemetry yet)
    assert ids(out.reports)[:1] == [mav.MAVLINK_MSG_ID_SWARM_ESTIMATE]
    assert set(c.timing.cpu_s) == {"estimator", "antenna_controller"} and c.timing.steps == 1
    full = Companion(load_scenario("formation5", ("onboard.avoidance=stop",)), 2, batched=True)
    assert [p.spec.slot for p, _ in full.apps] == ["estimator", "avoidance", "formation",
                                                  "antenna_controller"]


def test_a_users_app_takes_its_slot_and_an_extra_app_follows(caplog):
    scn = load_scenario("acda_pair", (
        'onboard.antenna_controller="ground.cli.app_template.steer:SteerToStrongest"',
        'onboard.apps=["tests.helpers.apps:Logger"]',
        'onboard.params."ground.cli.app_template.steer:SteerToStrongest".probe_deg=4'))
    c = Companion(scn, 1, batched=True)
    steer = c.app("antenna_controller")
    assert type(steer).__name__ == "SteerToStrongest" and steer.params.probe_deg == 4.0
    assert c.antennas is None  # no built-in antenna controller: nothing of it runs
    own = OwnTelemetry(gps_xy=(0.0, 0.0), heading_rad=0.0, plate_yaw={2: 0.0})
    with caplog.at_level(logging.INFO, logger="controllers.companion"):
        out = c.step(Tick(0, 0.0, own, RadioTick()))
    # the estimator's reports, then the logger's value and text; a plate command for plate 1
    assert ids(out.commands) == [mav.MAVLINK_MSG_ID_COMMAND_LONG]
    assert mav.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT in ids(out.reports)
    assert mav.MAVLINK_MSG_ID_STATUSTEXT in ids(out.reports)
    assert "app tests.helpers.apps:Logger: UAV 1 at 0.0 s: 0 neighbours" in caplog.text


@pytest.mark.parametrize("app,message", [
    ("RaisesInStep", "app tests.helpers.apps:RaisesInStep (app): step raised "
                     "ZeroDivisionError: division by zero"),
    ("WrongTypes", "plate_headings: expected plate ids of [1] with finite headings, "
                   "found 1: 'north'"),
    ("ReturnsDict", "step returned dict, expected AppOutput"),
    ("SendsBytesOverAir", "over_air: expected MAVLink messages, found bytes"),
])
def test_an_app_that_fails_its_step_is_named(app, message):
    scn = load_scenario("acda_pair", (f'onboard.apps=["tests.helpers.apps:{app}"]',))
    c = Companion(scn, 1, batched=True)
    with pytest.raises(AppError) as err:
        for k in range(5):
            c.step(tick(k))
    assert message in str(err.value)


def test_an_app_hears_the_setpoint_it_sent_and_its_frames_go_over_the_air():
    """The companion hands the last tick's velocity setpoint back (the flight controller
    flew it since), and an app's ``over_air`` messages leave on the radio, not the
    recording; a neighbour's companion reads a NAMED_VALUE_FLOAT as ``heard.named``."""
    scn = load_scenario("acda_pair", ('onboard.apps=["tests.helpers.apps:Chatty"]',))
    c = Companion(scn, 1, batched=True)
    outs = [c.step(tick(k)) for k in range(3)]
    assert c.app("app").seen == [None, (1.0, 0.0), (2.0, 0.0)]
    assert all(ids(o.radio) == [mav.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT] for o in outs)
    assert all(mav.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT not in ids(o.reports) for o in outs)
    assert mav.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED in ids(outs[0].commands)
    from comms.codec import views
    from comms.geo import home_of
    from controllers.companion_wire import READ_IDS, read_radio
    radio = read_radio(views(b"".join(outs[2].radio), ids=READ_IDS), 2, home_of(scn.world), {})
    assert radio.heard[1].named == {"tick": (2.0, 0.2)}
