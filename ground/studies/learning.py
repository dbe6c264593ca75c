"""Where an RSSI learner's error comes from: a run's learner inputs replayed
(`controllers.rssi_learning`, docs/models.md 6.1).

`record` runs a scenario in process and keeps every antenna learner's inputs (its
``trace``: each sample with the neighbour's shift as it had it) and the channel's true
link table of every tick. `replay` feeds one learner's inputs to a fresh learner of the
same settings, four ways:

* ``shared``: as recorded (the neighbour's antenna heading and learned shift, as it
  shared them over the air, model its gain);
* ``blind``: the neighbour's gain taken at its peak (no heading, shift 0): the learner
  before the network issue;
* ``truth``: the neighbour's true gain below its peak (the link table's pointing error
  of its antenna, the true environment) taken out of every reading, so the neighbour is
  at its peak as the blind learner assumes;
* ``own``: readings drawn afresh from the link table's mean RSSI with the neighbour's
  true loss taken out and the radio's noise: what the own dither alone leaves.

Truth enters here only, after the run: the replayed learners are offline copies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from comms.channel import table_from_bytes
from comms.radio import Pattern
from comms.scenario import Scenario
from comms.timebase import tick_at
from controllers.antenna import antenna_learner
from controllers.rssi_learning import RssiLearner
from ground.start import open_run

VARIANTS = ("shared", "blind", "truth", "own")


@dataclass
class Recorded:
    metrics: dict
    outcomes: list  # the scenario's expectations (`ground.record.expect.Outcome`)
    traces: dict[tuple[int, int], list]  # (sysid, peer) -> the learner's add() inputs
    tables: dict[int, np.ndarray]  # tick -> the true link table (comms.channel.LINK_DTYPE)


def record(scn: Scenario) -> Recorded:
    """Run ``scn`` in process, keeping the learners' inputs and the true link tables."""
    tables: dict[int, np.ndarray] = {}
    traces: dict[tuple[int, int], list] = {}
    with open_run(scn, None, "inprocess") as run:
        for node in run.nodes:
            control = getattr(node, "antennas", None)
            for peer, learner in (control.learners.items() if control is not None else ()):
                learner.trace = traces.setdefault((node.sysid, peer), [])
        links_key = run.keys.links

        def keep(key: str, tick: int, payload: bytes) -> None:
            if key == links_key:
                tables[tick] = table_from_bytes(payload).copy()

        run.listen(keep)
        result = run.run_all()
    return Recorded(result.metrics, result.outcomes, traces, tables)


def true_side(scn: Scenario, sysid: int) -> tuple[float, float, float]:
    """G_max, G_min (dBi) and the shift (rad, counter-clockwise) of a UAV's antennas."""
    env, ds = scn.vehicle(sysid).environment, scn.antenna
    gmax = ds.gain_max_dbi if env.gain_max_dbi is None else env.gain_max_dbi
    gmin = ds.gain_min_dbi if env.gain_min_dbi is None else env.gain_min_dbi
    return gmax, gmin, -math.radians(env.shift_deg)


def replay(scn: Scenario, rec: Recorded, sysid: int, peer: int, variant: str,
           seed: int = 0) -> RssiLearner:
    """A fresh learner of ``sysid``'s antenna towards ``peer`` fed its recorded inputs, the
    ``variant`` way (`VARIANTS`); ``seed``: the ``own`` variant's noise."""
    if variant not in VARIANTS:
        raise ValueError(f"variant: expected one of {', '.join(VARIANTS)}, found {variant!r}")
    plate = 1 + [m.peer for m in scn.vehicle(sysid).antennas].index(peer)
    learner = antenna_learner(scn, sysid, plate)
    links = {link: k for k, link in enumerate(scn.links())}
    into, out = links[(peer, sysid)], links[(sysid, peer)]  # the own reading, the peer's
    gmax, gmin, _ = true_side(scn, peer)
    pattern = Pattern(scn.antenna.elements, scn.antenna.spacing_wavelengths)
    rng = np.random.default_rng(seed)
    for t_s, sample, remote, peer_shift in rec.traces[(sysid, peer)]:
        row = rec.tables[tick_at(t_s, scn.run.dt_s)]
        # the neighbour's antenna is the receiver of the link from us to it
        error = np.array([float(row[out]["pointing_error_rad"])])
        loss = float(gmax - pattern.gain_dbi(error, gmax, gmin)[0])
        if variant == "shared":
            learner.peer_shift_rad = peer_shift
        elif variant in ("blind", "truth"):
            sample = replace(sample, peer_antenna_rad=None)
            if variant == "truth":
                sample = replace(sample, rssi_dbm=sample.rssi_dbm + loss)
                remote = None if remote is None else remote + loss
        else:  # own: the true mean, the neighbour at its peak, fresh noise
            mean = float(row[into]["mean_rssi_dbm"]) + loss
            noise = scn.radio.noise_sigma_db
            sample = replace(sample, rssi_dbm=mean + noise * rng.standard_normal(),
                             peer_antenna_rad=None)
            remote = None if remote is None else mean + noise * rng.standard_normal()
        # a tick passes, then the last tick's sample (the companion polls every tick, and
        # an input comes nearly every tick)
        learner.poll()
        learner.add(sample, t_s, remote)
    learner.flush()
    return learner
