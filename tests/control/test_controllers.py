"""The controllers as make_controller builds them: each mode's controller, its first command,
and refusals."""

import pytest

import atpid
from atpid.control.controllers import ClosedController, ControlSettings, FixedController, MeasuredResponseController


def test_each_mode_gets_its_controller():
    plant = atpid.Plant(grain_mass=0.1)
    assert isinstance(atpid.make_controller("closed", plant), ClosedController)
    assert isinstance(atpid.make_controller("fixed", plant, height=0.3), FixedController)
    assert isinstance(atpid.make_controller("measured", plant), MeasuredResponseController)
    with pytest.raises(ValueError, match="control_mode='nope'"):
        atpid.make_controller("nope", plant)


def test_the_default_settings_are_the_closed_loops():
    """make_controller's default control is run_closed_loop's, so the two agree unless told."""
    plant = atpid.Plant(grain_mass=0.1)
    control = ControlSettings(duration=4.0)
    a = atpid.run_closed_loop(plant, atpid.make_controller("fixed", plant, height=0.3), amplitude=0.02, control=control)
    b = atpid.run_closed_loop(
        plant, atpid.make_controller("fixed", plant, control, height=0.3), amplitude=0.02, control=control
    )
    assert a.segment_amplitudes() == b.segment_amplitudes()
    assert a.settle_times() == a.settle_times(ControlSettings().settle_band)
