"""A per-run certificate authority and the router's TLS certificate (docs/multihost.md).

The launcher (or ``shoal auth``) makes a fresh CA for every run, signs one server
certificate for the router with it, and throws the CA's private key away: nobody can issue
a second certificate that the run's clients would trust.  Clients check the router's
certificate against ``ca.crt`` (zenoh ``transport/link/tls/root_ca_certificate``), and the
router's certificate names every host a client may connect to (subjectAltName: DNS names
and IP addresses), so zenoh's name check on connect passes only for those.

Keys are ECDSA P-256, certificates X.509 v3, valid from one hour ago (clock skew between
hosts) for ``days`` days.  Written with :func:`shoal.world.acl.write_secret` (0600, no
window) into the auth directory.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from shoal.world import acl

#: the files in an auth directory (the CA's private key is never written)
CA_CERT, ROUTER_CERT, ROUTER_KEY = acl.CA_CERT, acl.ROUTER_CERT, acl.ROUTER_KEY
#: the hosts every router certificate names (a local run connects to 127.0.0.1)
LOCAL_HOSTS = ("localhost", "127.0.0.1")


def _name(common: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "shoal"),
                      x509.NameAttribute(NameOID.COMMON_NAME, common)])


def _san(hosts) -> x509.SubjectAlternativeName:
    names: list[x509.GeneralName] = []
    for h in dict.fromkeys(hosts):
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            names.append(x509.DNSName(h))
    return x509.SubjectAlternativeName(names)


def _builder(subject: x509.Name, issuer: x509.Name, public_key, days: float):
    now = dt.datetime.now(dt.UTC)
    return (x509.CertificateBuilder().subject_name(subject).issuer_name(issuer)
            .public_key(public_key).serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(hours=1))
            .not_valid_after(now + dt.timedelta(days=days)))


def make_ca(run: str, days: float = 30):
    """A self-signed CA certificate and its private key (kept in memory only)."""
    key = ec.generate_private_key(ec.SECP256R1())
    name = _name(f"shoal run {run} CA")
    cert = (_builder(name, name, key.public_key(), days)
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=False, content_commitment=False,
                                         key_encipherment=False, data_encipherment=False,
                                         key_agreement=False, key_cert_sign=True,
                                         crl_sign=True, encipher_only=False,
                                         decipher_only=False), critical=True)
            .sign(key, hashes.SHA256()))
    return cert, key


def make_server_cert(ca_cert, ca_key, hosts, days: float = 30):
    """A router certificate signed by the CA, naming ``hosts`` in its subjectAltName."""
    hosts = [str(h) for h in hosts]
    if not hosts:
        raise ValueError("a router certificate needs at least one host name or address")
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (_builder(_name(hosts[0]), ca_cert.subject, key.public_key(), days)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(_san(hosts), critical=False)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH]),
                           critical=False)
            .sign(ca_key, hashes.SHA256()))
    return cert, key


def _pem(cert) -> bytes:
    return cert.public_bytes(serialization.Encoding.PEM)


def _key_pem(key) -> bytes:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def write_tls(directory: str | os.PathLike, run: str, hosts=(), days: float = 30) -> Path:
    """Write ``ca.crt``, ``router.crt`` and ``router.key`` (each 0600) into the auth
    directory (made 0700 if it is new); the router's certificate names
    :data:`LOCAL_HOSTS` and ``hosts``.  Returns the CA certificate's path."""
    d = acl.make_private_dir(directory)
    ca_cert, ca_key = make_ca(run, days)
    cert, key = make_server_cert(ca_cert, ca_key, [*LOCAL_HOSTS, *hosts], days)
    acl.write_secret(d / ROUTER_KEY, _key_pem(key))
    acl.write_secret(d / ROUTER_CERT, _pem(cert) + _pem(ca_cert))
    return acl.write_secret(d / CA_CERT, _pem(ca_cert))
