"""The recording's look: event lines, trails at torus wraps, the camera, one colour per UAV."""

from __future__ import annotations

import numpy as np
import pytest

from comms.scenario import load_scenario
from ground.rerun.style import (
    GPS_DENIED,
    PALETTE,
    break_at_wraps,
    event_line,
    legend,
    link_groups,
    sigma_ellipse,
    top_down_eye,
    uav_colour,
)


def test_events_read_as_lines():
    assert event_line({"kind": "gps_denied", "sysid": 1, "t_s": 35.0}) == \
        "35.0 s  gps_denied  UAV 1"
    assert event_line({"kind": "link_up", "link": "1->2", "rssi_dbm": -81.686, "rx": 2,
                       "t_s": 0.4, "tx": 1}) == "0.4 s  link_up  link 1->2  rssi_dbm=-81.686  " \
                                                "rx=2  tx=1"


def test_a_trail_breaks_where_it_wraps_and_nowhere_else():
    box = 100.0
    xs = np.array([90.0, 95.0, 99.0, 3.0, 8.0, 12.0])  # wraps between 99 and 3
    points = np.stack([xs, np.full(6, 50.0), np.zeros(6)], axis=1)
    parts = break_at_wraps(points, box)
    assert [len(p) for p in parts] == [3, 3]
    assert len(break_at_wraps(points, None)) == 1  # open airspace: never broken
    assert all(np.abs(np.diff(p[:, 0])).max() < box / 2 for p in parts)


def test_the_camera_frames_the_swarm_from_above():
    (ex, ey, ez), (tx, ty, tz) = top_down_eye(load_scenario("airspace_rd"))
    assert (tx, ty) == (50.0, 50.0) and ez > tz + 100.0  # above the 100 m box's centre
    assert abs(ex - tx) < 1e-6 and abs(ey - ty) < 1.0  # looking (almost) straight down
    (_, _, ez2), (tx2, ty2, _) = top_down_eye(load_scenario("acda_pair"))
    assert (tx2, ty2) == (150.0, 50.0)  # the middle of the launch positions
    assert ez2 > 1000.0  # 300 m apart, and 30 s at 15 m/s each way


def test_every_uav_has_its_own_colour_and_none_is_the_denied_red():
    colours = [uav_colour(s) for s in range(1, len(PALETTE) + 1)]
    assert len(set(colours)) == len(PALETTE) and GPS_DENIED not in colours
    assert uav_colour(len(PALETTE) + 1) == uav_colour(1)  # cycling beyond the palette


def test_a_formation_is_framed_around_its_leader():
    scn = load_scenario("formation5")  # leader at (0, 0); offsets out to 80 m, 60 m
    (ex, ey, ez), (tx, ty, tz) = top_down_eye(scn)
    assert (tx, ty) == (0.0, 0.0) and ex == 0.0 and abs(ey) < 1.0
    assert ez - tz == pytest.approx(2.4 * (80.0 + 30.0))


def test_many_links_are_plotted_per_receiving_uav():
    pair = load_scenario("acda_pair").links()
    assert link_groups(pair) == {"": [0, 1]}
    links = load_scenario("formation5").links()  # 8 directed links
    groups = link_groups(links)
    assert sorted(groups) == ["/uav_1", "/uav_2", "/uav_3", "/uav_4", "/uav_5"]
    assert sorted(k for idx in groups.values() for k in idx) == list(range(len(links)))
    assert all(links[k][1] == int(g.split("_")[1]) for g, idx in groups.items() for k in idx)


def test_the_legend_names_each_uavs_colour_and_the_link_scale():
    text = legend(load_scenario("formation5"))
    assert "UAV 1 blue" in text and "UAV 5 pink" in text
    assert "-90 dBm" in text and "-50 dBm" in text and "world/formation" in text


def test_the_sigma_ellipse_is_the_covariances_k_sigma_contour():
    """Every ring point d from the centre has d^T C^-1 d = k^2, and the ring reaches the
    eigen semi-axes k sqrt(lambda) (so it is the whole ellipse, not a part of it)."""
    rng = np.random.default_rng(5)
    angles = np.linspace(0.0, 2.0 * np.pi, 721)
    unit = np.stack([np.cos(angles), np.sin(angles)])
    for _ in range(20):
        a = rng.normal(size=(2, 2))
        cov = a @ a.T + 0.01 * np.eye(2)
        ring = sigma_ellipse(3.0, -4.0, 70.0, cov[0, 0], cov[0, 1], cov[1, 1], unit, k=2.0)
        d = ring[:, :2] - (3.0, -4.0)
        np.testing.assert_allclose(np.einsum("ni,ij,nj->n", d, np.linalg.inv(cov), d), 4.0,
                                   rtol=1e-9)
        reach = np.linalg.norm(d, axis=1)
        lam = np.linalg.eigvalsh(cov)
        assert abs(reach.max() - 2.0 * np.sqrt(lam[1])) < 1e-3 * reach.max()
        assert abs(reach.min() - 2.0 * np.sqrt(lam[0])) < 1e-3 * reach.max()
        assert np.all(ring[:, 2] == 70.0)
