"""The grid of ``shoal sweep``: the flags' lists, the points, and reading a point's outcome."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path

from shoal import exitcodes, plugins, scenario_io
from shoal import scenario as sc
from shoal.launch.experiments import scaling
from shoal.launch.inputs import scenarios

STATUS_OF_EXIT = {exitcodes.OK: "converged", exitcodes.NOT_CONVERGED: "not_converged",
                  exitcodes.INPUT: "bad_input"}
COMPLETE_KEYS = ("converged", "end_reason", "metrics", "traffic", "vehicles")


def parse_list(text: str | None, default: list[str]) -> list[str]:
    if text is None:
        return default
    items = [x.strip() for x in text.split(",") if x.strip()]
    if not items:
        raise ValueError(f"empty list {text!r}")
    return items


def parse_seeds(text: str) -> list[int]:
    """``K`` -> 1..K; ``A-B`` -> A..B; ``S1,S2,...`` -> the list."""
    t = text.strip()
    try:
        if "," in t:
            return [int(x) for x in t.split(",") if x.strip()]
        if "-" in t[1:]:
            a, b = t.split("-", 1)
            lo, hi = int(a), int(b)
            if hi < lo:
                raise ValueError
            return list(range(lo, hi + 1))
        k = int(t)
    except ValueError:
        raise ValueError(f"--seeds {text!r}: give K, A-B or S1,S2,...") from None
    if k < 1:
        raise ValueError(f"--seeds {text!r}: K must be >= 1")
    return list(range(1, k + 1))


@dataclass
class Point:
    """One grid point and what became of it."""

    run_id: str
    n: int
    seed: int
    controller: str
    assignment: str
    scenario: sc.Scenario | None = None
    error: str | None = None       # a scenario that could not be built
    status: str = "pending"
    exit_code: int | None = None
    wall_s: float | None = None
    extra: dict = field(default_factory=dict)

    def params(self, name: str) -> dict:
        return {"run_id": self.run_id, "status": self.status, "exit_code": self.exit_code,
                "error": self.error, "scenario": name, "N": self.n, "seed": self.seed,
                "controller": self.controller, "assignment": self.assignment}


def _slug(name: str) -> str:
    """A plugin's import path as a run-id part ("pkg.mod:Cls" -> "pkg.mod-Cls")."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", name)


def build_grid(args) -> tuple[sc.Scenario, list[Point]]:
    """The base scenario and every grid point.  Raises ScenarioError / ValueError."""
    base, _ = scenarios.load(args.scenario, args.set)
    counts = [int(x) for x in parse_list(args.count, [str(base.swarm.count)])]
    controllers = parse_list(args.controller, [base.strategy.controller])
    assigns = parse_list(args.assign, [base.strategy.assignment])
    for flag, key, names in (("--controller", "strategy.controller", controllers),
                             ("--assign", "strategy.assignment", assigns)):
        for name in names:  # a built-in, an entry point or an import path (shoal.plugins)
            try:
                plugins.factory(key, name)
            except plugins.LoadError as e:
                raise ValueError(f"{flag} {name!r}: {e.problem}") from None
    seeds = parse_seeds(args.seeds)
    generated = _is_generated(args)
    points = []
    for n in counts:
        sized = scaling.scaled(base, n) if args.count is not None else base
        for seed in seeds:
            try:
                seeded = _seeded(args, sized, n, seed) if generated else sized
            except sc.ScenarioError as e:  # this seed's layout cannot hold the swarm
                points.extend(Point(f"n{n}-{_slug(c)}-{_slug(a)}-s{seed}", n, seed, c, a,
                                    error=str(e)) for c in controllers for a in assigns)
                continue
            for c in controllers:
                for a in assigns:
                    d = sc.to_dict(seeded)
                    d["seed"] = seed
                    d["strategy"] = {**d["strategy"], "controller": c, "assignment": a}
                    point = sc.from_dict(d)
                    if args.obstacles is not None:
                        point = scaling.random_obstacles(point, args.obstacles)
                    points.append(Point(f"n{n}-{_slug(c)}-{_slug(a)}-s{seed}", n, seed, c, a,
                                        scenario=point))
    return base, points


def _is_generated(args) -> bool:
    """Whether the scenario (overrides applied) has a ``[generate]`` section."""
    data, _ = scenario_io.raw_table(args.scenario)
    return "generate" in sc.apply_overrides(data, list(args.set))


def _seeded(args, sized: sc.Scenario, n: int, seed: int) -> sc.Scenario:
    """A generated scenario re-expanded with the run seed ``seed``, so a generator whose
    seed defaults to the scenario's draws a new layout per seed (an explicit
    ``generate.*.seed`` keeps its layout); ``--count`` rescales the expanded scenario as
    for any other.  Raises ScenarioError (this seed leaves no room for the swarm)."""
    s, _ = scenarios.load(args.scenario, args.set, seed=seed)
    return scaling.scaled(s, n) if args.count is not None else s


def complete_summary(path: Path) -> dict | None:
    """The summary if ``path`` holds a complete one (see the module docstring), else None."""
    try:
        s = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(s, dict) or any(k not in s for k in COMPLETE_KEYS):
        return None
    if str(s.get("end_reason", "")).startswith("interrupted"):
        return None
    return s


def read_outcome(run_dir: Path) -> dict | None:
    try:
        o = json.loads((run_dir / "outcome.json").read_text())
        return o if isinstance(o, dict) else None
    except (OSError, ValueError):
        return None


def status_of(code: int | None, summary: dict | None) -> str:
    if code in STATUS_OF_EXIT and (summary is not None or code == 2):
        return STATUS_OF_EXIT[code]
    return "failed"


def last_line(path: Path) -> str | None:
    try:
        lines = [x for x in Path(path).read_text(errors="replace").splitlines() if x.strip()]
    except OSError:
        return None
    return lines[-1][:300] if lines else None
