"""The engine's pass from a sweep's overrides to its rows: each point checked once where it
enters, and run as it was checked."""

from tests.pipelines.conftest import SMALL


def test_a_sweep_validates_each_point_once_and_its_worker_runs_the_checked_point(here, monkeypatch):
    """One validation per point, where it enters (the planner); the worker runs the spec and the
    plant it was given, without checking or building them again."""
    from atpid.operating_point import OperatingPoint

    counted = {"validate": 0, "build_plant": 0}
    for name in counted:
        original = getattr(OperatingPoint, name)

        def counting(self, _original=original, _name=name):
            counted[_name] += 1
            return _original(self)

        monkeypatch.setattr(OperatingPoint, name, counting)
    overrides = ["amplitude=0.02,0.03", "grain_mass=0.1,0.2", "control_mode=decision", "name=once", *SMALL]
    assert here(*overrides, "hydra/launcher=basic") == 0  # every point in this process
    rows = here.table("once")
    assert len(rows) == 4 and (rows.status == "ok").all()
    assert counted == {"validate": 4, "build_plant": 4}  # validate builds the plant: once a point
