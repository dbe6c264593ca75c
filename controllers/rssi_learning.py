"""Learning the environment-specific RSSI model of the own antenna (docs/models.md section
6.1, which has the measurements behind each choice).

Unknowns of the own receiving side: G_max, G_min and the shift angle theta_env. Each
sample is an RSSI reading with the geometry it was taken in: the own position and
antenna heading, the neighbour's estimated position, and the neighbour's antenna
heading as it shared it (NAMED_VALUE_FLOAT ``ant``). The residual

    r_i(p) = z_i - [free(d_i) + G_peer - L_peer,i + (G_max - G_max,ds)
                    + G(los_i + shift - theta_i; G_max, G_min)]

is minimised over a sliding window by bounded Levenberg-Marquardt
(`estimators.least_squares`: a fixed order of operations), warm-started, with
``G_max <= datasheet``, ``|shift| <= 45 deg`` and the depth G_max - G_min in
[1, datasheet depth + 20] dB; an estimate on the shift's or the depth's bound is
reported (`Diagnostics.at_bound`) and never counts as converged.

* ``L_peer``: the neighbour's gain below its peak, the datasheet's pattern at the heading
  it shared for the reading against its optimum by the shift it shares (``shf``, the
  latest): a neighbour re-pointing between the own slots is then not fitted as the own
  pattern's shape.
* ``(G_max - G_max,ds)``: one link sees only the sum of both ends' peaks; the neighbour's
  is taken as far below its datasheet as the own (the even split), and the learned model
  predicts with that peer gain.
* Samples leaving the window are marginalised into a quadratic prior on the pattern's
  shape (G_max projected out), faded with ``memory_s``.
* The sd: the larger of the Gauss-Newton one and a leverage-corrected block sandwich over
  ``BLOCK_S`` blocks of consecutive samples (`_sd`).
* Excitation: while uncertain, a +-10 deg sine dither in the own slot
  (`controllers.dither`: slots by a colouring of the link graph, the period), none before
  ``settle_s``; both readings of a tick (LINK_RSSI and LINK_REMOTE_RSSI) are samples.
* When: a refit is due every ``refit_every`` own-slot ticks, which ends a dither half-sweep
  for every antenna of the slot at once. The window is taken then, and the fit on it runs
  ``stagger`` (an index) modulo the refit interval ticks later (`poll`: a tick has
  passed), so that a slot's antennas do not all fit in the same tick
  (`controllers.antenna.antenna_learner` gives each antenna of the scenario its index).
  Once converged, a refit is due every ``converged_refit_every`` such intervals.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from comms import smallmat
from comms.timebase import ticks_in
from controllers.dither import dither_period
from estimators.least_squares import (
    Solution,
    apply,
    block_meat,
    block_shifts,
    bounded_least_squares,
    gram,
    project,
)
from estimators.rssi_model import RssiModel

# the fit's box: a shift within the main lobe's half-width (a search range, not a belief:
# an estimate on it is reported as such and is never converged)
SHIFT_BOUND_RAD = math.radians(45.0)
BOUND_TOL = 1e-3  # an estimate this close to a bound (its units) is at it
BLOCK_S = 1.0  # the sandwich covariance's blocks of consecutive samples
PEER_POINTING_DB = 3.0  # what the neighbour's pointing adds to a learned model's error
# once converged, a learner refits every 4th interval (docs/models.md 6.1, when a fit runs)
CONVERGED_REFIT_EVERY = 4


@dataclass(frozen=True)
class Sample:
    rssi_dbm: float
    own_xy: tuple[float, float]
    antenna_rad: float  # own boresight, world frame
    peer_xy: tuple[float, float]
    dz_m: float = 0.0
    # the neighbour's antenna heading at the reading, as it shares it over the air (world
    # frame); None: not shared, its gain is taken at its peak
    peer_antenna_rad: float | None = None


@dataclass(frozen=True)
class _Window:
    """What a fit works on, taken when it fell due: the samples and their times, the
    neighbour's shift as it shared it then, and the prior's state then (copies: the
    arrays are built when the fit runs, so that taking a window costs next to nothing)."""

    samples: tuple
    times: tuple
    peer_shift_rad: float
    prior_info: np.ndarray
    prior_lin: np.ndarray
    prior_meat: np.ndarray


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
    at_bound: bool = False  # the shift or the depth on its box
    shift_sd_white_rad: float = math.inf  # the Gauss-Newton sd alone (white residuals)


class RssiLearner:
    def __init__(self, datasheet: RssiModel, dt_s: float, *, window_s: float = 15.0,
                 window_samples: int = 150, min_samples_s: float = 2.0, refit_every_s: float = 1.0,
                 shift_sd_target_rad: float = math.radians(1.5),
                 gain_sd_target_db: float = 0.5, dither_amplitude_rad: float = math.radians(10.0),
                 dither_period_s: float | None = None, memory_s: float = 120.0,
                 settle_s: float = 0.0, noise_db: float = 1.0, depth_sd_db: float = 5.0,
                 slot: int = 0, slots: int = 1, stagger: int = 0,
                 converged_refit_every: int = CONVERGED_REFIT_EVERY) -> None:
        self.datasheet = datasheet
        # a sample a tick: the window, the fit's minimum and the refit interval, in ticks. The
        # window spans window_s and holds at least window_samples: the fit's precision is set
        # by its sample count (the shift's sd goes as 1 / sqrt(n)), so at coarse steps the
        # window lengthens rather than the estimate coarsening (the environment's parameters
        # are constants; what the window forgets is the neighbour's slowly varying pointing)
        self.samples: deque[Sample] = deque(maxlen=max(ticks_in(window_s, dt_s), window_samples))
        self._times: deque[float] = deque(maxlen=self.samples.maxlen)  # each sample's t_s
        # the first fit waits for min_samples_s of distinct geometries (ticks), however many
        # readings each brought: a second reading of the same geometry adds no excitation
        self.min_ticks = ticks_in(min_samples_s, dt_s, minimum=4)
        self._ticks = 0
        self.refit_every = ticks_in(refit_every_s, dt_s)
        # once converged, a refit every this many intervals (still at a half-sweep's end)
        self.converged_refit_every = max(1, converged_refit_every)
        # a due fit runs ``stagger`` (the antenna's index) modulo the refit interval ticks
        # later, on the window as it was: before the next falls due
        self.fit_delay = stagger % max(self.refit_every, 1)
        self._due: list | None = None  # a fit not yet taken: [ticks to wait, window, solved]
        self.shift_sd_target = shift_sd_target_rad
        self.gain_sd_target = gain_sd_target_db
        self.dither_amplitude = dither_amplitude_rad
        self.dither_period_s = dither_period(dt_s) if dither_period_s is None \
            else dither_period_s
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
        self._leaving_t: list[float] = []
        # the marginalised samples' block scores, sum g_b g_b^T (faded with the prior): the
        # sandwich's meat for what the prior's rows hold
        self.prior_meat = np.zeros((3, 3))
        # the shift the neighbour learned for its antenna serving us, as it last shared it
        self.peer_shift_rad = 0.0
        # a list to append every `add`'s inputs to, (t_s, sample, remote, peer_shift_rad),
        # for replay studies (`ground.studies.learning`); None: nothing kept
        self.trace: list | None = None

    @property
    def converged(self) -> bool:
        return self.diagnostics is not None and self.diagnostics.converged

    def in_slot(self, t_s: float) -> bool:
        """Is ``t_s`` in one of this UAV's dither periods?"""
        return int(math.floor(t_s / self.dither_period_s + 1e-9)) % self.slots == self.slot

    def dither_rad(self, t_s: float, probe_rad: float = 0.0) -> float:
        """The pointing offset to add at ``t_s``: a sine while uncertain, in the own slot
        after ``settle_s``; else 0.

        ``probe_rad``: the amplitude to keep even once converged (the pointing
        controller probes with it when RSSI is all it has to find the neighbour by).
        """
        amplitude = probe_rad if self.converged else self.dither_amplitude
        # none before the plates have settled: no sample is taken then
        if amplitude == 0.0 or not self.in_slot(t_s) or t_s < self.settle_s:
            return 0.0
        return amplitude * math.sin(2.0 * math.pi * t_s / self.dither_period_s)

    def add(self, sample: Sample, t_s: float, remote_rssi_dbm: float | None = None) -> bool:
        """Store a sample taken at ``t_s`` (own slots only), and a second reading of the same
        geometry if given (the neighbour's of our transmission); refit every ``refit_every``
        ticks (at once, or from `poll` when staggered).

        True when the model changed.
        """
        if self.trace is not None:
            self.trace.append((t_s, sample, remote_rssi_dbm, self.peer_shift_rad))
        if not self.in_slot(t_s) or t_s < self.settle_s:
            return False
        readings = [sample] if remote_rssi_dbm is None else [
            sample, replace(sample, rssi_dbm=remote_rssi_dbm)]
        for reading in readings:
            if len(self.samples) == self.samples.maxlen:
                self._leaving.append(self.samples[0])
                self._leaving_t.append(self._times[0])
            self.samples.append(reading)
            self._times.append(t_s)
        self._ticks += 1
        self._since_fit += 1
        every = self.refit_every * (self.converged_refit_every if self.converged else 1)
        if self._ticks < self.min_ticks or self._since_fit < every:
            return False
        self._since_fit = 0
        changed = self.flush()  # one still waiting runs first: the next starts from it
        self._marginalise(t_s)
        window = self._window()
        if self.fit_delay == 0:
            return self._apply(self._solve(window)) or changed
        self._due = [self.fit_delay, window, None]
        return changed

    def poll(self) -> bool:
        """A tick has passed: run the waiting fit if its delay is up. True when the model
        changed."""
        if self._due is None:
            return False
        self._due[0] -= 1
        return self.flush() if self._due[0] <= 0 else False

    def prepare(self) -> None:
        """Solve the waiting fit now (off the tick's deadline), to be taken at its tick: the
        same result, as nothing but a fit changes the parameters it starts from."""
        if self._due is not None and self._due[2] is None:
            self._due[2] = self._solve(self._due[1])

    def flush(self) -> bool:
        """Run the fit taken and not yet run, whatever its time (the next one falls due, or
        the inputs have ended): True when the model changed."""
        if self._due is None:
            return False
        _, window, solved = self._due
        self._due = None
        return self._apply(solved or self._solve(window))

    def _window(self) -> _Window:
        return _Window(tuple(self.samples), tuple(self._times), self.peer_shift_rad,
                       self.prior_info.copy(), self.prior_lin.copy(), self.prior_meat.copy())

    def _residual(self, p, z, base, offset):
        """The samples' residuals at ``p`` (3,), or at each row of ``p`` (k, 3) as rows."""
        ds = self.datasheet
        g_max, depth, shift = p[..., 0:1], p[..., 1:2], p[..., 2:3]  # (1,) or (k, 1)
        # the neighbour's peak is taken as far below its datasheet as ours is: a link's
        # readings see only the sum of both ends' peaks (docs/models.md 6.1, the peaks)
        return z - base - (g_max - ds.gain_max_dbi) - ds.pattern.gain_dbi(offset + shift, g_max,
                                                                          g_max - depth)

    def _marginalise(self, t_s: float) -> None:
        """Fade the prior to ``t_s``, then fold in the samples that left the window, each
        residual linearised at the current estimate (central differences)."""
        if self._prior_t is not None:
            fade = math.exp(-(t_s - self._prior_t) / self.memory_s)
            self.prior_info *= fade
            self.prior_lin *= fade
            self.prior_meat *= fade
        self._prior_t = t_s
        if not self._leaving:
            return
        z, base, offset = self._arrays(self._leaving, self.peer_shift_rad)
        times = np.array(self._leaving_t)
        self._leaving, self._leaving_t = [], []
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
        self.prior_meat += block_meat(jac, self._residual(p, z, base, offset), times, BLOCK_S)

    @staticmethod
    def _prior_rows(info: np.ndarray, lin: np.ndarray):
        """The prior on the pattern's shape (depth, shift) as two residual rows on p[1:]:
        ||L^T q + L^-1 b||^2 = q^T Lambda q + 2 b^T q + const. G_max is marginalised out
        (the Schur complement): it also carries the neighbour's transmit gain, which steps
        when the neighbour learns its own shift and re-points (by its pattern's loss at
        that shift, 0.5-2.2 dB for shifts of 10-20 deg), so only the window speaks for it."""
        if info[0, 0] <= 0.0:
            return None
        k = info[1:, :1] / info[0, 0]
        shape = info[1:, 1:] - k * info[:1, 1:]  # the outer product k info[0, 1:]
        lower = smallmat.cholesky(shape + 1e-9 * np.eye(2))
        return lower.T, smallmat.solve_lower(lower, lin[1:] - k[:, 0] * lin[0])

    def _arrays(self, s, peer_shift_rad: float):
        z = np.array([x.rssi_dbm for x in s])
        own = np.array([x.own_xy for x in s])
        peer = np.array([x.peer_xy for x in s])
        theta = np.array([x.antenna_rad for x in s])
        dz = np.array([x.dz_m for x in s])
        d = np.sqrt(((peer - own) ** 2).sum(axis=1) + dz * dz)
        los = np.arctan2(peer[:, 1] - own[:, 1], peer[:, 0] - own[:, 0])
        base = self.datasheet.free_space_db(d) + self.datasheet.peer_gain_dbi \
            - self._peer_loss(s, los, peer_shift_rad)
        return z, base, los - theta

    def _sd(self, jac: np.ndarray, fun: np.ndarray, n: int, rms: float, window: _Window
            ) -> tuple[np.ndarray, float]:
        """The sd of G_max, G_min and the shift at the solution, and the shift's Gauss-Newton
        sd alone. The first is the larger of the Gauss-Newton one (white residuals of the
        window's rms) and a block sandwich, which holds for residuals correlated within
        ``BLOCK_S`` of consecutive samples: the window's blocks by `block_shifts`, the
        marginalised ones as H^-1 (sum_b g_b g_b^T) H^-1 with g_b = J_b^T r_b their scores
        when they left (G_max projected out, as the prior's rows have it), and the depth
        prior's row as white."""
        try:
            info_all = gram(jac)  # the prior's rows add its information
            h_inv = smallmat.spd_inverse(info_all)
        except np.linalg.LinAlgError:
            return np.full(3, math.inf), math.inf
        meat = np.zeros((3, 3))
        meat[1, 1] += rms**2 * jac[n, 1] ** 2  # the datasheet depth's row
        info = window.prior_info
        if n + 1 < len(jac) and info[0, 0] > 0.0:
            # the prior's rows hold the shape part of the marginalised samples (G_max
            # projected out, as in `_prior_rows`): their scores the same way
            proj = np.hstack([-info[1:, :1] / info[0, 0], np.eye(2)])
            meat[1:, 1:] += smallmat.matmul(smallmat.matmul(proj, window.prior_meat), proj.T)
        white = float(math.sqrt(max(h_inv[2, 2], 0.0)) * rms)
        shifts = block_shifts(jac[:n], fun[:n], np.array(window.times), info_all, BLOCK_S)
        if not np.isfinite(shifts).all():  # one block holds all there is of a parameter
            return np.full(3, math.inf), white
        sd = np.zeros(3)
        for cov in (h_inv * rms**2,
                    smallmat.matmul(smallmat.matmul(h_inv, meat), h_inv) + shifts):
            # G_min = G_max - depth: its variance from the pair's covariance
            var_min = cov[0, 0] + cov[1, 1] - 2.0 * cov[0, 1]
            sd = np.maximum(sd, np.sqrt(np.maximum([cov[0, 0], var_min, cov[2, 2]], 0.0)))
        return sd, white

    def _peer_loss(self, s, los: np.ndarray, peer_shift_rad: float) -> np.ndarray:
        """The neighbour's gain below its peak at each sample (the datasheet's pattern): at
        the heading it shared then, against its optimum by ``peer_shift_rad`` (the shift it
        shared last, when the fit fell due)."""
        ds = self.datasheet
        heading = np.array([np.nan if x.peer_antenna_rad is None else x.peer_antenna_rad
                            for x in s])
        known = ~np.isnan(heading)
        loss = np.zeros(len(heading))
        if known.any():
            err = los[known] + math.pi + peer_shift_rad - heading[known]
            loss[known] = ds.peer_gain_dbi - ds.pattern.gain_dbi(err, ds.peer_gain_dbi,
                                                                 ds.gain_min_dbi)
        return loss

    def _solve(self, window: _Window) -> tuple[Diagnostics, Solution, float]:
        """The fit to ``window`` (`_window`) from the present parameters, the learner left
        as it is: its diagnostics, the solution and its residual rms (`_apply` takes it)."""
        z, base, offset = self._arrays(window.samples, window.peer_shift_rad)
        ds = self.datasheet
        prior = self._prior_rows(window.prior_info, window.prior_lin)
        depth = ds.gain_max_dbi - ds.gain_min_dbi
        # the datasheet's depth as a prior, sd depth_sd_db, in the residuals' units (noise_db)
        depth_weight = self.noise_db / self.depth_sd_db

        def residuals(ps):  # each row of ps (k, 3): the Jacobian's points in one call
            rows = [self._residual(ps, z, base, offset), depth_weight * (ps[:, 1:2] - depth)]
            if prior is not None:
                rows.append(smallmat.matvec_rows(prior[0], ps[:, 1:]) + prior[1])
            return np.concatenate(rows, axis=1)

        lower = [ds.gain_min_dbi + 1.0 - 20.0, 1.0, -SHIFT_BOUND_RAD]
        upper = [ds.gain_max_dbi, depth + 20.0, SHIFT_BOUND_RAD]
        x0 = np.clip(self.params, np.array(lower) + 1e-9, np.array(upper) - 1e-9)
        sol = bounded_least_squares(lambda p: residuals(p[None, :])[0], x0, lower, upper,
                                    x_scale=[1.0, 1.0, 0.1], fun_many=residuals)
        dof = max(len(z) - 3, 1)
        rms = float(math.sqrt(np.sum(sol.fun[:len(z)] ** 2) / dof))
        sd, white = self._sd(sol.jac, sol.fun, len(z), rms, window)
        x = sol.x
        at_bound = bool(min(x[1] - lower[1], upper[1] - x[1]) < BOUND_TOL
                        or min(x[2] - lower[2], upper[2] - x[2]) < BOUND_TOL)
        converged = bool(sol.success and not at_bound and sd[2] < self.shift_sd_target
                         and sd[0] < self.gain_sd_target)
        return Diagnostics(len(z), rms, float(sd[0]), float(sd[1]), float(sd[2]), converged,
                           self.fits + 1, int(sol.status), at_bound, white), sol, rms

    def _apply(self, solved: tuple[Diagnostics, Solution, float]) -> bool:
        """Take a solved fit (`_solve`): True when the model changed."""
        (self.diagnostics, sol, rms), ds = solved, self.datasheet
        self.fits += 1
        if not sol.success:
            return False
        self.params = sol.x
        # the fit saw a steady transmitter; in use the neighbour's own pointing varies
        # by a few dB that the model cannot know: widen the noise by that much
        self.model = ds.learned(float(sol.x[0]), float(sol.x[0] - sol.x[1]), float(sol.x[2]),
                                math.hypot(rms, PEER_POINTING_DB),
                                ds.peer_gain_dbi + float(sol.x[0]) - ds.gain_max_dbi)
        return True
