"""The heap-indexed transmit queue behaves exactly as the simple list it replaced (a
reference copy below) on random sequences of put / replace / cancel / clear / pop."""

import itertools

from hypothesis import given, settings
from hypothesis import strategies as st

from shoal.vehicle.radio import CONTROL, DATA, GUARD, TxQueue, _Item


class RefQueue:
    def __init__(self, bitrate_bps):
        self.bitrate, self._items, self._order = float(bitrate_bps), [], itertools.count()
        self.free_at, self.cancelled = 0.0, 0

    def __len__(self):
        return len(self._items)

    def put(self, payload, prio=DATA, key=None, phase="", cancel=None):
        if key is not None:
            for it in self._items:
                if it.key == key:
                    it.payload, it.phase = payload, phase
                    it.cancel = cancel if it.cancel is not None else None
                    return
        self._items.append(_Item(prio, next(self._order), key, bytes(payload), phase, cancel))

    def has(self, key):
        return any(it.key == key for it in self._items)

    def clear(self, prio=None):
        self._items = [it for it in self._items if prio is not None and it.prio != prio]

    def pop_due(self, now):
        out = []
        while self._items and self.free_at <= now + 1e-9:
            it = min(self._items, key=lambda i: (i.prio, i.order))
            self._items.remove(it)
            if it.cancel is not None and it.cancel():
                self.cancelled += 1
                continue
            self.free_at = max(now, self.free_at) + GUARD * (8.0 * len(it.payload) / self.bitrate)
            out.append((it.payload, it.phase))
        return out


ops = st.lists(st.one_of(
    st.tuples(st.just("put"), st.binary(min_size=1, max_size=30), st.sampled_from([CONTROL, DATA]),
              st.sampled_from([None, "hb", ("tab", 1), ("tab", 2), "epoch"]),
              st.sampled_from([None, True, False])),
    st.tuples(st.just("clear"), st.sampled_from([None, CONTROL, DATA])),
    st.tuples(st.just("pop"), st.floats(0.0, 2.0)),
), max_size=80)


@settings(max_examples=300, deadline=None)
@given(ops)
def test_same_packets_in_the_same_order_as_the_reference(seq):
    a, b, now = TxQueue(500.0), RefQueue(500.0), 0.0
    for k, op in enumerate(seq):
        if op[0] == "put":
            _, payload, prio, key, cancel = op
            fn = None if cancel is None else (lambda c=cancel: c)
            a.put(payload, prio, key, f"p{k}", fn)
            b.put(payload, prio, key, f"p{k}", fn)
        elif op[0] == "clear":
            a.clear(op[1])
            b.clear(op[1])
        else:
            now += op[1]
            assert a.pop_due(now) == b.pop_due(now)
        assert len(a) == len(b) and a.free_at == b.free_at and a.cancelled == b.cancelled
        for key in ("hb", ("tab", 1), "epoch"):
            assert a.has(key) == b.has(key)
    assert a.pop_due(1e9) == b.pop_due(1e9)
