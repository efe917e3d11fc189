"""Scenario files for ``shoal run``: resolve a name or a path, read, override, validate, write.

A SCENARIO argument is either a path to a TOML (or the launcher's resolved JSON) file, or
the name of a shipped scenario, ``scenarios/<name>.toml`` (the data package
``shoal.scenarios``).  ``--set section.key=value``, ``--seed S`` and ``--rtf X`` are applied as overrides
*before* strict validation (``shoal.scenario``), so they are checked like the file itself.
The fully resolved scenario (every default filled in) is written as ``DIR/scenario.json``
and handed to every process, so all of them read exactly the same values.
"""

from __future__ import annotations

import json
from pathlib import Path

from shoal import scenario as sc
from shoal import scenario_io

shipped_names = scenario_io.shipped_names
shipped_text = scenario_io.shipped_text


def load(spec: str, sets: list[str] = (), seed: int | None = None,
         rtf: float | None = None) -> tuple[sc.Scenario, str]:
    """Resolve, override and validate.  Returns (scenario, source).  Raises ScenarioError."""
    overrides = list(sets)
    if seed is not None:
        overrides.append(f"seed={int(seed)}")
    if rtf is not None:
        overrides.append('run.rtf="max"' if rtf == "max" else f"run.rtf={float(rtf)!r}")
    data, source = scenario_io.raw_table(spec)
    return sc.from_dict(sc.apply_overrides(data, overrides)), source


def check_spawn(s: sc.Scenario):
    """Initial poses, checking Assumption 1 (``shoal.spawn``).  Raises ``spawn.SpawnError``."""
    from shoal import spawn

    return spawn.initial_poses(s)


def write_resolved(directory: Path, s: sc.Scenario) -> Path:
    """Write ``DIR/scenario.json`` (the full scenario, defaults filled in); return its path."""
    directory.mkdir(parents=True, exist_ok=True)
    out = directory / "scenario.json"
    out.write_text(json.dumps(sc.to_dict(s), indent=2) + "\n")
    return out


def read_resolved(path: Path) -> sc.Scenario:
    """Read a ``scenario.json`` written by :func:`write_resolved`."""
    return sc.from_dict(json.loads(Path(path).read_text()))
