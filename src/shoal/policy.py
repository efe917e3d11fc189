"""The strategy's switches as policies, chosen once (docs/parameters.md "Profiles").

``strategy.*`` in a scenario are names; the code that acts on them takes the objects here,
resolved in one place (:func:`of`), so no module compares a switch's string:

* :class:`StopRule` (``strategy.stop_rule``): the per-update test of Alg. 2 line 8
  (``"paper"``: the damped step below eps_tr), ``"bounded"`` also the undamped error
  estimate (docs/adwcc.md), ``"mean"`` bounded, or the mean of the last loops' estimates
  below eps_tr with the latest below ``MEAN_LAST`` x eps_tr (docs/performance.md) - both
  halves of the "mean" rule live here;
* :class:`Beta` (``strategy.beta``): the ``x`` of eq. 7's ``beta = x / (x + e^(x-1))``,
  ``"paper"`` in metres as printed or ``"cosine"`` (docs/adwcc.md);
* :class:`Policies`: every switch of a scenario as a value (booleans for two-way
  switches), for the vehicle's procedures.

The library defaults (``shoal.adwcc.update``, ``shoal.consensus.update``,
``shoal.adwcc.beta``) are the scenario's defaults: :data:`DEFAULT_STOP`, :data:`DEFAULT_BETA`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MEAN_LAST = 1.5  # x eps_tr: the mean stop also wants the latest estimate this close


@dataclass(frozen=True)
class StopRule:
    """``strategy.stop_rule`` (module doc)."""

    name: str

    @property
    def bounded(self) -> bool:
        """The update's test wants the undamped estimate below eps_tr too."""
        return self.name != "paper"

    @property
    def mean(self) -> bool:
        """The vehicle also stops on the mean of its last loops' estimates."""
        return self.name == "mean"

    def test(self, step: np.ndarray, error: np.ndarray, eps_tr: float, have: bool) -> bool:
        """One update's stop (Alg. 2 line 8); never without a usable neighbour."""
        if not have:
            return False
        ok = bool(np.hypot(*step) < eps_tr)
        return ok and bool(np.hypot(*error) < eps_tr) if self.bounded else ok

    def mean_stop(self, mean: float | None, latest: float, eps_tr: float) -> bool:
        """The "mean" half: the mean of the last estimates (``None``: too few) below
        eps_tr and the latest one below ``MEAN_LAST`` x eps_tr."""
        return self.mean and mean is not None and mean < eps_tr and latest < MEAN_LAST * eps_tr


@dataclass(frozen=True)
class Beta:
    """``strategy.beta``: eq. 7's ``x`` for every row of ``e`` against the unit ``u``."""

    name: str

    def x(self, e: np.ndarray, u: np.ndarray) -> np.ndarray:
        x = np.abs(e @ u)
        if self.name == "cosine":
            norm = np.hypot(e[:, 0], e[:, 1])
            x = np.divide(x, norm, out=np.zeros_like(x), where=norm > 0)
        return x


STOP_RULES = {n: StopRule(n) for n in ("paper", "bounded", "mean")}
BETAS = {n: Beta(n) for n in ("paper", "cosine")}
DEFAULT_STOP = STOP_RULES["mean"]  # = Strategy.stop_rule's default
DEFAULT_BETA = BETAS["cosine"]  # = Strategy.beta's default


def _named(table: dict, what: str, value, cls):
    """``table[value]``, or ``value`` itself if it is a ``cls``; ValueError naming the
    choices."""
    if isinstance(value, cls):
        return value
    if value not in table:
        raise ValueError(f"{what} must be one of {tuple(table)}, got {value!r}")
    return table[value]


def stop_rule(rule: str | StopRule) -> StopRule:
    """The policy of a name (or the policy itself); ValueError naming the choices."""
    return _named(STOP_RULES, "stop_rule", rule, StopRule)


def beta(mode: str | Beta) -> Beta:
    """The policy of a name (or the policy itself); ValueError naming the choices."""
    return _named(BETAS, "beta mode", mode, Beta)


@dataclass(frozen=True)
class Policies:
    """Every ``strategy`` switch of a scenario, resolved (docs/parameters.md "Profiles")."""

    stop: StopRule
    beta: Beta
    far_steps: bool  # step = "estimate": undamped far steps in ADWCC loops
    sector_scan: bool  # loop_scan = "sector"
    sweep: bool  # scan_motion = "sweep"
    settle: bool  # settle = "adwcc": unhampered vehicles loop too, after the settle wait
    detour: bool  # hampered = "detour": around the obstacle, on along the leg
    reject_outliers: bool  # outliers = "reject"
    share_rocks: bool  # rocks = "share" | "shift": rock points go into the tables
    #: rocks = "share": the pose may turn to clear known rocks (vehicle/posing.py) and legs
    #: go around them (vehicle/routes.py); "shift" keeps the pre-#14 least shift only
    around_rocks: bool
    formation_stop: bool  # consensus_stop = "formation": a stopped baseline vehicle holds
    slot_pace: bool  # share_pace = "slot": under TDMA a heartbeat may go in every own slot
    commit_complete: bool  # commit = "complete": plan once every table is held
    hb_at_send: bool  # hb_content = "sent": a heartbeat says the state when it goes out
    hb_tab: bool  # hb_tab = "one": under TDMA a heartbeat and a fragment in one packet
    #: early_abandon = "return": an early plan's epoch ended unagreed: back to the scan spot
    early_return: bool
    settle_heard: bool  # settle_wait = "heard" | "done": the near members' plans as heard
    settle_done: bool  # settle_wait = "done": loops among the members past their legs
    closed_transit: bool  # transit = "closed": settled members seen on the leg correct it
    crossing_priority: bool  # crossing = "priority": the plan's schedule (rightofway.py)
    replan_blocked: bool  # blocked_slot = "replan": report a blocked slot, new epoch
    #: routes = "replan": a transit stopped on its route goes round and re-plans the route
    replan_routes: bool
    #: unreachable = "stop": ESCAPE_BUDGET escapes without a new best error end the loops
    stop_unreachable: bool


_cache: dict = {}


def of(sc) -> Policies:
    """The policies of scenario ``sc`` (memoised on its strategy section)."""
    st = sc.strategy
    hit = _cache.get(st)
    if hit is None:
        hit = _cache[st] = Policies(
            stop=stop_rule(st.stop_rule), beta=beta(st.beta), far_steps=st.step == "estimate",
            sector_scan=st.loop_scan == "sector", sweep=st.scan_motion == "sweep",
            settle=st.settle == "adwcc", detour=st.hampered == "detour",
            reject_outliers=st.outliers == "reject", share_rocks=st.rocks != "none",
            around_rocks=st.rocks == "share",
            formation_stop=st.consensus_stop == "formation",
            slot_pace=st.share_pace == "slot", commit_complete=st.commit == "complete",
            hb_at_send=st.hb_content == "sent",
            hb_tab=st.hb_tab == "one",
            early_return=st.early_abandon == "return",
            settle_heard=st.settle_wait != "own", settle_done=st.settle_wait == "done",
            closed_transit=st.transit == "closed",
            crossing_priority=st.crossing == "priority",
            replan_blocked=st.blocked_slot == "replan",
            replan_routes=st.routes == "replan",
            stop_unreachable=st.unreachable == "stop")
        if len(_cache) > 64:
            _cache.clear()
    return hit
