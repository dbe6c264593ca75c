"""The app against swarmlink's gps_align on acda_pair, both UAVs flying it, 30 s in
process (the swarm fixture of swarmlink's pytest plugin): it must keep the directional
links up about as well. Measured when the template was written: delivered ratios
0.87-0.90 against gps_align's 0.98 (and 0.48-0.51 for plates left where they are)."""

from __future__ import annotations

APP = "__APP__"  # this package's entry point in swarmlink.onboard


def delivered(swarm, controller: str) -> float:
    s = swarm("acda_pair", overrides=("run.duration_s=30",
                                      f'onboard.antenna_controller="{controller}"'))
    s.step(s.scn.run.ticks)  # the whole run
    links = s.metrics()["links"]
    return min(link["delivered_ratio"] for link in links.values())


def test_it_keeps_the_links_up_about_as_well_as_gps_align(swarm):
    ours, reference = delivered(swarm, APP), delivered(swarm, "gps_align")
    print(f"{APP}: {ours:.3f}, gps_align: {reference:.3f}")
    assert ours >= 0.8 * reference
