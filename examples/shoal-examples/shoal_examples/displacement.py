"""Displacement-based consensus with inverse-distance weights:
``strategy.controller = "displacement"`` or ``"shoal_examples.displacement:Displacement"``.

Not the paper's controller.  Each loop (a full scan, done by
:class:`shoal.vehicle.loopctl.LoopController`) the vehicle measures ``d_ij`` to the
planned neighbours it sees, compares them with the plan's ``d*_ij`` and moves by

    step = GAIN * sum_j w_j (d_ij - d*_ij) + sum_o alpha_o d_o,     w_j ~ 1 / |d*_ij|

the classic displacement-based consensus law (e.g. Oh, Park and Ahn, Automatica 2015,
Section 4), with weights inversely proportional to the planned distance (normalised to
sum 1: the nearest neighbours in the pattern, which the camera sees best, count most)
instead of ADWCC's spectral weights (eq. 8) and beta damping (eq. 7).  Obstacles closer
than two hull lengths push back as ADWCC's alpha term (``(d - 2r) / 2r``).  It stops when
both the weighted error and the step are below ``eps_tr`` (or, with the scenario's
``strategy.stop_rule = "mean"``, when the mean of the last loops' estimates is), or when
an obstacle within two hull lengths holds it off its slot (the step, pull plus push, is
shorter than ``BLOCKED`` x eps_tr: the slot lies on the rock; no loop gets closer).
"""

from __future__ import annotations

import numpy as np

from shoal.vehicle.loopctl import Decision, LoopController, Sighting

GAIN = 0.8
BLOCKED = 2.0  # x eps_tr: a step this short with an obstacle within 2 r is an equilibrium


class Displacement(LoopController):
    """A ``shoal.vehicle.controllers.Controller`` (module doc)."""

    phase = "consensus"

    def decide(self, s: Sighting) -> Decision:
        keys = sorted(s.measured)
        got = np.array([s.measured[o] for o in keys], dtype=float).reshape(-1, 2)
        want = np.array([s.expected[o] for o in keys], dtype=float).reshape(-1, 2)
        w = 1.0 / np.maximum(np.hypot(*want.T), 1e-6)
        w /= w.sum()
        err = w @ (got - want)
        obs = np.asarray(s.obstacles, dtype=float).reshape(-1, 2)
        d = np.hypot(*obs.T)
        two_r = 2.0 * s.hull_length
        push = (np.where(d < two_r, (d - two_r) / two_r, 0.0) @ obs) if len(obs) else 0.0
        step = GAIN * err + push
        e, n = float(np.hypot(*err)), float(np.hypot(*step))
        # at the slot, or held off it by an obstacle (the pull and the push balance)
        blocked = bool(len(obs)) and float(d.min()) < two_r and n < BLOCKED * s.eps_tr
        return Decision(step=(float(step[0]), float(step[1])),
                        stop=(e < s.eps_tr and n < s.eps_tr) or blocked, error=e,
                        estimate=(float(err[0]), float(err[1])))
