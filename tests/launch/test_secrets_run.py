"""During a real ``shoal run --tls``, no credential can be read by another local user: not
from any process's command line or environment, not from the auth directory (passwords,
the router's dictionary and private key); the run's other files stay readable; the auth
directory is gone after the run.

Reading as another user is done with ``runuser -u nobody`` (root only, skipped otherwise);
the /proc scan as root runs everywhere."""

import json
import os
import pwd
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.system
SHOAL = (sys.executable, "-m", "shoal.launch.cli")


def as_nobody(*argv) -> subprocess.CompletedProcess:
    return subprocess.run(["runuser", "-u", "nobody", "--", *argv], capture_output=True,
                          timeout=30)


def nobody_unavailable() -> str | None:
    if os.geteuid() != 0:
        return "runuser needs root"
    if shutil.which("runuser") is None:
        return "no runuser"
    try:
        pwd.getpwnam("nobody")
    except KeyError:
        return "no user nobody"
    return None


def wait_file(path: Path, proc: subprocess.Popen, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert proc.poll() is None, f"shoal run exited {proc.returncode} before {path}"
        assert time.monotonic() < deadline, f"no {path} after {timeout:g} s"
        time.sleep(0.05)


def secrets_of(auth: Path) -> list[bytes]:
    """Every password, and the router key's base64 body, as a reader would find them."""
    out = [p.read_text().strip().encode() for p in auth.glob("*.password")]
    key = (auth / "router.key").read_text().splitlines()
    out.append("".join(line for line in key if not line.startswith("-----")).encode()[:40])
    return out


@pytest.fixture
def shared_dir():
    """A run directory other users may enter (tmp_path's parents are 0700)."""
    d = Path(tempfile.mkdtemp(prefix="shoal-secrets-", dir="/tmp"))
    d.chmod(0o755)
    try:
        yield d
    finally:
        shutil.rmtree(d, ignore_errors=True)


def test_no_other_user_reads_a_running_swarms_credentials(shared_dir):
    out = shared_dir / "run"
    proc = subprocess.Popen([*SHOAL, "run", "paper-blender-6", "--tls", "--rtf", "5",
                             "--out", str(out), "--progress", "never"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        wait_file(out / "pids.json", proc, 90)
        auth = out / "auth"
        secrets = secrets_of(auth)
        assert len(secrets) == 2 + 6 + 1
        pids = [c["pid"] for c in json.loads((out / "pids.json").read_text())] + [proc.pid]
        # every child's (and the launcher's) command line and environment, read as root
        for pid in pids:
            for what in ("cmdline", "environ"):
                text = Path(f"/proc/{pid}/{what}").read_bytes()
                assert text, (pid, what)
                assert not [s for s in secrets if s in text], (pid, what)
        checked_as_nobody = nobody_unavailable() is None
        if checked_as_nobody:
            for pid in pids:
                r = as_nobody("cat", f"/proc/{pid}/cmdline")
                assert r.returncode == 0 and not [s for s in secrets if s in r.stdout]
                for private in ("environ", "mem"):
                    assert as_nobody("cat", f"/proc/{pid}/{private}").returncode != 0
            assert as_nobody("ls", str(auth)).returncode != 0
            for f in sorted(auth.iterdir()):  # passwords, users.txt, router.key, certs
                r = as_nobody("cat", str(f))
                assert r.returncode != 0 and not r.stdout, f
            r = as_nobody("cat", str(out / "scenario.json"))
            assert r.returncode == 0 and b"paper-blender-6" in r.stdout
        assert proc.poll() is None, "the run ended before every check was made"
        stdout, stderr = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(30)
    assert proc.returncode == 0, stderr.decode()[-2000:]
    assert not auth.exists()  # removed after the run (no --keep-auth)
    assert (out / "summary.json").exists() and (out / "run.mcap").exists()
    assert not [s for s in secrets if s in stdout + stderr]
    logs = b"".join(p.read_bytes() for p in (out / "logs").iterdir())
    assert not [s for s in secrets if s in logs]
    assert json.loads((out / "summary.json").read_text())["converged"] is True
    if not checked_as_nobody:
        pytest.skip(f"/proc checked as root only: {nobody_unavailable()}")


def test_plain_run_with_keep_auth_keeps_a_private_auth_dir(tmp_path):
    """Without --tls too, no child's command line or environment holds a password; with
    --keep-auth the auth dir outlives the run, still 0700 with 0600 files."""
    out = tmp_path / "run"
    proc = subprocess.Popen([*SHOAL, "run", "paper-blender-6", "--keep-auth", "--out", str(out),
                             "--progress", "never"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True)
    try:
        wait_file(out / "pids.json", proc, 90)
        passwords = [p.read_text().strip().encode() for p in (out / "auth").glob("*.password")]
        assert len(passwords) == 8
        leaks = []
        for c in json.loads((out / "pids.json").read_text()):
            for what in ("cmdline", "environ"):
                try:
                    text = Path(f"/proc/{c['pid']}/{what}").read_bytes()
                except OSError:  # a short run may be over already: its argv is in pids.json
                    continue
                leaks += [(c["name"], what) for s in passwords if s in text]
            leaks += [(c["name"], "pids.json") for s in passwords if s.decode() in
                      " ".join(c["argv"])]
        assert not leaks
        _, stderr = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(30)
    assert proc.returncode == 0, stderr.decode()[-2000:]
    auth = out / "auth"
    assert stat_mode(auth) == 0o700
    assert sorted(p.name for p in auth.iterdir()) == sorted(
        ["users.txt"] + [f"{u}.password" for u in ["world", "launcher"]
                         + [f"vehicle{i}" for i in range(1, 7)]])
    assert all(stat_mode(p) == 0o600 for p in auth.iterdir())
    umask = os.umask(0o022)
    os.umask(umask)
    if not umask & 0o044:  # the rest keeps the modes the user's umask gives it
        assert stat_mode(out / "summary.json") & 0o044 == 0o044


def stat_mode(path: Path) -> int:
    return path.stat().st_mode & 0o777
