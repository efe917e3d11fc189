"""``shoal plan POSITIONS``: assign pattern slots to initial positions, no swarm needed.

Reads a JSON list of ``{"id", "x", "y"}`` objects or a CSV file with a header naming the
columns ``id,x,y`` (extra columns are ignored; ``-`` reads standard input; the format comes
from the extension, else from the first character) and prints, in the input's frame::

    {"slots": [{"ord", "x", "y", "parent"}], "assignment": [{"id", "ord", "d", "eta_deg"}],
     "crossings", "crossings_exact", "total", "longest", "method", "pattern": {...}}

``crossings`` is counted up to ``--crossings-limit`` (10 000; 0 counts them all):
``crossings_exact`` is false when the count stopped there (then it is a lower bound).

``parent`` is the parent slot's ord (null for the leader); ``eta_deg`` is the compass heading
of the straight leg (0 = +x, counter-clockwise), ``d`` its length.  Bad input — an unreadable
file, a missing column or key, a non-numeric or non-finite coordinate, a bad or duplicate id,
no vehicles, ``--d-e <= 0``, ``--phi-e`` outside (0, 90), an unknown method — prints one line
naming the problem on stderr and exits with code 2.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
from pathlib import Path

import msgspec
import numpy as np

from shoal import exitcodes
from shoal.assign import METHODS, Plan, plan
from shoal.geometry import count_crossings
from shoal.pattern import make_pattern

#: crossings counted at most (10^5 vehicles' TOLC legs cross ~6.6 x 10^7 times: counting
#: them all takes minutes, the plan itself 0.2 s)
CROSSINGS_LIMIT = 10_000


class PositionsError(ValueError):
    """Unusable positions input; the message names the problem."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("positions", metavar="POSITIONS",
                   help="JSON list of {id, x, y} or CSV with header id,x,y ('-': stdin)")
    p.add_argument("--d-e", type=float, default=3.5, help="pattern spacing d_e in m (3.5)")
    p.add_argument("--phi-e", type=float, default=30.0, help="pattern angle phi_e in deg (30)")
    p.add_argument("--pattern", default="pyramid", help="pattern kind (pyramid)")
    p.add_argument("--assign", default="tolc", metavar="NAME",
                   help=f"assignment method: {', '.join(METHODS)} (tolc)")
    p.add_argument("--indent", type=int, default=None, help="pretty-print the JSON output")
    p.add_argument("--crossings-limit", type=int, default=CROSSINGS_LIMIT, metavar="K",
                   help=f"stop counting crossing legs at K ('crossings_exact': false); 0: "
                        f"count them all, however long it takes ({CROSSINGS_LIMIT})")


def _number(value, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise PositionsError(f"{what} must be a number, got {value!r}")
    try:
        x = float(value)
    except ValueError:
        raise PositionsError(f"{what} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise PositionsError(f"{what} is not finite ({value!r})")
    return x


def _vehicle_id(value, what: str) -> int:
    if isinstance(value, bool):
        raise PositionsError(f"{what}: id must be a positive integer, got {value!r}")
    if isinstance(value, str):
        value = value.strip()
        if not value.lstrip("+").isdigit():
            raise PositionsError(f"{what}: id must be a positive integer, got {value!r}")
        value = int(value)
    if not isinstance(value, int) or not 1 <= value <= 1_000_000:
        raise PositionsError(f"{what}: id must be an integer in 1..1000000, got {value!r}")
    return value


def _rows_from_json(text: str) -> list[tuple[object, object, object, str]]:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise PositionsError(f"invalid JSON: {e}") from None
    if not isinstance(data, list):
        raise PositionsError("JSON positions must be a list of {\"id\", \"x\", \"y\"} objects")
    rows = []
    for k, entry in enumerate(data):
        where = f"entry {k}"
        if not isinstance(entry, dict):
            raise PositionsError(f"{where}: expected an object with id, x, y, got {entry!r}")
        missing = [key for key in ("id", "x", "y") if key not in entry]
        if missing:
            raise PositionsError(f"{where}: missing key {', '.join(repr(m) for m in missing)}")
        rows.append((entry["id"], entry["x"], entry["y"], where))
    return rows


def _rows_from_csv(text: str) -> list[tuple[object, object, object, str]]:
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    while header is not None and not any(h.strip() for h in header):
        header = next(reader, None)
    if header is None:
        raise PositionsError("empty CSV: expected a header id,x,y")
    names = [h.strip().lower() for h in header]
    missing = [c for c in ("id", "x", "y") if c not in names]
    if missing:
        raise PositionsError(f"CSV header lacks column {', '.join(repr(m) for m in missing)}"
                             f" (header: {','.join(header)})")
    col = {c: names.index(c) for c in ("id", "x", "y")}
    rows = []
    for line, rec in enumerate(reader, start=2):
        if not any(f.strip() for f in rec):
            continue
        where = f"line {line}"
        if len(rec) < len(names):
            raise PositionsError(f"{where}: {len(rec)} fields, the header has {len(names)}")
        rows.append((rec[col["id"]], rec[col["x"]], rec[col["y"]], where))
    return rows


class _Position(msgspec.Struct):
    id: int
    x: float
    y: float


_FAST = msgspec.json.Decoder(list[_Position])


def _fast_json(text: str) -> tuple[list[int], np.ndarray] | None:
    """A well-formed JSON list (integer ids in range, distinct; finite numbers) decoded in
    one pass (10^5 vehicles: 0.05 s instead of 0.6 s); None for anything else, which the
    checking path below then names."""
    try:
        got = _FAST.decode(text)
    except msgspec.DecodeError:
        return None
    ids = [p.id for p in got]
    xy = np.array([(p.x, p.y) for p in got], dtype=float).reshape(-1, 2)
    if not ids or len(set(ids)) != len(ids) or not all(1 <= v <= 1_000_000 for v in ids) \
            or not np.isfinite(xy).all():
        return None
    return ids, xy


def parse_positions(text: str, fmt: str | None = None) -> tuple[list[int], np.ndarray]:
    """Ids and (n, 2) positions from JSON or CSV text; raises :class:`PositionsError`."""
    if fmt is None:
        fmt = "json" if text.lstrip()[:1] in ("[", "{") else "csv"
    fast = _fast_json(text) if fmt == "json" else None
    if fast is not None:
        return fast
    rows = _rows_from_json(text) if fmt == "json" else _rows_from_csv(text)
    if not rows:
        raise PositionsError("no vehicles: the positions list is empty")
    ids, xy, seen = [], [], set()
    for vid, x, y, where in rows:
        v = _vehicle_id(vid, where)
        if v in seen:
            raise PositionsError(f"duplicate id {v} ({where})")
        seen.add(v)
        ids.append(v)
        xy.append((_number(x, f"{where} (id {v}): x"), _number(y, f"{where} (id {v}): y")))
    return ids, np.array(xy, dtype=float)


def read_positions(path: str) -> tuple[list[int], np.ndarray]:
    """Read POSITIONS (a path or '-'); raises :class:`PositionsError` naming the problem."""
    try:
        if path == "-":
            text = sys.stdin.read()
        else:
            text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise PositionsError(f"cannot read {path}: {e}") from None
    suffix = Path(path).suffix.lower()
    fmt = {".json": "json", ".csv": "csv"}.get(suffix)
    return parse_positions(text, fmt)


def plan_json(p: Plan, points: np.ndarray, pattern_kind: str, d_e: float, phi_e_deg: float,
              limit: int = 0) -> dict:
    """The printed document (input frame); the legs ``points[i]`` -> its slot cross
    ``crossings`` times, counted up to ``limit`` (0: all; ``crossings_exact`` says which)."""
    goals = p.slots[[p.ord_of[v] for v in p.ids]]
    crossings = count_crossings(points, goals, limit=limit or None)
    return {
        "slots": [{"ord": o, "x": float(x), "y": float(y), "parent": p.parent[o]}
                  for o, (x, y) in enumerate(p.slots.tolist())],
        "assignment": [{"id": int(v), "ord": p.ord_of[v], "d": p.legs[v][0],
                        "eta_deg": p.legs[v][1]} for v in p.ids],
        "crossings": crossings,
        "crossings_exact": not limit or crossings < limit,
        "total": p.total,
        "longest": p.longest,
        "method": p.method,
        "pattern": {"kind": pattern_kind, "d_e": d_e, "phi_e_deg": phi_e_deg,
                    "axis_deg": p.axis_deg, "origin": [float(c) for c in p.origin]},
    }


def _check_parameters(args) -> None:
    if not (math.isfinite(args.d_e) and args.d_e > 0):
        raise PositionsError(f"--d-e must be a positive distance in m, got {args.d_e}")
    if not (math.isfinite(args.phi_e) and 0 < args.phi_e < 90):
        raise PositionsError(f"--phi-e must lie in (0, 90) degrees, got {args.phi_e}")
    if args.assign not in METHODS:
        raise PositionsError(f"--assign: unknown method {args.assign!r}; "
                             f"known: {', '.join(METHODS)}")


def main(args: argparse.Namespace) -> int:
    try:
        _check_parameters(args)
        pattern = make_pattern(args.pattern, args.d_e, args.phi_e)
        ids, points = read_positions(args.positions)
        if args.crossings_limit < 0:
            raise PositionsError(f"--crossings-limit must be >= 0, got {args.crossings_limit}")
        result = plan(ids, points, pattern, args.assign, crossings=False)
    except ValueError as e:          # PositionsError and the core's named errors
        print(f"shoal plan: {e}", file=sys.stderr)
        return exitcodes.INPUT
    doc = plan_json(result, points, args.pattern, args.d_e, args.phi_e, args.crossings_limit)
    sys.stdout.write(encode(doc, args.indent) + "\n")
    return exitcodes.OK


def encode(doc: dict, indent: int | None = None) -> str:
    """The printed JSON, compact (``--indent``: pretty), in one write.  msgspec's encoder:
    ``json.dump`` streamed ~36 small writes per vehicle through the pure-Python encoder (16
    of 20 s at 10^5 vehicles) and even ``json.dumps`` takes 0.9 s there, msgspec 0.08 s; the
    same document (keys, order, values: floats round-trip exactly)."""
    data = msgspec.json.encode(doc)
    if indent is not None:
        data = msgspec.json.format(data, indent=indent)
    return data.decode()
