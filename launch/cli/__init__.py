"""The ``shoal`` command: one subcommand per module.

Each subcommand module exposes ``add_arguments(parser)`` and ``main(args) -> int``;
argparse lives only here and in those functions, the work in plain functions
(zenoh-python example convention: ``main(conf, ...)`` around ``with zenoh.open(conf)``).
Modules are imported lazily so ``shoal plan`` never loads zenoh or pymunk.
"""

import argparse
import importlib
import sys

from shoal.proc import signals

SUBCOMMANDS = {
    "plan": ("shoal.launch.plan", "assign slots from initial positions (no swarm needed)"),
    "run": ("shoal.launch.cli.run", "launch a swarm: router, world, one process per vehicle"),
    "auth": ("shoal.launch.processes.auth", "write credentials (and a TLS CA) for processes started by hand"),
    "report": ("shoal.launch.analysis.report", "re-render pictures and tables from a run directory"),
    "view": ("shoal.launch.view.replay", "replay a run directory's run.mcap in the browser"),
    "sweep": ("shoal.launch.experiments.sweep", "a grid of runs (sizes, seeds, controllers, assignments)"),
    "router": ("shoal.world.router", "the zenoh router process (access control, no logic)"),
    "world": ("shoal.world.process", "the world process (physics, sensors, channel)"),
    "agent": ("shoal.agents.process", "one vehicle process"),
    "fuzz": ("shoal.launch.experiments.fuzz", "a run while random/mutated payloads flood every vehicle key"),
}


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="shoal", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (modname, help_) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_, description=help_)
        if only is None or only == name:
            mod = importlib.import_module(modname)
            mod.add_arguments(p)
            p.set_defaults(_module=mod)
    return parser


#: subcommands stopped by SIGTERM while still importing exit 0 (a restart that the run's end
#: overtakes on a loaded machine spends ~1-3 s importing); their main installs its own handler
CLEAN_EARLY_TERM = ("agent",)


def main(argv: list[str] | None = None) -> int:
    entry = argv is None  # the process's own command line, not a call from Python
    argv = sys.argv[1:] if argv is None else argv
    first = next((a for a in argv if not a.startswith("-")), None)
    if entry:
        signals.stacks_on_usr1()
        if first in CLEAN_EARLY_TERM:
            signals.exit_on_term()
    parser = build_parser(first if first in SUBCOMMANDS else None)
    args = parser.parse_args(argv)
    try:
        return int(args._module.main(args) or 0)
    finally:
        if entry:
            signals.ignore_late_signals()


