"""ground.live.certs: certificates are never silently replaced, every name and host is
checked before anything is written, and `check_tls` reads a triple as the bus will."""

from __future__ import annotations

import stat
from pathlib import Path

import pytest
from cryptography import x509
from cryptography.x509.oid import NameOID

from ground.live.certs import CertError, check_tls, make_certs


def common_name(path) -> str:
    cert = x509.load_pem_x509_certificate(path.read_bytes())
    return cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value


def test_each_agents_name_is_its_certificates_common_name(tmp_path):
    make_certs(tmp_path, ["198.18.0.1"], ["b", "c-2"])
    assert [common_name(tmp_path / f"{n}.pem") for n in ("b", "c-2")] == ["b", "c-2"]
    assert check_tls(str(tmp_path / "ca.pem"), str(tmp_path / "b.pem"),
                     str(tmp_path / "b.key"), "here") == "b"


def test_a_folder_with_a_ca_is_refused_and_add_signs_with_that_ca(tmp_path):
    make_certs(tmp_path, [], ["b"])
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    with pytest.raises(CertError, match="expected a folder without a CA"):
        make_certs(tmp_path, [], ["c"])
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before  # untouched
    written = make_certs(tmp_path, [], ["c"], add=True)
    assert sorted(p.name for p in written) == ["c.key", "c.pem"]
    assert stat.S_IMODE((tmp_path / "c.key").stat().st_mode) == 0o600
    ca = x509.load_pem_x509_certificate((tmp_path / "ca.pem").read_bytes())
    for name in ("b", "c"):  # the old certificate stays valid beside the new one
        x509.load_pem_x509_certificate((tmp_path / f"{name}.pem").read_bytes()) \
            .verify_directly_issued_by(ca)
    with pytest.raises(CertError, match="found certificates for c already"):
        make_certs(tmp_path, [], ["c"], add=True)
    with pytest.raises(CertError, match="expected ca.pem and ca.key for --add"):
        make_certs(tmp_path / "empty", [], ["d"], add=True)


@pytest.mark.parametrize("hosts,agents,message", [
    (["not a host!!"], ["b"], "--host: expected IP addresses or DNS names"),
    (["-bad.example"], ["b"], "--host: expected"),
    ([], ["x" * 300], "found 'xxxxxxxxxxxxxxxxxxxx'... (300 characters)"),
    ([], ["*"], "--agents: expected a name of 1-63"),
    ([], ["a/.."], "--agents: expected"),
    ([], ["ca"], "not ca or router"),
    ([], ["b", "b"], "each name once"),
])
def test_a_bad_name_or_host_writes_nothing(tmp_path, hosts, agents, message):
    target = tmp_path / "certs"
    with pytest.raises(CertError, match=message.replace("(", r"\(").replace(")", r"\)")
                       .replace("*", r"\*").replace(".", r"\.")):
        make_certs(target, hosts, agents)
    assert not target.exists()


def test_a_place_that_cannot_hold_the_files_is_one_error_and_leaves_nothing(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(CertError, match="found a file"):
        make_certs(tmp_path / "file", [], [])
    with pytest.raises(CertError, match="found Not a directory"):
        make_certs(tmp_path / "file" / "sub", [], [])
    with pytest.raises(CertError, match="can be written to"):  # /proc takes no new files
        make_certs(Path("/proc/1/swarmlink-certs"), [], [])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_check_tls_names_the_file_that_will_not_do(tmp_path):
    make_certs(tmp_path / "a", [], ["b"])
    make_certs(tmp_path / "other", [], ["b"])
    a = tmp_path / "a"
    ca, cert, key = str(a / "ca.pem"), str(a / "b.pem"), str(a / "b.key")
    (tmp_path / "junk.pem").write_text("not PEM at all\n")
    cases = [((str(tmp_path / "missing.pem"), cert, key), "expected a readable PEM file"),
             ((str(tmp_path / "junk.pem"), cert, key), "is not one"),
             ((ca, str(tmp_path / "junk.pem"), key), "expected a PEM certificate"),
             ((ca, cert, str(tmp_path / "junk.pem")), "expected an unencrypted PEM private key"),
             ((str(tmp_path / "other" / "ca.pem"), cert, key), "signed by the CA"),
             ((ca, cert, str(a / "router.key")), "to be the key of")]
    for triple, message in cases:
        with pytest.raises(CertError, match=message) as err:
            check_tls(*triple, where="bus.tls")
        assert str(err.value).startswith("bus.tls: ") and "\n" not in str(err.value)
