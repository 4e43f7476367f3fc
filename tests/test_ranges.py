"""Every number's range, declared once: what a range accepts, how it says what it refuses, and
that unusual values are warned about once."""

import logging

import pytest

from atpid.ranges import RANGES, Range, check


def test_a_range_says_its_bounds_as_the_messages_do():
    assert Range("x", "m", 0.0, 1.0).describe() == "in (0, 1] m"
    assert Range("x", "", 0.0, None, low_open=False, integer=True).describe() == "an integer >= 0"
    assert Range("x", "Hz", None, None).describe() == "any finite number Hz"


@pytest.mark.parametrize("value", [0.0, -1.0, 1.5, float("nan"), float("inf"), True, "0.5", 2**1100])
def test_a_value_outside_the_range_or_of_the_wrong_kind_is_refused_naming_the_key(value):
    with pytest.raises(ValueError, match=r"^grain_mass="):
        check("grain_mass", value)


def test_every_declared_range_accepts_its_usual_span():
    for key, declared in RANGES.items():
        if declared.usual is None:
            continue
        lo, hi = declared.usual
        for value in (lo, hi):
            value = int(value) if declared.integer else value
            if declared.inside(value):
                assert check(key, value) == value, key


def test_an_unusual_value_is_warned_about_once(caplog):
    with caplog.at_level(logging.WARNING, logger="atpid"):
        check("sim.duration", 0.25)
        check("sim.duration", 0.25)
    assert caplog.text.count("sim.duration=0.25: accepted, but unusual") == 1
