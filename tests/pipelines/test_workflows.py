"""The workflows the README and the docs show, end to end, in this process at small size: the
report on any kind of sweep, your own predictor in a sweep, one count and the values as typed
for a floating range, and the paper's experiments without warnings."""

import warnings

import numpy as np
import pytest

import atpid
from pipelines import report
from pipelines.studies import train_predictor
from tests.pipelines.conftest import SMALL
from tests.pipelines.tools.test_tools import write_map


@pytest.mark.parametrize(
    "sweeps",
    [
        [["+experiment=schedule", "pca.cm_duration=2.0", "name=schedule"]],
        [["control_mode=measured", "amplitude=0.01,0.02", "control.duration=3.0", "name=measured"]],
        [["control_mode=decision", "amplitude=0.01,0.02", "pca.cm_duration=2.0", "name=decision"]],
        [
            ["+experiment=schedule", "pca.cm_duration=2.0", "name=schedule"],
            ["control_mode=decision", "amplitude=0.01,0.02", "pca.cm_duration=2.0", "name=decision"],
        ],
    ],
    ids=["schedule", "measured-only", "decision-only", "a-mix"],
)
def test_the_report_works_for_any_sweep(here, tmp_path, sweeps):
    for args in sweeps:
        assert here(*args, "hydra.launcher.n_jobs=1") == 0
    folders = [str(here.dir(a[-1].split("=")[1])) for a in sweeps]
    report.main([*folders, "--out", str(tmp_path / "r")])
    assert (tmp_path / "r" / "summary.md").is_file() and list((tmp_path / "r").glob("*.png"))


@pytest.fixture
def own_predictor(tmp_path):
    """A predictor for the paper's plant, trained on a synthetic map (h = 5 A + 0.02)."""
    folder = write_map(tmp_path / "map")
    train_predictor.main([str(folder), "--heldout", "0"])
    return folder / "predictor.npz"


LEARNED = ["pca.start=learned", "control_mode=decision", "grain_mass=0.15", "gravity=9.81", "plant.max_height=60"]


def test_a_sweep_uses_your_own_predictor_and_keys_its_points_on_the_file(here, own_predictor):
    args = [*LEARNED, "amplitude=0.02,0.03", *SMALL]
    assert here(*args, f"pca.predictor={own_predictor}", "name=own") == 0
    table = here.table("own").sort_values("amplitude")
    predicted = atpid.HeightPredictor.load(own_predictor).predict(table.amplitude.to_numpy(), 0.15, 9.81)
    assert table.h_start.to_numpy() == pytest.approx(predicted) and (table.loop_outcome == "learned").all()
    assert here(*args, "name=shipped") == 0  # the shipped predictor: other starts, other keys
    assert set(here.table("shipped").point).isdisjoint(table.point)
    assert not np.allclose(here.table("shipped").sort_values("amplitude").h_start, table.h_start)


@pytest.mark.parametrize(
    "extra, said",
    [
        (["plant.stiffness=500"], "plant.stiffness=500.0: the predictor (the predictor in"),
        (["amplitude=0.5"], "amplitude=0.5: outside the predictor's domain [0.01, 0.04]"),
        (["pca.start=pca"], "read only by a learned start; set pca.start=learned too"),
    ],
)
def test_a_predictor_that_does_not_fit_is_refused_in_one_line(here, own_predictor, capsys, extra, said):
    args = [a for a in LEARNED if a.split("=")[0] not in {e.split("=")[0] for e in extra}]
    amplitude = [] if any(e.startswith("amplitude") for e in extra) else ["amplitude=0.02"]
    assert here(*args, *amplitude, *extra, f"pca.predictor={own_predictor}", *SMALL) == 2
    err = capsys.readouterr().err
    assert said in err and err.count("\n") == 1, err


def test_a_missing_predictor_file_is_refused(here, capsys, tmp_path):
    assert here(*LEARNED, "amplitude=0.02", f"pca.predictor={tmp_path}/none.npz", *SMALL) == 2
    assert "pca.predictor=" in capsys.readouterr().err


def test_a_predictor_without_a_learned_start_is_refused_by_the_api(own_predictor):
    predictor = atpid.HeightPredictor.load(own_predictor)
    with pytest.raises(ValueError, match="predictor=: read only by a learned start"):
        atpid.optimise_height(atpid.Plant(grain_mass=0.15, max_height=60.0), 0.02, predictor=predictor)


def test_a_floating_range_is_counted_once_and_named_as_typed(here):
    assert here("amplitude=range(0.01,0.0175,0.0025)", "control_mode=closed", *SMALL, "name=r") == 0
    assert "3 points: 0 done already" in here.log and "3 to compute" in here.log
    assert sorted(here.table("r").job) == ["amplitude=0.01", "amplitude=0.0125", "amplitude=0.015"]


@pytest.mark.parametrize("experiment", ["schedule", "schedule_learned"])
def test_the_papers_schedule_experiments_print_no_warning(here, experiment):
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        assert here(f"+experiment={experiment}", "pca.cm_duration=2.0", "hydra.launcher.n_jobs=1") == 0


def test_a_terminal_of_unknown_size_gets_the_progress_lines():
    """A terminal whose size cannot be read (a bare pseudo-terminal): the 5 s lines, not a bar
    that draws nothing."""
    import io

    from pipelines.engine.progress import Progress

    class Unsized(io.StringIO):
        def isatty(self):
            return True

    stream = Unsized()
    with Progress(3, every=0.05, stream=stream) as progress:
        progress.advance(1)
        import time

        time.sleep(0.2)
    assert progress.bar is None and "1/3 points" in stream.getvalue()


def test_an_interrupted_bar_leaves_no_count_behind(monkeypatch):
    """At Ctrl-C the bar goes: the line after it says how many rows were kept."""
    import io

    from pipelines.engine import progress as progress_module

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.setattr(progress_module, "_columns", lambda stream: 80)
    progress = progress_module.Progress(4, stream=Terminal())
    progress.__enter__()
    progress.advance(2)
    progress.__exit__(KeyboardInterrupt, KeyboardInterrupt(), None)
    assert progress.bar is not None and progress.bar.leave is False
