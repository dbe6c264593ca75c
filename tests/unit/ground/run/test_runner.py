"""ground.run.runner: the one exit-code rule both runners share, on the in-process runner."""

from __future__ import annotations

from ground.run.inprocess import InProcessRun
from tests.conftest import make_scenario


def run(**sections):
    r = InProcessRun(make_scenario(run={"duration_s": 2.0}, **sections))
    return r, r.run_all()


def test_a_run_that_keeps_its_expectations_exits_0():
    _r, res = run(expect=[{"event": "vehicle_lost", "count": 0}])
    assert (res.exit_code, res.passed, res.lost) == (0, True, [])
    assert res.metrics["expectations"] == [
        {"expect": res.outcomes[0].expect, "passed": True, "found": 0}]


def test_a_failed_expectation_exits_1_and_says_what_it_found():
    _r, res = run(expect=[{"metric": "ticks", "op": ">", "value": 1000}])
    assert res.exit_code == 1 and not res.outcomes[0].passed and res.outcomes[0].found == 20


def test_losing_every_vehicle_exits_1_and_losing_one_does_not():
    _r, one = run(script=[{"at_s": 1.0, "action": "kill", "sysids": [2]}])
    assert one.exit_code == 0 and one.lost == ["vehicle-2"]
    _r, both = run(script=[{"at_s": 1.0, "action": "kill", "sysids": [1, 2]}])
    assert both.exit_code == 1 and sorted(both.lost) == ["vehicle-1", "vehicle-2"]


def test_a_listener_that_raises_is_a_crash_that_stops_the_run():
    r = InProcessRun(make_scenario(run={"duration_s": 2.0}))

    def broken(_key, tick, _payload):
        if tick == 5:
            raise RuntimeError("listener bug")

    r.listen(broken)
    res = r.run_all()
    assert res.exit_code == 1 and res.metrics["crashed"] == ["listener"]
    assert res.metrics["interrupted"] is True and res.metrics["ticks"] < 20
    crash = [e for e in r.recorder.events if e["kind"] == "node_crashed"]
    assert crash == [{"t_s": 0.5, "kind": "node_crashed", "node": "listener",
                      "error": "RuntimeError: listener bug"}]
