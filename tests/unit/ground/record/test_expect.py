"""ground.record.expect: each kind of expectation passes, fails, and says what it found."""

from __future__ import annotations

import pytest

from comms.scenario.actions import EventExpect, MetricExpect, SeriesExpect
from ground.record.expect import check, metric_value, series_stat

METRICS = {"links": {"1->2": {"delivered_ratio": 0.42}}, "mode": "inprocess"}
EVENTS = [{"t_s": 2.0, "kind": "vehicle_lost", "sysid": 2},
          {"t_s": 5.0, "kind": "collision", "sysids": [1, 3]}]
SERIES = {"rssi": [(0.0, -60.0), (1.0, -70.0), (2.0, -80.0)]}


def test_metrics_by_dotted_path_with_what_was_found():
    ok = check(MetricExpect("links.1->2.delivered_ratio", "<", 0.5), METRICS, [], {})
    bad = check(MetricExpect("links.1->2.delivered_ratio", ">=", 0.9), METRICS, [], {})
    assert (ok.passed, bad.passed, bad.found) == (True, False, 0.42)
    assert bad.expect == "links.1->2.delivered_ratio >= 0.9"
    missing = check(MetricExpect("links.2->1.delivered_ratio", ">=", 0.9), METRICS, [], {})
    assert not missing.passed and "missing '2->1'" in missing.found
    # a comparison across types fails rather than raising
    assert not check(MetricExpect("mode", ">", 1.0), METRICS, [], {}).passed
    assert metric_value(METRICS, "links.1->2") == {"delivered_ratio": 0.42}


def test_events_by_kind_sysid_window_and_count():
    assert check(EventExpect("vehicle_lost", sysid=2, between_s=(1.0, 3.0)), {}, EVENTS,
                 {}).found == [2.0]
    assert not check(EventExpect("vehicle_lost", sysid=2, between_s=(3.0, 4.0)), {}, EVENTS,
                     {}).passed
    assert check(EventExpect("collision", sysid=3), {}, EVENTS, {}).passed  # among sysids
    assert check(EventExpect("vehicle_lost", count=0), {}, [], {}).passed
    two = check(EventExpect("vehicle_lost", count=2), {}, EVENTS, {})
    assert (two.passed, two.found) == (False, 1)


def test_series_statistics_in_a_window():
    assert check(SeriesExpect("rssi", (0.0, 1.0), ">=", -66.0), {}, [], SERIES).found == -65.0
    assert check(SeriesExpect("rssi", (0.0, 2.0), "<", -75.0, stat="min"), {}, [],
                 SERIES).passed
    empty = check(SeriesExpect("rssi", (5.0, 6.0), ">", 0.0), {}, [], SERIES)
    assert not empty.passed and "no samples of rssi" in empty.found


def test_names_the_scenario_does_not_have_are_found_before_the_run():
    from comms.scenario import load_scenario
    from ground.record.expect import expectation_problems, series_source

    scn = load_scenario("formation5")
    assert expectation_problems(scn) == []  # the built-in's own expectations all resolve
    links, sysids, followers = scn.links(), scn.sysids, (2, 3)
    a, b = links[0]
    assert series_source(f"links.{a}->{b}.rssi_dbm", links, sysids, followers) == \
        ("links", (0, "rssi_dbm"))
    assert series_source("vehicles.2.speed_mps", links, sysids, followers) == \
        ("vehicles", (2, "speed_mps"))
    assert series_source("cooperative.error_m.3", links, sysids, followers) == \
        ("cooperative", "cooperative.error_m.3")
    for bad in ("vehicles.99.speed_mps", "vehicles.2.speed", "links.1->1.rssi_dbm",
                f"links.{a}->{b}.rssi", "cooperative.error_m.9", "cooperative.nothing", "x"):
        assert series_source(bad, links, sysids, followers) is None, bad
    bad = load_scenario("swarm_small", (
        'expect=[{series = "vehicles.9.speed_mps", between_s = [0, 1], op = ">", value = 1},'
        ' {metric = "links.1->7.delivered_ratio", op = ">", value = 0.5},'
        ' {metric = "estimation.1/8.rmse_m", op = "<", value = 5},'
        ' {metric = "telemetry.1.messages.HEARTBEAT.rate_hz", op = ">", value = 0.5}]',))
    problems = expectation_problems(bad)
    assert [p.split(":")[0] for p in problems] == ["expect[0].series", "expect[1].metric",
                                                   "expect[2].metric"]
    assert "(no link 1->7)" in problems[1] and "(no observer/target pair 1/8)" in problems[2]


def test_the_absolute_series_stats():
    """abs_mean and abs_p95 (the 95th percentile of |x|: at least 95 % of samples at or
    below it), for a pointing error's share within a band."""
    samples = [0.01 * (-1) ** k * k for k in range(1, 101)]  # |x| = 0.01 .. 1.00
    assert series_stat("abs_mean", samples) == pytest.approx(0.505)
    assert series_stat("abs_p95", samples) == pytest.approx(0.95)
    assert series_stat("abs_p95", [-0.3]) == pytest.approx(0.3)
    assert series_stat("mean", [1.0, -3.0]) == -1.0
