"""Figures of a sweep directory, from ``results.csv`` (and the runs' summaries), matplotlib Agg.

``render(DIR)`` writes into ``DIR/plots/``:

* ``t_cvg.png`` — t_cvg and t_cvg / t_lb vs N, one series per (controller, assignment);
  converged runs only, the converged fraction printed beside each point;
* ``errors.png`` — max |d_re - d_e| / d_e and max |phi_re - phi_e| / phi_e vs N (all runs
  with a plan), the paper's 25 % / 40 % as dotted lines;
* ``traffic.png`` — packets and bytes sent per vehicle vs N;
* ``rtf.png`` — achieved real-time factor vs N (log scale);
* ``child_errors.png`` — histograms over every child of every run of the signed
  ``(d_re - d_e) / d_e`` and ``(phi_re - phi_e) / phi_e`` per controller (paper Fig. 7),
  read from ``DIR/runs/*/summary.json``.

Points are medians over seeds with error bars from the 25th to the 75th percentile
(errors and times are skewed: a mean +- one standard deviation would reach below zero).  Nothing here reruns anything; ``shoal report DIR`` calls :func:`render`.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from shoal.launch.analysis import results

PAPER_D, PAPER_PHI = 0.25, 0.40


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def series(rows: list[dict], column: str, only_converged: bool = False
           ) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]]:
    """label -> (N, median, (2, k) distances to the 25th / 75th percentiles, notes) of
    ``column`` grouped by (controller, assignment); notes are "used/total" runs."""
    by: dict[str, dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    tot: dict[str, dict[int, int]] = defaultdict(lambda: defaultdict(int))
    for r in rows:
        if r.get("N") is None:
            continue
        label, n = f"{r['controller']}/{r['assignment']}", int(r["N"])
        tot[label][n] += 1
        if only_converged and r.get("converged") is not True:
            continue
        v = r.get(column)
        if isinstance(v, float | int) and not isinstance(v, bool) and np.isfinite(v):
            by[label][n].append(float(v))
    out = {}
    for label, per_n in sorted(tot.items()):
        ns = sorted(n for n in per_n if by[label].get(n))
        if not ns:
            continue
        q = np.array([np.percentile(by[label][n], [25, 50, 75]) for n in ns])
        out[label] = (np.array(ns), q[:, 1], np.vstack([q[:, 1] - q[:, 0], q[:, 2] - q[:, 1]]),
                      [f"{len(by[label][n])}/{per_n[n]}" for n in ns])
    return out


def _panel(ax, data, ylabel: str, notes: bool = False, pct: bool = False) -> None:
    for label, (n, mid, err, note) in data.items():
        scale = 100.0 if pct else 1.0
        ax.errorbar(n, mid * scale, yerr=err * scale, marker="o", capsize=3, label=label)
        if notes:
            for x, y, t in zip(n, mid * scale, note, strict=True):
                ax.annotate(t, (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax.set_xlabel("N (vehicles)")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    if data:
        ax.legend(fontsize=7)


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path)
    _plt().close(fig)
    return path


def child_errors(directory: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """controller -> (signed rel_d, signed rel_phi) over every child of every run."""
    acc: dict[str, tuple[list, list]] = defaultdict(lambda: ([], []))
    for path in sorted((Path(directory) / "runs").glob("*/summary.json")):
        try:
            s = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        d, p = acc[str(s.get("controller"))]
        for c in (s.get("metrics") or {}).get("per_child") or []:
            d.append(c["rel_d"])
            p.append(c["rel_phi"])
    return {k: (np.asarray(d), np.asarray(p)) for k, (d, p) in sorted(acc.items())}


def render(directory: Path) -> list[Path]:
    """Write every figure of the sweep in ``directory``; return their paths."""
    directory = Path(directory)
    rows = results.read(directory / "results.csv")
    out = directory / "plots"
    out.mkdir(exist_ok=True)
    plt = _plt()
    made = []

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2), dpi=110)
    _panel(a, series(rows, "t_cvg_s", True), "t_cvg (s), converged runs", notes=True)
    _panel(b, series(rows, "t_cvg_over_t_lb", True), "t_cvg / t_lb")
    a.set_title("convergence time (converged/total beside each point)", fontsize=9)
    made.append(_save(fig, out / "t_cvg.png"))

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2), dpi=110)
    _panel(a, series(rows, "metrics.max_rel_distance_error"), "max |d_re - d_e| / d_e (%)",
           pct=True)
    _panel(b, series(rows, "metrics.max_rel_angle_error"), "max |phi_re - phi_e| / phi_e (%)",
           pct=True)
    a.axhline(100 * PAPER_D, ls=":", color="k", lw=1)
    b.axhline(100 * PAPER_PHI, ls=":", color="k", lw=1)
    made.append(_save(fig, out / "errors.png"))

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2), dpi=110)
    _panel(a, series(rows, "packets_per_vehicle"), "packets sent per vehicle")
    _panel(b, series(rows, "bytes_per_vehicle"), "bytes on the medium per vehicle")
    made.append(_save(fig, out / "traffic.png"))

    fig, ax = plt.subplots(figsize=(6, 4.2), dpi=110)
    _panel(ax, series(rows, "rtf_achieved"), "achieved real-time factor")
    ax.set_yscale("log")
    made.append(_save(fig, out / "rtf.png"))

    errs = child_errors(directory)
    if errs:
        fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2), dpi=110)
        for ctl, (d, p) in errs.items():
            a.hist(100 * d, bins=40, alpha=0.5, label=f"{ctl} ({len(d)} children)")
            b.hist(100 * p, bins=40, alpha=0.5, label=ctl)
        for ax, lim, name in ((a, PAPER_D, "(d_re - d_e) / d_e (%)"),
                              (b, PAPER_PHI, "(phi_re - phi_e) / phi_e (%)")):
            for sgn in (-1, 1):
                ax.axvline(sgn * 100 * lim, ls=":", color="k", lw=1)
            ax.set_xlabel(name)
            ax.set_ylabel("children")
            ax.legend(fontsize=7)
            ax.grid(alpha=0.3)
        made.append(_save(fig, out / "child_errors.png"))
    return made
