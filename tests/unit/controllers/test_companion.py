"""controllers.companion: the onboard software as a pipeline of stages, without a bus."""

from __future__ import annotations

from comms.codec import decode
from comms.dialect import swarmlink as mav
from comms.scenario import load_scenario
from controllers.companion import Companion, Emitted, Tick
from controllers.companion_wire import OwnTelemetry, RadioTick


def ids(frames: list[bytes]) -> list[int]:
    return [m.get_msgId() for f in frames for m in decode(f)]


def test_the_stages_run_in_order_and_a_replaced_stage_takes_its_place():
    scn = load_scenario("acda_pair")
    c = Companion(scn, 1, batched=True)
    assert [s.name for s in c.stages] == ["estimator", "avoidance", "formation",
                                         "antenna_controller", "learned-model report"]
    out = c.step(Tick(0, 0.0, OwnTelemetry(), RadioTick()))
    # the own estimate and the neighbour's, no command before a plan (no own telemetry yet)
    assert ids(out.reports)[:1] == [mav.MAVLINK_MSG_ID_SWARM_ESTIMATE]
    assert set(c.timing.cpu_s) == {s.name for s in c.stages} and c.timing.steps == 1

    seen = []

    class Hold:
        name = "hold"

        def step(self, companion, tick):
            seen.append((companion.sysid, tick.tick))
            return Emitted(commands=[companion.encoder.pack(
                mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_DO_PAUSE_CONTINUE, 0,
                                                 0, 0, 0, 0, 0, 0, 0))])

    c.stages[3] = Hold()  # instead of the antenna controller
    out = c.step(Tick(1, 0.1, OwnTelemetry(), RadioTick()))
    assert seen == [(1, 1)]
    assert ids(out.commands) == [mav.MAVLINK_MSG_ID_COMMAND_LONG]
    assert "hold" in c.timing.cpu_s
