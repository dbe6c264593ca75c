"""Simulation truth as the vehicles publish it (``<prefix>/uav/<sysid>/truth``), decoded once.

A truth payload holds one SWARM_TRUTH and one SWARM_PLATE_TRUTH per antenna
plate (framed by `vehicles.fc_wire`). The channel, the recorder and the Rerun
recorder all read it through `decode_truth`: field values as named tuples
(`comms.codec.unpack`), no message objects. Onboard code never reads it.
"""

from __future__ import annotations

from typing import Any, NamedTuple

from comms.codec import DecodeStats, scan, unpack
from comms.dialect import swarmlink as mav


class Truth(NamedTuple):
    body: Any  # SWARM_TRUTH values: x_m, y_m, z_m, heading_rad, speed_mps, turn_rate_rps, ...
    plates: tuple  # SWARM_PLATE_TRUTH values per plate: plate_id, peer_sysid, heading_rad, ...


def decode_truth(payload: bytes, stats: DecodeStats | None = None) -> Truth | None:
    """The vehicle's truth in ``payload``, or None if it holds no valid SWARM_TRUTH."""
    body, plates = None, []
    for msgid, raw in scan(payload, stats):
        if msgid == mav.MAVLINK_MSG_ID_SWARM_TRUTH:
            body = unpack(msgid, raw)
        elif msgid == mav.MAVLINK_MSG_ID_SWARM_PLATE_TRUTH:
            plates.append(unpack(msgid, raw))
    return None if body is None else Truth(body, tuple(plates))
