"""The view end to end: a short in-process run with --view, its run.mcap, its replay.

One run of reef-10 (50 sim s, paced at rtf 20, a loss fault, --video) serves the live page and lingers;
a real headless Chromium (tests/launch/browser.py) opens it and, later, the page of
``shoal view DIR``, and the test checks the screenshot's pixels against the recorded
truth: each vehicle's phase colour at its projected position, the rock colour at each
round rock's centre.  Where no Chromium is installed the browser tests skip saying so;
with CI=true they fail instead (.ci/run installs Debian's chromium).
"""

import math
import os
import subprocess
import sys
import threading
import time
from collections import defaultdict

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader

from shoal import wire
from shoal.launch.analysis import recorder
from shoal.launch.inputs.scenarios import read_resolved
from shoal.launch.view import hub as vh
from shoal.launch.view.foxglove import TOPICS, frame_of

from .browser import Browser

SHOAL = (sys.executable, "-m", "shoal.launch.cli")
TOL = 40  # per channel, on 8-bit colours (anti-aliasing at a hull's edge)


class Proc:
    """A ``shoal`` subprocess whose stdout lines are collected by a thread."""

    def __init__(self, argv):
        self.p = subprocess.Popen([*SHOAL, *argv], stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.p.stdout:
            self.lines.append(line)

    def wait_line(self, start: str, timeout: float = 240.0) -> str:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            hit = next((ln for ln in self.lines if ln.startswith(start)), None)
            if hit:
                return hit
            if self.p.poll() is not None and not any(ln.startswith(start) for ln in self.lines):
                break
            time.sleep(0.05)
        raise AssertionError(f"no line {start!r}: {''.join(self.lines[-20:])}")

    def url(self) -> str:
        return self.wait_line("view: ").split()[1]

    def stop(self):
        if self.p.poll() is None:
            self.p.terminate()  # lingering / serving: its outputs are written
            try:
                self.p.wait(15)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait()


# the per-link channel: on the shared medium (TDMA) the plan comes after 50 sim s
RUN_ARGS = ["reef-10", "--inproc", "--video", "--rtf", "20", "--set", "run.max_sim_s=50",
            "--set", "channel.collisions=none",
            "--fault", "loss:0.6:10@15", "--progress", "never"]


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    out = tmp_path_factory.mktemp("view") / "reef"
    proc = Proc(["run", *RUN_ARGS, "--view", "--view-linger", "600", "--out", str(out)])
    yield proc, out
    proc.stop()


def done(live):
    proc, out = live
    proc.wait_line("outputs in ")
    return out


@pytest.fixture
def browser(tmp_path):
    exe = Browser.find()
    if exe is None:
        if os.environ.get("CI") == "true":
            pytest.fail("CI must run the browser tests: no chromium (.ci/run installs it)")
        pytest.skip("no Chromium installed (apt-get install chromium): browser test skipped")
    with Browser(exe, tmp_path / "profile") as b:
        yield b


# ---------------------------------------------------------------------- the record
def bus(out):
    truths, statuses, events = [], defaultdict(list), []
    for _topic, m, _, _ in recorder.read(out / "run.mcap"):
        if isinstance(m, wire.Truth):
            truths.append(m)
        elif isinstance(m, wire.Status):
            statuses[int(m.src)].append(m)
        elif isinstance(m, wire.Event):
            events.append(m)
    return truths, statuses, events


def phase_at(statuses, vid, t):
    return next((s.phase for s in reversed(statuses[vid]) if s.t <= t), "")


def foxglove(out):
    """Every Foxglove message, decoded with the schema stored in the file (protobuf)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    classes, got = {}, defaultdict(list)
    with open(out / "run.mcap", "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if channel.message_encoding != "protobuf":
                continue
            if schema.name not in classes:
                pool = descriptor_pool.DescriptorPool()
                for fd in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
                    pool.Add(fd)
                classes[schema.name] = message_factory.GetMessageClass(
                    pool.FindMessageTypeByName(schema.name))
            got[channel.topic].append((schema.name, message.log_time,
                                       classes[schema.name].FromString(message.data)))
    return got


def test_mcap_foxglove_topics_carry_every_pose_at_the_truth_rate_and_the_rocks(live):
    out = done(live)
    s = read_resolved(out / "scenario.json")
    truths, statuses, events = bus(out)
    fox = foxglove(out)
    assert set(fox) == set(TOPICS.values())
    tf = fox[TOPICS["tf"]]
    assert {name for name, _, _ in tf} == {"foxglove.FrameTransforms"}
    assert [lt for _, lt, _ in tf] == [round(m.t * 1e9) for m in truths]  # one per Truth
    assert np.allclose(np.diff([m.t for m in truths]), 1 / s.world.truth_hz, atol=1e-6)
    for (_, _, msg), truth in zip(tf, truths, strict=True):
        poses = {frame_of(p.id): p for p in truth.poses}
        assert {t.child_frame_id for t in msg.transforms} == set(poses)
        for t in msg.transforms:
            p = poses[t.child_frame_id]
            assert t.parent_frame_id == "world"
            assert (t.translation.x, t.translation.y) == pytest.approx((p.x, p.y))
            yaw = math.degrees(2 * math.atan2(t.rotation.z, t.rotation.w))
            assert (yaw - p.heading_deg + 180) % 360 - 180 == pytest.approx(0, abs=1e-6)
    name, _, rocks = fox[TOPICS["rocks"]][0]
    assert name == "foxglove.SceneUpdate" and len(rocks.entities) == len(s.obstacles)
    for ent, ob in zip(rocks.entities, s.obstacles, strict=True):
        assert ent.frame_id == "world"
        if ob.circle is not None:
            (c,) = ent.cylinders
            assert (c.pose.position.x, c.pose.position.y) == pytest.approx(ob.circle.center)
            assert c.size.x == pytest.approx(2 * ob.circle.radius)
        else:
            (ln,) = ent.lines
            assert np.allclose([(p.x, p.y) for p in ln.points], ob.polygon)
    hulls = {}  # as Foxglove shows them: an entity replaces the one of the same id
    for _, _, up in fox[TOPICS["hulls"]]:
        hulls.update({e.id: e for e in up.entities})
    ids = sorted(p.id for p in truths[-1].poses)
    assert sorted(hulls) == sorted(f"hull/{v}" for v in ids)
    for e in hulls.values():  # the last hull colours are the vehicles' last phases
        vid = int(e.id.split("/")[1])
        assert e.frame_id == frame_of(vid) and e.frame_locked
        rgb = vh.PHASE_RGB.get(statuses[vid][-1].phase, vh.UNKNOWN_RGB)
        c = e.cubes[0].color
        assert (c.r, c.g, c.b) == pytest.approx(tuple(x / 255 for x in rgb))
    assert len(fox[TOPICS["log"]]) == len(events)
    assert {m.name for _, _, m in fox[TOPICS["log"]]} == {"world"}
    plan = fox[TOPICS["plan"]][-1][2]
    assert {e.id for e in plan.entities} == {"plan/slots", "plan/links"}


def test_the_view_changes_nothing_in_the_run(live, tmp_path):
    """The same in-process run without --view (unpaced): the same record, message for
    message kind, the same end (the in-process runner is deterministic)."""
    import json

    out = done(live)
    plain = tmp_path / "plain"
    r = subprocess.run([*SHOAL, "run", *RUN_ARGS, "--out", str(plain)], capture_output=True,
                       text=True)
    assert r.returncode in (0, 3), r.stderr
    a, b = (json.loads((d / "summary.json").read_text()) for d in (out, plain))
    assert a["messages"] == b["messages"] and a["recorder"] == b["recorder"]
    assert (a["t_end_s"], a["metrics"]) == (b["t_end_s"], b["metrics"])


def test_inproc_video_is_written(live):
    out = done(live)
    cap = cv2.VideoCapture(str(out / "replay.mp4"))
    ok, frame = cap.read()
    cap.release()
    assert ok and frame.shape[0] > 100


# ---------------------------------------------------------------------- the page
def near(img, x, y, rgb, r=3) -> bool:
    """Some pixel within ``r`` px of (x, y) has colour ``rgb`` (within TOL)."""
    h, w = img.shape[:2]
    xi, yi = int(round(x)), int(round(y))
    block = img[max(0, yi - r):min(h, yi + r + 1), max(0, xi - r):min(w, xi + r + 1), ::-1]
    return bool((np.abs(block.astype(int) - np.array(rgb)).max(axis=2) <= TOL).any())


def check_page(b, out):
    """The page's drawing against the record: poses, hull colours, rocks, counts."""
    s = read_resolved(out / "scenario.json")
    truths, statuses, _ = bus(out)
    b.eval("document.getElementById('rings').checked = false;"
           "document.getElementById('fov').checked = false")
    time.sleep(0.3)  # a few animation frames
    st = b.eval("window.shoal.stats()")
    # every vehicle in every frame; a replay's page gets every Truth (a live page that
    # connects late gets one per sim second of what it missed, then every one)
    assert {int(k): v for k, v in st["received"].items()} == {
        p.id: st["frames"] for p in truths[0].poses}
    if st["mode"] == "replay":
        assert st["frames"] == len(truths)
    assert {int(k): v for k, v in st["statuses"].items()} == {
        v: len(x) for v, x in statuses.items()}
    truth = min(truths, key=lambda m: abs(m.t - st["drawn_t"]))
    assert truth.t == pytest.approx(st["drawn_t"], abs=1e-9)
    png = b.screenshot()
    (out / f"page-{st['mode']}.png").write_bytes(png)  # kept with the run, to look at
    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    missing = []
    for p in truth.poses:
        assert st["drawn"][str(p.id)] == pytest.approx([p.x, p.y, p.heading_deg])
        x, y = b.eval(f"window.shoal.project({p.x}, {p.y})")
        rgb = vh.PHASE_RGB.get(phase_at(statuses, p.id, st["playhead"]), vh.UNKNOWN_RGB)
        if not near(img, x, y, rgb):
            missing.append((p.id, rgb, img[int(y), int(x), ::-1].tolist()))
    assert not missing, f"hulls not drawn in their phase colour at their truth position: {missing}"
    circles = [ob.circle for ob in s.obstacles if ob.circle is not None]
    assert circles
    for c in circles:
        x, y = b.eval(f"window.shoal.project({c.center[0]}, {c.center[1]})")
        assert near(img, x, y, vh.ROCK_RGB, r=1), f"no rock drawn at {c.center}"
    w = img.shape[1]  # and the rock colour is not everywhere: the page is a picture
    assert not near(img, w // 2, 5, vh.ROCK_RGB, r=1)
    return st


def test_live_page_draws_the_run_and_got_every_vehicle(live, browser):
    proc, out = live
    browser.open(proc.url())
    browser.wait_for("window.shoal && window.shoal.stats().ready")
    browser.wait_for("window.shoal.stats().ended", timeout=240)
    st = check_page(browser, done(live))
    assert st["mode"] == "live" and st["playhead"] == st["t"]  # following the run's end
    assert st["plans"] >= 1 and st["metrics"] >= 1


def test_replay_page_scrubs_to_a_time_and_draws_it(live, browser):
    out = done(live)
    truths, _, _ = bus(out)
    view = Proc(["view", str(out), "--for", "600"])
    try:
        browser.open(view.url())
        browser.wait_for("window.shoal && window.shoal.stats().ended")
        t_mid = truths[len(truths) // 2].t
        browser.eval(f"window.shoal.seek({t_mid})")
        st = check_page(browser, out)
        assert st["mode"] == "replay" and st["drawn_t"] == pytest.approx(t_mid)
    finally:
        view.stop()
