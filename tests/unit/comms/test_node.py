"""comms.node: the channel's scripted controls (PARAM_SET to system 250 on ``channel/rx``)
reach the channel model, and the ones that are not the channel's change nothing."""

from __future__ import annotations

import logging
import math

from comms import params
from comms.codec import Encoder
from comms.dialect import swarmlink as mav
from comms.keys import Keys
from comms.lockstep import Phase
from comms.node import CommsNode
from comms.params import CHANNEL_SYSID
from comms.scenario import load_scenario

GCS = Encoder(255, mav.MAV_COMP_ID_MISSIONPLANNER)


def frame(name: str, value: float, target: int = CHANNEL_SYSID) -> bytes:
    return GCS.pack(mav.MAVLink_param_set_message(target, 0, name.encode(), float(value),
                                                  mav.MAV_PARAM_TYPE_REAL32))


def step(node: CommsNode, *frames: bytes) -> None:
    node.step(0, Phase.CHANNEL, 0.0, {node.keys.channel_rx: b"".join(frames)})


def channel_node() -> CommsNode:
    scn = load_scenario("acda_pair")
    return CommsNode(scn, Keys("test"))


def test_an_environment_parameter_changes_that_vehicles_true_environment():
    node = channel_node()
    step(node, frame(params.environment_param(2, "shift_deg"), 30.0),
         frame(params.environment_param(1, "gain_max_dbi"), 11.5))
    gmax2, _gmin2, shift2 = node.channel._env[2]
    assert math.isclose(shift2, -math.radians(30.0))  # clockwise degrees -> radians
    assert node.channel._env[1][0] == 11.5
    assert gmax2 != 11.5  # vehicle 2's gain is its own


def test_blockage_and_antenna_loss_parameters_switch_the_channels_losses():
    node = channel_node()
    scn_zones = len(node.channel.zones)
    step(node, frame(params.antenna_loss_param(1, 2), 12.0))
    k = node.channel._index[(1, 2)]
    assert node.channel._side_loss[k] == 12.0
    step(node, frame(params.antenna_loss_param(1, 2), 0.0))
    assert node.channel._side_loss is None  # 0 removes the loss
    step(node, frame(params.blockage_param(scn_zones + 3), 0.0))  # no such zone: ignored
    assert node.channel.zone_on == [True] * scn_zones


def test_frames_not_for_the_channel_and_unknown_names_change_nothing(caplog):
    node = channel_node()
    before = dict(node.channel._env)
    with caplog.at_level(logging.WARNING, logger="comms.node"):
        step(node, frame(params.environment_param(2, "shift_deg"), 30.0, target=2),  # a vehicle
             frame("WPNAV_SPEED", 5.0),  # not a channel parameter
             frame(params.environment_param(9, "shift_deg"), 30.0),  # no vehicle 9
             frame(params.antenna_loss_param(1, 7), 3.0))  # no link 1-7
    assert node.channel._env == before and node.channel._side_loss is None
    warned = " ".join(r.getMessage() for r in caplog.records)
    assert "unknown parameter 'WPNAV_SPEED'" in warned
    assert "no vehicle 9" in warned and "no link 1-7" in warned
