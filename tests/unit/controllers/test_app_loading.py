"""controllers.app_loading: a slot's value resolved (built-in, module:attr, entry point),
the parameters checked against the app's declared Params, and each bad app one line."""

from __future__ import annotations

import pytest

from comms.scenario import load_scenario
from controllers import app_loading
from controllers.app_loading import apps_of, check_scenario, resolve
from controllers.apps import AppError

APPS = "tests.helpers.apps"
STEER = "ground.cli.app_template.steer:SteerToStrongest"


@pytest.mark.parametrize("value,message", [
    ("nosuch.module:X", "cannot import nosuch.module: ModuleNotFoundError: No module named "
                        "'nosuch'"),
    (f"{APPS}:Nope", f"{APPS} has no attribute 'Nope'"),
    (f"{APPS}:NOT_AN_APP", "expected a class or factory taking an AppContext, found int"),
    (f"{APPS}:NoStep", "expected a class with step(AppInput) -> AppOutput, found NoStep"),
    ("mpcm_p", "expected a built-in (mpcm_pi, gps_align, fixed), a package.module:attr, or "
               "a name an installed package registers in swarmlink.onboard"),
])
def test_a_bad_app_is_one_line_naming_it(value, message):
    with pytest.raises(AppError) as err:
        resolve("antenna_controller", value)
    assert message in str(err.value) and "\n" not in str(err.value)
    assert str(err.value).startswith(f"antenna_controller app {value!r}: ")


def test_built_ins_and_references_resolve_with_their_origin_and_version():
    builtin = resolve("antenna_controller", "gps_align")
    assert builtin.builtin and builtin.package == "swarmlink"
    user = resolve("antenna_controller", STEER)
    assert not user.builtin and user.origin == STEER
    assert user.params_type is not None and user.params_type.__name__ == "Params"
    assert user.describe().startswith(f"{STEER} = {STEER} (")


def test_an_installed_packages_entry_point_is_found_by_name(tmp_path, monkeypatch):
    """A distribution on the path whose metadata registers ``steer`` in swarmlink.onboard
    (what `pip install` of a package with that entry point leaves)."""
    dist = tmp_path / "steerpkg-0.3.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: steerpkg\nVersion: 0.3.1\n")
    (dist / "entry_points.txt").write_text(
        f"[swarmlink.onboard]\nsteer = {STEER}\n")
    (dist / "top_level.txt").write_text("steerpkg\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    app_loading._entry_points.cache_clear()
    try:
        spec = resolve("antenna_controller", "steer")
        assert spec.origin == STEER and spec.factory.__name__ == \
            "SteerToStrongest"
    finally:
        app_loading._entry_points.cache_clear()


def test_a_vehicles_own_onboard_table_overrides_the_scenarios_slot_by_slot():
    scn = load_scenario("acda_pair", (
        f'vehicle.2.onboard.antenna_controller="{STEER}"',
        f'vehicle.2.onboard.params."{STEER}".probe_deg=3',
        f'onboard.params."{STEER}".window_s=9', "onboard.estimator=gps"))
    one = [(p.spec.slot, p.spec.name) for p in apps_of(scn, 1)]
    two = apps_of(scn, 2)
    assert one == [("estimator", "gps"), ("antenna_controller", "mpcm_pi")]
    assert [(p.spec.slot, p.spec.name) for p in two] == [
        ("estimator", "gps"), ("antenna_controller", STEER)]
    params = two[1].params
    assert (params.probe_deg, params.window_s) == (3.0, 9.0)  # the vehicle's key wins


@pytest.mark.parametrize("params,message", [
    ("gain=4", f'onboard.params."{STEER}".gain: expected one of '
               f"{STEER}'s parameters (probe_deg, window_s), found 'gain'"),
    ('probe_deg="x"', "probe_deg: expected float, found str 'x'"),
    ("probe_deg=true", "probe_deg: expected float, found bool True"),
    ("probe_deg=400", "refused its parameters: ValueError: probe_deg: expected 0-90 deg, "
                      "found 400.0"),
])
def test_parameters_are_checked_against_the_apps_params(params, message):
    scn = load_scenario("acda_pair", (
        f'onboard.antenna_controller="{STEER}"',
        f'onboard.params."{STEER}".{params}'))
    problems = check_scenario(scn)
    assert len(problems) == 1 and message in problems[0], problems  # once, not per vehicle


def test_check_builds_each_users_app_so_a_constructor_that_raises_is_found_before_a_run():
    scn = load_scenario("acda_pair", (f'onboard.apps=["{APPS}:RaisesInConstructor"]',))
    assert check_scenario(scn) == [f"vehicle 1: app {APPS}:RaisesInConstructor: its "
                                   f"constructor raised RuntimeError: no calibration file"]
    assert check_scenario(load_scenario("formation5")) == []


def test_a_vehicle_with_an_external_companion_runs_no_apps_and_says_so():
    from controllers.app_loading import resolved_lines

    scn = load_scenario("acda_pair", (f'onboard.apps=["{APPS}:RaisesInConstructor"]',
                                      'vehicle.1.companion.external="udp:127.0.0.1:14600"'))
    assert [p.split(":")[0] for p in check_scenario(scn)] == ["vehicle 2"]  # not vehicle 1
    assert "# vehicle 1 companion: external, udp:127.0.0.1:14600" in resolved_lines(
        load_scenario("acda_pair", ('vehicle.1.companion.external="udp:127.0.0.1:14600"',)))
