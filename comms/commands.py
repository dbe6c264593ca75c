"""The MAVLink commands more than one side sends or checks, built in one place.

* `pause_continue`: MAV_CMD_DO_PAUSE_CONTINUE, param1 0 to hold (hover) and 1 to resume
  the mobility intent; the companion's sense-and-avoid and the ground's scripts send it;
* `VELOCITY_ONLY`: the SET_POSITION_TARGET_LOCAL_NED type mask of a velocity setpoint
  (position, acceleration, yaw and yaw rate ignored), as the companion sends it;
  `POSITION_IGNORED`: its position bits, which the flight controller requires before it
  takes a setpoint as a velocity command;
* `ACCELERATION_ONLY`: the mask of an acceleration setpoint (position, velocity, yaw and
  yaw rate ignored), which a dynamics vehicle flies (docs/models.md 9);
  `VELOCITY_IGNORED`: its velocity bits.
"""

from __future__ import annotations

from comms.dialect import swarmlink as mav

POSITION_IGNORED = (mav.POSITION_TARGET_TYPEMASK_X_IGNORE | mav.POSITION_TARGET_TYPEMASK_Y_IGNORE
                    | mav.POSITION_TARGET_TYPEMASK_Z_IGNORE)
VELOCITY_ONLY = (POSITION_IGNORED | mav.POSITION_TARGET_TYPEMASK_AX_IGNORE
                 | mav.POSITION_TARGET_TYPEMASK_AY_IGNORE | mav.POSITION_TARGET_TYPEMASK_AZ_IGNORE
                 | mav.POSITION_TARGET_TYPEMASK_YAW_IGNORE
                 | mav.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)

VELOCITY_IGNORED = (mav.POSITION_TARGET_TYPEMASK_VX_IGNORE | mav.POSITION_TARGET_TYPEMASK_VY_IGNORE
                    | mav.POSITION_TARGET_TYPEMASK_VZ_IGNORE)
ACCELERATION_ONLY = (POSITION_IGNORED | VELOCITY_IGNORED | mav.POSITION_TARGET_TYPEMASK_YAW_IGNORE
                     | mav.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)


def pause_continue(target_sysid: int, resume: bool) -> mav.MAVLink_command_long_message:
    """MAV_CMD_DO_PAUSE_CONTINUE to a vehicle's autopilot: hold (False) or resume (True)."""
    return mav.MAVLink_command_long_message(
        target_sysid, mav.MAV_COMP_ID_AUTOPILOT1, mav.MAV_CMD_DO_PAUSE_CONTINUE, 0,
        1.0 if resume else 0.0, 0, 0, 0, 0, 0, 0)
