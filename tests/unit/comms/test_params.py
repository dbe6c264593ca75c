"""The channel's parameter names: built and parsed in one place."""

from __future__ import annotations

import pytest

from comms import params
from comms.units import param_text


@pytest.mark.parametrize("field", sorted(params.ENV_FIELDS.values()))
def test_environment_names_round_trip(field):
    name = params.environment_param(12, field)
    assert params.parse(name, -3.5) == params.EnvironmentSet(12, field, -3.5)


def test_blockage_switch_and_unknown_names():
    assert params.parse(params.blockage_param(2), 1.0) == params.BlockageSet(2, True)
    assert params.parse("BLOCK2_ON", 0.4) == params.BlockageSet(2, False)
    assert params.parse("ENV1_COLOUR", 1.0) is None
    assert param_text(b"ENV3_SHIFT\x00\x00\x00\x00\x00\x00") == "ENV3_SHIFT"


def test_antenna_loss_names_round_trip():
    name = params.antenna_loss_param(7, 12)
    assert name == "ANT7_12_LOSS"
    assert params.parse(name, 60.0) == params.AntennaLossSet(7, 12, 60.0)
