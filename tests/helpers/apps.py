"""Onboard apps for the tests, written as a user would (`controllers.apps` only).

`SteerToStrongest` is a small antenna controller: each plate steps towards the heading at
which its link was strongest over the last seconds, and probes to either side of it.
The others are deliberately broken, one way each.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from controllers.apps import AppContext, AppInput, AppOutput


class SteerToStrongest:
    slot = "antenna_controller"

    @dataclass(frozen=True)
    class Params:
        probe_deg: float = 8.0  # the plate looks this far to either side, in turn
        window_s: float = 3.0  # how long a reading is remembered

        def __post_init__(self) -> None:
            if not 0.0 < self.probe_deg <= 90.0:
                raise ValueError(f"probe_deg: expected 0-90 deg, found {self.probe_deg}")

    def __init__(self, ctx: AppContext) -> None:
        self.params = ctx.params or self.Params()
        self.plates = dict(ctx.plates)  # plate id -> peer
        self.best: dict[int, list[tuple[float, float, float]]] = {}  # plate -> (t, rssi, hdg)
        self.turn = 1.0

    def step(self, inp: AppInput) -> AppOutput:
        if inp.navigation is None:
            return AppOutput()
        out = AppOutput()
        self.turn = -self.turn
        for plate, peer in self.plates.items():
            heading = inp.navigation.antenna_headings.get(peer)
            if heading is None:
                continue
            seen = [r for r in self.best.get(plate, []) if inp.t_s - r[0] <= self.params.window_s]
            heard = inp.heard.get(peer)
            if heard is not None and heard.rssi_dbm is not None:
                seen.append((inp.t_s, heard.rssi_dbm, heading))
            self.best[plate] = seen
            if seen:
                _, rssi, aim = max(seen, key=lambda r: r[1])
                out.values[f"rssi{plate}"] = rssi
            else:  # nothing heard: towards the neighbour's last relayed fix
                aim = heading
                nb = inp.neighbours.get(peer)
                if nb is not None:
                    x, y = inp.navigation.x[0], inp.navigation.x[1]
                    aim = math.atan2(nb.x[1] - y, nb.x[0] - x)
            out.plate_headings[plate] = aim + self.turn * math.radians(self.params.probe_deg)
        return out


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
