"""Reading scenario files: a TOML path, the launcher's resolved JSON, or a shipped name.

Shared by the launcher, the world and the agents (which may not import each other).
Shipped scenarios are package data of the data package ``shoal.scenarios``
(``scenarios/<name>.toml`` at the repository's root); only the data is read here, no code.  Every problem raises
:class:`shoal.scenario.ScenarioError`.
"""

import json
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from . import scenario as sc


def _shipped_folder():
    return resources.files("shoal.scenarios")


def shipped_names() -> list[str]:
    """Names of the scenarios shipped with the package, sorted."""
    return sorted(p.name[:-5] for p in _shipped_folder().iterdir() if p.name.endswith(".toml"))


def shipped_text(name: str) -> str:
    return (_shipped_folder() / f"{name}.toml").read_text()


def _parse(text: str, source: str, as_json: bool) -> dict[str, Any]:
    try:
        data = json.loads(text) if as_json else tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as e:
        kind = "JSON" if as_json else "TOML"
        raise sc.ScenarioError("", f"{source} is not valid {kind}: {e}") from None
    if not isinstance(data, dict):
        raise sc.ScenarioError("", f"{source} must hold a table / JSON object")
    return data


def raw_table(spec: str) -> tuple[dict[str, Any], str]:
    """The raw (unvalidated) table of a scenario name or path, and where it came from."""
    path = Path(spec)
    if path.suffix in (".toml", ".json") or path.exists():
        try:
            text = path.read_text()
        except (OSError, UnicodeDecodeError) as e:
            raise sc.ScenarioError("", f"cannot read {spec}: {getattr(e, 'strerror', None) or e}") \
                from None
        return _parse(text, spec, path.suffix == ".json"), str(path)
    names = shipped_names()
    if "/" in spec or spec not in names:
        raise sc.ScenarioError("", f"no scenario file or shipped scenario named {spec!r} "
                                   f"(shipped: {', '.join(names)})")
    return _parse(shipped_text(spec), f"shipped:{spec}", False), f"shipped:{spec}"


def load(spec: str, sets: list[str] = ()) -> sc.Scenario:
    """Resolve, apply ``section.key=value`` overrides and validate."""
    data, _ = raw_table(spec)
    return sc.from_dict(sc.apply_overrides(data, list(sets)))
