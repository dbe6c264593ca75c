"""The channel of one run: the radio model applied to the scenario's links, tick by tick.

`Channel` holds what persists between ticks (shadowing, the last positions)
and the per-link constants taken from the scenario: which antenna serves
each link on each side, and each UAV's true environment (gain max, gain min,
shift angle), which only this module reads. `Channel.step` turns the
vehicles' true states into a `LinkTable`; `deliver` decides, frame by frame,
what gets through.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from comms.radio import (
    Geometry,
    LinkSide,
    Pattern,
    blockage_loss_db,
    delivery_probability,
    mean_rssi_dbm,
    shadowing_step,
)
from comms.scenario import Scenario

#: the true link table published on ``<prefix>/links`` (one record per directed link)
LINK_DTYPE = np.dtype([
    ("tx", "u1"), ("rx", "u1"), ("active", "u1"), ("rssi_dbm", "<f8"),
    ("mean_rssi_dbm", "<f8"), ("pointing_error_rad", "<f8"), ("delivered", "<u2"),
    ("dropped", "<u2"),
])


@dataclass(frozen=True)
class VehicleTruth:
    sysid: int
    xyz_m: tuple[float, float, float]
    heading_rad: float
    plate_heading_rad: dict[int, float]  # peer sysid -> world-frame boresight
    speed_mps: float = 0.0


@dataclass
class LinkTable:
    tx: np.ndarray
    rx: np.ndarray
    active: np.ndarray  # both ends present this tick
    rssi_dbm: np.ndarray  # with noise and shadowing
    mean_rssi_dbm: np.ndarray  # without noise (with shadowing and blockage)
    pointing_error_rad: np.ndarray  # receiver's antenna against the true optimum
    p_deliver: np.ndarray
    delivered: np.ndarray
    dropped: np.ndarray

    def to_bytes(self) -> bytes:
        rec = np.zeros(len(self.tx), dtype=LINK_DTYPE)
        for name in LINK_DTYPE.names:
            rec[name] = getattr(self, name)
        return rec.tobytes()


def table_from_bytes(payload: bytes) -> np.ndarray:
    return np.frombuffer(payload, dtype=LINK_DTYPE)


class Channel:
    def __init__(self, scn: Scenario) -> None:
        self.scn = scn
        radio, ant = scn.radio, scn.antenna
        self.pattern = Pattern(ant.elements, ant.spacing_wavelengths)
        links = scn.links()
        self.tx = np.array([a for a, _ in links], dtype=int)
        self.rx = np.array([b for _, b in links], dtype=int)
        self.n = len(links)
        self.sysids = scn.sysids
        self.vidx = {s: i for i, s in enumerate(self.sysids)}
        self.tx_i = np.array([self.vidx[a] for a in self.tx], dtype=int)
        self.rx_i = np.array([self.vidx[b] for b in self.rx], dtype=int)

        def env(sysid: int):
            e = scn.vehicle(sysid).environment
            gmax = ant.gain_max_dbi if e.gain_max_dbi is None else e.gain_max_dbi
            gmin = ant.gain_min_dbi if e.gain_min_dbi is None else e.gain_min_dbi
            return gmax, gmin, -math.radians(e.shift_deg)  # file: clockwise positive

        def mounted(own: int, peer: int) -> bool:
            return any(m.peer == peer for m in scn.vehicle(own).antennas)

        self._env = {v.sysid: env(v.sysid) for v in scn.vehicles}
        self._mounted = (np.array([mounted(int(a), int(b)) for a, b in zip(self.tx, self.rx,
                                                                          strict=True)], bool),
                         np.array([mounted(int(b), int(a)) for a, b in zip(self.tx, self.rx,
                                                                          strict=True)], bool))
        self._sides()
        pairs = sorted({(min(a, b), max(a, b)) for a, b in links})
        pair_index = {p: i for i, p in enumerate(pairs)}
        self.link_pair = np.array([pair_index[(min(a, b), max(a, b))] for a, b in links],
                                  dtype=int)
        self.n_pairs = len(pairs)
        self.zones = tuple((np.array(z.polygon, dtype=float), z.loss_db) for z in radio.blockage)
        self.zone_on = [True] * len(self.zones)
        self.shadow_db: np.ndarray | None = None
        self.last_xyz: dict[int, np.ndarray] = {}

    def _sides(self) -> None:
        """Per-link environment arrays of both sides, from the per-UAV environment."""
        def side(own: np.ndarray, mounted: np.ndarray):
            e = np.array([self._env[int(s)] for s in own]) if self.n else np.zeros((0, 3))
            return e[:, 0], e[:, 1], e[:, 2], mounted

        self._tx_env = side(self.tx, self._mounted[0])
        self._rx_env = side(self.rx, self._mounted[1])
        self._tx_trig = (np.cos(self._tx_env[2]), np.sin(self._tx_env[2]))
        self._rx_trig = (np.cos(self._rx_env[2]), np.sin(self._rx_env[2]))

    def set_environment(self, sysid: int, *, gain_max_dbi: float | None = None,
                        gain_min_dbi: float | None = None, shift_deg: float | None = None) -> None:
        """Change one UAV's true environment from now on (scripted scenario changes)."""
        gmax, gmin, shift = self._env[sysid]
        self._env[sysid] = (gmax if gain_max_dbi is None else gain_max_dbi,
                            gmin if gain_min_dbi is None else gain_min_dbi,
                            shift if shift_deg is None else -math.radians(shift_deg))
        self._sides()

    def set_blockage(self, index: int, on: bool) -> None:
        self.zone_on[index] = on

    def geometry(self, truths: dict[int, VehicleTruth]):
        """Arrays of both ends of every link; lost vehicles make their links inactive."""
        pos = np.zeros((len(self.sysids), 3))
        present = np.zeros(len(self.sysids), dtype=bool)
        heading = np.zeros((len(self.sysids), len(self.sysids)))  # [own, peer] boresight
        for s, t in truths.items():
            i = self.vidx.get(s)
            if i is None:
                continue
            pos[i] = t.xyz_m
            present[i] = True
            for peer, h in t.plate_heading_rad.items():
                if peer in self.vidx:
                    heading[i, self.vidx[peer]] = h
        ti, ri = self.tx_i, self.rx_i
        geo = Geometry(pos[ti], pos[ri])
        return geo, heading[ti, ri], heading[ri, ti], present[ti] & present[ri]

    def evaluate(self, geo: Geometry, tx_heading: np.ndarray, rx_heading: np.ndarray,
                 rng: np.random.Generator, moved_m: np.ndarray | None = None):
        """RSSI (noisy and mean), pointing error and delivery probability of every link."""
        radio = self.scn.radio
        tg, tm, ts, td = self._tx_env
        rg, rm, rs, rd = self._rx_env
        tx = LinkSide(tg, tm, ts, tx_heading, td, self._tx_trig)
        rx = LinkSide(rg, rm, rs, rx_heading, rd, self._rx_trig)
        zones = tuple(z for z, on in zip(self.zones, self.zone_on, strict=True) if on)
        loss = blockage_loss_db(geo.tx_xyz[:, :2], geo.rx_xyz[:, :2], zones) if zones else 0.0
        mean, err = mean_rssi_dbm(self.pattern, radio.tx_power_dbm, radio.frequency_hz, geo,
                                  tx, rx, loss)
        noise = rng.standard_normal(self.n) * radio.noise_sigma_db
        if radio.shadowing_sigma_db > 0.0:
            moved = np.zeros(self.n_pairs) if moved_m is None else moved_m
            self.shadow_db = shadowing_step(self.shadow_db, moved, radio.shadowing_sigma_db,
                                            radio.shadowing_corr_m, rng)
            mean = mean + self.shadow_db[self.link_pair]
        rssi = mean + noise
        p = delivery_probability(rssi - radio.sensitivity_dbm, radio.per_midpoint_db,
                                 radio.per_slope_db)
        return rssi, mean, err, p

    def _moved(self, truths: dict[int, VehicleTruth]) -> np.ndarray:
        """Distance each pair's ends moved since the last tick (sum of both ends)."""
        moved = {}
        for s, t in truths.items():
            xyz = np.array(t.xyz_m)
            last = self.last_xyz.get(s)
            moved[s] = 0.0 if last is None else float(np.linalg.norm(xyz - last))
            self.last_xyz[s] = xyz
        out = np.zeros(self.n_pairs)
        for k, (a, b) in enumerate(zip(self.tx, self.rx, strict=True)):
            out[self.link_pair[k]] = moved.get(int(a), 0.0) + moved.get(int(b), 0.0)
        return out

    def step(self, truths: dict[int, VehicleTruth], frames_from: dict[int, int],
             rng: np.random.Generator) -> tuple[LinkTable, list[np.ndarray]]:
        """The link table of this tick and, per link, which of the sender's frames got through.

        ``frames_from[sysid]`` is how many frames that UAV transmitted this tick.
        """
        geo, tx_head, rx_head, active = self.geometry(truths)
        moved = self._moved(truths) if self.scn.radio.shadowing_sigma_db > 0 else None
        rssi, mean, err, p = self.evaluate(geo, tx_head, rx_head, rng, moved)
        p = np.where(active, p, 0.0)
        masks = []
        delivered = np.zeros(self.n, dtype=int)
        dropped = np.zeros(self.n, dtype=int)
        for k in range(self.n):  # draw order: links sorted, then frames in order
            count = frames_from.get(int(self.tx[k]), 0) if active[k] else 0
            mask = rng.random(count) < p[k]
            masks.append(mask)
            delivered[k] = int(mask.sum())
            dropped[k] = count - delivered[k]
        table = LinkTable(self.tx, self.rx, active, rssi, mean, err, p, delivered, dropped)
        return table, masks
