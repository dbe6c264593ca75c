"""ground.studies.batch: variants on the same seeds, compared pair by pair."""

from __future__ import annotations

import json
import math

import pytest

from ground.cli import main as cli
from ground.studies.batch import BatchSummary, compare, mean_ci95


def summary(values: dict[str, list[float]], seeds=(1, 2, 3)) -> BatchSummary:
    return BatchSummary("s", list(seeds), {k: {"mean": sum(v) / len(v),
                                               "ci95": list(mean_ci95(v)[1]), "values": v}
                                           for k, v in values.items()})


def test_differences_are_paired_seed_by_seed():
    base = summary({"links.x": [1.0, 5.0, 9.0]})
    other = summary({"links.x": [2.0, 6.5, 9.5]})  # +1, +1.5, +0.5: a spread of seeds
    report = compare("k", ["a", "b"], [base, other])
    d = report.differences["b"]["links.x"]
    assert d["values"] == [1.0, 1.5, 0.5] and d["mean"] == pytest.approx(1.0)
    # the paired interval is the t interval of the differences, far narrower than the
    # unpaired spread of either variant over the seeds
    lo, hi = d["ci95"]
    half = 4.302652729911275 * 0.5 / math.sqrt(3)  # t(0.975, 2) * sd / sqrt(n), sd = 0.5
    assert (lo, hi) == (pytest.approx(1.0 - half), pytest.approx(1.0 + half))
    spread = other.metrics["links.x"]["ci95"][1] - other.metrics["links.x"]["ci95"][0]
    assert hi - lo < spread / 5
    with pytest.raises(ValueError, match="expected the seeds"):
        compare("k", ["a", "b"], [base, summary({"links.x": [1, 2, 3]}, seeds=(4, 5, 6))])


def test_a_swept_set_runs_each_variant_on_the_same_seeds(tmp_path, capsys):
    argv = ["batch", "acda_pair", "--runs", "2", "--quiet", "--set", "run.duration_s=3"]
    assert cli.main([*argv, "--set", "onboard.antenna_controller=gps_align,fixed",
                     "--out", str(tmp_path / "v")]) == 0
    table = capsys.readouterr().out
    assert "onboard.antenna_controller = gps_align, fixed (differences are against " \
           "gps_align, paired by seed)" in table
    both = json.loads((tmp_path / "v" / "batch.json").read_text())
    assert [v["set"] for v in both["variants"]] == ["onboard.antenna_controller=gps_align",
                                                   "onboard.antenna_controller=fixed"]
    assert cli.main([*argv, "--set", "onboard.antenna_controller=fixed",
                     "--out", str(tmp_path / "f")]) == 0
    alone = json.loads((tmp_path / "f" / "batch.json").read_text())
    key = "links.1->2.delivered_ratio"
    assert both["variants"][1]["metrics"][key] == alone["metrics"][key]  # the same runs
    diff = both["differences"]["onboard.antenna_controller=fixed"][key]["values"]
    first = both["variants"][0]["metrics"][key]["values"]
    assert diff == [b - a for a, b in zip(first, alone["metrics"][key]["values"], strict=True)]


@pytest.mark.parametrize("sets,message", [
    (["onboard.antenna_controller=a,b", "onboard.estimator=gps,rssi"],
     "expected at most one swept key"),
    (["onboard.antenna_controller=fixed,fixed"], "expected distinct, non-empty variants"),
    (["onboard.antenna_controller=fixed,nosuch.mod:X"], "cannot import nosuch.mod"),
])
def test_bad_variants_are_refused_before_any_run(sets, message, capsys, tmp_path):
    argv = ["batch", "acda_pair", "--runs", "2", "--out", str(tmp_path / "o")]
    for item in sets:
        argv += ["--set", item]
    assert cli.main(argv) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
