"""The RSSI learner in a network: dither slots, the neighbour's shared heading and shift,
the split of a link's peak gains, bounds and the block-sandwich covariance."""

from __future__ import annotations

import math

import numpy as np

from comms.radio import Pattern
from comms.scenario.generate import ring
from comms.scenario.parse import parse_scenario
from controllers.antenna import antenna_learner
from controllers.dither import dither_slots
from controllers.rssi_learning import SHIFT_BOUND_RAD, RssiLearner, Sample
from estimators.rssi_model import RssiModel

DATASHEET = RssiModel(Pattern(8, 0.1), 20.0, 5.8e9, 13.0, -10.0, 0.0, 13.0, 1.0)
OWN_SHIFT, PEER_SHIFT = math.radians(15.0), math.radians(-18.0)
OWN = DATASHEET.learned(11.5, -12.0, OWN_SHIFT, 1.0)
PEER = DATASHEET.learned(11.5, -12.0, PEER_SHIFT, 1.0)


def test_dither_slots_colour_the_link_graph():
    """acda_network5's ring 1-2-3-4-5 with the chords 1-3 and 2-4 needs three slots (the
    triangle 1-2-3), not five; no two linked UAVs share one; a full graph needs one each."""
    links = [(1, 2), (2, 3), (3, 4), (4, 5), (5, 1), (1, 3), (2, 4)]
    slot, count = dither_slots((1, 2, 3, 4, 5), links + [(b, a) for a, b in links])
    assert count == 3 and slot == {1: 0, 2: 1, 3: 2, 4: 0, 5: 1}
    assert all(slot[a] != slot[b] for a, b in links)
    full = [(a, b) for a in range(1, 5) for b in range(1, 5) if a != b]
    assert dither_slots((1, 2, 3, 4), full) == ({1: 0, 2: 1, 3: 2, 4: 3}, 4)
    assert dither_slots((7,), []) == ({7: 0}, 1)


def _learn(seed: int, share: bool, shift_rad: float = OWN_SHIFT, seconds: float = 40.0,
           block_level_sd_db: float = 0.0, step_s: float = 3.0) -> RssiLearner:
    """The own antenna dithered in its slot (0 of 2) about the optimum it believes in; the
    neighbour holds still then, but between the own slots it learns and re-points: off
    its optimum by 18 deg (the datasheet's shift, 0) until ``step_s``, then on it, as a
    neighbour does when it has learned. ``share``: its heading and learned shift reach
    the learner (NAMED_VALUE_FLOAT ant, shf). The samples carry 1 dB of white noise and,
    with ``block_level_sd_db``, a level drawn afresh every half second (correlated residuals)."""
    learner = RssiLearner(DATASHEET, 0.1, slot=0, slots=2)
    truth = DATASHEET.learned(11.5, -12.0, shift_rad, 1.0)
    rng = np.random.default_rng(seed)
    own, peer0 = np.array([0.0, 0.0]), np.array([250.0, 80.0])
    level = 0.0
    for k in range(int(seconds / 0.1)):
        t = k * 0.1
        if k % 5 == 0:
            level = block_level_sd_db * rng.standard_normal()
        peer = peer0 + np.array([0.0, 12.0 * t])
        los = math.atan2(peer[1], peer[0])
        back = los + math.pi
        peer_shift = 0.0 if t < step_s else PEER_SHIFT  # what the neighbour believes
        peer_heading = back + peer_shift
        antenna = los + learner.model.shift_rad + learner.dither_rad(t)
        gain_peer = float(PEER.gain_dbi(np.array([peer_heading - back - PEER_SHIFT]))[0])
        z = float(truth.free_space_db(np.hypot(*peer))) + gain_peer \
            + float(truth.gain_dbi(np.array([antenna - los - shift_rad]))[0]) \
            + level + rng.normal(0.0, 1.0)
        if share:
            learner.peer_shift_rad = peer_shift
        learner.add(Sample(z, tuple(own), antenna, tuple(peer),
                           peer_antenna_rad=peer_heading if share else None), t)
    return learner


def test_the_neighbours_shared_heading_and_shift_take_its_repointing_out_of_the_fit():
    """The neighbour's gain steps by its pattern's loss at 18 deg (1.9 dB) when it re-points
    between the own first and second slots, where the own dither sweeps about different
    headings. Taken as constant, the step is fitted as the own pattern's shape: a bias
    (measured over 8 seeds: +3.3 deg on average, every seed +2.2 to +4.2); with the
    neighbour's shared heading and shift the learner models the step (measured: +0.09 deg
    on average, at most 1.9). Tolerances: the mean error blind above 2.5 deg, shared within
    1.2 deg (its standard error is about 0.45)."""
    shared = [math.degrees(_learn(seed, True).params[2] - OWN_SHIFT) for seed in range(8)]
    blind = [math.degrees(_learn(seed, False).params[2] - OWN_SHIFT) for seed in range(8)]
    assert abs(np.mean(shared)) < 1.2, shared
    assert np.mean(blind) > 2.5, blind


def test_a_link_learns_the_sum_of_both_peaks_split_evenly():
    """Only G_own + G_peer at their peaks is observable on one link: the learner takes the
    neighbour's peak as far below its datasheet as its own (both 11.5 here, of 13), and
    its model predicts with that peer gain, so the sum is the truth's."""
    m = _learn(1, True).model
    assert abs(m.gain_max_dbi - 11.5) < 0.3
    assert abs(m.gain_max_dbi + m.peer_gain_dbi - 23.0) < 0.6


def test_an_estimate_on_its_bound_is_reported_and_never_converged():
    """A shift beyond the box (50 deg against 45): the fit stops on the bound, which the
    diagnostics say, and the learner keeps dithering rather than claim convergence."""
    learner = _learn(2, True, shift_rad=math.radians(50.0))
    d = learner.diagnostics
    assert abs(learner.params[2] - SHIFT_BOUND_RAD) < 1e-3
    assert d.at_bound and not d.converged and not learner.converged
    assert learner.dither_rad(40.5) != 0.0


def test_the_block_sandwich_covers_correlated_residuals():
    """A level drawn afresh every half second (beside 1 dB of white noise) correlates five
    ticks' residuals, which the Gauss-Newton sd does not know. Over 20 seeds at 1 dB the
    95 % interval of the reported sd (the larger of the Gauss-Newton and the leverage-
    corrected block sandwich) holds the truth on 16 (measured; the Gauss-Newton sd alone:
    11; a plain sandwich, without the leverage, 13), and at 2 dB the reported sd is 2.1x
    the Gauss-Newton one (median over 10 seeds); with white residuals 1.13x (the
    sandwich's price: it slows the convergence a little). Tolerances: at least 15 of 20
    against at most 13 for the Gauss-Newton sd, a median ratio above 1.6 at 2 dB and
    below 1.3 when white."""
    covered = white = 0
    for seed in range(20):
        d = _learn(100 + seed, True, block_level_sd_db=1.0, seconds=30.0)
        err = abs(d.params[2] - OWN_SHIFT)
        covered += err < 1.96 * d.diagnostics.shift_sd_rad
        white += err < 1.96 * d.diagnostics.shift_sd_white_rad
    assert covered >= 15 and white <= 13, (covered, white)

    def ratio(level_sd_db):
        out = []
        for seed in range(10):
            d = _learn(100 + seed, True, block_level_sd_db=level_sd_db, seconds=30.0).diagnostics
            out.append(d.shift_sd_rad / d.shift_sd_white_rad)
        return float(np.median(out))

    assert ratio(2.0) > 1.6
    assert ratio(0.0) < 1.3


def open_loop_sample(k: int, rng) -> Sample:
    """Tick k's sample of a neighbour passing 250 m east, the antenna dithered +-10 deg
    about the line of sight whatever the model (open loop), 1 dB of noise."""
    t = k * 0.1
    peer = (250.0, 80.0 + 12.0 * t)
    los = math.atan2(peer[1], peer[0])
    antenna = los + math.radians(10.0) * math.sin(2.0 * math.pi * t / 2.0)
    z = float(OWN.free_space_db(math.hypot(*peer))) + DATASHEET.peer_gain_dbi \
        + float(OWN.gain_dbi(np.array([antenna - los - OWN_SHIFT]))[0]) + rng.normal()
    return Sample(z, (0.0, 0.0), antenna, peer)


def test_a_staggered_fit_is_the_same_fit_some_ticks_later():
    """A learner with a stagger takes its window when a fit falls due and fits it that many
    ticks later: fed the same samples (open loop, so that the pointing does not depend on
    the model), its models are the unstaggered learner's, bit for bit, 3 ticks later."""
    now, later = RssiLearner(DATASHEET, 0.1), RssiLearner(DATASHEET, 0.1, stagger=13)
    assert later.fit_delay == 3  # 13 modulo the refit interval of 10 ticks
    rng = np.random.default_rng(5)
    changes: dict[str, list[tuple[int, tuple]]] = {"now": [], "later": []}
    for k in range(120):
        t, sample = k * 0.1, open_loop_sample(k, rng)
        if later.poll():
            changes["later"].append((k, tuple(later.params)))
        for name, learner in (("now", now), ("later", later)):
            if learner.add(sample, t):
                changes[name].append((k, tuple(learner.params)))
    assert len(changes["now"]) >= 8
    assert [(k + 3, p) for k, p in changes["now"]][:-1] == changes["later"]  # the last: k 122
    assert later.flush() and tuple(later.params) == changes["now"][-1][1]


def test_a_fit_prepared_between_ticks_is_taken_at_its_own_tick_unchanged():
    """`prepare` solves the waiting fit as soon as the tick's outputs are out; the learner
    takes it when its delay is up, as it would have solved it then: the same models,
    diagnostics and fit counts at the same ticks, bit for bit, and none earlier."""
    plain, early = (RssiLearner(DATASHEET, 0.1, stagger=13) for _ in range(2))
    rng = np.random.default_rng(7)
    prepared = 0
    for k in range(160):
        t, sample = k * 0.1, open_loop_sample(k, rng)
        changed = [learner.poll() | learner.add(sample, t) for learner in (plain, early)]
        assert changed[0] == changed[1]
        assert np.array_equal(plain.params, early.params) and plain.fits == early.fits
        assert plain.diagnostics == early.diagnostics
        fits, params = early.fits, early.params.copy()
        early.prepare()  # solved now: nothing the learner shows moves until its tick
        prepared += early._due is not None and early._due[2] is not None
        assert early.fits == fits and np.array_equal(early.params, params)
    assert plain.fits >= 10 and prepared >= 10


def test_the_antennas_of_a_slot_fit_spread_over_the_refit_interval():
    """The 64-UAV ring, two antennas each, two dither slots: each slot's 64 antennas fall due
    at one tick, and their fits then run over the 10 ticks of the refit interval, at most
    7 in one tick (64 / 10, rounded up, plus the ring's wrap)."""
    scn = parse_scenario(ring(64))
    slots, count = dither_slots(scn.sysids, scn.links())
    assert count == 2
    for slot in range(count):
        delays = [antenna_learner(scn, s, plate).fit_delay
                  for s in scn.sysids if slots[s] == slot
                  for plate in range(1, len(scn.vehicle(s).antennas) + 1)]
        per_tick = np.bincount(delays, minlength=10)
        assert len(delays) == 64 and len(per_tick) == 10 and per_tick.max() <= 7, per_tick


def test_a_converged_learner_refits_every_fourth_interval():
    """A learner pointing with its own model and dither: after a fit that says converged the
    next is 40 ticks on (four refit intervals), after one that does not 10; with
    ``converged_refit_every=1`` always 10. The learner converges by 4 s either way."""
    counts = {}
    for every in (4, 1):
        learner = RssiLearner(DATASHEET, 0.1, converged_refit_every=every)
        rng = np.random.default_rng(7)
        fits: list[tuple[int, bool]] = []  # (tick, converged after it)
        for k in range(400):
            t = k * 0.1
            peer = (250.0, 80.0 + 12.0 * t)
            los = math.atan2(peer[1], peer[0])
            antenna = los + learner.model.shift_rad + learner.dither_rad(t)
            z = float(OWN.free_space_db(math.hypot(*peer))) + DATASHEET.peer_gain_dbi \
                + float(OWN.gain_dbi(np.array([antenna - los - OWN_SHIFT]))[0]) + rng.normal()
            if learner.add(Sample(z, (0.0, 0.0), antenna, peer), t):
                fits.append((k, learner.converged))
        assert any(c for k, c in fits if k < 40), fits
        for (k, converged), (k_next, _) in zip(fits, fits[1:], strict=False):
            assert k_next - k == 10 * (every if converged else 1), (every, fits)
        counts[every] = len(fits)
    assert counts[4] < counts[1] / 2, counts
