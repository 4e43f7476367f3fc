"""The sweep's planner: every point's config as Hydra's own compose gives it, checked up front,
named within a file name's length, and counted before anything is composed."""

import hashlib
import json
from dataclasses import replace

import pytest
from hydra.types import RunMode

from atpid.control.closed_loop import SensorSettings
from atpid.learned.predictor import file_digest, shipped_digest
from atpid.operating_point import CHECKED_ALONE, ControlMode, OperatingPoint
from pipelines.engine.config import checked_point
from pipelines.engine.plan import MAX_POINTS, BadInput, Planner, job_config, job_name
from pipelines.engine.provenance import RECORD_UNKEYED, UNKEYED, config_hash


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


# --- checked per distinct value ---------------------------------------------------------------


def keyed_text(config: dict) -> str:
    """The rule a point's key follows, written out on its own: the config less what changes no
    result (how it is watched, the predictor's path), with the predictor file's digest under a
    learned start, as sorted JSON."""
    data = {k: v for k, v in config.items() if k not in ("hydra", *(u for u in UNKEYED if "." not in u))}
    data["record"] = {k: v for k, v in data["record"].items() if k not in RECORD_UNKEYED}
    data["pca"] = {k: v for k, v in data["pca"].items() if k != "predictor"}
    if config["pca"]["start"] == "learned":
        path = config["pca"].get("predictor")
        data["predictor"] = shipped_digest() if path is None else file_digest(path)
    return json.dumps(data, sort_keys=True, default=str)


@pytest.mark.parametrize(
    "overrides",
    [
        ["sensor.seed=range(0,40)", "control_mode=decision"],  # derived from the point before
        ["amplitude=0.01,0.02", "pca.start=pca,learned", "record.mode=file,live", "record.rate=100,200"],
        ["control.schedule=[],[[0.0,0.02],[1.5,0.01]]", "sensor.noise_std=0,1e-3", "figures=[]"],
    ],
)
def test_a_points_key_is_the_hash_of_its_keyed_config(hydra_loader, overrides):
    """Made section by section, the key is still the SHA-256 of the whole keyed config's JSON."""
    plan, params, task = planner(hydra_loader, overrides)
    points = plan.points(params, task)
    for point in points:
        expected = hashlib.sha256(keyed_text(point.config).encode()).hexdigest()[:16]
        assert point.key == expected == config_hash(point.config), point.overrides
    assert len({p.key for p in points}) == len({keyed_text(p.config) for p in points}) > 1


def counting_validate(monkeypatch) -> list:
    calls = []
    original = OperatingPoint.validate

    def counting(self):
        calls.append(self)
        return original(self)

    monkeypatch.setattr(OperatingPoint, "validate", counting)
    return calls


def test_a_seed_sweep_is_validated_once_and_each_seed_checked_alone(hydra_loader, monkeypatch):
    calls = counting_validate(monkeypatch)
    plan, params, task = planner(hydra_loader, ["sensor.seed=range(0,300)", "control_mode=measured"])
    points = plan.points(params, task)
    assert len(calls) == 1 and len(points) == 300
    assert [p.spec.sensor.seed for p in points] == list(range(300))  # each point runs its own seed
    assert all(p.spec == replace(points[0].spec, sensor=p.spec.sensor) for p in points)
    assert len({id(p.plant) for p in points}) == 1
    # a bad seed deep in the range is still refused, named as written
    plan, params, task = planner(hydra_loader, ["sensor.seed=0,1,2,-3,4"])
    with pytest.raises(BadInput, match=r"sensor\.seed=-3") as info:
        plan.points(params, task)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "overrides, validated",
    [
        (["sensor.seed=0,1,2", "sensor.noise_std=0,1e-4"], 2),  # the noise is read by the checks
        (["sensor.seed=0,1,2", "amplitude=0.01,0.02"], 2),
        (["sensor.seed=0,1", "sensor.rate=1000,2000", "grain_mass=0.1,0.2"], 4),
        (["amplitude=0.01,0.02,0.01"], 2),  # a repeated config: one point
    ],
)
def test_a_point_that_differs_in_what_the_checks_read_is_validated_itself(
    hydra_loader, monkeypatch, overrides, validated
):
    calls = counting_validate(monkeypatch)
    plan, params, task = planner(hydra_loader, [*overrides, "control_mode=measured"])
    points = plan.points(params, task)
    assert len(calls) == validated
    for point in points:  # and each runs what a check of its own would give
        spec, plant = checked_point(point.config)
        assert point.spec == spec and point.plant == plant


class Untouchable:
    """A seed that fails any use but being held: arithmetic, order and ``range`` raise
    TypeError as for any plain object; equality, hashing, formatting and conversions raise here."""

    def _read(self, *args):
        raise AssertionError("validate read the seed")

    __eq__ = __ne__ = __hash__ = __format__ = __str__ = __repr__ = __int__ = __float__ = __index__ = __bool__ = _read


@pytest.mark.parametrize("mode", ["measured", "model", "search", "fixed", "closed", "decision"])
def test_validate_reads_nothing_it_leaves_to_the_keys_checked_alone(mode):
    """CHECKED_ALONE's claim, made a test: no check of validate touches those keys."""
    assert CHECKED_ALONE == {"sensor": ("seed",)}
    point = OperatingPoint(
        control_mode=ControlMode(mode), height=0.3 if mode == "fixed" else None, sensor=SensorSettings(seed=7)
    )
    object.__setattr__(point.sensor, "seed", Untouchable())
    point.validate()
