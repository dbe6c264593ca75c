"""An external companion in plain pymavlink (the project's dialect module is pymavlink's
generated code): it points UAV SYSID's antenna plate at the neighbour's last relayed GPS
fix, the classic antenna tracker (swarmlink's gps_align), from what its radio delivered.

    python -m tests.helpers.external_companion --connect 127.0.0.1:14600 --sysid 2 \\
        --peer 1 --plate 1

The lockstep handshake: after each tick's frames swarmlink sends TIMESYNC (tc1 = 0,
ts1 = the tick's time in ns); the program sends its commands for that tick, then answers
TIMESYNC (tc1 != 0, the same ts1). It exits when nothing has come for --idle-s.
"""

from __future__ import annotations

import argparse
import math
import random
import socket
import sys

from comms.dialect import swarmlink as mavlink

EARTH_RADIUS_M = 6_371_000.0


def bearing_enu(own: tuple[int, int], peer: tuple[int, int]) -> float:
    """From own to peer (1e-7 degree lat/lon), counter-clockwise from east (radians)."""
    lat0 = math.radians(own[0] * 1e-7)
    dy = math.radians((peer[0] - own[0]) * 1e-7) * EARTH_RADIUS_M
    dx = math.radians((peer[1] - own[1]) * 1e-7) * EARTH_RADIUS_M * math.cos(lat0)
    return math.atan2(dy, dx)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", required=True, help="HOST:PORT of swarmlink's endpoint")
    ap.add_argument("--sysid", type=int, required=True)
    ap.add_argument("--peer", type=int, required=True)
    ap.add_argument("--plate", type=int, default=1)
    ap.add_argument("--idle-s", type=float, default=15.0)
    ap.add_argument("--garbage", action="store_true",
                    help="also send 64 random bytes before each answer (a broken program)")
    args = ap.parse_args(argv)
    host, port = args.connect.rsplit(":", 1)
    where = (host, int(port))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(args.idle_s)
    mav = mavlink.MAVLink(None, srcSystem=args.sysid,
                          srcComponent=mavlink.MAV_COMP_ID_ONBOARD_COMPUTER)
    mav.robust_parsing = True

    def send(msg) -> None:
        sock.sendto(msg.pack(mav), where)

    heartbeat = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                                                  mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    sock.settimeout(0.5)  # until swarmlink answers: a heartbeat twice a second (UDP may
    own = fix = None      # reach a port nobody has bound yet)
    ticks = commands = 0
    connected = False
    while True:
        if not connected:
            send(heartbeat)
        try:
            data, _ = sock.recvfrom(65535)
        except TimeoutError:
            if connected:
                break
            continue
        if not connected:
            connected = True
            sock.settimeout(args.idle_s)
        for m in mav.parse_buffer(data) or []:
            kind, src = m.get_type(), m.get_srcSystem()
            if kind == "GLOBAL_POSITION_INT" and src == args.sysid:
                own = (m.lat, m.lon)  # the flight controller's navigation solution
            elif kind == "GPS_RAW_INT" and src == args.peer and m.fix_type >= 2:
                fix = (m.lat, m.lon)  # the neighbour's fix, relayed over the air
            elif kind == "TIMESYNC" and m.tc1 == 0:
                ticks += 1
                if own is not None and fix is not None:
                    compass = (90.0 - math.degrees(bearing_enu(own, fix))) % 360.0
                    send(mavlink.MAVLink_command_long_message(
                        args.sysid, mavlink.MAV_COMP_ID_AUTOPILOT1,
                        mavlink.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, 0, math.nan, compass,
                        math.nan, math.nan, mavlink.GIMBAL_MANAGER_FLAGS_YAW_IN_EARTH_FRAME, 0,
                        args.plate))
                    commands += 1
                if args.garbage:
                    sock.sendto(random.randbytes(64), where)
                send(mavlink.MAVLink_timesync_message(1, m.ts1))  # done with this tick
    print(f"external companion {args.sysid}: {ticks} ticks, {commands} plate commands")
    return 0


if __name__ == "__main__":
    sys.exit(main())
