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
import operator
from dataclasses import dataclass

import numpy as np

from comms.angles import wrap_angle
from comms.radio import (
    LinkSide,
    Pattern,
    blockage_loss_db,
    delivery_probability,
    line_of_sight,
    shadowing_step,
    side_gain_dbi,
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
        # Links come in both directions: link k = (a, b) is a's antenna towards b as
        # transmitter, and ``rev[k]`` = (b, a) is the same antenna pair the other way, so
        # every antenna side is evaluated once, as the transmitter side of its own link.
        index = {link: k for k, link in enumerate(links)}
        self.rev = np.array([index[(b, a)] for a, b in links], dtype=int)
        self._mounted = np.array([mounted(a, b) for a, b in links], dtype=bool)
        self._all_mounted = bool(self._mounted.all())
        pairs = sorted({(min(a, b), max(a, b)) for a, b in links})
        pair_index = {p: i for i, p in enumerate(pairs)}
        self.link_pair = np.array([pair_index[(min(a, b), max(a, b))] for a, b in links],
                                  dtype=int)
        self.n_pairs = len(pairs)
        self.pair_a = np.array([self.vidx[a] for a, _ in pairs], dtype=int)
        self.pair_b = np.array([self.vidx[b] for _, b in pairs], dtype=int)
        # the bearing of link (a, b) is the pair's bearing, plus pi when a is the pair's second
        self._flip = np.array([0.0 if a < b else math.pi for a, b in links])
        self._sides()
        # links are sorted by transmitter: each vehicle's antenna sides are one run of links
        peers_of = {s: tuple(b for a, b in links if a == s) for s in self.sysids}
        self._peers = [(s, peers, operator.itemgetter(*peers))
                       for s, peers in peers_of.items() if peers]
        self.zones = tuple((np.array(z.polygon, dtype=float), z.loss_db) for z in radio.blockage)
        self.zone_on = [True] * len(self.zones)
        self._index = index
        self._side_loss: np.ndarray | None = None  # per link, the transmitter side's dB
        self.shadow_db: np.ndarray | None = None
        self.last_xyz: dict[int, tuple[float, ...]] = {}

    def _sides(self) -> None:
        """Per-link environment arrays of the transmitter side, from the per-UAV environment."""
        e = np.array([self._env[int(s)] for s in self.tx]) if self.n else np.zeros((0, 3))
        self._gain_max, self._gain_min, self._shift = e[:, 0].copy(), e[:, 1].copy(), e[:, 2]
        self._offset = self._flip + self._shift  # optimum = pair bearing + offset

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

    def set_antenna_loss(self, sysid: int, peer: int, loss_db: float) -> bool:
        """Attenuate ``sysid``'s antenna towards ``peer`` by ``loss_db`` (both directions,
        from now on; 0 removes it). False if the topology has no such link."""
        k = self._index.get((sysid, peer))
        if k is None:
            return False
        loss = np.zeros(self.n) if self._side_loss is None else self._side_loss
        loss[k] = max(0.0, float(loss_db))
        self._side_loss = loss if loss.any() else None
        return True

    def geometry(self, truths: dict[int, VehicleTruth]):
        """Vehicle positions, every antenna side's boresight, and which links are active.

        Positions are ``(n_vehicles, 3)`` in sysid order; headings are per link, the
        transmitter's antenna towards the receiver. Lost vehicles make their links inactive.
        """
        here = [truths.get(s) for s in self.sysids]
        present = np.array([t is not None for t in here], dtype=bool)
        pos = np.array([(0.0, 0.0, 0.0) if t is None else t.xyz_m for t in here], dtype=float)
        values: list[float] = []
        for s, peers, getter in self._peers:  # in link order
            t = truths.get(s)
            plates = {} if t is None else t.plate_heading_rad
            try:
                got = getter(plates)  # a tuple, or the value itself for a single peer
                values.extend(got if len(peers) > 1 else (got,))
            except KeyError:  # a plate not reported: its link is evaluated at heading 0
                values.extend(plates.get(p, 0.0) for p in peers)
        heading = np.array(values, dtype=float)
        return pos, heading, present[self.tx_i] & present[self.rx_i]

    def evaluate(self, pos: np.ndarray, heading: np.ndarray, rng: np.random.Generator,
                 moved_m: np.ndarray | None = None):
        """RSSI (noisy and mean), receiver pointing error and delivery odds of every link.

        Free space and bearings are computed once per unordered pair and each antenna
        side's gain once (as its own link's transmitter side, reused for the reverse link).
        """
        radio = self.scn.radio
        x, y, z = np.ascontiguousarray(pos.T)
        a, b = self.pair_a, self.pair_b
        bearing, free = line_of_sight(x[b] - x[a], y[b] - y[a], z[b] - z[a],
                                      radio.tx_power_dbm, radio.frequency_hz)
        delta = bearing[self.link_pair]
        delta += self._offset
        np.subtract(heading, delta, out=delta)
        delta = wrap_angle(delta)
        side = LinkSide(self._gain_max, self._gain_min, self._shift, heading, self._mounted)
        gain = side_gain_dbi(self.pattern, delta, side, self._all_mounted)
        mean = free[self.link_pair]
        mean += gain
        mean += gain[self.rev]
        zones = tuple(z for z, on in zip(self.zones, self.zone_on, strict=True) if on)
        if zones:
            mean -= blockage_loss_db(pos[self.tx_i, :2], pos[self.rx_i, :2], zones)
        if self._side_loss is not None:  # each link crosses its own side and the reverse's
            mean -= self._side_loss + self._side_loss[self.rev]
        err = delta[self.rev]
        noise = rng.standard_normal(self.n)
        noise *= radio.noise_sigma_db
        if radio.shadowing_sigma_db > 0.0:
            moved = np.zeros(self.n_pairs) if moved_m is None else moved_m
            self.shadow_db = shadowing_step(self.shadow_db, moved, radio.shadowing_sigma_db,
                                            radio.shadowing_corr_m, rng)
            mean += self.shadow_db[self.link_pair]
        rssi = mean + noise
        p = delivery_probability(rssi - radio.sensitivity_dbm, radio.per_midpoint_db,
                                 radio.per_slope_db)
        return rssi, mean, err, p

    def _moved(self, truths: dict[int, VehicleTruth]) -> np.ndarray:
        """Distance each pair's ends moved since the last tick (sum of both ends)."""
        moved = {}
        for s, t in truths.items():
            xyz = tuple(t.xyz_m)
            last = self.last_xyz.get(s)
            # math.dist, not np.linalg.norm: a 1-D norm is a BLAS dot product, whose last bit
            # depends on the CPU's kernel (comms.smallmat)
            moved[s] = 0.0 if last is None else math.dist(xyz, last)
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
        pos, heading, active = self.geometry(truths)
        moved = self._moved(truths) if self.scn.radio.shadowing_sigma_db > 0 else None
        rssi, mean, err, p = self.evaluate(pos, heading, rng, moved)
        p = np.where(active, p, 0.0)
        # draw order: links sorted, then frames in order, as one draw of all of them (the
        # stream's doubles come out the same one at a time or together)
        sent = np.array([frames_from.get(s, 0) for s in self.sysids], dtype=int)[self.tx_i]
        counts = np.where(active, sent, 0)
        hit = rng.random(int(counts.sum())) < np.repeat(p, counts)
        masks = np.split(hit, np.cumsum(counts)[:-1])
        delivered = np.bincount(np.repeat(np.arange(self.n), counts), weights=hit,
                                minlength=self.n).astype(int)
        dropped = counts - delivered
        table = LinkTable(self.tx, self.rx, active, rssi, mean, err, p, delivered, dropped)
        return table, masks
