"""The launcher's subscriptions: which keys the recorder listens on (and why exact keys)."""

from __future__ import annotations

from shoal import keys, wire

#: message types only the world publishes (the recorder reports how many it has)
WORLD_MESSAGES = (wire.Sense, wire.Rx, wire.Clock, wire.Truth, wire.Event)


def bus_keys(run: str, count: int) -> list[str]:
    """The recorder's subscriptions: the exact keys each publisher's ACL rules name.

    A publisher learns that someone listens only from subscriber declarations its ACL
    lets through; a router rule naming ``agent/i/status`` hides a ``shoal/RUN/**``
    subscriber from vehicle i, whose declared publisher then sends nothing after its
    first sample.  Subscribing to the exact keys (and the world's own wildcards) keeps
    the recorder visible to every publisher; a catch-all ``**`` subscriber records
    anything else (samples on these keys are skipped there, so none is recorded twice).
    """
    out = [f"{keys.prefix(run)}/world/**", keys.agent_wildcard(run, "sense"),
           keys.agent_wildcard(run, "rx"), keys.ctl(run)]
    for i in range(1, count + 1):
        out += [keys.agent(run, i, k) for k in keys.AGENT_KINDS_OUT]
    return out


def is_bus_key(run: str, count: int, key: str) -> bool:
    """True if ``key`` is delivered by one of :func:`bus_keys`' subscriptions."""
    p = keys.prefix(run)
    if key == keys.ctl(run) or key.startswith(f"{p}/world/"):
        return True
    parsed = keys.parse_agent(key)
    return parsed is not None and key.startswith(p + "/") and (
        parsed[1] in keys.AGENT_KINDS_IN or int(parsed[0]) <= count)
