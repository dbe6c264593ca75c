"""The several-hosts commands' input handling: certs, agent, check's warnings, --hosts."""

from __future__ import annotations

import stat

import pytest
from cryptography import x509

from ground.cli import main as cli
from ground.live.certs import make_certs


def test_certs_make_a_ca_the_router_and_each_agent(tmp_path, capsys):
    assert cli.main(["certs", str(tmp_path / "c"), "--host", "198.18.0.1,sim.lab",
                     "--agents", "b,c"]) == 0
    names = sorted(p.name for p in (tmp_path / "c").iterdir())
    assert names == ["b.key", "b.pem", "c.key", "c.pem", "ca.key", "ca.pem", "router.key",
                     "router.pem"]
    for key in (tmp_path / "c").glob("*.key"):
        assert stat.S_IMODE(key.stat().st_mode) == 0o600
    ca = x509.load_pem_x509_certificate((tmp_path / "c" / "ca.pem").read_bytes())
    router = x509.load_pem_x509_certificate((tmp_path / "c" / "router.pem").read_bytes())
    router.verify_directly_issued_by(ca)  # raises if not signed by the CA
    alt = router.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert "sim.lab" in alt.get_values_for_type(x509.DNSName)
    assert {str(a) for a in alt.get_values_for_type(x509.IPAddress)} == {"127.0.0.1",
                                                                         "198.18.0.1"}
    assert len(capsys.readouterr().out.splitlines()) == 8


@pytest.mark.parametrize("argv,needle", [
    (["certs", "x", "--agents", "router"], "not ca or router"),
    (["agent", "--connect", "198.18.0.1:7447", "--name", "b"], "--connect: expected a Zenoh"),
    (["agent", "--connect", "tls/198.18.0.1:7447", "--name", "b"], "--certs: expected the"),
    (["agent", "--connect", "tls/198.18.0.1:7447", "--name", "b", "--certs", "/nonexistent"],
     "found no such file"),
    (["run", "swarm_small", "--hosts", "b"], "--hosts: expected NAME=SYSIDS"),
    (["agent", "--connect", "tcp/127.0.0.1:7447", "--name", "b", "--lease-s", "nan"],
     "--lease-s: expected"),
    (["airspace", "--jobs", "0"], "--jobs: expected"),
    (["run", "swarm_small", "--hosts", "b=3-4"], "bus.listen: expected the endpoint"),
    # the hardening issue's cases: names checked by one rule, before any join timeout
    (["agent", "--connect", "tcp/127.0.0.1:7447", "--name", "*"],
     "--name: expected a name of 1-63 letters, digits, '-' and '_', found '*'"),
    (["agent", "--connect", "tcp/127.0.0.1:7447", "--name", "a b"], "--name: expected"),
    (["agent", "--connect", "tcp/127.0.0.1:7447", "--name", ".."], "--name: expected"),
    (["agent", "--connect", "tcp/127.0.0.1:7447", "--name", "x" * 64], "--name: expected"),
    (["run", "swarm_small", "--hosts", "b=1-2,b=3-4"], "found b twice"),
    (["run", "swarm_small", "--hosts", "*=3"], "--hosts: expected a name of 1-63"),
    (["check", "swarm_small", "--set", 'hosts.b.sysids="1-100000"'], "sysids 1-255"),
    (["check", "swarm_small", "--set", 'hosts.b.sysids="1-99999999999999999999"'],
     "sysids 1-255"),
    (["check", "swarm_small", "--set", 'hosts.b.sysids="²-3"'], "sysids 1-255"),
    (["certs", "c", "--host", "not a host!!"], "--host: expected IP addresses or DNS names"),
    (["certs", "c", "--agents", "x" * 300], "(300 characters)"),
    (["certs", "c", "--days", "0"], "--days: expected 1-3650 days, found 0"),
    (["airspace", "--sense-m", "0.5"], "--sense-m: expected above --collide-m's default 1, "
                                       "found 0.5"),  # not "found" a value nobody wrote
    (["airspace", "--sense-m", "0.5", "--collide-m", "2"],
     "--collide-m: expected below --sense-m = 0.5, found 2"),
    (["certs", "a-file"], "expected a folder for the certificates, found a file"),
    (["certs", "a-file/under"], "found Not a directory"),
    (["certs", "/proc/1/certs"], "expected a folder the certificates can be written to"),
    (["check", "x" * 300], "expected names of at most 255 bytes in the path"),
    # found by the generated test (make fuzz): negative seeds reached numpy's SeedSequence
    (["margins", "--simulate", "--pinned", "1", "--edges", "1-2", "--seed", "-1"],
     "--seed: expected a whole number of at least 0, found -1"),
    (["airspace", "--seed", "-1"], "--seed: expected a whole number of at least 0, found -1"),
    (["airspace", "--collide-m", "1e-200"],  # found by make fuzz: d_c squared was 0
     "--collide-m: expected a number in [1e-6, 1e6], found 1e-200"),
    (["airspace", "--box-m", "1"],  # found by make fuzz: P_2 > 1, a math domain error
     "--box-m: expected at least twice --sense-m = 2 (the theory's discs must fit in the "
     "torus), found 1"),
    # found by the generated test: a name too long to look up was an OSError from is_dir
    (["test", "x" * 300], "expected names of at most 255 bytes in the path"),
    (["view", "x" * 300], "expected names of at most 255 bytes in the path"),
    (["run", "acda_pair", "--external", "x=udp:127.0.0.1:1"], "--external: expected SYSID="),
    (["run", "acda_pair", "--external", "2=udp:198.18.0.1:5"], "expected a loopback address"),
    (["run", "acda_pair", "--external", "9=udp:127.0.0.1:5"], "expected the sysid of a vehicle"),
    (["new-app", "a-file"], "DIR: expected a folder, found a file"),
    (["new-app", "x", "--slot", "estimator"], "--slot: expected antenna_controller"),
    (["new-app", "x", "--name", "class"], "--name: expected a Python package name"),
])
def test_bad_input_is_one_line_and_exit_2(argv, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a-file").write_text("x")
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err


def test_check_warns_about_plain_text_off_loopback_and_a_short_ack_timeout(capsys):
    assert cli.main(["check", "swarm_small", "--set", 'bus.listen=["tcp/198.18.0.1:7447"]',
                     "--set", "bus.insecure=true", "--set", 'hosts.b.sysids="3-4"']) == 0
    err = capsys.readouterr().err
    assert "plain text" in err and "run.ack_timeout_s = 5 s" in err
    assert "bus.lease_s = 10 s" in err
    assert cli.main(["check", "swarm_small", "--set", 'bus.listen=["tcp/127.0.0.1:7447"]',
                     "--set", "run.ack_timeout_s=20", "--set", "bus.lease_s=20",
                     "--set", 'hosts.b.sysids="3-4"']) == 0
    assert capsys.readouterr().err == ""


def test_check_warns_when_the_sampled_formation_design_is_unstable(capsys):
    assert cli.main(["check", "formation5"]) == 0
    assert capsys.readouterr().err == ""
    assert cli.main(["check", "formation5", "--set", "run.dt_s=1.0"]) == 0  # designed for it
    assert capsys.readouterr().err == ""
    assert cli.main(["check", "formation5", "--set", "run.dt_s=1.0",
                     "--set", 'cooperative.plant="continuous"']) == 0
    err = capsys.readouterr().err
    assert "spectral radius 1.3 >= 1" in err and 'cooperative.plant = "sampled"' in err


def test_sysid_ranges_are_checked_before_they_are_expanded(capsys):
    """A range is bounded by MAVLink's 1-255 first: "1-10000000" took 80 s and 1.3 GB."""
    argv = ["check", "swarm_small", "--set", 'bus.listen=["tcp/127.0.0.1:7447"]']
    assert cli.main([*argv, "--set", 'hosts.b.sysids="1-10000000"']) == 2
    assert "sysids 1-255" in capsys.readouterr().err
    assert cli.main([*argv, "--set", 'hosts.b.sysids="3-255"']) == 2  # in range, not vehicles
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown sysids 5, 6, 7, 8, 9, 10, 11, 12 and 243 more" in err[0]


def test_certs_refuses_a_folder_with_a_ca_and_adds_with_add(tmp_path, capsys):
    d = str(tmp_path / "c")
    assert cli.main(["certs", d, "--agents", "b"]) == 0
    ca = (tmp_path / "c" / "ca.pem").read_bytes()
    capsys.readouterr()
    assert cli.main(["certs", d, "--agents", "c"]) == 2
    assert "expected a folder without a CA" in capsys.readouterr().err
    assert cli.main(["certs", d, "--agents", "c", "--add"]) == 0
    assert capsys.readouterr().out.split() == [f"{d}/c.key", f"{d}/c.pem"]
    assert (tmp_path / "c" / "ca.pem").read_bytes() == ca


def test_the_tls_files_are_read_by_check_and_run_and_the_agent_checks_its_name(tmp_path,
                                                                              capsys):
    make_certs(tmp_path / "c", [], ["b", "c"])
    c = tmp_path / "c"
    (tmp_path / "junk.pem").write_text("junk\n")
    for ca in (tmp_path / "missing.pem", tmp_path / "junk.pem"):
        for command in ("check", "run"):
            argv = [command, "acda_pair", "--set", 'bus.listen=["tls/127.0.0.1:7447"]',
                    "--set", f'bus.tls.ca="{ca}"', "--set", f'bus.tls.cert="{c / "router.pem"}"',
                    "--set", f'bus.tls.key="{c / "router.key"}"', "--out", str(tmp_path / "o")]
            if command == "check":
                argv.remove("--out")
                argv.remove(str(tmp_path / "o"))
            assert cli.main(argv) == 2
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and "bus.tls: expected a" in err[0], err
    assert not (tmp_path / "o").exists()
    # an agent's certificate for c, under b's file names: the name in it is not b
    fake = tmp_path / "fake"
    fake.mkdir()
    for src, dst in (("ca.pem", "ca.pem"), ("c.pem", "b.pem"), ("c.key", "b.key")):
        (fake / dst).write_bytes((c / src).read_bytes())
    assert cli.main(["agent", "--connect", "tls/127.0.0.1:7447", "--name", "b",
                     "--certs", str(fake)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"swarmlink agent: --name: expected the name in {fake / 'b.pem'} ('c'), found 'b'")
