"""``shoal fuzz SCENARIO``: a run of the swarm while a fuzzer floods every key a vehicle may
write (``agent/<i>/{cmd,tx,status}``) with random and mutated payloads.

The fuzzer connects with each vehicle's own credentials (``DIR/auth``: a compromised
vehicle can write only its own keys) and sends, spread over all vehicles and keys:
random bytes, valid messages with flipped / replaced / inserted / deleted bytes, truncated
ones, oversized ones (> ``wire.MAX_BUS_BYTES``), NaN / inf numbers, unknown versions,
unknown fields, spoofed senders and messages of the wrong type.  Each payload is
classified *before* it is sent with the receivers' own decoder (``wire.decode_from`` as the
world, ``wire.decode`` as the recorder), so the expected drop count per key kind and
reason is known exactly; a mutation that still decodes as a valid command is never sent
(it would be a real command, not junk).  A few valid ``Tx`` carry junk acoustic payloads
(at most one per vehicle per :data:`RELAY_EVERY_S` of sim time, <= 16 bytes, checked not to
decode as a packet): the world relays them, so other vehicles receive them and must count
them as ``rx_drop_*``.

Checks after the run (printed, and ``DIR/fuzz.json``): every process exited 0, the
formation completed, ``world.json`` drops per reason equal the expected ones for cmd and
tx, the recorder's raw count per reason and the launcher's spoofed-Status count equal the
expected ones for status, and every junk ``Rx`` (from the recording) is counted by its
receiver.  Exit 0 when all hold, 1 otherwise, 2 on bad input.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from pathlib import Path
from types import SimpleNamespace

import msgspec
import numpy as np

from shoal import exitcodes, keys, wire, zconf
from shoal.vehicle import acoustic as ac

RELAY_EVERY_S = 5.0
#: the reasons of shoal.vehicle.acoustic.PacketError (rx_drop_<reason> in Status counters)
PACKET_REASONS = ("short", "crc", "version", "kind", "malformed")
KINDS = ("cmd", "tx", "status")
TYPES = {"cmd": wire.Cmd, "tx": wire.Tx, "status": wire.Status}
_ACTIONS = (wire.TurnTo(heading_deg=90.0), wire.Go(distance_m=1.0, heading_deg=0.0),
            wire.Stop(), wire.Frame())


# ------------------------------------------------------------------ payloads
def base_message(kind: str, vid: int, rng: np.random.Generator, t: float):
    """A valid message of ``kind`` from ``vid`` (the seed of the mutations)."""
    if kind == "cmd":
        return wire.Cmd(src=vid, seq=int(rng.integers(1, 1000)), t=t,
                        action=_ACTIONS[int(rng.integers(len(_ACTIONS)))])
    if kind == "tx":
        hb = ac.encode_join(ac.Join((0, 0), vid, 0, 0, int(rng.integers(0, 0x10000))))
        return wire.Tx(src=vid, dst=0, seq=int(rng.integers(1, 1000)), t=t, payload=hb)
    return wire.Status(src=vid, t=t, phase="scan", counters={"x": 1})


def _mutate_bytes(data: bytes, rng: np.random.Generator) -> bytes:
    b = bytearray(data)
    for _ in range(int(rng.integers(1, 4))):
        op = int(rng.integers(4))
        pos = int(rng.integers(0, len(b) + 1))
        if op == 0 and b:
            b[min(pos, len(b) - 1)] ^= 1 << int(rng.integers(8))
        elif op == 1 and b:
            b[min(pos, len(b) - 1)] = int(rng.integers(256))
        elif op == 2:
            b[pos:pos] = bytes(rng.integers(0, 256, int(rng.integers(1, 5)), dtype=np.uint8))
        elif b:
            del b[pos:pos + int(rng.integers(1, 4))]
    return bytes(b)


def _with(msg, rng: np.random.Generator, **changes) -> bytes:
    d = msgspec.to_builtins(msg, builtin_types=(bytes,))
    d.update(changes)
    return msgspec.msgpack.encode(d)


def candidate(kind: str, vid: int, count: int, rng: np.random.Generator, t: float) -> bytes:
    """One fuzz payload for ``agent/<vid>/<kind>`` (maybe still valid: see classify)."""
    msg = base_message(kind, vid, rng, t)
    good = wire.encode(msg)
    r = float(rng.random())
    if r < 0.20:
        return bytes(rng.integers(0, 256, int(rng.integers(0, 300)), dtype=np.uint8))
    if r < 0.45:
        return _mutate_bytes(good, rng)
    if r < 0.55:
        return good[: int(rng.integers(0, len(good)))]
    if r < 0.557:
        return good + bytes(wire.MAX_BUS_BYTES + 1 - len(good) + int(rng.integers(0, 64)))
    if r < 0.65:
        bad = (float("nan"), float("inf"), float("-inf"), 1e300)[int(rng.integers(4))]
        return _with(msg, rng, t=bad)
    if r < 0.72:
        return _with(msg, rng, v=int(rng.choice([0, 2, 3, 255])))
    if r < 0.78:
        return _with(msg, rng, zz=1)
    if r < 0.86:
        other = int(rng.integers(1, count + 1))
        return _with(msg, rng, src=other if other != vid else vid % count + 1)
    if r < 0.93:
        k2 = KINDS[(KINDS.index(kind) + 1 + int(rng.integers(2))) % 3]
        return wire.encode(base_message(k2, vid, rng, t))
    return msgspec.msgpack.encode({"k": kind, "src": vid, "t": t})  # required fields missing


def classify(kind: str, vid: int, data: bytes) -> str | None:
    """The drop reason the receiver of ``agent/<vid>/<kind>`` will count, or None if it
    would accept the payload (then the fuzzer does not send it)."""
    try:
        if kind == "status":
            msg = wire.decode(data)  # the recorder's decoder
            if isinstance(msg, wire.Status) and msg.src != vid:
                return "spoofed"  # the launcher's RunState drops it
            return None
        wire.decode_from(data, TYPES[kind], vid)  # the world's decoder
        return None
    except wire.WireError as e:
        return e.reason


def junk_acoustic(rng: np.random.Generator) -> bytes:
    """1..16 random bytes that the vehicles' packet decoder refuses."""
    while True:
        p = bytes(rng.integers(0, 256, int(rng.integers(1, 17)), dtype=np.uint8))
        try:
            ac.decode(p)
        except ac.PacketError:
            return p


# ------------------------------------------------------------------ the fuzzer
class Fuzzer:
    """Sends ``total`` payloads from ``start_s`` of sim time at ``rate`` per wall second,
    from one session per vehicle user; keeps the run alive until done (``holds``)."""

    def __init__(self, total: int, seed: int, start_s: float = 5.0, rate: float = 4000.0,
                 grace_s: float = 10.0):
        self.total, self.start_s, self.rate, self.grace_s = total, start_s, rate, grace_s
        self.rng = np.random.default_rng(seed)
        self.sent = 0
        self.expected: dict[str, Counter] = {k: Counter() for k in KINDS}
        self.relayed: Counter = Counter()
        self.skipped_valid = 0
        self.sessions, self.pubs = [], {}
        self._wall0: float | None = None
        self._last_relay: dict[int, float] = {}
        self.done_t: float | None = None

    def _open(self, launch) -> None:
        import zenoh

        from shoal.world import acl

        creds = acl.read_auth_dir(launch.out / "auth") if launch.acl else None
        for i in range(1, launch.s.swarm.count + 1):
            user = acl.vehicle_user(i)
            if creds is None and self.sessions:
                session = self.sessions[0]
            else:
                ns = SimpleNamespace(mode="client", connect=[launch.endpoint], listen=None,
                                     config=None, user=user if creds else None,
                                     password=creds[user] if creds else None,
                                     tls_root_ca=str(launch.out / "auth" / "ca.crt")
                                     if launch.tls else None, connect_timeout_ms=5000)
                session = zenoh.open(zconf.build(zenoh.Config, ns))
                self.sessions.append(session)
            for k in KINDS:
                self.pubs[(i, k)] = session.declare_publisher(
                    keys.agent(launch.run, i, k),
                    congestion_control=zenoh.CongestionControl.BLOCK)

    def holds(self, launch) -> bool:
        """True while the run must go on (not all sent, or junk Rx still in the water)."""
        return self.done_t is None or launch.state.t < self.done_t + self.grace_s

    def __call__(self, launch) -> None:
        t = launch.state.t
        if self.sent >= self.total or t < self.start_s:
            return
        if self._wall0 is None:
            self._open(launch)
            self._wall0 = time.monotonic()
        due = min(self.total, int((time.monotonic() - self._wall0) * self.rate) + 1)
        n = launch.s.swarm.count
        while self.sent < due:
            vid = int(self.rng.integers(1, n + 1))
            kind = KINDS[int(self.rng.integers(3))]
            data, reason = self._payload(kind, vid, n, t)
            if data is None:
                continue
            self.pubs[(vid, kind)].put(data)
            self.sent += 1
            if reason == "relay":
                self.relayed[vid] += 1
            else:
                self.expected[kind][reason] += 1
        if self.sent >= self.total:
            self.done_t = t
            self.close()

    def _payload(self, kind: str, vid: int, n: int, t: float):
        if kind == "tx" and t - self._last_relay.get(vid, -1e18) >= RELAY_EVERY_S \
                and self.rng.random() < 0.01:
            self._last_relay[vid] = t
            tx = wire.Tx(src=vid, dst=0, seq=1, t=t, payload=junk_acoustic(self.rng))
            return wire.encode(tx), "relay"
        data = candidate(kind, vid, n, self.rng, t)
        reason = classify(kind, vid, data)
        if reason is None:
            self.skipped_valid += 1
            return None, None
        return data, reason

    def close(self) -> None:
        for pub in self.pubs.values():
            try:
                pub.undeclare()
            except Exception:  # noqa: BLE001 - best effort at shutdown
                pass
        self.pubs = {}
        for s in self.sessions:
            try:
                s.close()
            except Exception:  # noqa: BLE001
                pass
        self.sessions = []


# ------------------------------------------------------------------ verification
def verify(out: Path, fz: Fuzzer, state_drops: Counter) -> dict:
    """Compare what was sent with what every receiver counted (module docstring)."""
    from shoal.launch.analysis import summary as sm
    from shoal.launch.analysis.safety import read_bus

    world = json.loads((out / "world.json").read_text())
    summary = sm.read(out / "summary.json")
    drops = world.get("drops", {})
    checks: dict[str, bool] = {}
    for kind in ("cmd", "tx"):
        got = {r: n for r, n in drops.get(kind, {}).items() if r in fz.expected[kind]}
        checks[f"world_{kind}_drops"] = got == dict(fz.expected[kind])
    bus = read_bus(out / "run.mcap")
    raw_status = {r: n for (k, r), n in bus["raw"].items() if k == "status"}
    exp_status = {r: n for r, n in fz.expected["status"].items() if r != "spoofed"}
    checks["status_raw"] = raw_status == exp_status
    checks["status_spoofed"] = state_drops.get("status_spoofed", 0) == \
        fz.expected["status"].get("spoofed", 0) == bus["spoofed_status"]
    junk_rx, latest = Counter(), {}
    for r in bus["rx"]:
        try:
            ac.decode(r.payload)
        except ac.PacketError as e:
            junk_rx[(int(r.dst), e.reason)] += 1
    for st in bus["status"]:  # in arrival order: the last is the "agent stopping" one
        latest[int(st.src)] = st
    counted = Counter({(v, k[len("rx_drop_"):]): n for v, st in latest.items()
                       for k, n in st.counters.items()
                       if k.startswith("rx_drop_") and k[len("rx_drop_"):] in PACKET_REASONS})
    checks["rx_junk_counted"] = counted == junk_rx
    checks["rx_junk_delivered"] = sum(junk_rx.values()) > 0 or not fz.relayed
    checks["no_crash"] = all(p["exit_code"] == 0 for p in summary["processes"])
    checks["converged"] = bool(summary["converged"])
    checks["accounting"] = bool(summary.get("accounting", {}).get("ok"))
    return {"sent": fz.sent, "expected": {k: dict(v) for k, v in fz.expected.items()},
            "relayed_tx": sum(fz.relayed.values()), "skipped_valid": fz.skipped_valid,
            "world_drops": drops, "status_raw": raw_status,
            "status_spoofed_dropped": state_drops.get("status_spoofed", 0),
            "rx_junk_delivered": {f"{v}:{r}": n for (v, r), n in sorted(junk_rx.items())},
            "rx_drop_counted": {f"{v}:{r}": n for (v, r), n in sorted(counted.items())},
            "checks": checks, "ok": all(checks.values())}


# ------------------------------------------------------------------ the command
def add_arguments(p) -> None:
    from shoal.launch.cli import run as run_cmd

    run_cmd.add_arguments(p)
    p.add_argument("--messages", type=int, default=100_000, help="payloads to send")
    p.add_argument("--fuzz-seed", type=int, default=0, help="seed of the fuzzer")
    p.add_argument("--fuzz-start", type=float, default=5.0, metavar="S",
                   help="sim time to start fuzzing at (default 5: during the scan)")
    p.add_argument("--fuzz-rate", type=float, default=4000.0, metavar="N",
                   help="payloads per wall second (default 4000)")


def main(args) -> int:
    import sys

    from shoal import scenario as sc
    from shoal.launch.inputs import faults, scenarios
    from shoal.launch.processes import execute as launcher
    from shoal.launch.processes import specs
    from shoal.spawn import SpawnError

    if args.messages < 1 or args.fuzz_rate <= 0:
        print("error: --messages and --fuzz-rate must be positive", file=sys.stderr)
        return exitcodes.INPUT
    if args.inproc or args.dry_run:
        print("error: shoal fuzz needs the real bus (no --inproc / --dry-run)",
              file=sys.stderr)
        return exitcodes.INPUT
    if getattr(args, "view", False) or getattr(args, "view_port", None) is not None:
        print("error: --view is not supported by shoal fuzz (watch the run's record "
              "afterwards with shoal view DIR)", file=sys.stderr)
        return exitcodes.INPUT
    try:
        s, _ = scenarios.load(args.scenario, args.set, args.seed, args.rtf)
        s = faults.with_cli_faults(s, args.fault or [])
        scenarios.check_spawn(s)
    except (sc.ScenarioError, SpawnError, faults.FaultSpecError) as e:
        print(f"error: {e}", file=sys.stderr)
        return exitcodes.INPUT
    out = Path(args.out) if args.out else Path("runs") / f"fuzz-{specs.run_name(s)}"
    fz = Fuzzer(args.messages, args.fuzz_seed, args.fuzz_start, args.fuzz_rate)
    launches = []
    code = launcher.execute(args, s, out, hooks=[fz], holds=[fz.holds], on_launch=launches.append)
    fz.close()
    if not (out / "world.json").exists() or not (out / "summary.json").exists():
        print("error: the run left no world.json / summary.json", file=sys.stderr)
        return exitcodes.FAIL
    result = verify(out, fz, launches[0].state.dropped if launches else Counter())
    result["run_exit_code"] = code
    (out / "fuzz.json").write_text(json.dumps(result, indent=1) + "\n")
    print(f"fuzz: sent {fz.sent} payloads ({result['relayed_tx']} junk acoustic Tx relayed), "
          f"expected drops {result['expected']}")
    for name, ok in result["checks"].items():
        print(f"  {'ok  ' if ok else 'FAIL'} {name}")
    return exitcodes.OK if result["ok"] and code == exitcodes.OK else exitcodes.FAIL
