"""Per-link statistics of a run and the link_up / link_down events, from the true link table.

A link goes *up* once its RSSI has stayed at or above ``sensitivity +
link_up_margin_db`` for ``link_hold_ticks`` ticks, and *down* once it has stayed
below the sensitivity for as long: the margin between the two thresholds and
the hold time are the hysteresis that keeps a noisy link from flapping.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from comms.scenario import Scenario

UNKNOWN, DOWN, UP = -1, 0, 1


class LinkStats:
    def __init__(self, scn: Scenario) -> None:
        self.scn = scn
        self.links = scn.links()
        n = len(self.links)
        self.samples = np.zeros(n, dtype=int)
        self.rssi_sum = np.zeros(n)
        self.abs_err_sum = np.zeros(n)
        self.delivered = np.zeros(n, dtype=int)
        self.dropped = np.zeros(n, dtype=int)
        self.state = np.full(n, UNKNOWN)
        self.above = np.zeros(n, dtype=int)  # ticks at or above the sensitivity
        self.up_run = np.zeros(n, dtype=int)
        self.down_run = np.zeros(n, dtype=int)
        # the same, over the ticks when either end's GPS is denied by the scenario
        self.denied_samples = np.zeros(n, dtype=int)
        self.denied_rssi_sum = np.zeros(n)
        self.denied_err_sum = np.zeros(n)
        self.denied_delivered = np.zeros(n, dtype=int)
        self.denied_dropped = np.zeros(n, dtype=int)

    def add(self, tick: int, table: np.ndarray) -> list[dict[str, Any]]:
        """Accumulate one tick's table; returns the link events it causes."""
        radio = self.scn.radio
        act = table["active"].astype(bool)
        rssi = table["rssi_dbm"]
        self.samples += act
        self.rssi_sum += np.where(act, rssi, 0.0)
        self.abs_err_sum += np.where(act, np.abs(table["pointing_error_rad"]), 0.0)
        self.delivered += table["delivered"]
        self.dropped += table["dropped"]
        self.above += act & (rssi >= self.scn.radio.sensitivity_dbm)
        t_s = tick * self.scn.run.dt_s
        if self.scn.gps.denied:
            den = act & np.array([any(w.covers(t_s, a) or w.covers(t_s, b)
                                      for w in self.scn.gps.denied) for a, b in self.links])
            self.denied_samples += den
            self.denied_rssi_sum += np.where(den, rssi, 0.0)
            self.denied_err_sum += np.where(den, np.abs(table["pointing_error_rad"]), 0.0)
            self.denied_delivered += np.where(den, table["delivered"], 0)
            self.denied_dropped += np.where(den, table["dropped"], 0)
        good = act & (rssi >= radio.sensitivity_dbm + radio.link_up_margin_db)
        bad = act & (rssi < radio.sensitivity_dbm)
        self.up_run = np.where(good, self.up_run + 1, 0)
        self.down_run = np.where(bad, self.down_run + 1, 0)
        hold = radio.link_hold_ticks
        events = []
        for k in np.flatnonzero((self.up_run >= hold) & (self.state != UP)):
            self.state[k] = UP
            events.append(self._event(t_s, "link_up", k, rssi[k]))
        for k in np.flatnonzero((self.down_run >= hold) & (self.state != DOWN)):
            self.state[k] = DOWN
            events.append(self._event(t_s, "link_down", k, rssi[k]))
        return events

    def _event(self, t_s: float, kind: str, k: int, rssi: float) -> dict[str, Any]:
        tx, rx = self.links[k]
        return {"t_s": round(t_s, 9), "kind": kind, "link": f"{tx}->{rx}", "tx": tx, "rx": rx,
                "rssi_dbm": round(float(rssi), 3)}

    def metrics(self) -> dict[str, Any]:
        out = {}
        for k, (tx, rx) in enumerate(self.links):
            n = int(self.samples[k])
            if n == 0:
                continue
            frames = int(self.delivered[k] + self.dropped[k])
            out[f"{tx}->{rx}"] = {
                "mean_rssi_dbm": float(self.rssi_sum[k] / n),
                "delivered_ratio": float(self.delivered[k] / frames) if frames else 0.0,
                "mean_abs_pointing_error_rad": float(self.abs_err_sum[k] / n),
                "frames_sent": frames,
                "samples": n,
                "up_ratio": float(self.above[k] / n),
            }
            nd = int(self.denied_samples[k])
            if nd:
                fd = int(self.denied_delivered[k] + self.denied_dropped[k])
                out[f"{tx}->{rx}"]["gps_denied"] = {
                    "mean_rssi_dbm": float(self.denied_rssi_sum[k] / nd),
                    "delivered_ratio": float(self.denied_delivered[k] / fd) if fd else 0.0,
                    "mean_abs_pointing_error_rad": float(self.denied_err_sum[k] / nd),
                    "samples": nd,
                }
        return out
