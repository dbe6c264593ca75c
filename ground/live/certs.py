"""``swarmlink certs DIR``: a test CA and the certificates for Zenoh's mutual TLS.

Made with the ``cryptography`` package: a self-signed CA (``ca.pem``, ``ca.key``),
the launcher router's certificate (``router.pem``, ``router.key``) valid for the
addresses agents connect to, and one client certificate per agent (``<name>.pem``,
``<name>.key``) whose common name is the agent's name: the identity the router's
access control (`ground.live.access`) ties that agent's keys to. ECDSA P-256, valid for
``days``; private keys are written 0600. For a lab or a test bed: a real deployment
signs with its own CA.

Nothing is ever replaced: a folder that holds a CA gets new agents' certificates only
with ``add`` (signed by that CA, so the ones handed out stay valid), and every name and
host is checked before the first file is written; a failure leaves no file behind.
`check_tls` reads a (CA, certificate, key) triple as the bus will, for ``swarmlink
check`` and the agent, so a bad file is one line before anything connects.
"""

from __future__ import annotations

import contextlib
import datetime
import ipaddress
import os
import re
from pathlib import Path

from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from comms.keys import AGENT_NAME, AGENT_NAME_RULE

RESERVED = ("ca", "router")  # the file stems of the CA's and the router's own pair
_DNS_LABEL = re.compile(r"(?!-)[A-Za-z0-9-]{1,63}(?<!-)")


class CertError(ValueError):
    """A certificate input or file that cannot be used: one line, what and where."""


def check_agent_name(name: str) -> None:
    if not AGENT_NAME.fullmatch(name) or name in RESERVED:
        shown = repr(name) if len(name) <= 40 else f"{name[:20]!r}... ({len(name)} characters)"
        raise CertError(f"--agents: expected a name of {AGENT_NAME_RULE} (not ca or router), "
                        f"found {shown}")


def check_host(host: str) -> None:
    """An IP address or a DNS name (RFC 1123 labels), as a certificate's SAN takes it."""
    try:
        ipaddress.ip_address(host)
        return
    except ValueError:
        pass
    labels = host.rstrip(".").split(".")
    if len(host) > 253 or not all(_DNS_LABEL.fullmatch(label) for label in labels):
        shown = repr(host) if len(host) <= 60 else f"{host[:30]!r}... ({len(host)} characters)"
        raise CertError(f"--host: expected IP addresses or DNS names, found {shown}")


def _name(common: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "swarmlink"),
                      x509.NameAttribute(NameOID.COMMON_NAME, common)])


def _alt_names(hosts: list[str]) -> list[x509.GeneralName]:
    out: list[x509.GeneralName] = []
    for h in ["localhost", "127.0.0.1", *hosts]:
        try:
            out.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            out.append(x509.DNSName(h))
    return list(dict.fromkeys(out))


def _ca(now: datetime.datetime, until: datetime.datetime):
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (x509.CertificateBuilder().subject_name(_name("swarmlink test CA"))
            .issuer_name(_name("swarmlink test CA")).public_key(key.public_key())
            .serial_number(x509.random_serial_number()).not_valid_before(now)
            .not_valid_after(until)
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True,
                                         crl_sign=True, content_commitment=False,
                                         key_encipherment=False, data_encipherment=False,
                                         key_agreement=False, encipher_only=False,
                                         decipher_only=False), critical=True)
            .sign(key, hashes.SHA256()))
    return key, cert


def _leaf(stem: str, hosts: list[str], ca_key, ca: x509.Certificate, now, until):
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (x509.CertificateBuilder().subject_name(_name(stem)).issuer_name(ca.subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now).not_valid_after(until)
            .add_extension(x509.SubjectAlternativeName(_alt_names(hosts)), critical=False)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                  ExtendedKeyUsageOID.CLIENT_AUTH]),
                           critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .sign(ca_key, hashes.SHA256()))
    return key, cert


def _pem_files(stem: str, key, cert: x509.Certificate) -> dict[str, bytes]:
    return {f"{stem}.key": key.private_bytes(serialization.Encoding.PEM,
                                             serialization.PrivateFormat.PKCS8,
                                             serialization.NoEncryption()),
            f"{stem}.pem": cert.public_bytes(serialization.Encoding.PEM)}


def make_certs(directory: Path, hosts: list[str], agents: list[str], days: int = 30,
               add: bool = False) -> list[Path]:
    """Write the CA, the router's and each agent's certificate (``add``: only the agents',
    signed by the CA already in ``directory``); the files written. Raises `CertError`
    before writing anything if a name, a host or the folder will not do."""
    for name in agents:
        check_agent_name(name)
    for host in hosts:
        check_host(host)
    if len(set(agents)) != len(agents):
        raise CertError(f"--agents: expected each name once, found {', '.join(agents)}")
    if directory.exists() and not directory.is_dir():
        raise CertError(f"{directory}: expected a folder for the certificates, found a file")
    now = datetime.datetime.now(datetime.UTC)
    until = now + datetime.timedelta(days=days)
    has_ca = (directory / "ca.pem").exists() or (directory / "ca.key").exists()
    files: dict[str, bytes] = {}
    if add:
        if hosts:
            raise CertError("--host: expected no hosts with --add (they go in the router's "
                            "certificate, which --add keeps), found " + ", ".join(hosts))
        ca_key, ca = load_ca(directory)
        taken = [n for n in agents if (directory / f"{n}.pem").exists()
                 or (directory / f"{n}.key").exists()]
        if taken:
            raise CertError(f"{directory}: expected new agent names, found certificates for "
                            f"{', '.join(taken)} already (never replaced)")
        if not agents:
            raise CertError("--agents: expected the names to add with --add, found none")
        stems = list(agents)
    else:
        if has_ca:
            raise CertError(f"{directory}: expected a folder without a CA, found ca.pem or "
                            f"ca.key (replacing it would void every certificate it signed; "
                            f"--add signs new agents' certificates with it)")
        ca_key, ca = _ca(now, until)
        files.update(_pem_files("ca", ca_key, ca))
        stems = ["router", *agents]
    for stem in stems:
        files.update(_pem_files(stem, *_leaf(stem, hosts, ca_key, ca, now, until)))
    _write_all(directory, files)
    return [directory / name for name in files]


def load_ca(directory: Path):
    """The CA's key and certificate in ``directory`` (for --add)."""
    try:
        ca = x509.load_pem_x509_certificate((directory / "ca.pem").read_bytes())
        key = serialization.load_pem_private_key((directory / "ca.key").read_bytes(), None)
    except OSError as exc:
        raise CertError(f"{directory}: expected ca.pem and ca.key for --add, found "
                        f"{exc.strerror} ({exc.filename})") from None
    except ValueError as exc:
        raise CertError(f"{directory}: expected the PEM CA that swarmlink certs made, found "
                        f"{str(exc).splitlines()[0]}") from None
    return key, ca


def _write_all(directory: Path, files: dict[str, bytes]) -> None:
    """Every file or none: each is written under a temporary name first (0600 for keys),
    then all are renamed; on any failure the ones already written are removed."""
    made_dir = not directory.exists()
    temporary: list[Path] = []
    final: list[Path] = []
    try:
        directory.mkdir(parents=True, exist_ok=True)
        for name, data in files.items():
            tmp = directory / f".{name}.tmp"
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL,
                         0o600 if name.endswith(".key") else 0o644)
            temporary.append(tmp)
            with os.fdopen(fd, "wb") as f:
                f.write(data)
        for name in files:
            os.link(directory / f".{name}.tmp", directory / name)  # fails if it exists
            final.append(directory / name)
    except OSError as exc:
        for path in final:
            _remove(path)
        raise CertError(f"{directory}: expected a folder the certificates can be written "
                        f"to, found {exc.strerror or exc}") from None
    finally:
        for path in temporary:
            _remove(path)
        if made_dir and not final:
            with contextlib.suppress(OSError):
                directory.rmdir()


def _remove(path: Path) -> None:
    with contextlib.suppress(OSError):
        path.unlink()


def check_tls(ca: str, cert: str, key: str, where: str) -> str:
    """Read a (CA, certificate, key) triple as Zenoh will: each a PEM file of its kind, the
    certificate signed by the CA and matching the key. Returns the certificate's common
    name; a `CertError` naming ``where`` and the file otherwise."""
    def read(path: str) -> bytes:
        try:
            return Path(path).read_bytes()
        except OSError as exc:
            raise CertError(f"{where}: expected a readable PEM file, found {path}: "
                            f"{exc.strerror}") from None

    def certificate(path: str) -> x509.Certificate:
        data = read(path)
        try:
            return x509.load_pem_x509_certificate(data)
        except ValueError:
            raise CertError(f"{where}: expected a PEM certificate, found {path} is not "
                            f"one") from None

    authority, leaf = certificate(ca), certificate(cert)
    key_data = read(key)
    try:
        private = serialization.load_pem_private_key(key_data, None)
    except (ValueError, TypeError):
        raise CertError(f"{where}: expected an unencrypted PEM private key, found {key} is "
                        f"not one") from None
    try:
        leaf.verify_directly_issued_by(authority)
    except (ValueError, TypeError, InvalidSignature):
        raise CertError(f"{where}: expected {cert} signed by the CA {ca}, found another "
                        f"issuer") from None
    if private.public_key().public_bytes(serialization.Encoding.DER,
                                         serialization.PublicFormat.SubjectPublicKeyInfo) != \
            leaf.public_key().public_bytes(serialization.Encoding.DER,
                                           serialization.PublicFormat.SubjectPublicKeyInfo):
        raise CertError(f"{where}: expected {key} to be the key of {cert}, found another "
                        f"key")
    names = leaf.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    return str(names[0].value) if names else ""
