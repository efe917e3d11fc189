"""Bad speed and reaction input: exit 2 naming the flag or the key; 'max' is accepted."""

import subprocess
import sys

import pytest

SHOAL = (sys.executable, "-m", "shoal.launch.cli")


@pytest.mark.parametrize("value", ["0", "-3", "abc", "inf", "nan"])
def test_a_bad_rtf_exits_2_naming_the_flag(value):
    r = subprocess.run([*SHOAL, "run", "paper-blender-6", "--rtf", value, "--dry-run"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--rtf" in r.stderr, r.stderr


def test_rtf_max_is_a_run_as_fast_as_the_slowest_allows():
    r = subprocess.run([*SHOAL, "run", "paper-blender-6", "--rtf", "max", "--dry-run"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "rtf max" in r.stdout, r.stderr


@pytest.mark.parametrize("key,value", [("vehicle.reaction_s", "0"),
                                       ("vehicle.reaction_s", "-0.1"),
                                       ("run.stall_grace_s", "0"), ("run.rtf", "fast")])
def test_a_bad_sync_key_exits_2_naming_it(key, value):
    r = subprocess.run([*SHOAL, "run", "paper-blender-6", "--set", f"{key}={value}",
                        "--dry-run"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and key in r.stderr, r.stderr
