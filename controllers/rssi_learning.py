"""Learning the environment-specific RSSI model of the own antenna (docs/models.md section 6.1).

Unknowns of the own receiving side: G_max, G_min and the shift angle
theta_env. Each sample is an RSSI reading with the geometry it was taken in:
the own position and antenna heading, the neighbour's estimated position.
The model is `estimators.rssi_model.RssiModel` (the transmitter's term is its
peak gain: the neighbour points at us), so

    r_i(p) = z_i - [free(d_i) + G_peer + G(los_i + shift - theta_i; G_max, G_min)]

is minimised over a sliding window by bounded Levenberg-Marquardt
(`estimators.least_squares`: a fixed order of operations, so the same fit on
every machine), warm-started from the previous solution, with bounds
``G_max <= datasheet``, ``|shift| <= 20 deg`` and ``G_min`` at least 1 dB below
``G_max`` (the fit's parameter is the depth G_max - G_min, in [1, datasheet depth
+ 20] dB).

The environment's parameters are constants, so what a sample says must not be lost when
it leaves the window. A sample leaving it is marginalised, as sliding-window
estimators do: its residual, linearised at the estimate of the moment, joins a
quadratic prior on the parameters (information Lambda = sum J^T J, and sum J^T a for
the linearised residuals a + J p). Its part on the pattern's shape (depth and shift,
G_max marginalised out: the level also carries the neighbour's pointing) enters every
later fit as two rows ``L^T q + L^-1 b`` with ``L L^T = Lambda``. The prior fades
with the time constant ``memory_s``, so the estimate can still follow a slow change.
Without it the sd grew back past its target as the dithered samples left the window,
and the dither resumed once or twice a minute (measured on the step-size issue's
pairs: 8-16 % of a 2 min run spent dithering, against 3-10 % with the prior at the
same +-25 deg; the dither was most of the controller's loss against perfect pointing).

Learning needs excitation: while the estimate is uncertain the controller adds
a dither to its pointing (`dither_rad`), a slow sine that sweeps the pointing
error across the main lobe; the dither stops once the standard deviations of
the shift and of G_max (from the Gauss-Newton covariance at the solution, with
the residual variance) are below their targets, and comes back if they grow.
The dither costs RSSI while it runs, so it is short: +-15 deg (near the peak a
sample's information on the shift and its loss both grow as the offset squared, so
a wide sweep buys nothing per dB lost), and a first fit after 2 s of samples. Measured
on the step-size issue's pairs, against +-25 deg and 4 s: +0.2 dB of mean RSSI. Its
price: the pattern's depth is weakly seen at +-15 deg. The datasheet's depth is
therefore a prior of the fit (sd ``depth_sd_db``, one residual row scaled by the
radio's ``noise_db``); without it the depth ran to its bound in one acda_pair run and
took an 18 deg shift to 9.5. Even so acda_pair's 18 deg shift is learned as 19.3-20
over 10 seeds (16-19 at +-25 deg, with less RSSI).

The received RSSI also carries the transmitter's gain, so a neighbour that
dithers at the same time corrupts the fit (measured: a 12 degree shift learned
as 1 to 5 degrees). Dithering is therefore time-slotted: UAV number ``slot``
of ``slots`` (its index among the scenario's vehicles) dithers, and records
samples, only during its own dither periods, when every neighbour holds its
antenna steady; and none before ``settle_s`` (the controller passes the longest
slew, 180 deg at the plates' rate limit), while the plates' first slews onto their
neighbours, the neighbour's too, change the received power in ways the own model
cannot explain (measured: a 13 deg shift learned as 6 from them, and then kept).

A tick can bring two readings of one geometry: the own LINK_RSSI, and the
neighbour's reading of our transmission (LINK_REMOTE_RSSI, as a telemetry radio
returns it). The channel is reciprocal (the same two gains and path) and draws its
noise per direction, so both join the window as samples; the first fit still waits
for ``min_samples_s`` of ticks, since a second reading adds no excitation. Measured
on the step-size issue's pairs: -0.02 dB of mean RSSI at dt 0.1, +0.08 at 0.5 and
+0.34 at 1 s, where samples are fewest.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from comms import smallmat
from comms.timebase import ticks_in
from estimators.least_squares import apply, bounded_least_squares, gram, project
from estimators.rssi_model import RssiModel

SHIFT_BOUND_RAD = math.radians(20.0)
PEER_POINTING_DB = 3.0  # what the neighbour's pointing adds to a learned model's error


@dataclass(frozen=True)
class Sample:
    rssi_dbm: float
    own_xy: tuple[float, float]
    antenna_rad: float  # own boresight, world frame
    peer_xy: tuple[float, float]
    dz_m: float = 0.0


@dataclass(frozen=True)
class Diagnostics:
    """What the last fit says about itself."""

    samples: int
    residual_rms_db: float
    gain_max_sd_db: float
    gain_min_sd_db: float
    shift_sd_rad: float
    converged: bool
    fits: int
    status: int  # `estimators.least_squares.Solution.status` (> 0: a solution)


class RssiLearner:
    def __init__(self, datasheet: RssiModel, dt_s: float, *, window_s: float = 15.0,
                 window_samples: int = 150, min_samples_s: float = 2.0, refit_every_s: float = 1.0,
                 shift_sd_target_rad: float = math.radians(1.5),
                 gain_sd_target_db: float = 0.5, dither_amplitude_rad: float = math.radians(15.0),
                 dither_period_s: float = 4.0, memory_s: float = 120.0, settle_s: float = 0.0,
                 noise_db: float = 1.0, depth_sd_db: float = 5.0, slot: int = 0,
                 slots: int = 1) -> None:
        self.datasheet = datasheet
        # a sample a tick: the window, the fit's minimum and the refit interval, in ticks. The
        # window spans window_s and holds at least window_samples: the fit's precision is set
        # by its sample count (the shift's sd goes as 1 / sqrt(n)), so at coarse steps the
        # window lengthens rather than the estimate coarsening (the environment's parameters
        # are constants; what the window forgets is the neighbour's slowly varying pointing)
        self.samples: deque[Sample] = deque(maxlen=max(ticks_in(window_s, dt_s), window_samples))
        # the first fit waits for min_samples_s of distinct geometries (ticks), however many
        # readings each brought: a second reading of the same geometry adds no excitation
        self.min_ticks = ticks_in(min_samples_s, dt_s, minimum=4)
        self._ticks = 0
        self.refit_every = ticks_in(refit_every_s, dt_s)
        self.shift_sd_target = shift_sd_target_rad
        self.gain_sd_target = gain_sd_target_db
        self.dither_amplitude = dither_amplitude_rad
        self.dither_period_s = dither_period_s
        self.slot, self.slots = slot, max(1, slots)
        # fitted as (G_max, depth = G_max - G_min, shift): a depth >= 1 dB keeps the pattern's
        # peak a peak (box bounds on G_max and G_min alone let G_min pass G_max, and an
        # inverted pattern sends the controller to point away: measured at 1 s steps)
        self.params = np.array([datasheet.gain_max_dbi,
                                datasheet.gain_max_dbi - datasheet.gain_min_dbi, 0.0])
        self.model = datasheet
        self.diagnostics: Diagnostics | None = None
        self._since_fit = 0
        self.fits = 0
        # the marginalised samples' prior: information, its linear term, and when it was
        # last faded (memory_s); the samples that left the window since the last fit
        self.memory_s = memory_s
        self.settle_s = settle_s
        self.noise_db, self.depth_sd_db = noise_db, depth_sd_db
        self.prior_info = np.zeros((3, 3))
        self.prior_lin = np.zeros(3)
        self._prior_t: float | None = None
        self._leaving: list[Sample] = []

    @property
    def converged(self) -> bool:
        return self.diagnostics is not None and self.diagnostics.converged

    def in_slot(self, t_s: float) -> bool:
        """Is ``t_s`` in one of this UAV's dither periods?"""
        return int(math.floor(t_s / self.dither_period_s + 1e-9)) % self.slots == self.slot

    def dither_rad(self, t_s: float, probe_rad: float = 0.0) -> float:
        """The pointing offset to add now: a sine while uncertain, in the own slot; else 0.

        ``probe_rad``: the amplitude to keep even once converged (the pointing
        controller probes with it when RSSI is all it has to find the neighbour by).
        """
        amplitude = probe_rad if self.converged else self.dither_amplitude
        if amplitude == 0.0 or not self.in_slot(t_s):
            return 0.0
        return amplitude * math.sin(2.0 * math.pi * t_s / self.dither_period_s)

    def add(self, sample: Sample, t_s: float, remote_rssi_dbm: float | None = None) -> bool:
        """Store a sample taken at ``t_s`` (own slots only), and a second reading of the same
        geometry if given (the neighbour's of our transmission); refit every ``refit_every``
        ticks.

        True when the model changed.
        """
        if not self.in_slot(t_s) or t_s < self.settle_s:
            return False
        readings = [sample] if remote_rssi_dbm is None else [
            sample, replace(sample, rssi_dbm=remote_rssi_dbm)]
        for reading in readings:
            if len(self.samples) == self.samples.maxlen:
                self._leaving.append(self.samples[0])
            self.samples.append(reading)
        self._ticks += 1
        self._since_fit += 1
        if self._ticks < self.min_ticks or self._since_fit < self.refit_every:
            return False
        self._since_fit = 0
        self._marginalise(t_s)
        return self.fit()

    def _residual(self, p, z, base, offset):
        pattern = self.datasheet.pattern
        return z - base - pattern.gain_dbi(offset + p[2], p[0], p[0] - p[1])

    def _marginalise(self, t_s: float) -> None:
        """Fade the prior to ``t_s``, then fold in the samples that left the window, each
        residual linearised at the current estimate (central differences)."""
        if self._prior_t is not None:
            fade = math.exp(-(t_s - self._prior_t) / self.memory_s)
            self.prior_info *= fade
            self.prior_lin *= fade
        self._prior_t = t_s
        if not self._leaving:
            return
        z, base, offset = self._arrays(self._leaving)
        self._leaving = []
        p = self.params
        jac = np.empty((len(z), 3))
        for i, h in enumerate((1e-4, 1e-4, 1e-5)):
            e = np.zeros(3)
            e[i] = h
            jac[:, i] = (self._residual(p + e, z, base, offset)
                         - self._residual(p - e, z, base, offset)) / (2.0 * h)
        a = self._residual(p, z, base, offset) - apply(jac, p)  # r(q) ~ a + J q
        self.prior_info += gram(jac)
        self.prior_lin += project(jac, a)

    def _prior_rows(self):
        """The prior on the pattern's shape (depth, shift) as two residual rows on p[1:]:
        ||L^T q + L^-1 b||^2 = q^T Lambda q + 2 b^T q + const. G_max is marginalised out
        (the Schur complement): it also carries the neighbour's transmit gain, which steps
        when the neighbour learns its own shift and re-points (by its pattern's loss at
        that shift, 0.5-2.2 dB for shifts of 10-20 deg), so only the window speaks for it."""
        info, lin = self.prior_info, self.prior_lin
        if info[0, 0] <= 0.0:
            return None
        k = info[1:, :1] / info[0, 0]
        shape = info[1:, 1:] - k * info[:1, 1:]  # the outer product k info[0, 1:]
        lower = smallmat.cholesky(shape + 1e-9 * np.eye(2))
        return lower.T, smallmat.solve_lower(lower, lin[1:] - k[:, 0] * lin[0])

    def _arrays(self, s=None):
        s = self.samples if s is None else s
        z = np.array([x.rssi_dbm for x in s])
        own = np.array([x.own_xy for x in s])
        peer = np.array([x.peer_xy for x in s])
        theta = np.array([x.antenna_rad for x in s])
        dz = np.array([x.dz_m for x in s])
        d = np.sqrt(((peer - own) ** 2).sum(axis=1) + dz * dz)
        los = np.arctan2(peer[:, 1] - own[:, 1], peer[:, 0] - own[:, 0])
        base = self.datasheet.free_space_db(d) + self.datasheet.peer_gain_dbi
        return z, base, los - theta

    def fit(self) -> bool:
        z, base, offset = self._arrays()
        ds = self.datasheet
        prior = self._prior_rows()
        depth = ds.gain_max_dbi - ds.gain_min_dbi
        # the datasheet's depth as a prior, sd depth_sd_db, in the residuals' units (noise_db)
        depth_weight = self.noise_db / self.depth_sd_db

        def residual(p):
            rows = [self._residual(p, z, base, offset), [depth_weight * (p[1] - depth)]]
            if prior is not None:
                rows.append(smallmat.matvec(prior[0], p[1:]) + prior[1])
            return np.concatenate(rows)

        lower = [ds.gain_min_dbi + 1.0 - 20.0, 1.0, -SHIFT_BOUND_RAD]
        upper = [ds.gain_max_dbi, depth + 20.0, SHIFT_BOUND_RAD]
        x0 = np.clip(self.params, np.array(lower) + 1e-9, np.array(upper) - 1e-9)
        sol = bounded_least_squares(residual, x0, lower, upper, x_scale=[1.0, 1.0, 0.1])
        self.fits += 1
        dof = max(len(z) - 3, 1)
        rms = float(math.sqrt(np.sum(sol.fun[:len(z)] ** 2) / dof))
        jtj = gram(sol.jac)  # the prior's rows add its information
        try:
            cov = smallmat.spd_inverse(jtj) * rms**2
            # G_min = G_max - depth: its variance from the pair's covariance
            var_min = cov[0, 0] + cov[1, 1] - 2.0 * cov[0, 1]
            sd = np.sqrt(np.maximum([cov[0, 0], var_min, cov[2, 2]], 0.0))
        except np.linalg.LinAlgError:
            sd = np.full(3, math.inf)
        converged = bool(sol.success and sd[2] < self.shift_sd_target
                         and sd[0] < self.gain_sd_target)
        self.diagnostics = Diagnostics(len(z), rms, float(sd[0]), float(sd[1]), float(sd[2]),
                                       converged, self.fits, int(sol.status))
        if not sol.success:
            return False
        self.params = sol.x
        # the fit saw a steady transmitter; in use the neighbour's own pointing varies
        # by a few dB that the model cannot know: widen the noise by that much
        self.model = ds.learned(float(sol.x[0]), float(sol.x[0] - sol.x[1]), float(sol.x[2]),
                                math.hypot(rms, PEER_POINTING_DB))
        return True
