"""Scripted actions (``[[script]]``) turned into what a user or ground station would do.

Everything on the bus goes out as ordinary MAVLink from a ground-station
identity (system 255, component 190), unstamped, on the keys any ground
station uses: PARAM_SET or COMMAND_LONG on a vehicle's ``fc/rx``, PARAM_SET to
the channel (system 250) on ``<prefix>/channel/rx``. Process actions are
signals (SIGKILL for ``kill``, SIGSTOP for ``freeze``). Actions at ``at_s``
are sent before the clock message of tick ``ceil(at_s / dt)``, on the same
ordered link, so they take effect at exactly that tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from comms import params
from comms.codec import Encoder
from comms.dialect import swarmlink as mav
from comms.keys import Keys, vehicle_node
from comms.params import CHANNEL_SYSID
from comms.scenario import SET_KEY, Scenario, ScriptAction
from comms.signing import Signer, parse_key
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
    return int(math.ceil(at_s / scn.run.dt_s - 1e-9))


def _param_set(target: int, comp: int, name: str, value: float) -> mav.MAVLink_message:
    return mav.MAVLink_param_set_message(target, comp, name.encode(), float(value),
                                         mav.MAV_PARAM_TYPE_REAL32)


def _command(target: int, cmd: int, *params: float) -> mav.MAVLink_message:
    p = list(params) + [0.0] * (7 - len(params))
    return mav.MAVLink_command_long_message(target, mav.MAV_COMP_ID_AUTOPILOT1, cmd, 0, *p)


def messages(a: ScriptAction) -> list[tuple[int | None, mav.MAVLink_message]]:
    """(vehicle sysid, or None for the channel) and the MAVLink message, per target."""
    out: list[tuple[int | None, mav.MAVLink_message]] = []
    if a.action in ("gps_deny", "gps_restore"):
        value = 1.0 if a.action == "gps_deny" else 0.0
        out += [(s, _param_set(s, mav.MAV_COMP_ID_AUTOPILOT1, GPS_DISABLE, value))
                for s in a.sysids]
    elif a.action == "command":
        for s in a.sysids:
            if a.command in ("hold", "resume"):
                msg = _command(s, mav.MAV_CMD_DO_PAUSE_CONTINUE, 0.0 if a.command == "hold" else 1)
            elif a.command == "plate_yaw":
                msg = _command(s, mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, 0.0, a.yaw_deg,
                               math.nan, math.nan, 0.0, 0.0, float(a.plate))
            else:
                msg = _param_set(s, mav.MAV_COMP_ID_AUTOPILOT1, a.param, a.value)
            out.append((s, msg))
    elif a.action == "set":
        m = SET_KEY.fullmatch(a.key)
        if m is None:
            raise ValueError(f"script set: unknown key {a.key!r}")
        name = params.blockage_param(int(m.group(3))) if m.group(3) is not None else \
            params.environment_param(int(m.group(1)), m.group(2))
        out.append((None, _param_set(CHANNEL_SYSID, mav.MAV_COMP_ID_TELEMETRY_RADIO, name,
                                     a.value)))
    return out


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
        nodes = (a.node,) if a.node else tuple(vehicle_node(s) for s in a.sysids)
        steps[k] = Step(
            frames=cur.frames + frames,
            kill=cur.kill + (nodes if a.action == "kill" else ()),
            freeze=cur.freeze + (nodes if a.action == "freeze" else ()),
            pause_s=cur.pause_s + (a.duration_s if a.action == "pause" else 0.0),
        )
    return steps
