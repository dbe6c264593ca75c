"""The fork server compiles the companion's kernels once (`controllers.node.warm_up`) and
forks; a call with a signature warm-up did not compile (another dtype, layout, or a
read-only array) is compiled again in every companion, at its first step: seconds of CPU
and tens of MB each. This checks that a run's calls add no signature."""

from __future__ import annotations

import numba

from comms.keys import companion_node
from comms.scenario import load_scenario
from controllers import node as companion
from controllers import pointing_compiled
from estimators import (
    least_squares,
    neighbour_compiled,
    neighbour_particles,
    own_filter_compiled,
)
from ground.run.replay import record_inputs


def signatures() -> dict[str, list]:
    return {f"{mod.__name__}.{name}": list(f.signatures)
            for mod in (neighbour_compiled, own_filter_compiled, pointing_compiled,
                        least_squares, neighbour_particles)
            for name, f in vars(mod).items()
            if isinstance(f, numba.core.registry.CPUDispatcher)}


def test_a_runs_kernel_calls_are_the_ones_warm_up_compiled():
    companion.warm_up()
    warm = signatures()
    assert warm["estimators.neighbour_compiled._steps"]
    assert warm["estimators.own_filter_compiled._update"]
    assert warm["estimators.least_squares._box_step_compiled"]
    assert warm["estimators.neighbour_particles._prediction_one"]
    # three antennas, GPS and RSSI; 6 s: the RSSI learners fit (their box step)
    scn = load_scenario("acda_network5", ("run.duration_s=6",))
    record_inputs(scn, [companion_node(s) for s in scn.sysids])  # every companion steps
    assert signatures() == warm
