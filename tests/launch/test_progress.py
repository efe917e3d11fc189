"""The progress line: quiet off a terminal, redrawn in place on one, honest rtf."""

import io

import pytest

from shoal.launch.analysis.progress import Progress, format_line, format_phases


class FakeTTY(io.StringIO):
    def isatty(self):
        return True


def test_quiet_when_not_a_tty():
    out = io.StringIO()
    p = Progress(out)
    assert not p.enabled and not p.due(100.0)
    p.draw(100.0, "x")
    p.close()
    assert out.getvalue() == ""
    p.message("final")
    assert out.getvalue() == "final\n"


def test_redraws_one_line_on_a_tty():
    out = FakeTTY()
    p = Progress(out, interval_s=0.25)
    assert p.enabled and p.due(0.0)
    p.draw(0.0, "a long first line")
    assert not p.due(0.1) and p.due(0.3)
    p.draw(0.3, "short")
    p.message("note")
    p.draw(0.6, "again")
    p.close()
    text = out.getvalue()
    assert "\n" not in text.split("note")[0]  # progress lines never scroll
    assert "\rshort" + " " * (len("a long first line") - len("short")) in text
    assert text.endswith("again\n")


def test_rtf_is_sim_over_wall_in_a_window():
    p = Progress(io.StringIO())
    assert p.rtf(0.0, 0.0) is None
    for k in range(1, 40):
        r = p.rtf(0.5 * k, 10.0 * k)  # 20 sim s per wall s
    assert r == pytest.approx(20.0)
    for k in range(40, 60):  # it slows to 5x: the window forgets the past
        r = p.rtf(0.5 * k, 10.0 * 39 + 2.5 * (k - 39))
    assert r == pytest.approx(5.0)


def test_line_shows_time_rtf_phases_and_error():
    line = format_line(123.45, 19.8, {"transit": 2, "arrived": 3, "adwcc": 1}, (0.12, 0.3), 6)
    assert "t=   123.5 s" in line and "19.8x" in line
    assert "transit 2 adwcc 1 arrived 3" in line and "[6/6]" in line
    assert "err d 12% phi 30%" in line
    assert "err -" in format_line(0.0, None, {}, None, 6)
    assert format_phases({}) == "waiting"
    assert format_phases({"weird": 1, "scan": 2}) == "scan 2 weird 1"
