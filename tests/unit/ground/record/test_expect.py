"""ground.record.expect: each kind of expectation passes, fails, and says what it found."""

from __future__ import annotations

from comms.scenario.actions import EventExpect, MetricExpect, SeriesExpect
from ground.record.expect import check, metric_value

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
