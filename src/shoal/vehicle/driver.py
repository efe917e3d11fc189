"""Runs one generator procedure against the world: requests -> numbered commands -> results.

The driver numbers every command (``Cmd.seq``) so that it can match the autopilot reports
and camera frames that come back in ``Sense`` messages:

* ``Turn``: waits for the autopilot report of that seq in a final state (done, blocked,
  stopped).
* ``Snap``: waits for the ``CameraFrame`` of that seq.
* ``Move``: sends ``Go`` and a ``Frame``; every frame of the current frame seq goes to the
  watch and, unless the watch says stop, the next ``Frame`` is requested; ends with the
  ``Go``'s final report, or - after the driver sent ``Stop`` - with the final report of
  either the ``Go`` or the ``Stop``.
* ``Sweep``: a ``TurnTo`` per heading, in turn, each once the previous one is final, and a
  ``Frame`` whenever none is in flight; ends with the frames (ok or not) once the last
  turn is final and the frame in flight then has come back.
* ``Wait``: answered with the sim time once its deadline passed (at once for 0 s).
* A request unanswered past its deadline (sim time) is re-issued (turn, frame) or ended as
  ``timeout`` (move, after a ``Stop``), and counted.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator
from dataclasses import dataclass

import numpy as np

from shoal import wire
from shoal.scenario import Scenario

from .primitives import Move, MoveResult, Request, Snap, Sweep, Turn, Wait

FINAL = ("done", "blocked", "stopped")
SLACK_S = 5.0


@dataclass
class _Wait:
    kind: str
    seq: int
    req: Request
    deadline: float
    frame_seq: int | None = None
    stop_seq: int | None = None
    travelled: float = 0.0
    hampered: bool = False
    odo0: tuple[float, float] = (0.0, 0.0)
    step: int = 0  # sweep: index of the current heading
    frames: list | None = None  # sweep: frames so far
    turned: bool = False  # sweep: the last turn is final


class Driver:
    """One procedure at a time; ``send_cmd(action) -> seq`` and ``arm(at)`` are the machine's."""

    def __init__(self, sc: Scenario, send_cmd: Callable[[object], int],
                 arm: Callable[[float], None], odometry: Callable[[], np.ndarray]):
        self.sc = sc
        self._send = send_cmd
        self._arm = arm
        self._odo = odometry
        self._proc: Generator | None = None
        self._done: Callable[[object], None] | None = None
        self._wait: _Wait | None = None
        self.timeouts = 0
        self.now = 0.0

    @property
    def busy(self) -> bool:
        return self._proc is not None

    def run(self, proc: Generator, done: Callable[[object], None], now: float) -> None:
        self.abort()
        self.now = now
        self._proc, self._done = proc, done
        self._step(None)

    def abort(self) -> None:
        """Drop the current procedure; a running move is stopped."""
        w = self._wait
        if w is not None and w.kind == "move" and w.stop_seq is None:
            self._send(wire.Stop())
        self._wait = None
        if self._proc is not None:
            proc, self._proc = self._proc, None
            proc.close()

    # ------------------------------------------------------------------ internals
    def _step(self, value) -> None:
        try:
            req = self._proc.send(value)
        except StopIteration as stop:
            done, self._proc, self._done = self._done, None, None
            done(stop.value)
            return
        self._issue(req)

    def _issue(self, req: Request) -> None:
        v, cam = self.sc.vehicle, self.sc.camera
        turn_s = 180.0 / v.yaw_rate_deg_s
        if isinstance(req, Turn):
            seq = self._send(wire.TurnTo(heading_deg=float(req.heading_deg) % 360.0))
            self._wait = _Wait("turn", seq, req, self.now + turn_s + SLACK_S)
        elif isinstance(req, Snap):
            seq = self._send(wire.Frame())
            self._wait = _Wait("snap", seq, req,
                               self.now + cam.frame_interval_s + cam.latency_s + SLACK_S)
        elif isinstance(req, Move):
            seq = self._send(wire.Go(distance_m=float(req.distance_m),
                                     heading_deg=float(req.heading_deg) % 360.0))
            dl = self.now + turn_s + 2.0 * req.distance_m / v.max_speed + 2 * SLACK_S
            o = self._odo()
            self._wait = _Wait("move", seq, req, dl, odo0=(float(o[0]), float(o[1])))
            self._wait.frame_seq = self._send(wire.Frame())
        elif isinstance(req, Sweep):
            if not req.headings_deg:
                self._step([])
                return
            seq = self._send(wire.TurnTo(heading_deg=float(req.headings_deg[0]) % 360.0))
            self._wait = _Wait("sweep", seq, req, self.now + turn_s + SLACK_S, frames=[])
            self._wait.frame_seq = self._send(wire.Frame())
        elif isinstance(req, Wait):
            if req.seconds <= 0:
                self._step(self.now)
                return
            self._wait = _Wait("wait", 0, req, self.now + float(req.seconds))
        else:
            raise TypeError(f"unknown request {req!r}")
        self._arm(self._wait.deadline)

    def _finish(self, value) -> None:
        self._wait = None
        self._step(value)

    def _moved(self, w: _Wait) -> float:
        o = self._odo()
        return max(w.travelled, math.hypot(o[0] - w.odo0[0], o[1] - w.odo0[1]))

    def on_sense(self, s: wire.Sense, now: float) -> None:
        self.now = now
        if self._wait is not None and s.frame is not None:
            self._on_frame(s.frame)
        if self._wait is not None and s.autopilot is not None:
            self._on_autopilot(s.autopilot)

    def _on_frame(self, f: wire.CameraFrame) -> None:
        w = self._wait
        if w.kind == "sweep" and f.seq == w.frame_seq:
            w.frames.append(f)
            if w.turned:
                self._finish(w.frames)
            else:
                w.frame_seq = self._send(wire.Frame())
        elif w.kind == "snap" and f.seq == w.seq:
            self._finish(f)
        elif w.kind == "move" and f.seq == w.frame_seq and w.stop_seq is None:
            watch = w.req.watch
            if watch is not None and watch(f, self._moved(w)):
                w.hampered = True
                w.stop_seq = self._send(wire.Stop())
            else:
                w.frame_seq = self._send(wire.Frame())

    def _on_autopilot(self, ap: wire.Autopilot) -> None:
        w = self._wait
        if w.kind == "sweep" and ap.seq == w.seq and ap.state in FINAL and not w.turned:
            self._sweep_next(w)
        elif w.kind == "turn" and ap.seq == w.seq and ap.state in FINAL:
            self._finish(ap)
        elif w.kind == "move":
            if ap.seq == w.seq:
                w.travelled = max(w.travelled, ap.travelled_m)
                if ap.state in FINAL:
                    self._finish(MoveResult(ap.state, self._moved(w), w.hampered))
            elif w.stop_seq is not None and ap.seq == w.stop_seq and ap.state in FINAL + ("idle",):
                self._finish(MoveResult("stopped", self._moved(w), w.hampered))

    def _sweep_next(self, w: _Wait) -> None:
        """The current turn of a sweep is final: the next heading, or wait for the frame."""
        hs = w.req.headings_deg
        w.step += 1
        if w.step < len(hs):
            w.seq = self._send(wire.TurnTo(heading_deg=float(hs[w.step]) % 360.0))
            w.deadline = self.now + 180.0 / self.sc.vehicle.yaw_rate_deg_s + SLACK_S
            self._arm(w.deadline)
        else:
            w.turned = True
            w.deadline = self.now + self.sc.camera.frame_interval_s + \
                self.sc.camera.latency_s + SLACK_S
            self._arm(w.deadline)

    def on_deadline(self, now: float) -> None:
        self.now = now
        w = self._wait
        if w is None or now < w.deadline - 1e-9:
            if w is not None:
                self._arm(w.deadline)
            return
        if w.kind == "wait":
            self._finish(now)
            return
        self.timeouts += 1
        if w.kind == "sweep":  # a lost turn report or frame: go on without it
            if w.turned:
                self._finish(w.frames)
            else:
                self._sweep_next(w)
                if not w.turned:
                    w.frame_seq = self._send(wire.Frame())
            return
        if w.kind == "move":
            if w.stop_seq is None:
                self._send(wire.Stop())
            self._finish(MoveResult("timeout", self._moved(w), w.hampered))
        else:
            self._issue(w.req)
