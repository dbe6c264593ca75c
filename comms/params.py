"""The channel model's parameters (PARAM_SET to system 250 on ``<prefix>/channel/rx``).

``ENV<sysid>_SHIFT`` / ``_GMAX`` / ``_GMIN`` change a vehicle's true antenna
environment (degrees clockwise, dBi); ``BLOCK<i>_ON`` switches blockage zone i
(value >= 0.5: on); ``ANT<sysid>_<peer>_LOSS`` attenuates the antenna of ``sysid``
that serves ``peer`` by that many dB, both ways (an obstruction on the antenna; 0
removes it). Scripts (`ground.run.script`) build the names, the channel
(`comms.node`) parses them: both through this module.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

CHANNEL_SYSID = 250  # the channel's MAVLink system (a radio modem component of 0 is not allowed)
ENV_FIELDS = {"SHIFT": "shift_deg", "GMAX": "gain_max_dbi", "GMIN": "gain_min_dbi"}
_NAME = re.compile(r"ENV(\d+)_(SHIFT|GMAX|GMIN)|BLOCK(\d+)_ON|ANT(\d+)_(\d+)_LOSS")


def environment_param(sysid: int, field: str) -> str:
    """The parameter that sets ``field`` (shift_deg, gain_max_dbi, gain_min_dbi) of ``sysid``."""
    code = {v: k for k, v in ENV_FIELDS.items()}[field]
    return f"ENV{sysid}_{code}"


def blockage_param(index: int) -> str:
    return f"BLOCK{index}_ON"


def antenna_loss_param(sysid: int, peer: int) -> str:
    return f"ANT{sysid}_{peer}_LOSS"


@dataclass(frozen=True)
class AntennaLossSet:
    sysid: int
    peer: int
    loss_db: float


@dataclass(frozen=True)
class EnvironmentSet:
    sysid: int
    field: str  # shift_deg | gain_max_dbi | gain_min_dbi
    value: float


@dataclass(frozen=True)
class BlockageSet:
    index: int
    enabled: bool


def parse(name: str, value: float) -> EnvironmentSet | BlockageSet | AntennaLossSet | None:
    """What a channel parameter asks for, or None if the name is not one of the channel's."""
    m = _NAME.fullmatch(name)
    if m is None:
        return None
    if m.group(3) is not None:
        return BlockageSet(int(m.group(3)), value >= 0.5)
    if m.group(4) is not None:
        return AntennaLossSet(int(m.group(4)), int(m.group(5)), float(value))
    return EnvironmentSet(int(m.group(1)), ENV_FIELDS[m.group(2)], float(value))
