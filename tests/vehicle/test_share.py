"""The sharing state of one epoch: completion, first-version-wins, and the agreement gate."""

import itertools

import numpy as np

from shoal.vehicle import acoustic as ac
from shoal.vehicle.share import Sharing, digest_of

ROSTER = (1, 2, 3, 4)
EPOCH = (0, 0)


def tables(seed: int) -> dict[int, list]:
    rng = np.random.default_rng(seed)
    return {v: [(j, *map(float, rng.uniform(-5, 5, 2))) for j in ROSTER if j != v]
            for v in ROSTER}


def frags(epoch, origin, ents, max_bytes=40):
    return [ac.decode(f) for f in ac.encode_table(epoch, origin, sorted(ents), max_bytes)]


def hb(sh: Sharing, digest=None) -> ac.Heartbeat:
    n = len(sh.roster)
    return ac.Heartbeat(sh.epoch, "share", False, sh.digest if digest is None else digest, n,
                        sh.have_bits(), sh.agree_bits())


def full(me: int, tabs, order_seed: int = 0) -> Sharing:
    sh = Sharing(EPOCH, ROSTER, me)
    sh.set_own(tabs[me])
    fs = [f for v in ROSTER if v != me for f in frags(EPOCH, v, tabs[v])]
    np.random.default_rng(order_seed).shuffle(fs)
    for f in fs + fs[:3]:  # duplicates too
        sh.add_fragment(f)
    return sh


def test_digest_is_independent_of_arrival_order_and_duplicates():
    tabs = tables(1)
    digests = {full(me, tabs, s).digest for me in ROSTER for s in range(5)}
    assert len(digests) == 1 and None not in digests


def test_digest_changes_with_any_table_epoch_or_roster():
    tabs = tables(2)
    q = {v: tuple(sorted((j, ac.quantise(x), ac.quantise(y)) for j, x, y in t))
         for v, t in tabs.items()}
    base = digest_of(EPOCH, ROSTER, q)
    moved = dict(q)
    moved[3] = ((q[3][0][0], q[3][0][1] + 0.01, q[3][0][2]),) + q[3][1:]
    assert digest_of(EPOCH, ROSTER, moved) != base
    assert digest_of((1, 1), ROSTER, q) != base


def test_agreement_needs_every_table_and_every_members_digest():
    tabs = tables(3)
    subs = {v: full(v, tabs) for v in ROSTER}
    me = subs[1]
    assert not me.agreed()  # only its own announcement so far
    for v in (2, 3):
        me.on_heartbeat(v, hb(subs[v]))
    assert not me.agreed()
    me.on_heartbeat(4, hb(subs[4]))
    assert me.agreed()


def test_agreement_by_gossip_of_agree_bitmaps():
    tabs = tables(4)
    subs = {v: full(v, tabs) for v in ROSTER}
    # 2 hears 3 and 4; 1 hears only 2: 2's agree bitmap vouches for 3 and 4
    for v in (3, 4, 1):
        subs[2].on_heartbeat(v, hb(subs[v]))
    assert subs[2].agreed()
    assert not subs[1].agreed()
    subs[1].on_heartbeat(2, hb(subs[2]))
    assert subs[1].agreed()


def test_a_second_version_of_a_table_never_replaces_the_first():
    tabs = tables(5)
    a = full(1, tabs)
    other = [(j, x + 1.0, y) for j, x, y in tabs[3]]
    for f in frags(EPOCH, 3, other):
        assert not a.add_fragment(f)
    assert a.tables[3] == tuple(sorted((j, ac.quantise(x), ac.quantise(y)) for j, x, y in tabs[3]))


def test_different_sets_never_agree_and_are_a_conflict():
    """Safety at the unit level: vehicles holding different sets never both pass the gate,
    whatever heartbeats they exchange."""
    tabs = tables(6)
    alt = dict(tabs)
    alt[4] = [(j, x + 0.5, y) for j, x, y in tabs[4]]
    x, y = full(1, tabs), full(2, alt)
    assert x.digest != y.digest
    others = {v: full(v, tabs) for v in (3, 4)}
    for _ in range(2):
        for a, b in itertools.permutations([x, y, *others.values()], 2):
            b.on_heartbeat(a.me, hb(a))
    assert not (x.agreed() and y.agreed())
    assert not y.agreed()
    assert x.conflict() and y.conflict()


def test_fragments_of_other_epochs_or_non_members_are_ignored():
    sh = Sharing(EPOCH, ROSTER, 1)
    assert not any(sh.add_fragment(f) for f in frags((1, 1), 2, [(1, 1.0, 1.0)]))
    assert not any(sh.add_fragment(f) for f in frags(EPOCH, 9, [(1, 1.0, 1.0)]))
    assert sh.tables == {}


def test_lacking_lists_tables_the_peer_misses():
    tabs = tables(7)
    a = full(1, tabs)
    b = Sharing(EPOCH, ROSTER, 2)
    b.set_own(tabs[2])
    assert sorted(a.lacking(hb(b, digest=0))) == [1, 3, 4]


def test_digest_is_blake2b_of_the_documented_byte_layout():
    """The digest packs, per origin, (origin, count) then each sorted entry as (id, x cm,
    y cm): checked against a reference that packs one field group at a time."""
    import hashlib
    import struct

    def reference(epoch, roster, tables):
        h = hashlib.blake2b(digest_size=8)
        h.update(struct.pack("<HH", *epoch))
        h.update(struct.pack(f"<{len(roster)}H", *roster))
        for origin in roster:
            ents = sorted(tables[origin])
            h.update(struct.pack("<HH", origin, len(ents)))
            for j, x, y in ents:
                h.update(struct.pack("<Hhh", j, round(x * 100), round(y * 100)))
        return int.from_bytes(h.digest()[:4], "little") or 1

    rng = np.random.default_rng(1)
    for _ in range(200):
        roster = list(range(1, int(rng.integers(1, 30)) + 1))
        tables = {o: tuple((int(rng.integers(1, 60)), float(rng.uniform(-300, 300)),
                            float(np.round(rng.uniform(-300, 300), 2)))
                           for _ in range(int(rng.integers(0, 15)))) for o in roster}
        assert digest_of((3, 1), roster, tables) == reference((3, 1), roster, tables)
