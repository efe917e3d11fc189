"""``shoal report DIR``: re-render ``trajectories.png`` and the Table-1 table of a run.

Reads ``DIR/summary.json`` and, when present, ``DIR/run.mcap`` (replayed into a
:class:`~shoal.launch.analysis.state.RunState` for the actual paths and phase timelines), without
rerunning anything.  The picture is the paper's Fig. 6 view: initial points (red), obstacles
(blue), destinations (black rings, the leader's ring holding a red point), the straight
TOLC legs start -> slot (red lines), the actual truth paths (grey), their ADWCC / consensus
portions highlighted (green dashed, star where the vehicle was hampered: yellow ring).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from shoal import exitcodes
from shoal.launch.analysis import recorder
from shoal.launch.analysis.state import RunState

LOOP_PHASES = ("adwcc", "consensus")


# ------------------------------------------------------------------------ table
def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.2f}%"


def _m(x) -> str:
    return "-" if x is None else f"{x:.2f} m"


def _sec(x) -> str:
    return "-" if x is None else f"{x:.1f} s"


def _limited_by(summary: dict) -> str:
    """" (limited by vehicles: vehicle 3)" from world.json's barrier figures (docs/sync.md)."""
    sync = (summary.get("world") or {}).get("sync") or {}
    top = sync.get("limited_by")
    if not top:
        return ""
    waits = {k: v for k, v in (sync.get("limits_s") or {}).items() if k.startswith("vehicle")}
    most = f": {max(waits, key=waits.get)} most" if top == "vehicles" and waits else ""
    return f" (limited by {top}{most})"


def table(summary: dict) -> str:
    """The paper's Table 1 for one run (plus t_lb and the ratio)."""
    m = summary.get("metrics", {})
    t_cvg, t_lb = summary.get("t_cvg_s"), summary.get("t_lb_s")
    ratio = (t_cvg / t_lb) if t_cvg is not None and t_lb else None
    name = summary.get("scenario", {}).get("name", "?")
    col = f"{summary.get('controller', '?')} / {summary.get('assignment', '?')}"
    fit = "fit_slot_error_max_m" in m  # a pattern other than the pyramid (docs/plugins.md)
    rows = [
        ("max |d_re - d_e| / d_e", _pct(m.get("max_rel_distance_error"))),
        ("max |phi_re - phi_e| / phi_e", _pct(m.get("max_rel_angle_error"))),
    ] if not fit else [
        ("max slot error, rigid fit", _m(m.get("fit_slot_error_max_m"))
         + f" ({_pct(m.get('fit_slot_error_max_rel'))} of d_e)"),
        ("mean slot error, rigid fit", _m(m.get("fit_slot_error_mean_m"))),
    ]
    rows += [
        ("t_cvg", _sec(t_cvg) if summary.get("converged") else "not converged"),
        ("t_lb", _sec(t_lb)),
        ("t_cvg / t_lb", "-" if ratio is None else f"{ratio:.2f}"),
        ("hampered / escapes", f"{m.get('hampered', 0)} / {m.get('escapes', 0)}"),
        ("distance total / longest", f"{m.get('distance_total_m', 0):.1f} m / "
                                     f"{m.get('distance_longest_m', 0):.1f} m"),
        ("rtf achieved", "-" if summary.get("rtf_achieved") is None
         else f"{summary['rtf_achieved']:.1f}x" + _limited_by(summary)),
        ("wall", _sec(summary.get("wall_s"))),
    ]
    stalled = ((summary.get("world") or {}).get("sync") or {}).get("stalled") or []
    if stalled:  # docs/sync.md "Hangs": the barrier let go of them, so the run is not exact
        ids = sorted({int(s["vehicle"]) for s in stalled})
        rows.append(("NOT REPRODUCIBLE", f"{len(ids)} vehicle(s) stalled "
                     f"(first at t={min(s['t'] for s in stalled):.1f} s: "
                     f"{', '.join(map(str, ids[:8]))}{' ...' if len(ids) > 8 else ''})"))
    w = max(len(r[0]) for r in rows)
    head = f"{name} (seed {summary.get('seed')}): {col}"
    lines = [head, "-" * max(len(head), w + 20)]
    lines += [f"{k:<{w}}  {v}" for k, v in rows]
    return "\n".join(lines)


# ------------------------------------------------------------------------ replay
def replay(mcap_path: Path, run: str, count: int) -> RunState:
    """Rebuild the run state from a recording."""
    state = RunState(run, count)
    for topic, msg, _, _ in recorder.read(mcap_path):
        if topic != recorder.RAW_TOPIC and not isinstance(msg, dict):
            state.feed(topic, msg)
    return state


def _loop_masks(state: RunState, vid: int, ts: np.ndarray) -> np.ndarray:
    """True where vehicle ``vid`` was in an ADWCC / consensus loop at truth times ``ts``."""
    mask = np.zeros(ts.shape, bool)
    log = state.vehicles.get(vid)
    if log is None:
        return mask
    tl = log.timeline
    for (t0, phase, _), nxt in zip(tl, tl[1:] + [(np.inf, "", 0)], strict=True):
        if phase in LOOP_PHASES:
            mask |= (ts >= t0) & (ts <= nxt[0])
    return mask


# ------------------------------------------------------------------------ picture
def _draw_obstacles(ax, scenario: dict) -> None:
    from matplotlib.patches import Circle, Polygon

    for i, ob in enumerate(scenario.get("obstacles", [])):
        label = "obstacle" if i == 0 else None
        if ob.get("circle"):
            c = ob["circle"]
            ax.add_patch(Circle(c["center"], c["radius"], color="tab:blue", alpha=0.6,
                                label=label))
        elif ob.get("polygon"):
            ax.add_patch(Polygon(ob["polygon"], closed=True, color="tab:blue", alpha=0.6,
                                 label=label))


class _Once:
    """A legend label the first time a key is drawn, None after (one entry per kind)."""

    def __init__(self) -> None:
        self.seen: set[str] = set()

    def __call__(self, key: str, text: str) -> str | None:
        if key in self.seen:
            return None
        self.seen.add(key)
        return text


def _draw_vehicle(ax, v: dict, state: RunState | None, once: _Once) -> None:
    """One vehicle: its TOLC leg, destination ring, actual path (loops marked), its id."""
    start, slot = v.get("start"), v.get("slot")
    if start is not None and slot is not None:
        ax.plot([start[0], slot[0]], [start[1], slot[1]], "-", color="red", lw=1.0,
                alpha=0.8, label=once("tolc", "TOLC leg (start -> slot)"))
    if slot is not None:
        ax.plot(*slot, "o", ms=14, mfc="none", mec="black", mew=1.5,
                label=once("ring", "destination"))
    if state is not None and v["id"] in state.tracks:
        tr = state.track_array(v["id"])
        ax.plot(tr[:, 1], tr[:, 2], "-", color="0.35", lw=1.0,
                label=once("path", "actual path"))
        loop = _loop_masks(state, v["id"], tr[:, 0])
        if loop.any():
            seg = np.where(loop, tr[:, 1], np.nan), np.where(loop, tr[:, 2], np.nan)
            ax.plot(*seg, "--", color="tab:green", lw=2.0,
                    label=once("loop", "ADWCC / consensus loops"))
            k = int(np.argmax(loop))
            ax.plot(tr[k, 1], tr[k, 2], "o", ms=11, mfc="none", mec="gold", mew=2,
                    label=once("stop", "hampered (switch to loops)"))
    elif v.get("final") is not None and start is not None:
        ax.plot([start[0], v["final"][0]], [start[1], v["final"][1]], ":", color="0.35")
    if start is not None:
        ax.annotate(str(v["id"]), start[:2], textcoords="offset points", xytext=(4, 4),
                    fontsize=8, color="darkred")


def _draw_formation(ax, vehicles: list[dict], once: _Once) -> None:
    """The achieved pattern (each child to its parent, final truth), starts, finals, leader."""
    by_id = {v["id"]: v for v in vehicles}
    for v in vehicles:
        par = by_id.get(v.get("parent_id"))
        if par is not None and v.get("final") and par.get("final"):
            ax.plot([v["final"][0], par["final"][0]], [v["final"][1], par["final"][1]], "-",
                    color="black", lw=0.6, alpha=0.5, label=once("edge", "final child -> parent"))
    starts = np.array([v["start"][:2] for v in vehicles if v.get("start")], float)
    if len(starts):
        ax.plot(starts[:, 0], starts[:, 1], "o", color="red", ms=5, label="initial position")
    finals = np.array([v["final"][:2] for v in vehicles if v.get("final")], float)
    if len(finals):
        ax.plot(finals[:, 0], finals[:, 1], "s", color="black", ms=3, label="final position")
    leader = next((v for v in vehicles if v.get("ord") == 0 and v.get("slot")), None)
    if leader is not None:
        ax.plot(*leader["slot"], "o", color="red", ms=6)
        ax.plot(*leader["slot"], "*", color="red", ms=12, label=f"leader (vehicle {leader['id']})")


def render_trajectories(summary: dict, state: RunState | None, path: Path) -> Path:
    """Write the Fig. 6 view of a run to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 8), dpi=110)
    _draw_obstacles(ax, summary.get("scenario", {}))
    vehicles = summary.get("vehicles", [])
    once = _Once()
    for v in vehicles:
        _draw_vehicle(ax, v, state, once)
    _draw_formation(ax, vehicles, once)
    m = summary.get("metrics", {})
    sc = summary.get("scenario", {})
    err = (f"d {_pct(m.get('max_rel_distance_error'))}  phi {_pct(m.get('max_rel_angle_error'))}"
           if "fit_slot_error_max_m" not in m else  # a pattern other than the pyramid
           f"{(summary.get('pattern') or {}).get('kind', '')}: slot error after a rigid fit "
           f"max {_m(m.get('fit_slot_error_max_m'))}")
    ax.set_title(f"{sc.get('name', '')}  {summary.get('controller', '')}/"
                 f"{summary.get('assignment', '')}  {err}  t_cvg "
                 f"{_sec(summary.get('t_cvg_s'))}", fontsize=10)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=7, framealpha=0.8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


# ------------------------------------------------------------------------ command
def render_dir(directory: Path, video: bool = False) -> tuple[dict, RunState | None]:
    """Render the pictures of a run directory; return (summary, replayed state or None)."""
    summary = json.loads((directory / "summary.json").read_text())
    mcap_path = directory / "run.mcap"
    state = None
    if mcap_path.exists():
        state = replay(mcap_path, summary.get("run", ""), len(summary.get("vehicles", [])))
    render_trajectories(summary, state, directory / "trajectories.png")
    if video and state is not None:
        from shoal.launch.analysis import video as vid

        vid.write(directory / "replay.mp4", summary, state)
    return summary, state


def add_arguments(p) -> None:
    p.add_argument("dir", metavar="DIR",
                   help="a run directory (summary.json, run.mcap) or a sweep directory "
                        "(results.csv)")
    p.add_argument("--video", action="store_true", help="also write replay.mp4")


def render_sweep(directory: Path) -> int:
    """A sweep directory (holds results.csv): re-render its figures, print its table."""
    from shoal.launch.analysis import plots, results

    try:
        made = plots.render(directory)
    except (ValueError, KeyError, OSError) as e:
        print(f"error: cannot render {directory}: {e}", file=sys.stderr)
        return exitcodes.FAIL
    print(results.summarise(results.read(directory / "results.csv")))
    print(f"wrote {len(made)} figures in {directory / 'plots'}")
    return exitcodes.OK


def main(args) -> int:
    directory = Path(args.dir)
    if (directory / "results.csv").is_file() and not (directory / "summary.json").is_file():
        return render_sweep(directory)
    if not (directory / "summary.json").is_file():
        print(f"error: {directory} has no summary.json (not a run directory) and no "
              f"results.csv (not a sweep directory)", file=sys.stderr)
        return exitcodes.INPUT
    try:
        summary, _ = render_dir(directory, video=args.video)
    except (ValueError, KeyError, OSError) as e:
        print(f"error: cannot render {directory}: {e}", file=sys.stderr)
        return exitcodes.FAIL
    print(table(summary))
    print(f"wrote {directory / 'trajectories.png'}")
    return exitcodes.OK
