"""``shoal run --dry-run`` prints every process with a command line its subcommand accepts."""

import importlib
import importlib.util
import shlex
import subprocess
import sys

import pytest

from shoal.launch import cli

SHOAL = (sys.executable, "-m", "shoal.launch.cli")


def dry_run(*argv):
    r = subprocess.run([*SHOAL, "run", *argv, "--dry-run"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    procs = {}
    for line in r.stdout.splitlines()[1:]:
        name, _, cmd = line.partition(": ")
        procs[name] = cmd
    return r.stdout, procs


@pytest.mark.parametrize("name,count", [("paper-blender-6", 6), ("swarm-21", 21)])
def test_dry_run_lists_router_world_agents_and_recorder(name, count, tmp_path):
    out, procs = dry_run(name, "--port", "7555", "--out", str(tmp_path / "r"))
    agents = sorted(int(k.split("-")[1]) for k in procs if k.startswith("agent-"))
    assert agents == list(range(1, count + 1))
    assert {"router", "world"} <= set(procs)
    assert any(k.startswith("recorder") for k in procs)
    ep = "tcp/127.0.0.1:7555"
    assert f"--listen {ep}" in procs["router"] and "--auth-dir" in procs["router"]
    for i in agents:
        argv = shlex.split(procs[f"agent-{i}"])
        assert argv[argv.index("--id") + 1] == str(i)
        assert argv[argv.index("--connect") + 1] == ep
        assert argv[argv.index("--user") + 1] == f"vehicle{i}"
        pw_file = argv[argv.index("--password-file") + 1]
        assert pw_file == str(tmp_path / "r" / "auth" / f"vehicle{i}.password")
        assert not any(a.startswith("--password=") or a == "--password" for a in argv)
        assert argv[argv.index("--scenario") + 1] == str(tmp_path / "r" / "scenario.json")
    assert "--user world" in procs["world"]
    # a dry run starts nothing and writes nothing
    assert not (tmp_path / "r").exists()


def test_dry_run_no_acl_has_no_credentials():
    out, procs = dry_run("paper-blender-6", "--no-acl")
    assert "--no-auth" in procs["router"]
    assert all("--user" not in cmd and "--password" not in cmd for cmd in procs.values())


def test_dry_run_defaults_out_and_overrides():
    out, procs = dry_run("paper-blender-6", "--seed", "4", "--rtf", "40")
    assert "out runs/paper-blender-6-4" in out.splitlines()[0]
    assert "rtf 40" in out.splitlines()[0]


@pytest.mark.parametrize("sub,module", [("router", "shoal.world.router"),
                                        ("world", "shoal.world.process"),
                                        ("agent", "shoal.agents.process")])
def test_planned_command_lines_parse(sub, module):
    """Each planned command line is accepted by the real subcommand's argument parser."""
    importlib.import_module(module)  # a broken module fails here, it does not skip
    _, procs = dry_run("paper-blender-6")
    lines = [cmd for name, cmd in procs.items() if name == sub or name.startswith(sub + "-")]
    assert lines
    for cmd in lines:
        argv = shlex.split(cmd)[3:]  # drop python -m shoal.launch.cli
        args = cli.build_parser(sub).parse_args(argv)
        assert args.command == sub


def test_no_password_on_any_planned_command_line(tmp_path):
    """The planned command lines name each process's password file, never a password (even
    one starting with '-'), with and without TLS."""
    from shoal.launch.inputs import scenarios
    from shoal.launch.processes import specs

    s = scenarios.load("paper-blender-6")[0]
    creds = {"world": "-w0rld", "launcher": "-l"} | {f"vehicle{i}": f"--v{i}" for i in range(1, 7)}
    for tls in (False, True):
        planned = specs.plan(s, tmp_path, 7447, "r-1", creds, tls=tls)
        for spec in planned[1:]:
            args = cli.build_parser(spec.argv[3]).parse_args(list(spec.argv[3:]))
            assert args.password is None
            assert args.password_file == str(tmp_path / "auth" / f"{args.user}.password")
            assert (args.tls_root_ca == str(tmp_path / "auth" / "ca.crt")) == tls
            assert all(a.startswith("tls/") == tls for a in args.connect)
            assert not any(pw in " ".join(spec.argv) for pw in creds.values())
        assert ("--tls" in planned[0].argv) == tls


def test_dry_run_tls_names_the_tls_endpoint(tmp_path):
    out, procs = dry_run("paper-blender-6", "--tls", "--port", "7556", "--out", str(tmp_path))
    assert "router tls/127.0.0.1:7556" in out.splitlines()[0]
    assert "--listen tls/127.0.0.1:7556" in procs["router"] and "--tls" in procs["router"]
    ca = str(tmp_path / "auth" / "ca.crt")
    for name, cmd in procs.items():
        if name == "world" or name.startswith("agent-"):
            argv = shlex.split(cmd)
            assert argv[argv.index("--tls-root-ca") + 1] == ca
            assert argv[argv.index("--connect") + 1] == "tls/127.0.0.1:7556"


def test_tls_without_access_control_is_refused():
    r = subprocess.run([*SHOAL, "run", "paper-blender-6", "--tls", "--no-acl", "--dry-run"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--no-acl" in r.stderr
