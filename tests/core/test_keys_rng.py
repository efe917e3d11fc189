"""Keys round-trip; RNG streams are reproducible and independent per subsystem."""

import pytest

from shoal import keys, rng


def test_agent_keys_round_trip():
    for vid in (1, 7, 120):
        for kind in ("cmd", "sense", "tx", "rx", "status"):
            assert keys.parse_agent(keys.agent("r1", vid, kind)) == (vid, kind)
    assert keys.parse_agent("shoal/r1/world/truth") is None
    assert keys.parse_agent("shoal/r1/agent/x/cmd") is None
    assert keys.parse_agent("shoal/r1/agent/0/cmd") is None


@pytest.mark.parametrize("bad", ["", "a/b", "a*", "$x"])
def test_bad_run_names(bad):
    with pytest.raises(ValueError):
        keys.prefix(bad)


def test_streams_reproducible_and_independent():
    a = rng.stream(5, "channel").random(8)
    assert (a == rng.stream(5, "channel").random(8)).all()
    assert not (a == rng.stream(5, "camera").random(8)).all()
    assert not (a == rng.stream(6, "channel").random(8)).all()
    assert not (rng.stream(5, "camera", 1).random(4) == rng.stream(5, "camera", 2).random(4)).all()
