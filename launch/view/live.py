"""``shoal run SCENARIO --view``: the page served while the run goes.

The launcher (multi-process or ``--inproc``) builds its :class:`RunState` from the
recorder's subscription; :meth:`LiveView.attach` adds the hub's tap to that state's
observers, so the view sees exactly what is recorded and the world and vehicles do
nothing extra.  An in-process run goes as fast as it can; with ``--view`` it is paced to
``run.rtf`` (``--rtf``) so that it can be watched (:meth:`LiveView.pacer`).
``--foxglove [PORT]`` serves run.mcap's Foxglove topics live (launch/view/foxglove_live.py),
fed the same way.
"""

from __future__ import annotations

import argparse
import sys
import time

from shoal import scenario as sc
from shoal import wire
from shoal.launch.view.hub import Hub, init_message
from shoal.launch.view.server import PortInUse, ViewServer

FOXGLOVE_PORT = 8765  # the Foxglove app's default for a Foxglove WebSocket connection


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``shoal run`` flags of the view."""
    p.add_argument("--view", action="store_true",
                   help="serve a live view of the run on 127.0.0.1 (URL printed at start; "
                        "docs/run.md)")
    p.add_argument("--view-port", type=int, default=None, metavar="P",
                   help="with --view: the port (default: a free port)")
    p.add_argument("--view-linger", type=float, default=0.0, metavar="S",
                   help="with --view: keep serving the page S wall seconds after the run "
                        "(Ctrl-C ends it sooner; default 0)")
    p.add_argument("--foxglove", type=int, nargs="?", const=FOXGLOVE_PORT, default=None,
                   metavar="PORT",
                   help="serve run.mcap's Foxglove topics live over the Foxglove SDK's "
                        f"WebSocket server on 127.0.0.1:PORT (default {FOXGLOVE_PORT})")


class LiveView:
    def __init__(self, s: sc.Scenario, run: str, port: int | None):
        self.s = s
        self.hub = Hub(s, run, live=True)
        self.server = ViewServer(self.hub, init_message(s, "live"), port=port)

    def start(self) -> LiveView:
        self.server.start()
        print(f"view: {self.server.url}", flush=True)
        return self

    def attach(self, state, pace: bool = False) -> None:
        """Feed the hub from ``state`` (a RunState); ``pace``: hold the sim to run.rtf."""
        state.observers.append(self.hub.tap)
        if pace:
            state.observers.append(self.pacer(self.s))

    @staticmethod
    def pacer(s: sc.Scenario):
        """An in-process run's observer: on each Clock, sleep while sim time is ahead of
        ``run.rtf`` x the wall time since the first Clock."""
        wall0: list[float] = []
        rtf = sc.rtf_cap(s)  # "max": not held back

        def pace(key: str, msg) -> None:
            if type(msg) is not wire.Clock:
                return
            now = time.monotonic()
            if not wall0:
                wall0.append(now - msg.t / rtf)
            ahead = wall0[0] + msg.t / rtf - now
            if ahead > 0:
                time.sleep(min(ahead, 1.0))

        return pace

    def finish(self, linger_s: float) -> None:
        """The run is over: the last update and ``end``, then serve on ``linger_s`` s."""
        try:
            self.server.end()
            if linger_s > 0:
                print(f"view: serving {self.server.url} for {linger_s:g} s more "
                      "(Ctrl-C to stop)", flush=True)
                time.sleep(linger_s)
        except KeyboardInterrupt:
            pass
        finally:
            self.server.stop()


def open_view(args, s: sc.Scenario, run: str) -> LiveView | None:
    """The started live view ``args`` asks for; None (the error printed) on a bad flag."""
    port = getattr(args, "view_port", None)
    if not getattr(args, "view", False):
        return _bad("--view-port needs --view")
    if port is not None and not 0 < port < 65536:
        return _bad(f"--view-port {port}: not a port (1..65535)")
    if getattr(args, "view_linger", 0.0) < 0:
        return _bad(f"--view-linger {args.view_linger:g}: must be >= 0")
    try:
        return LiveView(s, run, port).start()
    except PortInUse as e:
        return _bad(f"--view-port {port}: {e}")


def wanted(args) -> bool:
    """--view (or a view flag that needs it) was given."""
    return bool(getattr(args, "view", False) or getattr(args, "view_port", None) is not None)


def _bad(text: str) -> None:
    print(f"error: {text}", file=sys.stderr)
    return None


class Session:
    """``with Session(args, s, run) as v``: the live view and / or the live Foxglove server
    around one ``shoal run`` (nothing without --view / --foxglove); ``v.code`` is 2 when a
    flag is bad (the error printed), else None."""

    def __init__(self, args, s: sc.Scenario, run: str):
        self.args, self.s, self.run = args, s, run
        self.view: LiveView | None = None
        self.fox = None
        self.code: int | None = None

    def __enter__(self) -> Session:
        if wanted(self.args):
            self.view = open_view(self.args, self.s, self.run)
            if self.view is None:
                self.code = 2
                return self
        port = getattr(self.args, "foxglove", None)
        if port is not None:
            from shoal.launch.view.foxglove_live import FoxgloveLive

            if not 0 < port < 65536:
                self.code = 2
                _bad(f"--foxglove {port}: not a port (1..65535)")
                return self
            try:
                self.fox = FoxgloveLive(self.s, port)
            except PortInUse as e:
                self.code = 2
                _bad(f"--foxglove {port}: {e}")
                return self
            print(f"foxglove: {self.fox.url} (Foxglove: open connection, Foxglove WebSocket)",
                  flush=True)
        return self

    def _attach(self, state, pace: bool) -> None:
        if self.view is not None:
            self.view.attach(state, pace=pace)
        if self.fox is not None:
            self.fox.attach(state)
            if pace and self.view is None:
                state.observers.append(LiveView.pacer(self.s))

    def attach_launch(self, launch) -> None:
        self._attach(launch.state, pace=False)

    def attach_inproc(self, r) -> None:
        self._attach(r.state, pace=True)

    def __exit__(self, *exc) -> None:
        if self.view is not None:
            self.view.finish(float(getattr(self.args, "view_linger", 0.0) or 0.0))
        if self.fox is not None:
            self.fox.stop()
