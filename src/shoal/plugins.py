"""Plugins: the pattern, the assignment and the controller a scenario names (docs/plugins.md).

Three scenario keys name an algorithm, each by a built-in name, an entry-point name or an
import path ``"package.module:attr"``:

=======================  ======================  ===================================
key                      entry-point group       interface (what the factory returns)
=======================  ======================  ===================================
``pattern.kind``         ``shoal.patterns``      :class:`shoal.pattern.Pattern`
``strategy.assignment``  ``shoal.assigners``     :class:`shoal.assign.Assigner`
``strategy.controller``  ``shoal.controllers``   :class:`shoal.vehicle.controllers.Controller`
=======================  ======================  ===================================

The name resolves to a *factory* that is called once with the resolved
:class:`shoal.scenario.Scenario` and returns the object (a class whose ``__init__`` takes
the scenario is a factory).  Built-in names first, then the group's entry points
(``importlib.metadata``), then an import path.  A name that resolves to nothing, an import
error, a factory that raises, or an object that lacks the interface's methods raises
:class:`LoadError` naming the key, which :func:`shoal.scenario.from_dict` turns into its
``ScenarioError`` (the launcher and the vehicle processes exit 2 on it).  Every process resolves the same scenario the same way, so a plugin runs
in-process, with processes and on other hosts alike (where it is installed).

A loaded plugin (not a built-in: those are today's code, unchanged) is wrapped so that what
it gives back is checked where it is used: a pattern's slots must be ``n`` finite points
with valid parent links, an assigner's answer a permutation, a controller's requests
finite primitives.  A plugin that raises or breaks the contract raises (pattern, assigner)
or ends the mission (controller) with :class:`PluginError`, which the vehicle reports as
its failure (phase "failed", the note names the plugin and the problem) instead of dying.
Pure: importing a module is the only effect; nothing here reads a clock or a file.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Generator
from dataclasses import dataclass
from importlib import metadata
from typing import Any

import numpy as np

from .assign import Assigner
from .pattern import Pattern, Slots
from .vehicle.primitives import Move, Snap, Sweep, Turn, Wait

#: key -> entry-point group
GROUPS = {"pattern.kind": "shoal.patterns", "strategy.assignment": "shoal.assigners",
          "strategy.controller": "shoal.controllers"}
#: built-in names per key: "module:factory" (imported when used)
BUILTIN: dict[str, dict[str, str]] = {
    "pattern.kind": {"pyramid": "shoal.pattern:pyramid"},
    "strategy.assignment": {m: f"shoal.assign:{m.replace('-', '_')}"
                            for m in ("tolc", "tolc-uncross", "hungarian", "capt", "bottleneck")},
    "strategy.controller": {"hybrid": "shoal.vehicle.controllers:Hybrid",
                            "consensus": "shoal.vehicle.controllers:Consensus"},
}


class LoadError(ValueError):
    """A plugin name that does not load; ``key`` is the scenario key (the scenario's
    ``ScenarioError`` carries the same key and problem)."""

    def __init__(self, key: str, problem: str):
        self.key, self.problem = key, problem
        super().__init__(f"scenario key '{key}': {problem}")





class PluginError(ValueError):
    """A plugin broke its contract at run time; ``key`` names the scenario key."""

    def __init__(self, key: str, spec: str, problem: str):
        self.key, self.spec, self.problem = key, spec, problem
        super().__init__(f"{key} = {spec!r}: {problem}"[:300])


def _entry_point(group: str, name: str):
    try:
        eps = metadata.entry_points(group=group)
    except Exception:  # a broken distribution's metadata: no entry points from it
        return None
    return next((ep for ep in eps if ep.name == name), None)


def _import(key: str, spec: str):
    mod, sep, attr = spec.partition(":")
    if not sep or not mod or not attr:
        names = sorted(BUILTIN[key])
        raise LoadError(key, f"unknown name {spec!r}: not built in ({', '.join(names)}), "
                            f"not an entry point of '{GROUPS[key]}', and not an import path "
                            "'module:attr'")
    try:
        obj = importlib.import_module(mod)
    except Exception as e:  # ImportError, or whatever the module raised while importing
        raise LoadError(key, f"cannot import {mod!r}: {type(e).__name__}: {e}") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise LoadError(key, f"module {mod!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


def factory(key: str, spec: str):
    """The factory ``spec`` names for ``key`` (built-in, entry point, import path)."""
    if spec in BUILTIN[key]:
        return _import(key, BUILTIN[key][spec])
    ep = _entry_point(GROUPS[key], spec)
    if ep is not None:
        try:
            return ep.load()
        except Exception as e:
            raise LoadError(key, f"entry point {spec!r} ({ep.value}) cannot be loaded: "
                                f"{type(e).__name__}: {e}") from None
    return _import(key, spec)


_METHODS = {"pattern.kind": ("slots",), "strategy.assignment": ("assign",),
            "strategy.controller": ("mission",)}


def build(key: str, spec: str, sc):
    """Load and construct the plugin of ``key``; check it has the interface's methods."""
    make = factory(key, spec)
    if not callable(make):
        raise LoadError(key, f"{spec!r} is a {type(make).__name__}, not a factory")
    try:
        obj = make(sc)
    except LoadError:
        raise
    except Exception as e:
        raise LoadError(key, f"{spec!r} failed to construct: {type(e).__name__}: {e}") \
            from None
    missing = [m for m in _METHODS[key] if not callable(getattr(obj, m, None))]
    if missing:
        raise LoadError(key, f"{spec!r} gave a {type(obj).__name__} without "
                            f"{', '.join(m + '()' for m in missing)}: not a "
                            f"{key.split('.')[-1]} plugin (docs/plugins.md)")
    return obj


@dataclass(frozen=True, eq=False)
class Resolved:
    """The scenario's three algorithms (plugins wrapped in their checks)."""

    pattern: Pattern
    assigner: Assigner
    controller: Any  # shoal.vehicle.controllers.Controller


_cache: dict[Any, Resolved] = {}


def resolve(sc) -> Resolved:
    """The pattern, assigner and controller of ``sc``, built once per scenario (memoised:
    every vehicle of an in-process run shares them; plugins are stateless by contract)."""
    try:
        hit = _cache.get(sc)
    except TypeError:
        hit = None
    if hit is not None:
        return hit
    kind, asg, ctl = sc.pattern.kind, sc.strategy.assignment, sc.strategy.controller
    pat = build("pattern.kind", kind, sc)
    a = build("strategy.assignment", asg, sc)
    c = build("strategy.controller", ctl, sc)
    out = Resolved(
        pattern=pat if kind in BUILTIN["pattern.kind"] else CheckedPattern(pat, kind),
        assigner=a if asg in BUILTIN["strategy.assignment"] else CheckedAssigner(a, asg),
        controller=c if ctl in BUILTIN["strategy.controller"] else _checked_controller(c, ctl))
    if len(_cache) > 8:
        _cache.clear()
    try:
        _cache[sc] = out
    except TypeError:
        pass
    return out


def names(sc) -> dict[str, str]:
    """key -> the name the scenario gives it."""
    return {"pattern.kind": sc.pattern.kind, "strategy.assignment": sc.strategy.assignment,
            "strategy.controller": sc.strategy.controller}


def check(sc) -> None:
    """Load every plugin ``sc`` names (:class:`LoadError` naming the key); built-in names
    need no loading."""
    if any(v not in BUILTIN[k] for k, v in names(sc).items()):
        resolve(sc)


# ------------------------------------------------------------------ run-time checks
def check_slots(got, n: int, key: str = "pattern.kind", spec: str = "?") -> Slots:
    """``got`` as :class:`Slots` of ``n`` finite points with valid parent ords."""
    if not isinstance(got, Slots):
        raise PluginError(key, spec, f"slots({n}) returned a {type(got).__name__}, not Slots")
    xy = got.xy
    if xy.shape != (n, 2):
        raise PluginError(key, spec, f"slots({n}) returned {xy.shape[0]} slots")
    if not np.isfinite(xy).all():
        raise PluginError(key, spec, f"slots({n}) returned a non-finite slot")
    for o, p in enumerate(got.parent):
        if p is not None and not (isinstance(p, int | np.integer) and 0 <= p < n and p != o):
            raise PluginError(key, spec, f"slots({n}): slot {o} has parent {p!r}")
    return got


class CheckedPattern:
    """A plugin pattern whose ``slots`` answers are checked (:func:`check_slots`); its
    other attributes (``formation_errors``, ...) are the plugin's."""

    def __init__(self, inner, spec: str):
        self.inner, self.spec = inner, spec

    def slots(self, n: int) -> Slots:
        try:
            got = self.inner.slots(n)
        except Exception as e:
            raise PluginError("pattern.kind", self.spec,
                              f"slots({n}) raised {type(e).__name__}: {e}") from None
        return check_slots(got, n, "pattern.kind", self.spec)

    def __getattr__(self, name):
        return getattr(self.inner, name)


def check_permutation(perm, n: int, key: str = "strategy.assignment", spec: str = "?"
                      ) -> np.ndarray:
    """``perm`` as an int64 array holding every ord ``0 .. n-1`` exactly once."""
    try:
        a = np.asarray(perm)
    except Exception:
        a = np.zeros(0)
    ok = a.shape == (n,) and (np.issubdtype(a.dtype, np.integer) or (
        np.issubdtype(a.dtype, np.floating) and np.isfinite(a).all() and np.all(a == np.round(a))))
    if not ok or not np.array_equal(np.sort(a.astype(np.int64)), np.arange(n)):
        shown = np.array2string(a.ravel()[:12], separator=",") if a.size else repr(perm)[:40]
        raise PluginError(key, spec, f"assign() returned {shown}: not a permutation of "
                          f"0..{n - 1}")
    return a.astype(np.int64)


class CheckedAssigner:
    """A plugin assigner whose answers are checked (:func:`check_permutation`)."""

    def __init__(self, inner, spec: str):
        self.inner, self.spec, self.name = inner, spec, spec

    def assign(self, starts: np.ndarray, slots: np.ndarray, keys: np.ndarray) -> np.ndarray:
        try:
            got = self.inner.assign(starts.copy(), slots.copy(), keys.copy())
        except Exception as e:
            raise PluginError("strategy.assignment", self.spec,
                              f"assign() raised {type(e).__name__}: {e}") from None
        return check_permutation(got, len(starts), "strategy.assignment", self.spec)


def _checked_controller(inner, spec: str):
    return CheckedController(inner, spec)


def _request_problem(req) -> str | None:
    """What is wrong with a controller's request (None: a finite primitive)."""
    if isinstance(req, Move):
        ok = _finite(req.distance_m, req.heading_deg) and req.distance_m >= 0
        return None if ok else f"Move({req.distance_m!r}, {req.heading_deg!r})"
    if isinstance(req, Turn):
        return None if _finite(req.heading_deg) else f"Turn({req.heading_deg!r})"
    if isinstance(req, Wait):
        ok = _finite(req.seconds) and req.seconds >= 0
        return None if ok else f"Wait({req.seconds!r})"
    if isinstance(req, Sweep):
        ok = all(_finite(h) for h in req.headings_deg)
        return None if ok else f"Sweep({list(req.headings_deg)!r})"
    if isinstance(req, Snap):
        return None
    return f"{type(req).__name__} is not a request of shoal.vehicle.primitives"


def _finite(*values) -> bool:
    try:
        return all(math.isfinite(float(v)) for v in values)
    except (TypeError, ValueError):
        return False


OUTCOMES = ("arrived", "gave_up")


def guarded(proc: Generator, spec: str, ctx) -> Generator:
    """Drive a plugin controller's procedure, checking every request it yields; an
    exception, a non-finite or foreign request, or an unknown outcome ends it with the
    outcome "failed" and ``ctx.failure`` saying why (the vehicle then reports it)."""
    key = "strategy.controller"
    value = None
    try:
        while True:
            try:
                req = proc.send(value)
            except StopIteration as stop:
                if stop.value in OUTCOMES:
                    return stop.value
                problem = f"mission ended with {stop.value!r}, not one of {OUTCOMES}"
                break
            except Exception as e:
                problem = f"raised {type(e).__name__}: {e}"
                break
            problem = _request_problem(req)
            if problem is not None:
                problem = f"yielded {problem}: not a finite primitive"
                break
            value = yield req
    finally:
        proc.close()
    ctx.failure = str(PluginError(key, spec, problem))
    return "failed"


class CheckedController:
    """A plugin controller whose missions run under :func:`guarded`."""

    def __init__(self, inner, spec: str):
        self.inner, self.spec = inner, spec

    def mission(self, ctx) -> Generator:
        try:
            proc = self.inner.mission(ctx)
        except Exception as e:
            return _failed(ctx, self.spec, f"mission() raised {type(e).__name__}: {e}")
        if not isinstance(proc, Generator):
            return _failed(ctx, self.spec, f"mission() returned a {type(proc).__name__}, "
                           "not a generator")
        return guarded(proc, self.spec, ctx)

    def __getattr__(self, name):
        return getattr(self.inner, name)


def _failed(ctx, spec: str, problem: str) -> Generator:
    ctx.failure = str(PluginError("strategy.controller", spec, problem))
    return "failed"
    yield  # a generator that ends at once
