"""The scenario's sections (docs/scenarios.md): strict msgspec structs with defaults.

:class:`shoal.scenario.Scenario` is made of these; :mod:`shoal.scenario` validates a raw
table into them (naming the key at fault) and re-exports every name here, so
``shoal.scenario.Strategy`` and the like keep working.  Pure data: no IO.
"""

from typing import Annotated, Any, Literal

import msgspec

Pos = Annotated[float, msgspec.Meta(gt=0.0, le=1e9)]
NonNeg = Annotated[float, msgspec.Meta(ge=0.0, le=1e9)]
Prob = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
Coord = Annotated[float, msgspec.Meta(ge=-1e6, le=1e6)]
Angle = Annotated[float, msgspec.Meta(ge=-720.0, le=720.0)]
XY = tuple[Coord, Coord]

CONTROLLERS = ("hybrid", "consensus")
ASSIGNMENTS = ("tolc", "tolc-uncross", "hungarian", "capt", "bottleneck")
FAULT_KINDS = (
    "kill", "restart", "pause", "partition", "loss", "delay", "duplicate", "reorder",
    "swizzle", "blackout", "misread", "compass-bias", "world-restart",
)


class _S(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    pass


class Spawn(_S):
    area: tuple[XY, XY]
    min_separation: NonNeg = 1.5
    max_tries: Annotated[int, msgspec.Meta(ge=1, le=1_000_000)] = 2000

    def __post_init__(self):
        (x0, y0), (x1, y1) = self.area
        if not (x1 > x0 and y1 > y0):
            raise ValueError("area must be [[xmin, ymin], [xmax, ymax]] with max > min")


class Swarm(_S):
    count: Annotated[int, msgspec.Meta(ge=1, le=100_000)]
    positions: tuple[tuple[Coord, Coord, Angle], ...] | None = None
    spawn: Spawn | None = None

    def __post_init__(self):
        if self.positions is None and self.spawn is None:
            raise ValueError("give either positions or spawn")
        if self.positions is not None and self.spawn is not None:
            raise ValueError("give positions or spawn, not both")
        if self.positions is not None and len(self.positions) != self.count:
            raise ValueError(f"positions has {len(self.positions)} entries, count is {self.count}")


#: a plugin name (docs/plugins.md): built in, an entry point, or "package.module:attr"
PluginName = Annotated[str, msgspec.Meta(min_length=1, max_length=256)]


class Pattern(_S):
    #: "pyramid" (the paper's) or a pattern plugin (shoal.plugins, docs/plugins.md)
    kind: PluginName = "pyramid"
    d_e: Pos = 3.5
    phi_e_deg: Annotated[float, msgspec.Meta(gt=0.0, lt=90.0)] = 30.0


class Strategy(_S):
    #: the named set of switches below (:data:`PROFILES`, docs/parameters.md "Profiles"),
    #: applied by :func:`from_dict` to every switch the scenario leaves out: "shoal" = the
    #: defaults written here; "paper" = every switch at the paper's reading.  A switch set
    #: explicitly wins over the profile.
    profile: Literal["paper", "shoal"] = "shoal"
    #: "hybrid" | "consensus", or a controller plugin (shoal.plugins, docs/plugins.md)
    controller: PluginName = "hybrid"
    #: "tolc" | "tolc-uncross" | "hungarian" | "capt" | "bottleneck", or an assigner plugin
    assignment: PluginName = "tolc"
    #: ADWCC stopping threshold as a fraction of d_e (Alg. 2 eps_tr)
    eps_tr_frac: Annotated[float, msgspec.Meta(gt=0.0, le=1.0)] = 0.05
    #: "paper": stop when the damped step |e_i| < eps_tr; "bounded": stop when the
    #: undamped mean neighbour error is below eps_tr as well (docs/adwcc.md); "mean":
    #: bounded, or the mean of the last loops' estimates below eps_tr (docs/performance.md)
    stop_rule: Literal["paper", "bounded", "mean"] = "mean"
    q: Annotated[float, msgspec.Meta(ge=1.0, le=1e6)] = 1.0
    c: Annotated[float, msgspec.Meta(ge=1.0, le=1e6)] = 1.0
    #: an obstacle closer than this along the path means "hampered" (m)
    clearance_m: NonNeg = 1.0
    max_loops: Annotated[int, msgspec.Meta(ge=1, le=100_000)] = 200
    #: a peer silent for this long is declared lost (s of sim time)
    heartbeat_s: Pos = 10.0
    lost_after_s: Pos = 60.0
    #: ADWCC beta (eq. 7): "paper" = x in metres as printed (steps stall beyond ~1.6 d_e);
    #: "cosine" = x = |cos(e_ij, e_hat)|, scale-free (docs/adwcc.md); pass to adwcc.update.
    #: Default "cosine": with "paper" hampered vehicles crawl (docs/performance.md)
    beta: Literal["paper", "cosine"] = "cosine"
    #: a hampered vehicle: "adwcc" = Alg. 2 loops from where it stopped (the paper);
    #: "detour" = around the obstacle, on along the leg, ADWCC near the goal (docs/performance.md)
    hampered: Literal["adwcc", "detour"] = "detour"
    #: frames of each ADWCC / consensus loop: "full" = 24 (Alg. 2 lines 4-6); "sector" = only
    #: where the plan expects neighbours, full scan if too few seen (docs/performance.md)
    loop_scan: Literal["full", "sector"] = "sector"
    #: step of a loop: "adwcc" = eq. 6 (beta <= 0.5 damps it); "estimate" = the undamped
    #: error estimate while it exceeds FAR_EPS x eps_tr, eq. 6 nearer (docs/performance.md)
    step: Literal["adwcc", "estimate"] = "estimate"
    #: "adwcc": unhampered vehicles too run ADWCC loops once all legs should be over
    #: (corrects the movement error of dead reckoning; docs/performance.md); "none": paper
    settle: Literal["none", "adwcc"] = "adwcc"
    #: "reject": a loop leaves out neighbours whose error vector is far from the others'
    #: median (still moving, misread); "keep": all, as eq. 6 (docs/performance.md)
    outliers: Literal["keep", "reject"] = "reject"
    #: a loop's scan: "stop" = turn, stop, frame at each heading (Alg. 2); "sweep" = frames
    #: while turning through them (docs/performance.md)
    scan_motion: Literal["stop", "sweep"] = "sweep"
    #: "share": the tables carry the rock points each scan saw and the plan chooses the
    #: pattern's pose (turn + shift) that keeps every slot off them (shoal.vehicle.posing,
    #: issue #14); "shift": the same tables, eq. 5's pose moved by the least translation
    #: only (before #14, shoal.vehicle.rocks); "none": sightings only (paper)
    rocks: Literal["share", "shift", "none"] = "share"
    #: the consensus baseline's end: "formation" = a vehicle that meets its stop test
    #: reports arrived but re-checks, and loops again while its estimate is off (the run ends
    #: when every vehicle's latest check is within eps_tr: a formation-wide stop, fair to
    #: compare with the hybrid); "early" = the first stop ends it (shoal before #15)
    consensus_stop: Literal["formation", "early"] = "formation"
    #: heartbeats while sharing (shoal.vehicle.pace): "duty" = at most one per 2.5 medium
    #: costs of one (under TDMA: one per 2.6 frames); "slot" = under TDMA one may go in
    #: every own slot, and a packet that fits the rest of the slot goes ahead (docs/performance.md)
    share_pace: Literal["duty", "slot"] = "slot"
    #: the gate to planning (shoal.vehicle.pace.may_commit): "agreed" = every table held and
    #: every member known to announce the same digest; "complete" = every table held (the
    #: announcements go on while moving; a conflict still opens a new epoch).  "complete"
    #: spreads the plans over the sharing tail: safe with settle_wait = "heard" only (with
    #: "own" swarm-21 settled on neighbours not yet moved, 36-76 % distance errors;
    #: docs/performance.md "#16").  An epoch that ends before the agreement after early
    #: plans needs early_abandon = "return" (without it the shipped reef-dense-21 did not
    #: converge: an early mover broke the camera graph the next epoch scanned, and five
    #: members were left unplaced).  "agreed" stays the default: with "complete" + "heard"
    #: the clutter bench had a few more pairs out of bounds and two other hull contacts
    #: (docs/performance.md "#16, Third round")
    commit: Literal["agreed", "complete"] = "agreed"
    #: what a queued heartbeat says under TDMA (shoal.vehicle.heartbeats): "queued" = the
    #: state when it was queued; "sent" = the state when it goes on the air, and one is kept
    #: queued (it waits up to a frame for the own slot: a stale heartbeat asked for tables
    #: that had come meanwhile)
    hb_content: Literal["queued", "sent"] = "sent"
    #: under TDMA (shoal.vehicle.pace.pair_bytes): "one" = a heartbeat and a table fragment
    #: go as one HBTAB packet (tables cut into the fewest fragments, evenly, so most fit
    #: beside a heartbeat), so a slot carries both a NACK and a table or repair; "apart":
    #: one packet each (the default: with "one" paper-blender-6 seed 1 with a kill, a pause
    #: and a restart ended with the restarted vehicle unplaced, tests/sync/test_modes.py)
    hb_tab: Literal["apart", "one"] = "apart"
    #: a vehicle that moved on a plan made before it saw its epoch's agreement (commit =
    #: "complete") when that epoch ends before it sees it: "return" = back along its moves to
    #: where it scanned, then the rescan (the next epoch scans from where the agreed gate
    #: would have left the swarm); "stay" = rescan where it is (before; the paper never
    #: plans early).  shoal.vehicle.retrace, docs/performance.md "#16"
    early_abandon: Literal["stay", "return"] = "return"
    #: the settle wait before an unhampered vehicle's ADWCC loops (shoal.vehicle.legclock):
    #: "own" = the near members' longest leg counted from the own plan; "heard" = each near
    #: member's leg counted from its plan as its heartbeats say (they carry the plan's
    #: age), over for a member heard past its leg; "done" = as "heard", or once
    #: SETTLE_QUORUM near members are heard past their legs, and the loops then count only
    #: the members heard past their legs (docs/performance.md "#16")
    settle_wait: Literal["own", "heard", "done"] = "own"
    #: a leg: "dead-reckoned" = the planned vector by odometry (Strategy 1 (1)); "closed" =
    #: members heard past their legs and seen on the way correct the end of the leg by one
    #: short move (shoal.vehicle.closedloop, docs/performance.md "#16")
    transit: Literal["dead-reckoned", "closed"] = "dead-reckoned"
    #: legs that meet (issue #14, shoal.vehicle.rightofway): "priority" = a schedule from the
    #: plan (an order, start delays, side steps) that provably ends, the reactive give-way
    #: under it; "give_way" = the reactive give-way alone (before #14; the paper has neither)
    crossing: Literal["give_way", "priority"] = "priority"
    #: a loop that ends "slot blocked" (shoal.vehicle.blocked): "replan" = it reports the
    #: slot (a rock point in its next table) and asks for a new epoch, once; "stay": it
    #: stays by the rock (before #14, the paper; the default: a re-plan costs a whole epoch,
    #: measured slower on the cluttered families, docs/clutter.md)
    blocked_slot: Literal["stay", "replan"] = "stay"
    #: a transit stopped on a leg of its route around known rocks (shoal.vehicle.routes):
    #: "replan" = go round what it saw towards the waypoint and plan the route again from
    #: there; "once" = hand over to the detour towards the slot, the route dropped (the
    #: rule of #14, which on a grid of rocks led straight into the rocks the route avoided)
    routes: Literal["replan", "once"] = "replan"
    #: a loop that keeps escaping without getting nearer (shoal.vehicle.loop): "stop" =
    #: after ESCAPE_BUDGET escapes with no new best error it stops where it is and calls
    #: the slot unreachable (as a blocked slot); "loop": it goes on to max_loops (before;
    #: grid-21 seed 4 looped 115 times, 29 escapes, to the end of the run)
    unreachable: Literal["loop", "stop"] = "stop"


class Run(_S):
    #: real-time factor: a cap on sim seconds per wall second with processes (the world also
    #: waits for its slowest vehicle, docs/sync.md); "max": as fast as the slowest allows
    rtf: Pos | Literal["max"] = 20.0
    max_sim_s: Pos = 1800.0
    #: wall seconds a vehicle may keep the world waiting *silent* (no Ack, no Busy) before
    #: it is declared stalled and the world goes on without it (docs/sync.md)
    stall_grace_s: Pos = 10.0
    #: wall seconds a vehicle that says it is busy (``Busy``, docs/sync.md "Hangs") may
    #: keep the world waiting for one answer before it is declared stalled all the same
    busy_limit_s: Pos = 600.0
    #: "barrier": the world waits for its slowest vehicle (docs/sync.md); "none": it waits
    #: for nobody, paced by the wall clock alone (results then depend on the machine)
    sync: Literal["barrier", "none"] = "barrier"


class World(_S):
    dt: Annotated[float, msgspec.Meta(gt=0.0, le=1.0)] = 0.05
    arena: tuple[XY, XY] = ((-100.0, -100.0), (100.0, 100.0))
    current: XY = (0.0, 0.0)
    truth_hz: Annotated[float, msgspec.Meta(ge=2.0, le=1000.0)] = 5.0
    sense_hz: Annotated[float, msgspec.Meta(gt=0.0, le=1000.0)] = 5.0

    def __post_init__(self):
        (x0, y0), (x1, y1) = self.arena
        if not (x1 > x0 and y1 > y0):
            raise ValueError("arena must be [[xmin, ymin], [xmax, ymax]] with max > min")


class Vehicle(_S):
    """CISCREA-like hull (docs/parameters.md)."""

    length_m: Pos = 0.55
    width_m: Pos = 0.45
    mass_kg: Pos = 15.0
    max_speed: Pos = 0.5
    yaw_rate_deg_s: Pos = 30.0
    drag_linear: NonNeg = 5.0
    drag_quadratic: NonNeg = 20.0
    blocked_after_s: Pos = 3.0
    #: sim seconds from a vehicle's inputs to its actions taking effect in the world (the
    #: barrier's lookahead, docs/sync.md); the same in-process and with processes
    reaction_s: Pos = 0.05


class Camera(_S):
    mode: Literal["geometric", "rendered"] = "geometric"
    hfov_deg: Annotated[float, msgspec.Meta(gt=0.0, lt=180.0)] = 60.0
    range_m: Pos = 7.0
    min_range_m: NonNeg = 0.2
    #: detection probability is 1 up to this fraction of range_m, then falls linearly
    #: to p_at_range at range_m
    falloff_start: Prob = 0.6
    p_at_range: Prob = 0.5
    dropout: Prob = 0.1
    frame_interval_s: NonNeg = 0.2
    latency_s: NonNeg = 0.1
    width_px: Annotated[int, msgspec.Meta(ge=16, le=8192)] = 640
    height_px: Annotated[int, msgspec.Meta(ge=16, le=8192)] = 480
    misread_p: Prob = 0.0
    obstacle_rays: Annotated[int, msgspec.Meta(ge=1, le=1024)] = 31


#: modem presets (docs/channel.md cites the figures): the keys they fill unless set
PRESETS: dict[str, dict[str, Any]] = {
    "default": {"bitrate_bps": 500.0, "max_packet_bytes": 64, "range_m": 100.0, "loss": 0.2},
    "micromodem-psk1": {"bitrate_bps": 490.0, "max_packet_bytes": 32, "range_m": 2000.0,
                        "loss": 0.2},
    "nanomodem": {"bitrate_bps": 640.0, "max_packet_bytes": 64, "range_m": 2000.0,
                  "loss": 0.2},
    "m64": {"bitrate_bps": 64.0, "max_packet_bytes": 64, "range_m": 200.0, "loss": 0.2},
}
MACS = ("auto", "none", "aloha", "csma", "tdma")
COLLISIONS = ("overlap", "capture", "none")


class Channel(_S):
    #: fills bitrate_bps, max_packet_bytes, range_m and loss where they are not given
    preset: Literal["default", "micromodem-psk1", "nanomodem", "m64"] = "default"
    bitrate_bps: Pos = 500.0
    max_packet_bytes: Annotated[int, msgspec.Meta(ge=8, le=4096)] = 64
    sound_speed_mps: Pos = 1500.0
    loss: Prob = 0.2
    #: extra loss probability per 100 m of range
    loss_per_100m: Prob = 0.0
    range_m: Pos = 100.0
    duplicate_p: Prob = 0.0
    reorder_p: Prob = 0.0
    reorder_delay_s: NonNeg = 2.0
    queue_limit: Annotated[int, msgspec.Meta(ge=1, le=100_000)] = 64
    #: the shared medium (docs/channel.md): arrivals overlapping at a receiver destroy each
    #: other ("overlap"), or the stronger survives by capture_db ("capture"); "none": every
    #: modem has the water to itself (no medium model at all, half_duplex included)
    collisions: Literal["overlap", "capture", "none"] = "overlap"
    #: a modem hears nothing while it transmits
    half_duplex: bool = True
    capture_db: NonNeg = 6.0
    #: when a vehicle may transmit (shoal.vehicle.mac): "none" when its queue says, "aloha"
    #: after a random backoff, "csma" after the carrier at its modem is clear, "tdma" in its
    #: slot (ids in order); "auto": "tdma" with a shared medium, "none" with collisions "none"
    mac: Literal["auto", "none", "aloha", "csma", "tdma"] = "auto"
    #: TDMA slot (s); 0 = one packet's airtime + range_m / sound_speed_mps + one world step
    tdma_slot_s: NonNeg = 0.0


class Noise(_S):
    compass_deg: NonNeg = 2.0
    compass_bias_deg: Angle = 0.0
    #: "paper": delta_img uniform within +-img_frac of d_e (range) and phi_e (bearing);
    #: "pixel": pinhole pixel noise turned into range and bearing
    image: Literal["paper", "pixel"] = "paper"
    img_frac: Annotated[float, msgspec.Meta(ge=0.0, le=0.5)] = 0.1
    pixel_px: NonNeg = 1.0
    #: "paper": per leg, a distance error uniform within +-move_frac x d_e and a heading
    #: error uniform within +-move_frac x phi_e (the paper's delta_move, literally);
    #: "relative": the leg's length x U(1 - move_frac, 1 + move_frac), no heading error
    #: (called "paper" before #15); "physical": speed-scale error and heading bias per
    #: hull.  Left out, the profile picks it (docs/parameters.md)
    move: Literal["paper", "relative", "physical"] = "relative"
    move_frac: Annotated[float, msgspec.Meta(ge=0.0, le=0.5)] = 0.1
    speed_scale_sd: Annotated[float, msgspec.Meta(ge=0.0, le=0.5)] = 0.05
    heading_bias_deg: Angle = 0.0
    odom_frac: Annotated[float, msgspec.Meta(ge=0.0, le=0.5)] = 0.02


class Circle(_S):
    center: XY
    radius: Pos


class Obstacle(_S):
    circle: Circle | None = None
    polygon: tuple[XY, ...] | None = None

    def __post_init__(self):
        if (self.circle is None) == (self.polygon is None):
            raise ValueError("an obstacle is exactly one of circle or polygon")
        if self.polygon is not None and len(self.polygon) < 3:
            raise ValueError("a polygon needs at least 3 points")


class Fault(_S):
    at_s: NonNeg
    kind: Literal[
        "kill", "restart", "pause", "partition", "loss", "delay", "duplicate", "reorder",
        "swizzle", "blackout", "misread", "compass-bias", "world-restart",
    ]
    vehicle: Annotated[int, msgspec.Meta(ge=1)] | None = None
    duration_s: NonNeg | None = None
    groups: tuple[tuple[Annotated[int, msgspec.Meta(ge=1)], ...], ...] | None = None
    one_way: bool = False
    value: Annotated[float, msgspec.Meta(ge=-1e6, le=1e6)] | None = None

    def __post_init__(self):
        if self.kind in ("kill", "restart", "pause", "blackout", "misread", "compass-bias") \
                and self.vehicle is None:
            raise ValueError(f"fault '{self.kind}' needs 'vehicle'")
        if self.kind in ("pause", "partition", "loss", "delay", "duplicate", "reorder",
                         "swizzle", "blackout") and self.duration_s is None:
            raise ValueError(f"fault '{self.kind}' needs 'duration_s'")
        if self.kind == "partition" and not self.groups:
            raise ValueError("fault 'partition' needs 'groups'")
        if self.kind in ("loss", "duplicate", "reorder", "misread") and self.value is not None \
                and not 0.0 <= self.value <= 1.0:
            raise ValueError(f"fault '{self.kind}' value is a probability in [0, 1]")
