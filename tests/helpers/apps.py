"""Onboard apps for the tests, written as a user would (`controllers.apps` only), loaded
as ``tests.helpers.apps:<name>`` from the working directory: `Logger` (an extra app that
prints and records), and apps that are broken, one way each. The antenna controller the
tests fly is the template's (``ground.cli.app_template.steer:SteerToStrongest``)."""

from __future__ import annotations

import time

from comms.dialect import swarmlink as mav
from controllers.apps import AppContext, AppInput, AppOutput


class Logger:
    """An extra app: prints, and records a value and a line of text each second."""

    def __init__(self, ctx: AppContext) -> None:
        self.sysid = ctx.sysid

    def step(self, inp: AppInput) -> AppOutput:
        if inp.tick % 10:
            return AppOutput()
        print(f"UAV {self.sysid} at {inp.t_s:.1f} s: {len(inp.neighbours)} neighbours")
        return AppOutput(values={"nbrs": float(len(inp.neighbours))},
                         text=[f"{len(inp.heard)} heard"])


class Chatty:
    """Commands a velocity each tick and shares its tick number over the air; records what
    it was told it commanded last tick (``AppInput.commanded_velocity``)."""

    def __init__(self, ctx: AppContext) -> None:
        self.seen: list = []

    def step(self, inp: AppInput) -> AppOutput:
        self.seen.append(inp.commanded_velocity)
        return AppOutput(velocity_setpoint=(1.0 + inp.tick, 0.0), over_air=[
            mav.MAVLink_named_value_float_message(inp.tick * 100, b"tick", float(inp.tick))])


class SendsBytesOverAir:
    def __init__(self, ctx: AppContext) -> None:
        pass

    def step(self, inp: AppInput) -> AppOutput:
        return AppOutput(over_air=[b"\xfd\x00"])


NOT_AN_APP = 42


class NoStep:
    def __init__(self, ctx: AppContext) -> None:
        pass


class RaisesInConstructor:
    def __init__(self, ctx: AppContext) -> None:
        raise RuntimeError("no calibration file")

    def step(self, inp: AppInput) -> AppOutput:
        return AppOutput()


class RaisesInStep:
    def __init__(self, ctx: AppContext) -> None:
        pass

    def step(self, inp: AppInput) -> AppOutput:
        if inp.tick >= 3:
            raise ZeroDivisionError("division by zero")
        return AppOutput()


class WrongTypes:
    def __init__(self, ctx: AppContext) -> None:
        pass

    def step(self, inp: AppInput) -> AppOutput:
        return AppOutput(plate_headings={1: "north"})


class ReturnsDict:
    def __init__(self, ctx: AppContext) -> None:
        pass

    def step(self, inp: AppInput) -> dict:
        return {"plate_headings": {1: 0.0}}


class Sleepy:
    """Blocks for 10 s at tick 5 (lockstep: lost, with a reason naming it)."""

    def __init__(self, ctx: AppContext) -> None:
        pass

    def step(self, inp: AppInput) -> AppOutput:
        if inp.tick == 5:
            time.sleep(10.0)  # the point of this app: a step that blocks
        return AppOutput()
