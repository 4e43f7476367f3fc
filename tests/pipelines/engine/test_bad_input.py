"""The bad-input corpus: every category of wrong value, on the command line and through the
Python API, gets a clear error naming the key before any work, and valid input is accepted.
The counts are in the README's reliability section."""

import dataclasses
import math

import numpy as np
import pytest
from hydra import compose
from hydra.errors import HydraException
from omegaconf.errors import OmegaConfBaseException

import atpid
from atpid.control.closed_loop import SensorSettings, run_closed_loop
from atpid.control.controllers import ControlSettings, MeasuredResponseController, make_controller
from atpid.operating_point import OperatingPoint, RecordSettings, RunSettings, run_point
from atpid.ranges import RANGES
from pipelines.engine.config import checked_point
from tests.pipelines.conftest import SMALL, run_sweep

# override -> the key its message must name
COMMAND_LINE = {
    # types
    "grain_mass=abc": "grain_mass",
    "amplitude=[1,2]": "amplitude",
    "sensor.seed=1.5": "sensor.seed",
    "control.measure_periods=2.5": "control.measure_periods",
    "record.rerun=maybe": "record.rerun",
    "control.schedule=[[0,abc]]": "control.schedule",
    "control.schedule=[abc]": "control.schedule",
    "control.schedule=5": "control.schedule",
    # ranges of single keys
    "grain_mass=0": "grain_mass",
    "grain_mass=1.5": "grain_mass",
    "grain_mass=0.999": "grain_mass",
    "amplitude=-0.01": "amplitude",
    "amplitude=0": "amplitude",
    "amplitude=nan": "amplitude",
    "amplitude=inf": "amplitude",
    "gravity=-1": "gravity",
    "gravity=1e9": "gravity",
    "control_mode=foo": "control_mode",
    "pca.start=guess": "pca.start",
    "pca.start=learned plant.stiffness=500": "plant.stiffness",
    "pca.start=learned grain_mass=0.6": "grain_mass",
    "pca.start=learned amplitude=0.001": "amplitude",
    "pca.start=learned gravity=20": "gravity",
    "pca.start=learned frequency=6": "frequency",
    "pca.start=learned plant.max_height=0.2 amplitude=0.2": "plant.max_height",
    "pca.learned_runs=0": "pca.learned_runs",
    "control_mode=decision control.schedule=[[0,0.02],[1,0.01]]": "control_mode",
    "control_mode=fixed": "height",
    "control_mode=fixed height=0.001": "height",
    "control_mode=fixed height=99": "height",
    "frequency=0": "frequency",
    "frequency=-5": "frequency",
    "frequency=1000": "frequency",
    "frequency=1e6": "frequency",
    "frequency=0.01": "frequency",
    "plant.stiffness=-1": "stiffness",
    "plant.beam_mass=0": "beam_mass",
    "plant.damping=-0.1": "damping",
    "plant.grain_radius=0": "grain_radius",
    "plant.grain_radius=10": "plant.grain_radius",
    "plant.grain_radius=0.5 plant.max_height=0.9": "max_height",
    "plant.max_height=0.001": "max_height",
    "plant.grain_poisson=0.7": "grain_poisson",
    "plant.wall_youngs=0": "wall_youngs",
    "plant.contact_damping_factor=-1": "contact_damping_factor",
    "sim.rtol=0": "sim.rtol",
    "sim.rtol=1": "sim.rtol",
    "sim.atol=1": "sim.atol",
    "sim.max_step=0": "sim.max_step",
    "sim.max_steps=0": "sim.max_steps",
    "sim.duration=0": "sim.duration",
    "sim.trace_rate=-1": "sim.trace_rate",
    "pca.cm_duration=0": "pca.cm_duration",
    "pca.max_iterations=0": "pca.max_iterations",
    "pca.gamma=-1": "pca.gamma",
    "pca.transient_periods=-1": "pca.transient_periods",
    "pca.fixed_point_tolerance=0": "pca.fixed_point_tolerance",
    "objective.measure=best": "objective.measure",
    "objective.window_periods=1": "objective.window_periods",
    "objective.transient_periods=-1": "objective.transient_periods",
    "tuning.method=magic": "tuning.method",
    "tuning.tolerance=0": "tuning.tolerance",
    "tuning.probe_ratio=1": "tuning.probe_ratio",
    "tuning.probes=-1": "tuning.probes",
    "tuning.max_iterations=0": "tuning.max_iterations",
    "control.duration=0": "control.duration",
    "control.actuator_time=0": "control.actuator_time",
    "control.max_speed=0": "control.max_speed",
    "control.measure_periods=0": "control.measure_periods",
    "control.deadband=-0.1": "control.deadband",
    "control.deadband=5": "control.deadband",
    "control.detection_threshold=0": "control.detection_threshold",
    "control.model_stiffness_error=1": "control.model_stiffness_error",
    "control.compute_delay=-1": "control.compute_delay",
    "control.schedule=[[0,0.02],[0,0.01]]": "control.schedule",
    "control.schedule=[[0,-0.02]]": "control.schedule",
    "sensor.rate=0": "sensor.rate",
    "sensor.noise_std=-1": "sensor.noise_std",
    "sensor.seed=-1": "sensor.seed",
    "record.mode=stream": "record.mode",
    "record.rate=0": "record.rate",
    "record.live_batch=0": "record.live_batch",
    "record.connect_url=notaurl": "record.connect_url",
    "record.connect_url=http://host:abc": "record.connect_url",
    "resume=sometimes": "resume",
    "figures=[sensitivity,fig99]": "figures",
    "name=": "name",
    "name=../elsewhere": "name",
    "name=nested/study": "name",
    "name=..": "name",
    "name=.": "name",
    "no_such_key=1": "no_such_key",
    "+no_such_key=1": "no_such_key",
    "plant.no_such=1": "no_such",
    # checks that combine keys
    "amplitude=1": "amplitude",  # Eq. (15) above plant.max_height in model mode
    "amplitude=1e9 control_mode=closed": "amplitude",  # a base motion beyond the ceiling's travel
    "sim.duration=1e9 control_mode=closed": "sim.duration",  # memory from duration
    "control.duration=1e9 control_mode=measured": "control.duration",
    "sim.trace_rate=1e12 control_mode=closed": "sim.trace_rate",  # memory from duration and rate
    "sensor.rate=1e12 control_mode=measured": "sensor.rate",
    "sensor.rate=2 control_mode=measured": "sensor.rate",  # below the vibration it must see
    "record=rerun record.rate=1e9 control_mode=measured": "record.rate",
}
VALID = [
    "grain_mass=0.99",
    "gravity=0",
    "gravity=24.8",
    "frequency=5.0",
    "control_mode=fixed height=0.39",
    "control_mode=closed height=-1",  # height applies to fixed only: left out of the row
    "sim.rtol=1e-3",
    "control.deadband=0",
    "sensor.noise_std=1 control_mode=measured",  # warned, not refused
    "record.connect_url=rerun+http://127.0.0.1:9876/proxy",
    "amplitude=0.9 plant.max_height=40",
    "control.schedule=[[0,0.02],[5,0.01]]",
    "name=my_study-2",
]


@pytest.fixture(scope="module")
def composer(hydra_loader):
    return lambda line: checked_point(compose("config", overrides=line.split()))[0]


@pytest.mark.parametrize("line, key", COMMAND_LINE.items())
def test_bad_command_line_input_names_its_key(composer, line, key):
    """Composition (types, unknown keys) or atpid's checks (ranges, combinations) reject it; the
    sweeper prints either as one line and exits 2 (test_sweep checks that path end to end)."""
    with pytest.raises((ValueError, HydraException, OmegaConfBaseException)) as info:
        composer(line)
    assert key in str(info.value), str(info.value)


@pytest.mark.parametrize("line", VALID)
def test_valid_command_line_input_is_accepted(composer, line):
    point = composer(line)
    assert point.amplitude > 0


# one of each kind through the real command (a type at composition, an atpid check, a group's
# option); every other refusal takes the same path in this process (COMMAND_LINE, test_edges)
@pytest.mark.parametrize("line", ["control.schedule=[[0,abc]]", "frequency=1000", "tuning=foo"])
@pytest.mark.parametrize("multirun", [False, True])
def test_one_line_and_exit_2_in_both_modes(tmp_path, line, multirun):
    proc = run_sweep(*line.split(), *SMALL, *(["-m"] if multirun else []), cwd=tmp_path)
    assert proc.returncode == 2
    out = proc.stderr + proc.stdout
    assert "Traceback" not in out and not (tmp_path / "data").exists()
    errors = [line for line in out.splitlines() if "error" in line.lower()]
    assert len(errors) == 1, out


def plant(**kw):
    return lambda: atpid.Plant(**kw)


API = {
    "Plant(grain_mass='a')": (plant(grain_mass="a"), "grain_mass"),
    "Plant(grain_mass=None)": (plant(grain_mass=None), "grain_mass"),
    "Plant(grain_mass=True)": (plant(grain_mass=True), "grain_mass"),
    "Plant(grain_mass=1.0)": (plant(grain_mass=1.0), "grain_mass"),
    "Plant(gravity=nan)": (plant(gravity=math.nan), "gravity"),
    "Plant(stiffness=[1])": (plant(stiffness=[1]), "stiffness"),
    "Plant(max_height=0.01)": (plant(max_height=0.01), "max_height"),
    "simulate(amplitude='x')": (lambda: atpid.simulate(atpid.Plant(), "x", 0.3, 1.0), "amplitude"),
    "simulate(height='x')": (lambda: atpid.simulate(atpid.Plant(), 0.02, "x", 1.0), "height"),
    "simulate(height=0.001)": (lambda: atpid.simulate(atpid.Plant(), 0.02, 0.001, 1.0), "height"),
    "simulate(t_end=None)": (lambda: atpid.simulate(atpid.Plant(), 0.02, 0.3, None), "t_end"),
    "simulate(t_end=-1)": (lambda: atpid.simulate(atpid.Plant(), 0.02, 0.3, -1.0), "t_end"),
    "simulate(t_end=1e6)": (lambda: atpid.simulate(atpid.Plant(), 0.02, 0.3, 1e6), "t_end"),
    "simulate(t0=nan)": (lambda: atpid.simulate(atpid.Plant(), 0.02, 0.3, 1.0, t0=math.nan), "t0"),
    "simulate(frequency=0)": (lambda: atpid.simulate(atpid.Plant(), 0.02, 0.3, 1.0, frequency=0), "frequency"),
    "simulate(sample_rate=0)": (lambda: atpid.simulate(atpid.Plant(), 0.02, 0.3, 1.0, sample_rate=0), "sample_rate"),
    "optimise_height(amplitude='0.02')": (lambda: atpid.optimise_height(atpid.Plant(), "0.02"), "amplitude"),
    "optimise_height(amplitude=-1)": (lambda: atpid.optimise_height(atpid.Plant(), -1.0), "amplitude"),
    "predict_height(response=nan)": (lambda: atpid.predict_height(atpid.Plant(), math.nan), "amplitude"),
    "SolverSettings(rtol='1')": (lambda: atpid.SolverSettings(rtol="1"), "sim.rtol"),
    "SolverSettings(rtol=0.1)": (lambda: atpid.SolverSettings(rtol=0.1), "sim.rtol"),
    "SolverSettings(max_steps=1.5)": (lambda: atpid.SolverSettings(max_steps=1.5), "sim.max_steps"),
    "PCASettings(max_iterations=0)": (lambda: atpid.PCASettings(max_iterations=0), "pca.max_iterations"),
    "TuningSettings(method='x')": (lambda: atpid.TuningSettings(method="x"), "tuning.method"),
    "ObjectiveSettings(measure='x')": (lambda: atpid.ObjectiveSettings(measure="x"), "objective.measure"),
    "ControlSettings(schedule=[[0,'a']])": (lambda: ControlSettings(schedule=[[0, "a"]]), "control.schedule"),
    "ControlSettings(deadband=2)": (lambda: ControlSettings(deadband=2.0), "control.deadband"),
    "SensorSettings(seed=-1)": (lambda: SensorSettings(seed=-1), "sensor.seed"),
    "SensorSettings(seed=1.5)": (lambda: SensorSettings(seed=1.5), "sensor.seed"),
    "RecordSettings(connect_url='x')": (lambda: RecordSettings(connect_url="x"), "record.connect_url"),
}
P = atpid.Plant()
MEASURED = ControlSettings(duration=2.0)
API.update(
    {
        "simulate(t_end=10**400)": (lambda: atpid.simulate(P, 0.02, 0.3, 10**400), "t_end"),
        "simulate(amplitude=10**400)": (lambda: atpid.simulate(P, 10**400, 0.3, 1.0), "amplitude"),
        "simulate(height=True)": (lambda: atpid.simulate(P, 0.02, True, 1.0), "height"),
        "simulate(amplitude beyond the ceiling)": (lambda: atpid.simulate(P, 20.0, 0.3, 1.0), "amplitude"),
        "optimise_height(frequency=True)": (lambda: atpid.optimise_height(P, 0.02, frequency=True), "frequency"),
        "optimise_height(pca.cm_duration=1e7)": (
            lambda: atpid.optimise_height(P, 0.02, atpid.DecisionSettings(atpid.PCASettings(cm_duration=1e7))),
            "pca.cm_duration",
        ),
        "Plant(beam_mass=10**400)": (plant(beam_mass=10**400), "plant.beam_mass"),
        "Plant(wall_poisson=0.5)": (plant(wall_poisson=0.5), "plant.wall_poisson"),
        "PCASettings(max_iterations=2.0)": (lambda: atpid.PCASettings(max_iterations=2.0), "pca.max_iterations"),
        "SensorSettings(noise_std=10)": (lambda: SensorSettings(noise_std=10.0), "sensor.noise_std"),
        "SensorSettings(rate=True)": (lambda: SensorSettings(rate=True), "sensor.rate"),
        "run_closed_loop(amplitude=10)": (
            lambda: run_closed_loop(P, MeasuredResponseController(MEASURED), amplitude=10.0, control=MEASURED),
            "amplitude",
        ),
        "run_closed_loop(sensor rate 1 Hz)": (
            lambda: run_closed_loop(
                P,
                MeasuredResponseController(MEASURED),
                amplitude=0.01,
                control=MEASURED,
                sensor=SensorSettings(rate=1.0),
            ),
            "sensor.rate",
        ),
        "run_closed_loop(control.duration=1e7)": (
            lambda: run_closed_loop(
                P,
                MeasuredResponseController(MEASURED),
                amplitude=0.01,
                control=ControlSettings(duration=1e7),
            ),
            "control.duration",
        ),
        "make_controller('foo')": (lambda: make_controller("foo", P, MEASURED), "control_mode"),
        "make_controller('fixed') without a height": (lambda: make_controller("fixed", P, MEASURED), "height"),
        "ControlSettings(schedule='abc')": (lambda: ControlSettings(schedule="abc"), "control.schedule"),
        "ControlSettings(schedule=[[0,168]])": (lambda: ControlSettings(schedule=[[0, 168.0]]), "control.schedule"),
        "ControlSettings(max_speed='1')": (lambda: ControlSettings(max_speed="1"), "control.max_speed"),
        "ControlSettings(measured_delay=1)": (lambda: ControlSettings(measured_delay=1), "control.measured_delay"),
        "ControlSettings(compute_delay=20) in a 15 s run": (
            lambda: ControlSettings(compute_delay=20.0),
            "control.compute_delay",
        ),
        "ControlSettings(actuator_time=1e-12)": (lambda: ControlSettings(actuator_time=1e-12), "control.actuator_time"),
        "RecordSettings(rerun='yes')": (lambda: RecordSettings(rerun="yes"), "record.rerun"),
        "RecordSettings(rate=1e-9)": (lambda: RecordSettings(rate=1e-9), "record.rate"),
        "OperatingPoint(control_mode='x')": (lambda: OperatingPoint(control_mode="x").validate(), "control_mode"),
        "OperatingPoint(amplitude=True)": (lambda: OperatingPoint(amplitude=True).validate(), "amplitude"),
        "OperatingPoint(plant={'x': 1})": (lambda: OperatingPoint(plant={"x": 1}).validate(), "plant.x"),
        "TuningSettings(probes=True)": (lambda: atpid.TuningSettings(probes=True), "tuning.probes"),
        "TuningSettings(probe_ratio=1e300)": (lambda: atpid.TuningSettings(probe_ratio=1e300), "tuning.probe_ratio"),
        "cliff_search(h_start='a')": (
            lambda: atpid.cliff_search(lambda h: h, "a", bounds=(0.017, 5.0)),
            "h_start",
        ),
        "clamp_height(height='a')": (lambda: atpid.clamp_height(P, "a"), "height"),
        "SolverSettings(rtol=1e-300)": (lambda: atpid.SolverSettings(rtol=1e-300), "sim.rtol"),
    }
)
# a wrong kind of object where an atpid object belongs: TypeError naming the argument and value
API_TYPES = {
    "simulate(solver='x')": (lambda: atpid.simulate(P, 0.02, 0.3, 1.0, solver="x"), "solver='x'"),
    "simulate(plant=None)": (lambda: atpid.simulate(None, 0.02, 0.3, 1.0), "plant=None"),
    "optimise_height(plant='x')": (lambda: atpid.optimise_height("x", 0.02), "plant='x'"),
    "optimise_height(settings=1)": (lambda: atpid.optimise_height(P, 0.02, 1), "settings=1"),
    "DecisionSettings(pca=1)": (lambda: atpid.DecisionSettings(pca=1), "pca=1"),
    "DecisionSettings(tuning=None)": (lambda: atpid.DecisionSettings(tuning=None), "tuning=None"),
    "run_closed_loop(controller=None)": (
        lambda: run_closed_loop(P, None, amplitude=0.01, control=MEASURED),
        "controller=None",
    ),
    "run_closed_loop(control=1)": (
        lambda: run_closed_loop(P, MeasuredResponseController(MEASURED), amplitude=0.01, control=1),
        "control=1",
    ),
    "OperatingPoint(sim=None)": (lambda: OperatingPoint(sim=None).validate(), "sim=None"),
    "run_point('x')": (lambda: run_point("x"), "point='x'"),
    "check_run(None)": (lambda: atpid.check_run(None), "run=None"),
    "Plant(extra=1)": (plant(extra=1), "'extra'"),  # Python's own message: it names the argument
}


# a value of any numeric kind -> (the call, what it must give: the same as with plain floats)
API_VALID = {
    "Plant(grain_mass=np.float32(0.1))": (
        lambda: atpid.Plant(grain_mass=np.float32(0.1)),
        lambda p: type(p.grain_mass) is float and p.grain_mass == float(np.float32(0.1)),
    ),
    "Plant(stiffness=np.int64(427))": (
        lambda: atpid.Plant(stiffness=np.int64(427)),
        lambda p: type(p.stiffness) is float and p.stiffness == 427.0,
    ),
    "simulate(np.float32 amplitude and height, np.int64 t_end)": (
        lambda: atpid.simulate(atpid.Plant(), np.float32(0.02), np.float64(0.39), np.int64(1)),
        lambda run: run.ok and run.t_end == 1.0 and len(run.impacts) > 0,
    ),
    "SolverSettings(max_steps=np.int64(1000))": (
        lambda: atpid.SolverSettings(max_steps=np.int64(1000)),
        lambda s: s.max_steps == 1000,
    ),
    "SensorSettings(seed=np.int64(3))": (lambda: SensorSettings(seed=np.int64(3)), lambda s: s.seed == 3),
}


API_CASES = [(name, *API[name], ValueError) for name in API] + [
    (name, *API_TYPES[name], TypeError) for name in API_TYPES
]


@pytest.mark.parametrize("name, call, key, error", API_CASES, ids=[c[0] for c in API_CASES])
def test_bad_api_input_is_a_one_line_error_naming_the_argument(name, call, key, error):
    """A bad value is a ValueError, a wrong object where an atpid one belongs a TypeError: one
    line naming the argument (and its value)."""
    with pytest.raises(error) as info:
        call()
    message = str(info.value)
    assert type(info.value) is error and key in message and "\n" not in message, message


@pytest.mark.parametrize("name", API_VALID)
def test_the_api_takes_numbers_of_any_kind(name):
    call, gives = API_VALID[name]
    assert gives(call())


# --- every declared bound, on the command line and in the API -------------------------------

COMBINED_FIRST = {"height"}  # checked with the mode and the plant (test_edges, COMMAND_LINE above)
# the settings classes the API builds, by the prefix of their keys
API_CLASSES = {
    "sim": (atpid.SolverSettings, "atpid.SolverSettings"),
    "pca": (atpid.PCASettings, "atpid.PCASettings"),
    "objective": (atpid.ObjectiveSettings, "atpid.ObjectiveSettings"),
    "tuning": (atpid.TuningSettings, "atpid.TuningSettings"),
    "control": (ControlSettings, "ControlSettings"),
    "sensor": (SensorSettings, "SensorSettings"),
    "record": (RecordSettings, "RecordSettings"),
}


def beyond(declared) -> list:
    """Values just outside a declared range: at an open bound, past a closed one."""
    out = []
    if declared.low is not None:
        if declared.low_open:
            out.append(int(declared.low) if declared.integer else declared.low)
        else:
            out.append(int(declared.low) - 1 if declared.integer else declared.low - max(abs(declared.low), 1.0))
    if declared.high is not None:
        if declared.high_open:
            out.append(int(declared.high) if declared.integer else declared.high)
        else:
            out.append(int(declared.high) * 2 if declared.integer else declared.high * 2)
    return out


BOUNDS = [(key, value) for key, declared in RANGES.items() if key not in COMBINED_FIRST for value in beyond(declared)]


@pytest.mark.parametrize("key, value", BOUNDS, ids=[f"{k}={v!r}" for k, v in BOUNDS])
def test_every_declared_bound_is_refused_on_the_command_line(composer, key, value):
    """The command line refuses a value just past each bound of ``RANGES``, with the message
    the declaration states: ``key=value: must be <range>``."""
    with pytest.raises(ValueError) as info:
        composer(f"{key}={value!r}")
    assert str(info.value).startswith(f"{key}={value!r}: must be {RANGES[key].describe()}"), str(info.value)


API_BOUNDS = [(k, v) for k, v in BOUNDS if k.split(".")[0] in API_CLASSES]


@pytest.mark.parametrize("key, value", API_BOUNDS, ids=[f"{k}={v!r}" for k, v in API_BOUNDS])
def test_every_declared_bound_is_refused_by_the_api(key, value):
    """The same bound through the settings class the API builds (the same declaration)."""
    prefix, name = key.split(".")
    cls = API_CLASSES[prefix][0]
    if name not in {f.name for f in dataclasses.fields(cls)}:  # sim.duration, sim.trace_rate: the open loop's
        cls = RunSettings
    kw = {name: value}
    if key == "control.compute_delay":
        kw["duration"] = 1e9  # the run longer than the delay: the bound, not the combined check
    with pytest.raises(ValueError) as info:
        cls(**kw)
    assert str(info.value).startswith(f"{key}={value!r}: must be {RANGES[key].describe()}"), str(info.value)


def test_unusual_values_are_warned_once_and_accepted(caplog):
    """Inside the range, outside the usual span: accepted, one warning naming key and value."""
    for _ in range(3):
        assert atpid.SolverSettings(rtol=1e-12).rtol == 1e-12
    warnings = [r.getMessage() for r in caplog.records if "sim.rtol=1e-12" in r.getMessage()]
    assert warnings == ["sim.rtol=1e-12: accepted, but unusual (usually in [1e-10, 0.0001])"]


@pytest.mark.parametrize(
    "make, key",
    [
        (lambda: atpid.TuningSettings(turn_divisor=3.0), "tuning.turn_divisor=3.0: ignored by tuning.method=cliff"),
        (lambda: atpid.TuningSettings.paper(probes=5), "tuning.probes=5: ignored by tuning.method=paper"),
        (
            lambda: atpid.ObjectiveSettings(measure="paper", window_periods=80),
            "objective.window_periods=80: ignored by objective.measure=paper",
        ),
    ],
)
def test_keys_the_chosen_method_ignores_are_warned_about(caplog, make, key):
    make()
    assert key in caplog.text
