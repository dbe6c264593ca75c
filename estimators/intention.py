"""Online intention estimation for a smooth-turn neighbour (docs/models.md section 5.3).

Input, each step: the neighbour filter's estimate of the maneuver it flies
(speed v and turn rate omega, from its kept mode K). Per-step estimates
from noisy positions inflate the variances (the seed's table: speed variance
three times too large), so this works per maneuver *segment*:

* a switch is declared when the mean of the last ``window`` samples leaves the
  current segment's mean by more than a threshold (``n_sigma`` times the
  measured noise of that difference, at least ``omega_floor`` /
  ``speed_floor``) for ``confirm`` consecutive steps; the interval since the
  previous switch is one holding time sample;
* a segment's maneuver is the mean of the filtered (v, omega) over its settled
  part (after ``settle_s``, when the filter has caught up with the switch);
  kappa = omega / v;
* the segment values update the pdf parameters recursively (no stored
  history), with docs/models.md's formulas:

      mu[k]  = (k-1)/k mu[k-1] + x[k]/k
      var[k] = (k-2)/(k-1) var[k-1] + (x[k] - mu[k-1])^2 / k     (exact; see RunningStats)
      lam[j] = j lam[j-1] / (j - 1 + lam[j-1] tau[j])

* measurement noise is corrected for: each segment value carries an error
  variance (the spread of its samples over their count, inflated for their
  correlation over about ``window`` samples), and the running mean of that
  error variance is subtracted from the sample variance;
* switches to a maneuver too close to the previous one for the detector to
  see thin the switching process; a thinned Poisson process is Poisson with
  rate q lam, so the rate is divided by the detection probability q, computed
  from the current pdf estimates (Gauss-Legendre over both speeds, closed form
  in the curvatures);
* short segments. After a declared switch the detector ignores ``settle_s``
  (b) and then needs two windows (w each: the test window and as many trusted
  samples) before it can declare the next one. A segment that ends within b
  is never sampled: its value is lost, which thins the values but does not
  bias their variance (the values are independent of the holds). A segment
  that ends in [b, b + 2w) is sampled for at most 2w and then merges with the
  next one, whose samples run for about a mean hold H: the merged value is
  w_o x_old + (1 - w_o) x_new with w_o about w / (w + H), whose variance is
  (w_o^2 + (1 - w_o)^2) sigma^2, about (1 - 2 w_o) sigma^2. With holds
  Exp(1/H) the merging fraction is exp(-b/H) (1 - exp(-2w/H)), so the sample
  variance of the values is sigma^2 c with

      c = 1 - 2 exp(-b/H) (1 - exp(-2w/H)) w / (w + H),

  and the variances are divided by c (H the corrected mean hold). At b = 3 s,
  w = 1 s and H = 20 s, c = 0.992: with a 1 s window merging is a small
  effect. The larger bias was elsewhere and is gone: the filter's combined
  estimate is pulled towards the prior by the recent-switch hypotheses
  (segment means regressed on the true maneuvers: slope 0.96), so the samples
  come from the filter's kept mode K (slope 0.99). Measured on 16 seeds x
  10 min at dt 0.1 (estimate / realised): speed variance 0.96, curvature
  variance 1.03, mean hold 1.01; with a 2 s window 0.93, 0.96 and 1.05.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

from comms.timebase import ticks_in
from estimators.neighbour import ManeuverPrior

MIN_SEGMENTS = 3  # below this the scenario's prior is used for the MPCM points
#: how many segments the scenario's declared pdfs weigh as, once the learned ones are fed
#: back to the MPCM points (`predictive_prior`)
PRIOR_SEGMENTS = 3
CALIBRATION_SAMPLES = 30  # detector noise samples (3 s at 10 Hz) before any switch is declared


class RunningStats:
    """Recursive mean and unbiased variance of a scalar (docs/models.md 5.3).

    docs/models.md writes the variance step with the new mean, ``(x - mu[k])^2 / (k-1)``,
    which is short by a factor (k-1)/k; with the previous mean (Welford's form,
    ``(x - mu[k-1])^2 / k``) it is the exact sample variance, still without history.
    """

    def __init__(self) -> None:
        self.k = 0
        self.mean = 0.0
        self.var = 0.0

    def add(self, value: float) -> None:
        self.k += 1
        k = self.k
        previous = self.mean
        self.mean = (k - 1) / k * self.mean + value / k
        if k >= 2:
            self.var = (k - 2) / (k - 1) * self.var + (value - previous) ** 2 / k


@dataclass(frozen=True)
class IntentionEstimate:
    speed_mean_mps: float
    speed_var: float
    curvature_mean_per_m: float
    curvature_var: float
    mean_hold_s: float
    segments: int  # completed segments behind the estimate

    def to_prior(self) -> ManeuverPrior:
        half = math.sqrt(3.0 * self.speed_var)  # uniform speed: v_min/max = mu -+ sqrt(3 var)
        return ManeuverPrior(self.speed_mean_mps - half, self.speed_mean_mps + half,
                             self.curvature_mean_per_m, self.curvature_var, self.mean_hold_s)


class IntentionEstimator:
    def __init__(self, prior: ManeuverPrior, dt_s: float, *, settle_s: float = 3.0,
                 window_s: float = 1.0, confirm_s: float = 0.3, n_sigma: float = 4.0,
                 omega_floor_rps: float = 0.02, speed_floor_mps: float = 0.3) -> None:
        self.prior = prior
        self.dt_s = dt_s
        self.settle_s = settle_s
        self.window = ticks_in(window_s, dt_s, minimum=2)  # samples in the test window
        self.confirm = ticks_in(confirm_s, dt_s)  # consecutive samples that confirm a switch
        self.n_sigma = n_sigma
        self.omega_floor = omega_floor_rps
        self.speed_floor = speed_floor_mps
        self.speed = RunningStats()
        self.curvature = RunningStats()
        self.speed_err_var = RunningStats()  # error variance of each segment value
        self.curv_err_var = RunningStats()
        # the detector's own noise: differences window mean - segment mean while no switch
        self.noise_w = RunningStats()
        self.noise_v = RunningStats()
        self.switches = 0
        self.lam_detected = 0.0  # recursive rate of the detected switches
        self.threshold_omega = RunningStats()  # thresholds at the detections
        self.threshold_speed = RunningStats()
        self._segment_start_s = 0.0
        self._cached: IntentionEstimate | None = None  # estimates change only at a switch
        self._reset_segment()

    def _reset_segment(self) -> None:
        self._n = 0
        self._sum_v = 0.0
        self._sum_w = 0.0
        self._sq_w = 0.0
        self._sq_v = 0.0
        self._recent: deque[tuple[float, float]] = deque(maxlen=self.window)
        self._exceed = 0

    def _thresholds(self) -> tuple[float, float] | None:
        """The test's thresholds, or None while the detector's noise is not yet measured."""
        if self.noise_w.k < CALIBRATION_SAMPLES:
            return None
        return (max(self.omega_floor, self.n_sigma * math.sqrt(self.noise_w.var)),
                max(self.speed_floor, self.n_sigma * math.sqrt(self.noise_v.var)))

    def update(self, t_s: float, speed_mps: float, turn_rate_rps: float) -> bool:
        """One filtered maneuver sample at time ``t_s``; True when a switch was declared.

        The test compares the mean of the last ``window`` samples with the mean
        of the segment before them; its threshold is ``n_sigma`` times the
        standard deviation of that difference measured while no switch was
        declared (the filter's own noise, correlated as it is), with floors.
        """
        if t_s - self._segment_start_s < self.settle_s:
            return False
        self._recent.append((speed_mps, turn_rate_rps))
        if len(self._recent) < self.window:
            return False
        old_v, old_w = self._recent[0]
        if self._n >= self.window:
            win_v = sum(r[0] for r in self._recent) / self.window
            win_w = sum(r[1] for r in self._recent) / self.window
            d_v = win_v - self._sum_v / self._n
            d_w = win_w - self._sum_w / self._n
            thresholds = self._thresholds()
            if thresholds is None:  # calibrating: the first segment's noise, clipped as below
                half_w = 0.5 * self.n_sigma * self.omega_floor
                half_v = 0.5 * self.n_sigma * self.speed_floor
                self.noise_w.add(max(-half_w, min(half_w, d_w)))
                self.noise_v.add(max(-half_v, min(half_v, d_v)))
            elif abs(d_w) > thresholds[0] or abs(d_v) > thresholds[1]:
                self._exceed += 1
                if self._exceed >= self.confirm:
                    self.threshold_omega.add(thresholds[0])
                    self.threshold_speed.add(thresholds[1])
                    # the window straddles the switch: date it by the window's middle
                    self._close_segment(t_s - 0.5 * self.window * self.dt_s)
                    return True
                return False  # a suspect sample joins no segment
            else:
                self._exceed = 0
                # clipped at half the threshold (two standard deviations): the slow start
                # of a switch that has not crossed yet must not inflate the noise it is
                # judged by
                half_w, half_v = thresholds[0] / 2, thresholds[1] / 2
                self.noise_w.add(max(-half_w, min(half_w, d_w)))
                self.noise_v.add(max(-half_v, min(half_v, d_v)))
        # the oldest windowed sample is now trusted to belong to the segment
        self._n += 1
        self._sum_v += old_v
        self._sum_w += old_w
        self._sq_v += old_v * old_v
        self._sq_w += old_w * old_w
        return False

    def _close_segment(self, switch_s: float) -> None:
        v = self._sum_v / self._n
        w = self._sum_w / self._n
        if v > 1e-6:
            self.speed.add(v)
            self.curvature.add(w / v)
            # error variance of a segment mean: the samples' spread over the segment,
            # divided by their count and inflated for their correlation (the filter
            # smooths over about `window` samples)
            n = self._n
            var_v = max(self._sq_v / n - v * v, 0.0) * min(1.0, self.window / n)
            var_w = max(self._sq_w / n - w * w, 0.0) * min(1.0, self.window / n)
            self.speed_err_var.add(var_v)
            self.curv_err_var.add(var_w / (v * v))
        tau = switch_s - self._segment_start_s
        self.switches += 1
        j = self.switches
        if j == 1:
            self.lam_detected = 1.0 / tau
        else:
            lam = self.lam_detected
            self.lam_detected = j * lam / (j - 1 + lam * tau)
        self._segment_start_s = switch_s
        self._cached = None
        self._reset_segment()

    # ------------------------------------------------------------ estimates
    def detection_probability(self, est: IntentionEstimate) -> float:
        """Chance that a switch changes the maneuver by more than the detector can see."""
        prior = est.to_prior()
        lo, hi = prior.speed_min_mps, prior.speed_max_mps
        nodes, weights = np.polynomial.legendre.leggauss(24)
        v = 0.5 * (hi - lo) * nodes + 0.5 * (hi + lo)
        w = 0.5 * weights  # uniform density on [lo, hi], weights summing to 1
        v1, v2 = np.meshgrid(v, v, indexing="ij")
        ww = np.outer(w, w)
        # omega2 - omega1 given both speeds: Normal(mu (v2 - v1), var (v1^2 + v2^2))
        m = est.curvature_mean_per_m * (v2 - v1)
        s = np.sqrt(np.maximum(est.curvature_var * (v1 * v1 + v2 * v2), 1e-18))
        t_w = self.threshold_omega.mean if self.threshold_omega.k else self.omega_floor
        t_v = self.threshold_speed.mean if self.threshold_speed.k else self.speed_floor
        miss_w = ndtr((t_w - m) / s) - ndtr((-t_w - m) / s)
        # the speed test misses when |v2 - v1| < t_v: a smooth approximation of the step
        miss_v = ndtr((t_v - np.abs(v2 - v1)) / (0.1 * t_v + 1e-9))
        miss = float(np.sum(ww * miss_w * miss_v))
        return max(1.0 - miss, 1e-3)

    def estimate(self) -> IntentionEstimate | None:
        """Current pdf parameters, or None before the first completed segment."""
        if self.speed.k == 0:
            return None
        if self._cached is None:
            self._cached = self._estimate()
        return self._cached

    def _estimate(self) -> IntentionEstimate:
        speed_var = max(self.speed.var - self.speed_err_var.mean, 0.0)
        curv_var = max(self.curvature.var - self.curv_err_var.mean, 0.0)
        hold = 1.0 / self.lam_detected if self.lam_detected > 0 else math.inf
        est = IntentionEstimate(self.speed.mean, speed_var, self.curvature.mean, curv_var,
                                hold, self.speed.k)
        for _ in range(3):  # the detection probability depends on the rate itself
            q = self.detection_probability(est)
            est = IntentionEstimate(est.speed_mean_mps, est.speed_var,
                                    est.curvature_mean_per_m, est.curvature_var,
                                    hold * q, est.segments)
        c = self.merge_factor(est.mean_hold_s)
        return IntentionEstimate(est.speed_mean_mps, est.speed_var / c, est.curvature_mean_per_m,
                                 est.curvature_var / c, est.mean_hold_s, est.segments)

    def merge_factor(self, mean_hold_s: float) -> float:
        """c of the module docstring: the share of the variance that merged segments keep."""
        if not math.isfinite(mean_hold_s) or mean_hold_s <= 0.0:
            return 1.0
        b, w, h = self.settle_s, self.window * self.dt_s, mean_hold_s
        return 1.0 - 2.0 * math.exp(-b / h) * (1.0 - math.exp(-2.0 * w / h)) * w / (w + h)

    def current_prior(self) -> ManeuverPrior:
        """The pdfs for the neighbour filter's MPCM points: the scenario's until there are
        enough segments, then the predictive pdfs of the next maneuver given the learned
        ones and the scenario's (`predictive_prior`)."""
        est = self.estimate()
        if est is None or est.segments < MIN_SEGMENTS or est.speed_var <= 0.0 \
                or est.curvature_var <= 0.0:
            return self.prior
        return predictive_prior(self.prior, est)


def predictive_prior(declared: ManeuverPrior, est: IntentionEstimate,
                     prior_segments: int = PRIOR_SEGMENTS) -> ManeuverPrior:
    """The pdfs of the next maneuver: the learned moments combined with the scenario's,
    which count as ``prior_segments`` segments (the conjugate normal-scaled-inverse-chi^2
    prior, Gelman et al., Bayesian Data Analysis, 3.3), and the uncertainty of both moments
    carried into the predictive variance.

    For speed and curvature alike, with n segments of mean m and variance s^2 and the
    scenario's mean m0 and variance s0^2 (k0 = nu0 = ``prior_segments``, k = k0 + n):

        mean = (k0 m0 + n m) / k
        s_n^2 = (k0 s0^2 + (n - 1) s^2 + k0 n / k (m - m0)^2) / k
        var = s_n^2 (1 + 1 / k) k / (k - 2)       (the predictive Student t's variance)

    and the mean hold (k0 H0 + n H) / k (the gamma prior's posterior mean of the rate,
    inverted). Why not the learned moments alone: three segments' sample variance is a
    chi-square of 2 dof, below a tenth of the truth one time in ten, and MPCM points from
    such a pdf cannot reach the next maneuver. acda_pair seed 14: three segments put the
    curvature's sd well below the scenario's 0.01 /m, the next turn (0.0091 /m) fell
    outside the points, the filter's jump hypothesis held 0.29 for 30 s while its NEES
    grew past 400 under GPS, and the denial that followed went to 160 m of error (with
    the scenario's pdfs: under 10 m). With many segments the learned moments dominate:
    at 30 the declared ones weigh 9 % and the predictive variance is 1.1 x the learned."""
    n, k0 = est.segments, prior_segments
    k = k0 + n

    def combine(m0: float, v0: float, m: float, v: float) -> tuple[float, float]:
        mean = (k0 * m0 + n * m) / k
        s2 = (k0 * v0 + (n - 1) * v + k0 * n / k * (m - m0) ** 2) / k
        return mean, s2 * (1.0 + 1.0 / k) * k / (k - 2.0)

    speed_mean, speed_var = combine(declared.speed_mean, declared.speed_var,
                                    est.speed_mean_mps, est.speed_var)
    curv_mean, curv_var = combine(declared.curvature_mean_per_m, declared.curvature_var,
                                  est.curvature_mean_per_m, est.curvature_var)
    hold = est.mean_hold_s if not math.isfinite(declared.mean_hold_s) \
        else (k0 * declared.mean_hold_s + n * est.mean_hold_s) / k
    return IntentionEstimate(speed_mean, speed_var, curv_mean, curv_var, hold, n).to_prior()
