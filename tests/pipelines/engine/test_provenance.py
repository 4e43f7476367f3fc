"""Results that can be trusted: identical on every run, never reused from other code, and no
one-off compile counted as compute."""

import shutil

import pandas as pd
import pandas.testing as pdt

from pipelines.engine.store import TRACES
from tests.pipelines.conftest import ROOT, SMALL, TIMING, run_sweep

# SMALL without its fixed compute delay: the default must be deterministic by itself.
SHORT = [o for o in SMALL if not o.startswith("control.compute_delay")]
SCHEDULES = "control.schedule=[],[[0.0,0.02],[1.5,0.01]]"  # constant amplitude; a change at 1.5 s


def tables(out):
    """The merged table and every trace, each without its wall-clock columns."""
    found = {"results": pd.read_parquet(out / "results.parquet")}
    for kind in sorted((out / TRACES).iterdir()):
        frame = pd.read_parquet(kind)
        found[kind.name] = frame.sort_values("point", kind="stable").reset_index(drop=True)
    return {
        name: frame.drop(columns=[c for c in TIMING if c in frame.columns]).sort_index(axis=1)
        for name, frame in found.items()
    }


def test_a_sweep_is_identical_run_to_run_and_with_one_or_two_workers(here):
    """A model-mode point (PCA row and closed loop) and a model-based schedule, three times:
    twice on two workers, once in one process. Every column and every trace agrees to the bit."""
    runs = []
    workers = ["hydra.launcher.fan_out=always", "hydra.launcher.points_per_chunk=1"]
    for name, launcher in (("a", workers), ("b", workers), ("c", ["hydra/launcher=basic"])):
        assert here("control_mode=model", SCHEDULES, *SHORT, *launcher, f"name={name}") == 0
        runs.append(tables(here.dir(name)))
    first = runs[0]
    assert len(first["results"]) == 2 and (first["results"].status != "failed").all()
    assert first["commands"].point.nunique() == 2  # each point ran the model-based controller
    assert first["decisions"].point.nunique() == 1  # the schedule's own; the other reuses its row's
    for other in runs[1:]:
        assert other.keys() == first.keys()
        for name in first:
            pdt.assert_frame_equal(first[name], other[name], check_exact=True, obj=name)
    # the decisions waited the configured delay in simulated time, not their measured time
    assert (first["commands"].delay_s.round(12) == 0.7).all()


def copy_of_the_code(tmp_path):
    """The project's code in a folder of its own (numba's cache and file times kept), so that a
    test may edit a source file."""
    code = tmp_path / "code"
    for part in ("atpid", "pipelines", "hydra_plugins", "conf"):
        shutil.copytree(ROOT / part, code / part, copy_function=shutil.copy2)
    return code


def test_a_source_change_recomputes_every_row_and_reuse_is_marked(tmp_path):
    code = copy_of_the_code(tmp_path)
    out = code / "data" / "sweeps" / "sweep"
    args = ["grain_mass=0.1,0.2", *SMALL, "name=sweep"]

    def sweep(*extra):
        proc = run_sweep(*args, *extra, "-m", cwd=code)
        assert proc.returncode == 0, proc.stderr[-3000:]
        return proc.stderr + proc.stdout, pd.read_parquet(out / "results.parquet")

    _, first = sweep()
    log, again = sweep()
    assert "2 done already (resume=same_code), 0 to compute" in log
    assert set(again.source_hash) == set(first.source_hash) and len(set(first.source_hash)) == 1
    assert not again.stale.any()

    # an uncommitted edit of any library file: every point is computed again
    plant = code / "atpid" / "model" / "plant.py"
    plant.write_text(plant.read_text() + "\n# an edit\n")
    log, edited = sweep()
    assert "0 done already (resume=same_code), 2 to compute" in log
    assert set(edited.source_hash).isdisjoint(first.source_hash) and not edited.stale.any()
    pdt.assert_series_equal(edited.h_opt, first.h_opt)  # a comment changes no number

    # another edit, and rows kept on purpose: marked stale in the table
    plant.write_text(plant.read_text() + "# another edit\n")
    log, kept = sweep("resume=reuse_stale")
    assert "2 done already (resume=reuse_stale), 0 to compute" in log
    assert kept.stale.all() and set(kept.source_hash) == set(edited.source_hash)


def test_the_one_off_compile_runs_before_the_points_and_says_so(tmp_path):
    """With an empty numba cache the sweep compiles once, announced, before it computes a point;
    the workers only load the cache."""
    workers = ["hydra.launcher.fan_out=always", "hydra.launcher.points_per_chunk=1"]
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "nb")}
    proc = run_sweep("grain_mass=0.1,0.2,0.3", *SMALL, *workers, "name=fresh", "-m", cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    log = proc.stderr + proc.stdout
    assert log.count("numba: compiling") == 1
    assert log.index("numba: kernels ready") < log.index("to compute on")
    assert list((tmp_path / "nb").rglob("*.nbi"))  # the cache the workers load


def test_which_stored_rows_stand_in_for_their_points_under_each_resume_policy():
    """A row stands in for computing its point again when it is ok, its traces and recording
    were written (a recording that failed but exists stands), and, under ``same_code``, this
    code computed it; ``reuse_stale`` takes any code's; ``never`` takes none. Read as it is
    stored: some columns absent, missing values as None or NaN."""
    from pipelines.engine.provenance import source_hash
    from pipelines.engine.store import done_points

    mine, other = source_hash(), "0123456789abcdef"
    rows = pd.DataFrame(
        [
            ("kept", "ok", None, None, None, mine),
            ("failed", "failed", None, None, None, mine),
            ("trace lost", "ok", "not written: time_series", None, None, mine),
            ("recording lost", "ok", None, "disk full", None, mine),
            ("recording kept", "ok", None, "viewer went away", "recordings/a.rrd", mine),
            ("other code", "ok", float("nan"), float("nan"), None, other),
            ("no status", None, None, None, None, mine),
        ],
        columns=["point", "status", "trace_error", "recording_error", "recording", "source_hash"],
    )
    assert done_points(rows, "same_code") == {"kept", "recording kept"}
    assert done_points(rows, "reuse_stale") == {"kept", "recording kept", "other code"}
    assert done_points(rows, "never") == set()
    bare = rows[["point", "status", "source_hash"]]  # a table without the error columns
    assert done_points(bare, "same_code") == {"kept", "trace lost", "recording lost", "recording kept"}
    assert done_points(rows.iloc[:0], "same_code") == set()
