"""Safety, liveness and accounting checks of one run, computed from its recording.

In the spirit of FoundationDB's simulation tests and Jepsen: safety properties must hold
at every moment of every run whatever the faults; liveness only once the faults healed.
Everything is read back from ``DIR/run.mcap`` (what was really on the bus) and the world's
``world.json`` (its channel accounting and contacts), never from the vehicles' own claims
alone.

Safety (``summary.json`` ``safety``):

* **one set per epoch** - no two vehicles plan from different shared sets in one epoch
  (docs/protocol.md, the agreement claim): among the Status messages of vehicles that have
  planned (a slot, or a planned phase), one digest per epoch ``(epoch, coord)``;
* **one holder per slot** - no two vehicles hold the same ``ord`` in one epoch;
* **no hard contact** - no hull-hull contact faster than :data:`MAX_CONTACT_MPS`.

Liveness (``liveness``): the formation was complete (launcher rule, docs/run.md) within
``budget_s`` of sim time after the last fault healed (:func:`shoal.launch.inputs.faults.settle_time`).

Accounting (``accounting``): ``packets_sent == delivered + sum(dropped)`` exactly; every
packet the world delivered is on the bus once (``rx_unique == packets_delivered``, copies ==
``duplicates``); every recorded ``Rx`` carries the payload of a ``Tx`` its source really
sent (``unexpected`` counts those that do not); no vehicle counts more received packets
than the world published to it (``vehicle_excess``).  ``lost`` sums every discrepancy: it
must be 0.
"""

from __future__ import annotations

import json
from collections import Counter, defaultdict
from pathlib import Path

import msgspec
from mcap.reader import make_reader

from shoal import keys, policy, wire
from shoal import scenario as sc
from shoal.launch.inputs.faults import settle_time
from shoal.vehicle import rightofway

#: m/s: a hull-hull contact faster than this is a collision (a hull at half its cruise
#: speed, 0.5 m/s, meeting a hull at rest; slower touches are the pushes of crowding)
MAX_CONTACT_MPS = 0.3
PLANNED = ("plan", "transit", "adwcc", "consensus", "arrived")
_DEC = {t.__name__: msgspec.json.Decoder(t) for t in (wire.Status, wire.Rx, wire.Tx,
                                                       wire.Event)}


def default_budget(s: sc.Scenario) -> float:
    """Sim seconds allowed from the last heal to a complete formation: detecting a loss
    (``lost_after_s``), one more epoch change (the coordinator's wait, a rejoin round of
    ``heartbeat_s``), then a rescan, sharing and transit (~120 s on small swarms), and
    with ``strategy.crossing = "priority"`` the right-of-way schedule's bound on a start
    delay (:data:`shoal.vehicle.rightofway.MAX_DELAY_S`: a wait the protocol itself may
    add before a leg, docs/clutter.md "Legs that meet")."""
    wait = rightofway.MAX_DELAY_S if policy.of(s).crossing_priority else 0.0
    return s.strategy.lost_after_s + 2 * s.strategy.heartbeat_s + 180.0 + wait


def read_bus(path: Path) -> dict:
    """Statuses, Rx, Tx, events and raw samples from ``run.mcap`` (only those topics)."""
    out = {"status": [], "rx": [], "tx": [], "event": [], "raw": Counter(), "spoofed_status": 0}
    want = {"Status": "status", "Rx": "rx", "Tx": "tx", "Event": "event"}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            name = schema.name if schema is not None else ""
            if name in want:
                msg = _DEC[name].decode(message.data)
                parsed = keys.parse_agent(channel.topic)
                if name == "Status" and (parsed is None or int(parsed[0]) != int(msg.src)):
                    out["spoofed_status"] += 1  # a Status in another's name: not its word
                    continue
                out[want[name]].append(msg)
            elif channel.topic == "raw":
                body = json.loads(message.data)
                kind = body.get("key", "").rsplit("/", 1)[-1]
                out["raw"][(kind, body.get("reason", ""))] += 1
    return out


def plan_checks(statuses: list[wire.Status]) -> dict:
    """One digest and distinct ords per epoch among vehicles that planned."""
    digests: dict[tuple, dict[str, set]] = defaultdict(lambda: defaultdict(set))
    ords: dict[tuple, dict[int, set]] = defaultdict(lambda: defaultdict(set))
    for st in statuses:
        planned = st.ord is not None or st.phase in PLANNED
        if not planned or not st.digest:
            continue
        key = (int(st.epoch), int(st.coord))
        digests[key][st.digest].add(int(st.src))
        if st.ord is not None:
            ords[key][int(st.ord)].add(int(st.src))
    plan_bad = [{"epoch": e, "coord": c, "digests": {d: sorted(v) for d, v in ds.items()}}
                for (e, c), ds in sorted(digests.items()) if len(ds) > 1]
    slot_bad = [{"epoch": e, "coord": c, "ord": o, "vehicles": sorted(v)}
                for (e, c), os_ in sorted(ords.items()) for o, v in sorted(os_.items())
                if len(v) > 1]
    return {"epochs_planned": len(digests), "plan_violations": plan_bad,
            "slot_violations": slot_bad}


def contact_checks(world_report: dict | None, limit: float = MAX_CONTACT_MPS) -> dict:
    contacts = (world_report or {}).get("contacts") or []
    hull = [c for c in contacts if c.get("b", 0) != 0]
    bad = [c for c in hull if c.get("max_speed", 0.0) > limit]
    return {"threshold_mps": limit, "hull_contacts": len(hull),
            "max_hull_contact_speed": max((c["max_speed"] for c in hull), default=0.0),
            "contact_violations": bad, "known": world_report is not None}


def accounting(bus: dict, world_report: dict | None) -> dict:
    """Exact traffic accounting (module docstring)."""
    tr = (world_report or {}).get("traffic") or {}
    if "packets_sent" not in tr:
        return {"ok": False, "source": "no traffic accounting in world.json", "lost": None}
    dropped = sum(tr.get("packets_dropped", {}).values())
    unaccounted = tr["packets_sent"] - tr["packets_delivered"] - dropped - tr.get("in_flight", 0)
    sent_payloads = {(int(t.src), bytes(t.payload)) for t in bus["tx"]}
    copies = Counter((int(r.pid), int(r.dst)) for r in bus["rx"])
    unexpected = sum(1 for r in bus["rx"] if (int(r.src), bytes(r.payload)) not in sent_payloads
                     or r.pid >= tr["packets_sent"] or r.t < r.t_sent)
    rx_unique = len(copies)
    dup = sum(copies.values()) - rx_unique
    published = Counter(int(r.dst) for r in bus["rx"])
    excess = {}
    latest: dict[int, wire.Status] = {}
    for st in bus["status"]:
        latest[int(st.src)] = st
    for vid, st in latest.items():
        c = st.counters
        got = sum(n for k, n in c.items() if k in ("rx_tab", "rx_hb", "rx_epoch", "rx_join")
                  or k.startswith("rx_drop_") or k.startswith("adapter_drop_rx_"))
        if got > published.get(vid, 0):
            excess[vid] = got - published.get(vid, 0)
    lost = abs(unaccounted) + abs(tr["packets_delivered"] - rx_unique) \
        + abs(dup - tr.get("duplicates", dup))
    out = {"packets_sent": tr["packets_sent"], "packets_delivered": tr["packets_delivered"],
           "packets_dropped": dict(tr.get("packets_dropped", {})),
           "unaccounted": unaccounted, "rx_unique": rx_unique, "rx_copies": dup,
           "duplicates": tr.get("duplicates"), "unexpected": unexpected,
           "vehicle_excess": excess, "lost": lost}
    # a world that stopped itself at max_sim_s while the recorder lagged (load > cores)
    # takes the messages still queued in its session with it: the record's tail is missing
    t_rec = max((r.t for r in bus["rx"]), default=0.0)
    out["record_gap_s"] = max(0.0, float((world_report or {}).get("sim_s") or 0.0) - t_rec)
    out["ok"] = lost == 0 and unexpected == 0 and not excess
    return out


def liveness(s: sc.Scenario, t_complete: float | None, budget_s: float | None,
             t_heal: float | None = None) -> dict:
    heal = settle_time(s) if t_heal is None else max(settle_time(s), t_heal)
    budget = default_budget(s) if budget_s is None else float(budget_s)
    recover = None if t_complete is None else max(0.0, t_complete - heal)
    return {"t_heal_s": heal, "t_complete_s": t_complete, "recover_s": recover,
            "budget_s": budget, "ok": recover is not None and recover <= budget}


def evaluate(s: sc.Scenario, mcap: Path, world_report: dict | None, *,
             t_complete: float | None, budget_s: float | None = None,
             t_heal: float | None = None) -> dict:
    """``{"safety", "liveness", "accounting"}`` for summary.json (never raises on a
    missing or damaged recording: the problem is reported instead)."""
    try:
        bus = read_bus(Path(mcap))
    except Exception as e:  # noqa: BLE001 - a damaged file is a finding, not a crash
        err = f"cannot read {mcap}: {type(e).__name__}: {e}"
        return {"safety": {"ok": False, "error": err}, "accounting": {"ok": False, "error": err},
                "liveness": liveness(s, t_complete, budget_s, t_heal)}
    plans = plan_checks(bus["status"])
    contacts = contact_checks(world_report)
    safety = {**plans, **contacts}
    safety["ok"] = not (plans["plan_violations"] or plans["slot_violations"]
                        or contacts["contact_violations"])
    acc = accounting(bus, world_report)
    acc["bus_raw"] = {f"{k}:{r}": n for (k, r), n in sorted(bus["raw"].items())}
    acc["spoofed_status"] = bus["spoofed_status"]
    return {"safety": safety, "liveness": liveness(s, t_complete, budget_s, t_heal),
            "accounting": acc}
