"""The several-hosts commands' input handling: certs, agent, check's warnings, --hosts."""

from __future__ import annotations

import stat

import pytest
from cryptography import x509

from ground.cli import main as cli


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
])
def test_bad_input_is_one_line_and_exit_2(argv, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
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
    assert cli.main(["check", "formation5", "--set", "run.dt_s=1.0"]) == 0
    assert "spectral radius 1.3 >= 1" in capsys.readouterr().err
