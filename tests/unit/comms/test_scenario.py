"""Scenario validation: every error reported at once, with file, key path, expected and found."""

from __future__ import annotations

import copy
import tomllib

import pytest
import tomli_w

from comms.scenario import (
    ScenarioError,
    apply_override,
    builtin_names,
    dump_scenario,
    load_scenario,
    parse_scenario,
)
from ground.cli.main import main
from tests.conftest import BASE


def broken(mutate):
    raw = copy.deepcopy(BASE)
    mutate(raw)
    return raw


def setv(path, value):
    def mutate(raw):
        node = raw
        for part in path[:-1]:
            node = node[part]
        node[path[-1]] = value
    return mutate


def delv(path):
    def mutate(raw):
        node = raw
        for part in path[:-1]:
            node = node[part]
        del node[path[-1]]
    return mutate


# (mutation, key path named in the error, a word of what was expected)
MALFORMED = [
    (delv(["run"]), "run", "required"),
    (setv(["run", "dt_s"], 0.0), "run.dt_s", ">= 0.001"),
    (setv(["run", "dt_s"], "fast"), "run.dt_s", "number"),
    (setv(["run", "duration_s"], -5.0), "run.duration_s", "> 0"),
    (setv(["run", "mode"], "turbo"), "run.mode", "lockstep"),
    (setv(["run", "seed"], 1.5), "run.seed", "integer"),
    (setv(["run", "sede"], 3), "run.sede", "known key"),
    (setv(["run", "name"], "a b/c"), "run.name", "letters"),
    (setv(["wrold"], {}), "wrold", "known key"),
    (setv(["world"], {"home_lat_deg": 95.0}), "world.home_lat_deg", "<= 90"),
    (setv(["world"], {"airspace": {"kind": "torus"}}), "world.airspace.size_m", "required"),
    (setv(["world"], {"airspace": {"kind": "sphere"}}), "world.airspace.kind", "torus"),
    (setv(["gps"], {"sigma_m": -1.0}), "gps.sigma_m", ">= 0"),
    (setv(["gps"], {"denied": [{"start_s": 5.0, "end_s": 2.0}]}), "gps.denied[0].end_s",
     "after start_s"),
    (setv(["gps"], {"denied": [{"start_s": 1.0, "end_s": 2.0, "sysids": [9]}]}),
     "gps.denied[0].sysids", "vehicles in the scenario"),
    (setv(["radio"], {"topology": [[1, 3]]}), "radio.topology[0]", "vehicles in the scenario"),
    (setv(["radio"], {"topology": [[1, 1]]}), "radio.topology[0]", "two different sysids"),
    (setv(["radio"], {"topology": "ring"}), "radio.topology", "'all'"),
    (setv(["antenna"], {"gain_min_dbi": 20.0}), "antenna.gain_min_dbi", "below gain_max_dbi"),
    (setv(["antenna"], {"elements": 0}), "antenna.elements", "integer in"),
    (setv(["onboard"], {"estimator": "no such app"}), "onboard.estimator",
     "one of gps, rssi, fusion"),
    (setv(["onboard"], {"collide_m": 20.0}), "onboard.collide_m", "below sense_m"),
    (setv(["telemetry"], {"rates_hz": {"ATTITUDE": 50.0}}), "telemetry.rates_hz.ATTITUDE",
     "tick rate"),
    (setv(["telemetry"], {"rates_hz": {"BOGUS": 1.0}}), "telemetry.rates_hz.BOGUS", "known key"),
    (setv(["vehicle"], []), "vehicle", "at least one"),
    (delv(["vehicle"]), "vehicle", "required"),
    (setv(["vehicle", 1, "sysid"], 1), "vehicle[1].sysid", "not used by another"),
    (setv(["vehicle", 0, "sysid"], 300), "vehicle[0].sysid", "integer in [1, 255]"),
    (setv(["vehicle", 0, "mobility"], {"model": "teleport"}), "vehicle[0].mobility.model",
     "smooth_turn"),
    (setv(["vehicle", 0, "mobility"], {"model": "smooth_turn", "speed_min_mps": 20.0}),
     "vehicle[0].mobility.speed_max_mps", ">= speed_min_mps"),
    (setv(["vehicle", 0, "mobility"], {"model": "hold", "speed_mps": 3.0}),
     "vehicle[0].mobility.speed_mps", "known key"),
    (setv(["vehicle", 0, "antennas"], [{"peer": 5}]), "vehicle[0].antennas[0].peer",
     "another vehicle"),
    (setv(["vehicle", 0, "antennas"], [{"peer": 2}, {"peer": 2}]),
     "vehicle[0].antennas[1].peer", "one antenna per peer"),
    (setv(["vehicle", 0, "start"], {"x_m": "left"}), "vehicle[0].start.x_m", "number"),
    (setv(["vehicle", 0, "environment"], {"shift_deg": 120.0}),
     "vehicle[0].environment.shift_deg", "<= 90"),
    (setv(["vehicle", 0, "colour"], "red"), "vehicle[0].colour", "known key"),
    (setv(["script"], [{"at_s": 10.0, "action": "gps_deny", "sysids": [2]}]), "script[0].at_s",
     "within the run"),
    (setv(["script"], [{"at_s": 1.0, "action": "explode"}]), "script[0].action", "gps_deny"),
    (setv(["script"], [{"at_s": 1.0, "action": "gps_deny"}]), "script[0].sysids",
     "the vehicles"),
    (setv(["script"], [{"at_s": 1.0, "action": "set", "key": "radio.power", "value": 1.0}]),
     "script[0].key", "environment"),
    (setv(["script"], [{"at_s": 1.0, "action": "command", "command": "dance",
                        "sysids": [1]}]), "script[0].command", "hold"),
    (setv(["script"], [{"at_s": 1.0, "action": "kill", "sysids": [7]}]), "script[0].sysids",
     "vehicles in the scenario"),
    (setv(["expect"], [{"metric": "a.b", "event": "collision", "count": 0}]), "expect[0]",
     "exactly one of"),
    (setv(["expect"], [{"metric": "a.b", "op": "~", "value": 1}]), "expect[0].op", "<="),
    (setv(["expect"], [{"series": "links.1->2.rssi_dbm", "op": ">", "value": 1}]),
     "expect[0].between_s", "window"),
    (setv(["expect"], [{"event": "collision"}]), "expect[0].between_s", "count"),
    # physically sensible bounds (numbers that once crashed a process, or lost every node)
    (setv(["vehicle", 0, "start"], {"x_m": 1e300}), "vehicle[0].start.x_m", "<= 100000"),
    (setv(["vehicle", 0, "mobility"], {"model": "smooth_turn", "speed_max_mps": 1e300}),
     "vehicle[0].mobility.speed_max_mps", "<= 100"),
    (setv(["run", "ack_timeout_s"], 1e-9), "run.ack_timeout_s", ">= 0.5"),
    (setv(["run", "dt_s"], 1e-9), "run.dt_s", ">= 0.001"),
    (setv(["run", "duration_s"], 1e12), "run.duration_s", "<= 1e+07"),
    (setv(["run", "duration_s"], 2e6), "run.duration_s", "at most 10000000 ticks"),
    (setv(["run", "name"], "n" * 300), "run.name", "at most 64 characters"),
    (setv(["bus"], {"zenoh_connect": ["foo/bar"]}), "bus.zenoh_connect[0]", "PROTOCOL/HOST:PORT"),
    (setv(["bus"], {"zenoh_connect": ["tcp/127.0.0.1:99999"]}), "bus.zenoh_connect[0]",
     "port 1-65535"),
    (setv(["vehicle"], [{"sysid": 1 + i % 255} for i in range(300)]), "vehicle",
     "at most 255 vehicles"),
    (setv(["script"], [{"at_s": 1.0, "action": "command", "command": "param", "param": "X",
                        "value": 1e300, "sysids": [1]}]), "script[0].value", "<= 1e+06"),
    # [cooperative]: BASE has vehicles 1 and 2, linked
    (setv(["cooperative"], {"leader": 1}), "cooperative.follower", "at least one"),
    (setv(["cooperative"], {"follower": [{"sysid": 2, "hears": [1]}]}), "cooperative.leader",
     "leading vehicle"),
    (setv(["cooperative"], {"leader": 1, "design": "pid",
                            "follower": [{"sysid": 2, "hears": [1]}]}),
     "cooperative.design", "'graphical_game'"),
    (setv(["cooperative"], {"leader": 1, "follower": [{"sysid": 2}]}),
     "cooperative.follower[0].hears", "whose states"),
    (setv(["cooperative"], {"leader": 1, "follower": [{"sysid": 1, "hears": [2]}]}),
     "cooperative.follower[0].sysid", "other than the leader"),
    (setv(["cooperative"], {"leader": 1, "follower": [{"sysid": 2, "hears": [5]}]}),
     "cooperative.follower[0].hears[0]", "the leader or another follower"),
    (setv(["cooperative"], {"leader": 9, "follower": [{"sysid": 2, "hears": [9]}]}),
     "cooperative.leader", "a vehicle in the scenario"),
    (setv(["cooperative"], {"leader": 1, "follower": [{"sysid": 2, "hears": [1],
                                                       "offset": {"x_m": 1e9}}]}),
     "cooperative.follower[0].offset.x_m", "<= 10000"),
    (setv(["cooperative"], {"leader": 1, "perturbation": {"phase_deg": 400.0},
                            "follower": [{"sysid": 2, "hears": [1]}]}),
     "cooperative.perturbation.phase_deg", "<= 180"),
    (setv(["cooperative"], {"leader": 1, "delivery_threshold": 0.0,
                            "follower": [{"sysid": 2, "hears": [1]}]}),
     "cooperative.delivery_threshold", "> 0"),
    (setv(["script"], [{"at_s": 1.0, "action": "set", "key": "vehicle.1.antenna.x.loss_db",
                        "value": 1.0}]), "script[0].key", "antenna.<peer>.loss_db"),
    # several hosts: nothing listens off loopback without TLS or an explicit opt-out
    (setv(["bus"], {"listen": ["tcp/192.0.2.1:7447"]}), "bus.listen[0]", "insecure = true"),
    (setv(["bus"], {"listen": ["tls/192.0.2.1:7447"]}), "bus.listen[0]", "tls = { ca"),
    (setv(["bus"], {"tls": {"ca": "ca.pem"}}), "bus.tls", "all of ca, cert and key"),
    (setv(["bus"], {"listen": ["ws/1.2.3.4:1"]}), "bus.listen[0]", "PROTOCOL/HOST:PORT"),
    (setv(["hosts"], {"b": {"sysids": "2"}}), "bus.listen", "agents of [hosts]"),
    (setv(["hosts"], {"b": {"sysids": "2-5"}}), "hosts.b.sysids", "unknown sysids 3, 4, 5"),
    (setv(["hosts"], {"b": {"sysids": "x"}}), "hosts.b.sysids", "ranges such as"),
    (setv(["hosts"], {"b": {"sysids": [2]}, "c": {"sysids": "2"}}), "hosts.c.sysids",
     "each vehicle on one host"),
    (setv(["hosts"], {"b": {}}), "hosts.b", "sysids or channel"),
    (setv(["hosts"], {"b c": {"sysids": "2"}}), "hosts.b c", "host name"),
    (setv(["hosts"], {"b": {"sysids": "2", "cpus": 4}}), "hosts.b.cpus", "known key"),
]


@pytest.mark.parametrize("mutate,path,expected", MALFORMED)
def test_malformed_scenario_is_rejected_with_its_key_path(mutate, path, expected):
    with pytest.raises(ScenarioError) as err:
        parse_scenario(broken(mutate), "bad.toml")
    lines = [e for e in err.value.errors if f"bad.toml: {path}: " in e]
    assert lines, err.value.errors
    assert expected in lines[0], lines[0]
    assert "found" in lines[0]


def test_every_error_is_reported_at_once():
    raw = broken(lambda r: (setv(["run", "dt_s"], -1)(r), setv(["gps"], {"sigma_m": -2})(r),
                            setv(["vehicle", 0, "mobility"], {"model": "x"})(r)))
    with pytest.raises(ScenarioError) as err:
        parse_scenario(raw, "bad.toml")
    paths = " ".join(err.value.errors)
    assert "run.dt_s" in paths and "gps.sigma_m" in paths and "vehicle[0].mobility.model" in paths


@pytest.mark.parametrize("mutate,path,expected", MALFORMED[:22])
def test_cli_check_and_run_exit_2_before_any_process_starts(tmp_path, capsys, mutate, path,
                                                            expected):
    f = tmp_path / "bad.toml"
    f.write_text(tomli_w.dumps(broken(mutate)))
    assert main(["check", str(f)]) == 2
    assert path in capsys.readouterr().err
    out = tmp_path / "out"
    assert main(["run", str(f), "--out", str(out), "--quiet"]) == 2
    assert not out.exists()  # nothing was written, nothing was spawned


def test_toml_syntax_error_and_missing_file_exit_2(tmp_path, capsys):
    f = tmp_path / "syntax.toml"
    f.write_text("[run\nname = 1")
    assert main(["check", str(f)]) == 2
    assert "valid TOML" in capsys.readouterr().err
    assert main(["check", str(tmp_path / "none.toml")]) == 2
    assert main(["check", "no_such_builtin"]) == 2


def test_builtins_validate_and_round_trip_through_the_resolved_file():
    assert {"swarm_small", "acda_pair", "airspace_rd"} <= set(builtin_names())
    for name in builtin_names():
        scn = load_scenario(name)
        assert parse_scenario(tomllib.loads(dump_scenario(scn)), "x") == scn


def test_overrides_go_through_validation_and_address_vehicles_by_sysid():
    scn = load_scenario("acda_pair", ("vehicle.2.mobility.speed_max_mps=20",
                                      "onboard.antenna_controller=gps_align", "run.seed=9"))
    assert scn.vehicle(2).mobility.speed_max_mps == 20.0
    assert scn.vehicle(1).mobility.speed_max_mps == 15.0
    assert scn.onboard.antenna_controller == "gps_align"
    assert scn.run.seed == 9
    with pytest.raises(ScenarioError) as err:
        load_scenario("acda_pair", ("onboard.antenna_controller=tele pathy", "vehicle.7.x=1"))
    text = "\n".join(err.value.errors)
    assert "onboard.antenna_controller" in text and "vehicle.7.x" in text


def test_override_without_equals_is_an_error():
    with pytest.raises(ScenarioError):
        apply_override({}, "run.seed")


def test_seed_option_replaces_the_scenario_seed():
    assert load_scenario("swarm_small", seed=42).run.seed == 42


def test_a_gps_denial_after_a_shortened_run_is_allowed():
    # acda_pair denies GPS from 35 s: a 10 s run of it is still a valid scenario
    scn = load_scenario("acda_pair", ("run.duration_s=10",))
    assert scn.gps.denied[0].start_s == 35.0 and scn.run.duration_s == 10.0


@pytest.mark.parametrize("table,record", [
    ({"action": "gps_deny", "sysids": [1]}, "GpsDeny"),
    ({"action": "gps_restore", "sysids": [1]}, "GpsRestore"),
    ({"action": "command", "command": "hold", "sysids": [1]}, "Hold"),
    ({"action": "command", "command": "resume", "sysids": [1]}, "Resume"),
    ({"action": "command", "command": "plate_yaw", "sysids": [1], "yaw_deg": 30.0, "plate": 1},
     "PlateYaw"),
    ({"action": "command", "command": "param", "sysids": [1], "param": "SIM_GPS_SIGMA",
      "value": 3.0}, "SetParam"),
    ({"action": "set", "key": "vehicle.1.environment.shift_deg", "value": 5.0}, "SetChannel"),
    ({"action": "kill", "sysids": [2]}, "Kill"),
    ({"action": "freeze", "node": "comms"}, "Freeze"),
    ({"action": "pause", "duration_s": 1.0}, "Pause"),
])
def test_each_script_action_is_its_own_record_and_round_trips(table, record):
    from comms.scenario import dump_scenario

    scn = parse_scenario(broken(setv(["script"], [{"at_s": 1.0, **table}])), "s.toml")
    (action,) = scn.script
    assert type(action).__name__ == record and action.at_s == 1.0
    again = parse_scenario(tomllib.loads(dump_scenario(scn)), "again.toml")
    assert again.script == scn.script


@pytest.mark.parametrize("table,key", [
    ({"action": "gps_deny", "sysids": [1], "yaw_deg": 30.0}, "yaw_deg"),
    ({"action": "command", "command": "hold", "sysids": [1], "value": 2.0}, "value"),
    ({"action": "pause", "duration_s": 1.0, "sysids": [1]}, "sysids"),
])
def test_a_key_the_action_does_not_take_is_an_error(table, key):
    with pytest.raises(ScenarioError) as err:
        parse_scenario(broken(setv(["script"], [{"at_s": 1.0, **table}])), "s.toml")
    assert any(f"script[0].{key}: expected a key" in e for e in err.value.errors), \
        err.value.errors


def test_expectations_are_tagged_by_what_they_check():
    from comms.scenario.actions import EventExpect, MetricExpect, SeriesExpect

    scn = parse_scenario(broken(setv(["expect"], [
        {"metric": "links.1->2.delivered_ratio", "op": ">=", "value": 0.5},
        {"event": "vehicle_lost", "count": 0},
        {"series": "links.1->2.rssi_dbm", "between_s": [0.0, 1.0], "op": ">", "value": -90}])),
        "e.toml")
    assert [type(e) for e in scn.expect] == [MetricExpect, EventExpect, SeriesExpect]
    assert scn.expect[1].describe() == "event vehicle_lost count 0"


@pytest.mark.parametrize("dt_s", [0.05, 0.1, 0.2, 0.5, 1.0])
def test_rates_default_to_the_tick_rate_at_any_step_size(dt_s):
    from comms.scenario import DEFAULT_RATES_HZ, builtin_names, load_scenario

    for name in builtin_names():
        scn = load_scenario(name, (f"run.dt_s={dt_s}",))
        tick_hz = 1.0 / dt_s
        assert scn.gps.rate_hz == min(10.0, tick_hz)
        rates = dict(scn.telemetry.rates_hz)
        for stream, nominal in DEFAULT_RATES_HZ.items():
            assert rates[stream] == min(nominal, tick_hz)


def test_a_written_rate_above_the_tick_rate_names_the_keys_to_change():
    with pytest.raises(ScenarioError) as err:
        parse_scenario(broken(setv(["gps"], {"rate_hz": 10.0})) | {"run": {"dt_s": 0.5}},
                       "r.toml")
    assert any("gps.rate_hz: expected a rate <= the tick rate 2 Hz (lower gps.rate_hz or "
               "run.dt_s)" in e for e in err.value.errors), err.value.errors


def test_cooperative_edges_must_be_radio_links_and_reach_every_follower():
    vehicles = [{"sysid": s, "mobility": {"model": "smooth_turn"}} for s in (1, 2, 3, 4)]
    raw = {"run": {"name": "c"}, "vehicle": vehicles,
           "radio": {"topology": [[1, 2], [2, 3], [3, 4]]},
           "cooperative": {"leader": 1, "follower": [
               {"sysid": 2, "hears": [1]}, {"sysid": 3, "hears": [1]},
               {"sysid": 4, "hears": [3]}]}}
    with pytest.raises(ScenarioError) as err:
        parse_scenario(raw, "c.toml")
    assert err.value.errors == [
        "c.toml: cooperative.follower[1].hears[0]: expected a sysid with a radio link to 3 "
        "(radio.topology), found 1, not linked"]
    raw["cooperative"]["follower"][1]["hears"] = [4]  # 3 and 4 hear each other only
    with pytest.raises(ScenarioError) as err:
        parse_scenario(raw, "c.toml")
    assert [e.split(": ")[1] for e in err.value.errors] == ["cooperative.follower[1].hears",
                                                            "cooperative.follower[2].hears"]
    raw["cooperative"]["follower"][1]["hears"] = [2, 4]  # now 3 is reached through 2
    coop = parse_scenario(raw, "c.toml").cooperative
    assert coop.enabled and coop.follower(3).hears == (2, 4) and coop.follower(1) is None


def test_hosts_place_vehicles_companions_and_the_channel():
    raw = broken(setv(["hosts"], {"b": {"sysids": "2"}, "c": {"channel": True}}))
    raw["bus"] = {"listen": ["tls/192.0.2.1:7447"],
                  "tls": {"ca": "ca.pem", "cert": "r.pem", "key": "r.key"}}
    scn = parse_scenario(raw, "h.toml")
    assert [(h.name, h.sysids, h.channel) for h in scn.hosts] == [("b", (2,), False),
                                                                 ("c", (), True)]
    assert [scn.host_of(n) for n in ("vehicle-2", "companion-2", "comms", "vehicle-1",
                                     "recorder")] == ["b", "b", "c", None, None]
    assert parse_scenario(tomllib.loads(dump_scenario(scn)), "h.toml") == scn
    raw["bus"] = {"listen": ["tcp/192.0.2.1:7447"], "insecure": True}  # the explicit opt-out
    assert parse_scenario(raw, "h.toml").bus.insecure
