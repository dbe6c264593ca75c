"""Scripted actions (``[[script]]``) turned into what a user or ground station would do.

Everything on the bus goes out as ordinary MAVLink from a ground-station
identity (system 255, component 190), unstamped, on the keys any ground
station uses: PARAM_SET or COMMAND_LONG on a vehicle's ``fc/rx``, PARAM_SET to
the channel (system 250) on ``<prefix>/channel/rx``. Process actions are
signals (SIGKILL for ``kill``, SIGSTOP for ``freeze``). Actions at ``at_s``
are sent before the clock message of the first tick at or after ``at_s``
(`comms.timebase.first_tick_from`), on the same ordered link, so they take effect
at exactly that tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from comms import params
from comms.codec import Encoder
from comms.commands import pause_continue
from comms.dialect import swarmlink as mav
from comms.keys import Keys, vehicle_node
from comms.params import CHANNEL_SYSID
from comms.scenario import SET_KEY, Scenario, ScriptAction
from comms.scenario.actions import (
    Freeze,
    GpsDeny,
    GpsRestore,
    Hold,
    Kill,
    Pause,
    PlateYaw,
    Resume,
    SetChannel,
    SetParam,
)
from comms.signing import Signer, parse_key
from comms.timebase import first_tick_from
from vehicles.params import GPS_DISABLE

GCS_SYSID = 255


@dataclass(frozen=True)
class Step:
    """What to do before one tick: frames to publish, nodes to kill or freeze, a pause."""

    frames: tuple[tuple[str, bytes], ...] = ()
    kill: tuple[str, ...] = ()
    freeze: tuple[str, ...] = ()
    pause_s: float = 0.0


def tick_of(scn: Scenario, at_s: float) -> int:
    return first_tick_from(at_s, scn.run.dt_s)


def _param_set(target: int, comp: int, name: str, value: float) -> mav.MAVLink_message:
    return mav.MAVLink_param_set_message(target, comp, name.encode(), float(value),
                                         mav.MAV_PARAM_TYPE_REAL32)


def _command(target: int, cmd: int, *params: float) -> mav.MAVLink_message:
    p = list(params) + [0.0] * (7 - len(params))
    return mav.MAVLink_command_long_message(target, mav.MAV_COMP_ID_AUTOPILOT1, cmd, 0, *p)


def messages(a: ScriptAction) -> list[tuple[int | None, mav.MAVLink_message]]:
    """(vehicle sysid, or None for the channel) and the MAVLink message, per target."""
    ap = mav.MAV_COMP_ID_AUTOPILOT1
    match a:
        case GpsDeny() | GpsRestore():
            value = 1.0 if isinstance(a, GpsDeny) else 0.0
            return [(s, _param_set(s, ap, GPS_DISABLE, value)) for s in a.sysids]
        case Hold() | Resume():
            return [(s, pause_continue(s, resume=isinstance(a, Resume))) for s in a.sysids]
        case PlateYaw():
            return [(s, _command(s, mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, 0.0, a.yaw_deg,
                                 math.nan, math.nan, 0.0, 0.0, float(a.plate)))
                    for s in a.sysids]
        case SetParam():
            return [(s, _param_set(s, ap, a.param, a.value)) for s in a.sysids]
        case SetChannel():
            m = SET_KEY.fullmatch(a.key)
            if m is None:
                raise ValueError(f"script set: unknown key {a.key!r}")
            if m.group(3) is not None:
                name = params.blockage_param(int(m.group(3)))
            elif m.group(4) is not None:
                name = params.antenna_loss_param(int(m.group(4)), int(m.group(5)))
            else:
                name = params.environment_param(int(m.group(1)), m.group(2))
            return [(None, _param_set(CHANNEL_SYSID, mav.MAV_COMP_ID_TELEMETRY_RADIO, name,
                                      a.value))]
    return []  # process actions (kill, freeze) and pauses send no frames


def schedule(scn: Scenario, keys: Keys) -> dict[int, Step]:
    """The steps of the scenario's script, by tick, in file order within a tick."""
    enc = Encoder(GCS_SYSID, mav.MAV_COMP_ID_MISSIONPLANNER)
    signer = Signer(parse_key(scn.gcs.signing_key), link_id=2) if scn.gcs.signing_key else None
    steps: dict[int, Step] = {}
    for a in scn.script:
        k = tick_of(scn, a.at_s)
        cur = steps.get(k, Step())
        frames = tuple((keys.fc_rx(s) if s is not None else keys.channel_rx,
                        signer.sign(enc.pack(msg)) if signer else enc.pack(msg))
                       for s, msg in messages(a))
        nodes = () if not isinstance(a, Kill | Freeze) else (a.node,) if a.node else \
            tuple(vehicle_node(s) for s in a.sysids)
        steps[k] = Step(
            frames=cur.frames + frames,
            kill=cur.kill + (nodes if isinstance(a, Kill) else ()),
            freeze=cur.freeze + (nodes if isinstance(a, Freeze) else ()),
            pause_s=cur.pause_s + (a.duration_s if isinstance(a, Pause) else 0.0),
        )
    return steps
