"""The sweep's planner: every point's config as Hydra's own compose gives it, checked up front,
named within a file name's length, and counted before anything is composed."""

import pytest
from hydra.types import RunMode

from pipelines.engine.plan import MAX_POINTS, BadInput, Planner, job_config, job_name


def planner(loader, overrides):
    """The planner of a sweep, with the module's Hydra context (the composed config's cache kept)."""
    master = loader.load_configuration("config", overrides, run_mode=RunMode.MULTIRUN)
    params = [f"{k}={v}" for k, v in (master.hydra.sweeper.params or {}).items()]
    return Planner(master, loader), params, list(master.hydra.overrides.task)


CASES = {
    "leaf sweeps": ["amplitude=0.01,0.02", "grain_mass=0.1,0.3", "plant.max_height=40"],
    "group overrides": ["tuning=paper,cliff", "objective=robust,paper", "amplitude=0.01,0.05"],
    "an experiment's sweep": ["+experiment=smoke", "amplitude=0.02,0.03"],
    "cases as groups": ["+case=case_1,case_2,stand_1", "control_mode=model,measured"],
    "an interpolation of a swept key": [
        "amplitude=0.01,0.02",
        "+experiment=noise_follows_amplitude",
        "control_mode=measured",
    ],
    "hydra keys": ["amplitude=0.01,0.02", "hydra.job.chdir=false", "hydra.launcher.n_jobs=1", "name=x"],
    "lists and schedules": ["control.schedule=[],[[0.0,0.02],[1.5,0.01]]", "sensor.seed=1,2"],
}


@pytest.fixture(scope="module")
def own_configs(tmp_path_factory):
    """A user's config folder with an experiment whose value interpolates a swept key."""
    root = tmp_path_factory.mktemp("configs")
    (root / "experiment").mkdir()
    (root / "experiment" / "noise_follows_amplitude.yaml").write_text(
        "# @package _global_\nsensor:\n  noise_std: ${amplitude}\n"
    )
    return f"hydra.searchpath=[file://{root}]"


@pytest.mark.parametrize("case", CASES)
def test_every_point_is_the_config_hydra_composes(hydra_loader, own_configs, case):
    """The fast path (compose once per group combination, set the leaves) against Hydra's
    compose of each point from scratch, for every kind of override."""
    plan, params, task = planner(hydra_loader, [*CASES[case], own_configs])
    points = plan.points(params, task)
    assert len(points) >= 2
    for point in points:
        expected = job_config(hydra_loader.load_sweep_config(plan.master, list(point.overrides)))
        assert point.config == expected, point.overrides
    if case == "an interpolation of a swept key":  # the interpolation follows each point's value
        assert {p.config["sensor"]["noise_std"] for p in points} == {0.01, 0.02}
        assert plan.composed_by_hydra == len(points)  # taken the slow, exact way
    elif case == "leaf sweeps":
        assert plan.composed_by_hydra == 0 and len(plan.compositions) == 1


def test_values_are_typed_by_the_schema_and_one_config_is_one_point(hydra_loader):
    plan, params, task = planner(hydra_loader, ["amplitude=0.02,0.020,2e-2", "sim.max_steps=100000"])
    points = plan.points(params, task)
    assert len(points) == 1  # three spellings of one config
    assert isinstance(points[0].config["amplitude"], float) and points[0].config["sim"]["max_steps"] == 100000


@pytest.mark.parametrize(
    "overrides, shown",
    [
        (["grain_mass=0.1,1.5"], "grain_mass=1.5"),  # out of range, on the second point
        (["grain_mass=0.1,abc"], "grain_mass=abc"),  # a wrong type, found converting the leaf
        (["control_mode=model,foo"], "control_mode='foo'"),
        (["sim.rtol=1e-5,0"], "sim.rtol=0"),
        (["tuning=cliff,nope"], "nope"),  # a group option that does not exist
        (["amplitude=0.01", "amplitude=0.02"], "amplitude: given twice"),
        (["amplitude=interval(0.01,0.02)"], "interval sweep"),
    ],
)
def test_a_bad_point_is_named(hydra_loader, overrides, shown):
    plan, params, task = planner(hydra_loader, overrides)
    with pytest.raises(BadInput) as info:
        plan.points(params, task)
    assert shown in str(info.value) and "\n" not in str(info.value)


def test_the_first_bad_point_of_a_long_range_is_reported_at_once(hydra_loader):
    """10^4 points with a bad one early: it is found after checking a handful, not all."""
    plan, params, task = planner(hydra_loader, ["grain_mass=0.1,0.2,1.5", "amplitude=range(1,10001)"])
    with pytest.raises(BadInput, match="grain_mass=1.5|amplitude=1"):
        plan.points(params, task)
    assert len(plan.compositions) == 1


def test_a_huge_sweep_is_refused_before_anything_is_composed(hydra_loader):
    plan, params, task = planner(hydra_loader, ["amplitude=range(0,1000000)", "grain_mass=range(0,1000)"])
    with pytest.raises(BadInput, match=f"more than {MAX_POINTS:,}"):
        plan.points(params, task)
    assert not plan.compositions  # counted, not expanded: 10^9 points are never listed


def test_an_experiments_values_give_way_to_the_command_lines(hydra_loader):
    plan, params, task = planner(hydra_loader, ["+experiment=smoke", "amplitude=0.05"])
    points = plan.points(params, task)
    assert {p.config["amplitude"] for p in points} == {0.05} and len(points) == 4


def test_job_names_are_bounded_file_names():
    schedule = "control.schedule=[" + ",".join(f"[{t}.0,0.0{t % 9 + 1}]" for t in range(40)) + "]"
    name = job_name([schedule, "grain_mass=0.1", "name=x"], exclude=["name"])
    assert len(name) <= 120 and "/" not in name and "~" in name
    assert name != job_name([schedule.replace("0.01", "0.02"), "grain_mass=0.1"], exclude=["name"])
    assert job_name(["grain_mass=0.1", "+case=stand/1"], exclude=[]) == "+case=stand_1,grain_mass=0.1"
    assert job_name([], exclude=[]) == "default"
