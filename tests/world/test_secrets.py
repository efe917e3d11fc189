"""Credentials at rest: the auth directory's modes, password files, certificates, bad input
(world/acl.py, src/shoal/secret_io.py, launch/processes/tls.py, launch/processes/credentials.py)."""

import argparse
import os
import stat
import subprocess
import sys

import pytest
from cryptography import x509
from cryptography.hazmat.primitives.asymmetric import ec

from shoal import secret_io
from shoal.launch.processes import credentials, tls
from shoal.world import acl

SHOAL = (sys.executable, "-m", "shoal.launch.cli")


def mode(path) -> int:
    return stat.S_IMODE(os.lstat(path).st_mode)


def client_args(**kw):
    base = dict(mode="client", connect=None, listen=None, config=None, user=None,
                password=None, password_file=None, tls_root_ca=None, connect_timeout_ms=100)
    return argparse.Namespace(**(base | kw))


@pytest.fixture
def open_umask():
    old = os.umask(0)  # the worst case: nothing taken away from what we ask for
    try:
        yield
    finally:
        os.umask(old)


def test_auth_dir_is_private_from_creation_even_with_umask_0(tmp_path, open_umask):
    creds = acl.make_credentials(3)
    d = tmp_path / "auth"
    acl.write_auth_dir(d, creds)
    assert mode(d) == 0o700
    names = sorted(p.name for p in d.iterdir())
    assert names == sorted([acl.DICTIONARY] + [f"{u}.password" for u in creds])
    assert all(mode(p) == 0o600 for p in d.iterdir())
    for user, pw in creds.items():
        assert secret_io.read_password_file(acl.password_file(d, user)) == pw
    assert acl.read_auth_dir(d) == creds


def test_rewriting_an_open_auth_dir_closes_it_before_writing(tmp_path, open_umask):
    d = tmp_path / "auth"
    d.mkdir(mode=0o777)
    old = d / acl.DICTIONARY
    old.write_text("stale\n")
    old.chmod(0o666)
    target = tmp_path / "elsewhere"
    (d / "world.password").symlink_to(target)  # a planted link is replaced, not followed
    acl.write_auth_dir(d, acl.make_credentials(1))
    assert mode(d) == 0o700 and mode(old) == 0o600 and not target.exists()
    assert not (d / "world.password").is_symlink() and mode(d / "world.password") == 0o600


def test_tls_files_private_and_router_cert_signed_by_the_run_ca(tmp_path, open_umask):
    d = tmp_path / "auth"
    acl.write_auth_dir(d, acl.make_credentials(1))
    ca_path = tls.write_tls(d, "r-1", hosts=["10.213.1.1", "hostA.example"])
    assert mode(d) == 0o700
    for name in (acl.CA_CERT, acl.ROUTER_CERT, acl.ROUTER_KEY):
        assert mode(d / name) == 0o600
    assert not [p for p in d.iterdir() if "ca" in p.name and p.name != acl.CA_CERT]
    ca = x509.load_pem_x509_certificate(ca_path.read_bytes())
    leaf = x509.load_pem_x509_certificates((d / acl.ROUTER_CERT).read_bytes())[0]
    leaf.verify_directly_issued_by(ca)
    san = leaf.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert set(san.get_values_for_type(x509.DNSName)) == {"localhost", "hostA.example"}
    assert {str(a) for a in san.get_values_for_type(x509.IPAddress)} == {"127.0.0.1",
                                                                          "10.213.1.1"}
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    other = x509.load_pem_x509_certificate(tls.write_tls(tmp_path / "b", "r-2").read_bytes())
    assert other.public_key() != ca.public_key()  # a fresh CA per run
    assert isinstance(ca.public_key(), ec.EllipticCurvePublicKey)


def test_credentials_removed_after_a_run_unless_kept(tmp_path):
    creds = credentials.prepare(tmp_path, "r-1", 2, tls=True)
    (tmp_path / "scenario.json").write_text("{}")
    assert set(creds) == {"world", "launcher", "vehicle1", "vehicle2"}
    credentials.remove(tmp_path, keep=True)
    assert (tmp_path / "auth" / acl.ROUTER_KEY).exists()
    credentials.remove(tmp_path, keep=False)
    assert not (tmp_path / "auth").exists() and (tmp_path / "scenario.json").exists()


@pytest.mark.parametrize("setup,needle", [
    (lambda p: None, "cannot read it"),
    (lambda p: (p.write_text("pw\n"), p.chmod(0o644)), "chmod 600"),
    (lambda p: (p.write_text("pw\n"), p.chmod(0o640)), "mode 0640"),
    (lambda p: (p.write_text(""), p.chmod(0o600)), "empty"),
    (lambda p: p.mkdir(mode=0o700), "not a regular file"),
])
def test_bad_password_file_is_named(tmp_path, setup, needle):
    p = tmp_path / "pw"
    setup(p)
    with pytest.raises(secret_io.SecretError) as e:
        secret_io.read_password_file(p)
    assert str(p) in str(e.value) and needle in str(e.value)


def test_tls_flags_must_agree_with_the_endpoints(tmp_path):
    ca = tls.write_tls(tmp_path / "auth", "r")
    with pytest.raises(secret_io.SecretError, match="needs --tls-root-ca"):
        secret_io.resolve(client_args(connect=["tls/127.0.0.1:7447"]))
    with pytest.raises(secret_io.SecretError, match="not tls/"):
        secret_io.resolve(client_args(connect=["tcp/127.0.0.1:7447"], tls_root_ca=str(ca)))
    with pytest.raises(secret_io.SecretError, match="not tls/"):  # the default is tcp
        secret_io.resolve(client_args(tls_root_ca=str(ca)))
    junk = tmp_path / "junk.crt"
    junk.write_text("hello")
    for bad, needle in ((junk, "not a PEM certificate"), (tmp_path / "none", "cannot read")):
        with pytest.raises(secret_io.SecretError, match=needle) as e:
            secret_io.resolve(client_args(connect=["tls/127.0.0.1:1"], tls_root_ca=str(bad)))
        assert str(bad) in str(e.value)
    ok = client_args(connect=["tls/127.0.0.1:1"], tls_root_ca=str(ca))
    secret_io.resolve(ok)
    assert ok.tls_root_ca == str(ca.resolve())


def test_router_refuses_an_auth_dir_others_can_enter(tmp_path):
    d = tmp_path / "auth"
    acl.write_auth_dir(d, acl.make_credentials(1))
    d.chmod(0o755)
    with pytest.raises(ValueError, match="chmod 700"):
        acl.router_config("r", 1, "tcp/127.0.0.1:7447", d)
    d.chmod(0o700)
    with pytest.raises(FileNotFoundError, match="router.crt"):
        acl.router_config("r", 1, "tls/127.0.0.1:7447", d, tls=True)


def test_agent_with_a_missing_password_file_exits_2_naming_it(tmp_path):
    missing = tmp_path / "vehicle1.password"
    r = subprocess.run([*SHOAL, "agent", "--id", "1", "--scenario", "paper-blender-6",
                        "--run", "r", "--user", "vehicle1", "--password-file", str(missing)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and str(missing) in r.stderr, r.stderr


@pytest.mark.parametrize("argv,needle", [
    (["--listen", "tcp/127.0.0.1:7447", "--tls"], "is not tls/"),
    (["--listen", "tls/127.0.0.1:7447", "--no-auth"], "needs --tls"),
    (["--tls", "--no-auth"], "--tls needs --auth-dir"),
])
def test_router_tls_bad_input_exits_2(argv, needle):
    r = subprocess.run([*SHOAL, "router", *argv], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and needle in r.stderr, r.stderr


def test_shoal_auth_writes_a_private_dir_and_prints_no_secret(tmp_path):
    d = tmp_path / "auth"
    r = subprocess.run([*SHOAL, "auth", str(d), "--count", "2", "--tls", "--host", "10.9.8.7"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert mode(d) == 0o700 and all(mode(p) == 0o600 for p in d.iterdir())
    creds = acl.read_auth_dir(d)
    assert set(creds) == {"world", "launcher", "vehicle1", "vehicle2"}
    assert not any(pw in r.stdout + r.stderr for pw in creds.values())
    leaf = x509.load_pem_x509_certificates((d / acl.ROUTER_CERT).read_bytes())[0]
    san = leaf.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert "10.9.8.7" in {str(a) for a in san.get_values_for_type(x509.IPAddress)}
    r = subprocess.run([*SHOAL, "auth", str(tmp_path / "x"), "--count", "2", "--host", "h"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--tls" in r.stderr
