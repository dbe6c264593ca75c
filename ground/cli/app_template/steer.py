"""An onboard antenna controller: each plate steps towards the heading at which its link was
strongest over the last seconds, probing to either side of it in turn; before anything is
heard, it points at the neighbour's estimate. Written against `controllers.apps` only."""

from __future__ import annotations

import math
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
