"""ground.run.script: a scenario's script by tick, in file order within a tick."""

from __future__ import annotations

from comms.codec import decode
from comms.dialect import swarmlink as mav
from comms.keys import Keys
from comms.scenario import load_scenario
from ground.run.script import schedule


def test_actions_land_on_the_first_tick_at_or_after_their_time_in_file_order():
    scn = load_scenario("swarm_small", (
        "script=[{at_s=0.95, action='command', command='hold', sysids=[1, 2]}, "
        "{at_s=1.0, action='command', command='resume', "
        "sysids=[2]}, {at_s=2.0, action='freeze', sysids=[3]}, {at_s=2.0, action='kill', "
        "node='companion-4'}, {at_s=2.0, action='pause', duration_s=0.5}, "
        "{at_s=3.0, action='gps_deny', sysids=[1]}]",))
    keys = Keys("p")
    steps = schedule(scn, keys)
    assert sorted(steps) == [10, 20, 30]
    at10 = [(key, m.get_type(), m.command, m.param1) for key, raw in steps[10].frames
            for m in decode(raw)]
    assert at10 == [(keys.fc_rx(1), "COMMAND_LONG", mav.MAV_CMD_DO_PAUSE_CONTINUE, 0.0),
                    (keys.fc_rx(2), "COMMAND_LONG", mav.MAV_CMD_DO_PAUSE_CONTINUE, 0.0),
                    (keys.fc_rx(2), "COMMAND_LONG", mav.MAV_CMD_DO_PAUSE_CONTINUE, 1.0)]
    assert (steps[20].freeze, steps[20].kill, steps[20].pause_s, steps[20].frames) == (
        ("vehicle-3",), ("companion-4",), 0.5, ())
    (key, raw), = steps[30].frames
    msg, = decode(raw)
    assert key == keys.fc_rx(1) and msg.get_type() == "PARAM_SET" and msg.param_value == 1.0
    assert all(m.get_srcSystem() == 255 for s in steps.values() for _k, r in s.frames
               for m in decode(r))  # sent as the ground station
