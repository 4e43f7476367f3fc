"""Round 4 of the bad-input corpus: Hydra's messages made whole (the reason of a type error,
near matches for an unknown key, the override a grammar error is in), settings that the mode
would ignore, sizes and resolution checked up front, and sweeps counted as they enumerate.
In this process (``command``: the command line run here), where the behaviour is the command
line's."""

import pytest

from tests.pipelines.conftest import SMALL, command

# the command line -> what its one line says (exit 2, nothing written)
ROUND_4 = {
    # Hydra's reason kept on a type error
    ("amplitude=abc",): "amplitude=abc: Value 'abc' of type 'str' could not be converted to Float",
    ("grain_mass=abc", "-m"): "grain_mass=abc: Value 'abc'",
    (
        "sim.max_steps=1.5",
    ): "sim.max_steps=1.5: Value '1.5' of type 'float' could not be converted to Integer (needs an",
    ("pca.max_iterations=2.5",): "(needs an integer)",
    ("record.rerun=maybe",): "record.rerun=maybe: Value 'maybe' is not a valid bool",
    ("control.schedule=abc",): "control.schedule=abc: Invalid value assigned",
    ("amplitude=2**1024",): "amplitude=2**1024: Value '2**1024'",
    (f"amplitude={2**1024}",): "amplitude: int too large to convert to float (above 1.8e+308)",
    (f"amplitude=0.1,{2**1024}", "-m"): "int too large to convert to float",
    # an unknown key: its near matches and its section's keys, not Hydra's "+KEY" hint
    ("plant.stifness=500",): "plant.stifness: no such key (did you mean plant.stiffness",
    ("plant.foo=1",): "plant.foo: no such key; plant has: beam_mass, contact_damping_factor, damping",
    ("n_jobs_inner=0",): "n_jobs_inner: no such key; the top level has: amplitude",
    ("hydra.sweeper.max_batch_size=0", "-m"): "hydra.sweeper.max_batch_size: no such key",
    # a grammar error names the override
    ("grain_mass=0.1,", "-m"): "grain_mass=0.1,: not in Hydra's override grammar",
    ("record.connect_url=rerun+http://[::1:9876/proxy",): "record.connect_url=rerun+http://[::1:9876/proxy: not in",
    # deleting a key, sweeping experiments, an experiment's sweep without -m
    ("~amplitude",): "~amplitude: atpid reads every key of its config; give amplitude=VALUE",
    ("~amplitude", "-m"): "~amplitude: atpid reads every key",
    ("+experiment=design_map,smoke", "-m"): "each experiment is a sweep of its own",
    ("+experiment=design_map",): "+experiment=design_map: the experiment is a sweep (over",
    # sizes and resolution, up front, naming the key as written
    ("objective.transient_periods=1000000",): "objective.transient_periods=1000000: a run that long needs about 47 GiB",
    (
        "control.model_stiffness_error=0.1",
        "pca.start=learned",
    ): "control.model_stiffness_error=0.1: the controller's model",
    ("amplitude=1e-300",): "amplitude=1e-300: the beam's response (~2.2e-299 m) is below 100 x sim.atol",
    ("grain_mass=1e-300",): "grain_mass=1e-300 at amplitude=0.02: the grain's contacts last 5.2e-124 s",
    ("sim.max_step=1e-12",): "sim.max_steps=5000000 with sim.max_step=1e-12 s: a 5 s run (pca.cm_duration=5) takes",
    ("sim.duration=1e-9", "control_mode=closed"): "sim.duration=1e-09: the steady amplitude is measured over",
    ("pca.cm_duration=1e-3",): "pca.cm_duration=0.001: a CM run is measured over its last pca.amplitude_periods=2",
    (
        "sim.max_steps=1",
        "control_mode=closed",
    ): "sim.max_steps=1 with sim.max_step=0.01 s: a 10 s run (sim.duration=10)",
}


@pytest.mark.parametrize("argv", ROUND_4, ids=[" ".join(a)[:60] for a in ROUND_4])
def test_round_4_input_gets_one_line_that_says_what_is_wrong(tmp_path, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    code, problem = command(*argv)
    assert code == 2 and ROUND_4[argv] in problem and problem.count("\n") == 1, problem
    assert "To append" not in problem and "https://" not in problem
    assert not (tmp_path / "data" / "runs").exists()


@pytest.mark.parametrize(
    "argv, said",
    [
        (["sim.max_steps=1"], "sim.max_steps=1 with sim.max_step=0.01 s: a 2 s run (pca.cm_duration=2)"),
        (["amplitude=1e-300,0.02"], "amplitude=1e-300: the beam's response"),
        (["hydra/launcher=local", "hydra.launcher.cpus_per_task=0"], "hydra.launcher.cpus_per_task=0: must be a whole"),
        (["hydra/launcher=local", "hydra.launcher.timeout_min=0"], "hydra.launcher.timeout_min=0: must be a whole"),
        (["+hydra.launcher.foo=1"], "hydra.launcher.foo: not a key of this launcher (cores), which would ignore it"),
    ],
)
def test_a_sweeps_bad_values_are_refused_by_its_planner(here, capsys, argv, said):
    assert here(*argv, *SMALL) == 2
    err = capsys.readouterr().err
    assert said in err and err.count("\n") == 1, err


@pytest.mark.parametrize(
    "argv, warned",
    [
        (["control_mode=model", "height=1000"], "height=1000.0: control_mode=model does not read it"),
        (["control_mode=decision", "height=0.3"], "height=0.3: control_mode=decision does not read it"),
        (["control_mode=decision", "record.rerun=true"], "record.rerun=true: control_mode=decision runs no trajectory"),
        (["control_mode=closed", "pca.start=learned"], "pca.start=learned: control_mode=closed makes no model-based"),
        (["control_mode=measured", "pca.start=learned"], "pca.start=learned: control_mode=measured makes no"),
        (["control_mode=decision", "pca.start=learned", "objective=paper"], "the predictor learned the robust measure"),
    ],
)
def test_a_setting_the_mode_does_not_read_is_warned_about_once(here, argv, warned):
    """Two points share the setting: one warning for the sweep, not one per point."""
    assert here("amplitude=0.02,0.03", *argv, *SMALL) in (0, 5)
    assert here.log.count(warned) == 1, here.log


def test_a_single_run_says_what_it_does_not_read(tmp_path):
    from tests.pipelines.conftest import run_sweep

    result = run_sweep(
        "control_mode=closed", "sim.duration=1.0", "record.sweep_view=true", "record.mode=live", cwd=tmp_path
    )
    assert result.returncode == 0, result.stderr
    assert "record.sweep_view=true: a single run has no sweep view" in result.stderr + result.stdout
    assert "record.mode=live: record.rerun=false, so nothing is recorded" in result.stderr + result.stdout


@pytest.mark.parametrize(
    "sweep, count, values",
    [
        ("amplitude=range(0.005,0.1,0.0025)", 38, ["0.005", "0.0075", "0.01"]),
        ("amplitude=range(0.001,0.101,0.001)", 100, ["0.001", "0.002", "0.003"]),
        ("sensor.seed=range(0,1999)", 1999, ["0", "1", "2"]),
        ("amplitude=range(0.1,0.0,-0.05)", 2, ["0.1", "0.05"]),
    ],
)
def test_a_range_is_counted_as_it_is_enumerated_and_valued_as_typed(sweep, count, values):
    """One count for one sweep: the limit and the log see the points that run; a floating
    range's values are the decimals typed (0.0075, not 0.007500000000000001)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from pipelines.engine.plan import expand

    (choices,), counted = expand(OverridesParser.create().parse_overrides([sweep]), 0)
    assert counted == len(choices) == count
    assert [c.split("=", 1)[1] for c in choices[:3]] == values


def test_the_point_limit_holds_for_floating_ranges():
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from pipelines.engine.plan import BadInput, expand

    parsed = OverridesParser.create().parse_overrides(
        ["amplitude=range(0.001,0.101,0.0005)", "sensor.seed=range(0,1001)"]
    )
    with pytest.raises(BadInput, match="the sweep has 200,200 points, more than 200,000"):
        expand(parsed, 0)


@pytest.mark.parametrize(
    "argv",
    [
        ("grain_mass=0.1,abc", "-m", "name=x"),
        ("-m", "grain_mass=0.1,abc"),
        ("--multirun", "grain_mass=abc", "sensor.seed=1"),
    ],
)
def test_the_multirun_flag_is_taken_wherever_it_is_written(tmp_path, monkeypatch, argv):
    """``a -m b`` as ``-m a b`` (Hydra's parser alone says "unrecognized arguments: b"): the
    sweep is planned, and its bad value refused by name."""
    monkeypatch.chdir(tmp_path)
    code, problem = command(*argv)
    assert code == 2 and "grain_mass=abc" in problem and "unrecognized" not in problem, problem
