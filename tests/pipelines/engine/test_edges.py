"""Input at the edges: paths, repeated keys, schedules, results that mean nothing, the compile
cache. In this process, where the behaviour is the command line's."""

import math
import pickle

import pytest

import atpid
from atpid.control.controllers import ControlSettings
from atpid.operating_point import OperatingPoint, RunSettings, run_point
from tests.pipelines.conftest import command


@pytest.mark.parametrize(
    "argv, shown",
    [
        (["hydra.sweep.dir=/tmp/elsewhere", "-m"], "hydra.sweep.dir=/tmp/elsewhere: Hydra's output folders"),
        (["hydra.run.dir=../x"], "hydra.run.dir=../x: Hydra's output folders"),
        (["hydra.sweep.subdir=../../x", "-m"], "hydra.sweep.subdir"),
        (["hydra.output_subdir=/tmp"], "hydra.output_subdir"),
        (["hydra.job.chdir=true"], "hydra.job.chdir"),
        (["grain_mass=0.1", "grain_mass=0.2"], "grain_mass: given twice"),
        (["grain_mass=0.1,0.2", "grain_mass=0.3", "-m"], "grain_mass: given twice"),
        (["name=../../x"], "name='../../x'"),
        (["name=.", "-m"], "name='.'"),
        (["name=..", "-m"], "name='..'"),
        (["name=a/b"], "name='a/b'"),
        (["name=" + "x" * 101], "at most 100 characters"),
        (["grain_mass=0.1,0.2"], "needs -m"),
        (["grain_mass=0.1,,0.2", "-m"], "grain_mass=0.1,,0.2"),
        (["amplitude=range(a,b)", "-m"], "range(a,b)"),
        (["control.schedule=[[0,0.02],[99,0.01]]", "control.duration=15"], "control.schedule time 99"),
        (["control.schedule=[[0,0.02],[5,168]]"], "control.schedule amplitude 168 at t=5: must be in (0, 10] m"),
        (["control.schedule=[[0,0.02],[5,0.5]]"], "Eq. (15)"),  # model mode: the container would exceed 5 m
    ],
)
def test_refused_before_anything_is_written(tmp_path, monkeypatch, argv, shown):
    monkeypatch.chdir(tmp_path)
    code, said = command(*argv)
    assert code == 2 and shown in said and said.count("\n") == 1, said
    assert not (tmp_path / "data").exists()


def test_a_grammar_error_keeps_hydras_reason():
    _, problem = command("grain_mass=0.1,,0.2", "-m")
    assert "mismatched input" in problem or "extraneous input" in problem or "no viable" in problem, problem


def test_a_run_too_short_to_measure_is_refused_before_it_runs():
    with pytest.raises(ValueError, match=r"sim.duration=0.001: the steady amplitude is measured over the run's last 2"):
        run_point(OperatingPoint(control_mode="closed", run=RunSettings(duration=1e-3)))


def test_a_row_that_is_not_finite_is_failed_not_ok(monkeypatch):
    from atpid import operating_point
    from atpid.operating_point import PointResult

    nan = {"status": "ok", "message": None, "steady_amplitude": math.nan}
    monkeypatch.setattr(operating_point, "_dispatch", lambda *a: PointResult(dict(nan)))
    result = run_point(OperatingPoint(control_mode="closed"))
    assert result.status == "failed" and "steady_amplitude=nan: not a finite number" in result.row["message"]


def test_a_schedule_past_the_run_end_is_refused_in_the_api_too():
    """Refused where the settings are made, before any point or run can hold them."""
    with pytest.raises(ValueError, match="control.schedule time 9: at or after the run's end"):
        ControlSettings(duration=3.0, schedule=[[0, 0.02], [9, 0.01]])


def test_off_resonance_rows_say_so():
    plant = atpid.Plant()
    on = OperatingPoint().parameters(plant)
    off = OperatingPoint(frequency=1.2 * plant.resonance_hz).parameters(plant)
    assert on["at_resonance"] and not off["at_resonance"]


def test_a_corrupted_compile_cache_is_removed_and_rebuilt(monkeypatch, caplog):
    from pipelines.engine import warmup

    calls, cleared = [], []

    def compile_once_corrupt():
        calls.append(1)
        if len(calls) == 1:
            raise pickle.UnpicklingError("invalid load key, 'g'.")

    monkeypatch.setattr(atpid, "compile_kernels", compile_once_corrupt)
    monkeypatch.setattr(warmup, "clear_cache", lambda: cleared.append(1) or 27)
    assert math.isfinite(warmup.compile_kernels())
    assert len(calls) == 2 and cleared and "cache is unreadable (UnpicklingError); removed 27 files" in caplog.text


@pytest.mark.parametrize(
    "point, key",
    [
        (OperatingPoint(pca=atpid.PCASettings(cm_duration=1e8)), "pca.cm_duration=100000000.0"),
        (
            OperatingPoint(objective=atpid.ObjectiveSettings(window_periods=10**9)),
            "objective.window_periods=1000000000",
        ),
        (  # the key that made the run long is named, not its partner
            OperatingPoint(objective=atpid.ObjectiveSettings(transient_periods=10**9)),
            "objective.transient_periods=1000000000",
        ),
    ],
)
def test_the_decisions_runs_are_sized_up_front(point, key):
    with pytest.raises(ValueError, match=f"{key}.*GiB"):
        point.validate()


@pytest.mark.parametrize("height", [True, "0.3", None, math.nan, -1.0])
def test_a_height_schedule_takes_metres_only(height):
    with pytest.raises(ValueError, match="height="):
        atpid.HeightSchedule(height)


@pytest.mark.parametrize(
    "kw, key",
    [
        (dict(sensor=atpid.SensorSettings(rate=1.0)), "sensor.rate=1.0"),
        (dict(amplitude=10.0), "amplitude=10.0"),
    ],
)
def test_the_closed_loop_api_checks_as_the_command_line_does(kw, key):
    from atpid.control.controllers import MeasuredResponseController

    args = dict(amplitude=0.01, control=ControlSettings(duration=1.0)) | kw
    with pytest.raises(ValueError, match=key):
        atpid.run_closed_loop(atpid.Plant(grain_mass=0.2), MeasuredResponseController(ControlSettings()), **args)


@pytest.mark.parametrize(
    "row, named",
    [
        ({"steady_amplitude": 2.0}, "steady_amplitude=2 m: more than the base motion can drive"),
        ({"x_od": -5.0}, "x_od=-5 m: more than the base motion can drive"),
        ({"h_opt": 7.5}, "h_opt=7.5 m: outside the ceiling's travel [0.017, 5] m"),
        ({"h_opt": 0.3, "h_start": 0.001}, "h_start=0.001 m: outside the ceiling's travel"),
    ],
)
def test_an_ok_row_beyond_what_the_physics_allows_is_failed_with_the_column(monkeypatch, row, named):
    """Base motion of 0.02 m drives the beam to 0.445 m at most (its own damping alone); a
    larger response, or a height the ceiling cannot reach, is no measurement."""
    from atpid import operating_point
    from atpid.operating_point import PointResult

    monkeypatch.setattr(operating_point, "_dispatch", lambda *a: PointResult({"status": "ok", "message": None, **row}))
    result = run_point(OperatingPoint(amplitude=0.02, control_mode="closed"))
    assert result.status == "failed" and named in result.row["message"], result.row["message"]


def test_a_run_stopped_by_its_step_limit_says_which_key_to_raise_and_how_far():
    """Past the up-front check (400 steps cover 3 s at sim.max_step=0.01 s), the impacts take
    more: a failed row that names sim.max_steps, where the run stopped and the pace it ran at."""
    point = OperatingPoint(
        control_mode=atpid.ControlMode.FIXED,
        height=0.39,
        sim=atpid.SolverSettings(max_steps=400),
        run=RunSettings(duration=3.0),
    )
    row = run_point(point).row
    assert row["status"] == "failed"
    message = row["message"]
    assert (
        message.startswith("step limit reached: sim.max_steps=400 steps reached t = ")
        and "of sim.duration=3 s" in message
    )
    pace = float(message.split("(")[1].split(" steps/s")[0])
    assert 100 < pace < 2000  # the impacts' pace, about 400 a second here
    assert float(message.rsplit("about ", 1)[1]) > 400


def test_a_table_of_an_earlier_release_is_read_under_the_new_column_names(tmp_path):
    """h_pca (before) reads as h_start; a table that has both keeps its own h_start."""
    import pandas as pd

    from pipelines.engine.schema import RENAMED
    from pipelines.engine.store import read_table

    assert RENAMED == {"h_pca": "h_start"}
    pd.DataFrame({"point": ["a"], "h_pca": [0.39], "h_opt": [0.42]}).to_parquet(tmp_path / "old.parquet")
    old = read_table(tmp_path / "old.parquet")
    assert list(old.columns) == ["point", "h_start", "h_opt"] and old.h_start.iloc[0] == 0.39
    pd.DataFrame({"h_pca": [1.0], "h_start": [2.0]}).to_parquet(tmp_path / "both.parquet")
    assert read_table(tmp_path / "both.parquet").h_start.iloc[0] == 2.0
    result = atpid.optimise_height(atpid.Plant(), 0.02, atpid.DecisionSettings(pca=atpid.PCASettings(start="learned")))
    assert result.h_pca == result.h_start and "h_pca" not in result.to_row()  # the old name, read-only
