"""Ctrl-C, SIGTERM and kill -9 at every moment of a local sweep, made deterministic by the
test hook ``ATPID_PAUSE_AT`` (``pipelines.engine.lifecycle``): each stops within 5 s with the exit
code it documents and no traceback, leaves no process behind, keeps what was written, and a
re-run of the same command completes the table, identical to an uninterrupted run."""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from pathlib import Path

import pandas.testing as pdt
import psutil
import pytest

from pipelines.engine.lifecycle import INTERRUPTED, MOMENTS, TERMINATED
from tests.conftest import start_command
from tests.pipelines.conftest import comparable, small

# the fault tier: make test runs it after the rest (pytest -m faults)
pytestmark = pytest.mark.faults

# three points; the workers start at once and take a point each while this process computes
# the first (fan_out=always), so that every moment below is met
POINTS = ["grain_mass=0.1,0.2,0.3", *small()]
SWEEP = [*POINTS, "hydra.launcher.fan_out=always", "hydra.launcher.points_per_chunk=1"]
STOP_S = 5.0


class Running:
    """The user's command in a process group of its own, its output read as it comes."""

    def __init__(self, folder: Path, pause: str):
        env = {**os.environ, "ATPID_PAUSE_AT": pause, "ATPID_PAUSE_S": "60", "HYDRA_FULL_ERROR": "0"}
        self.proc = start_command([sys.executable, "-m", "pipelines.sweep", *SWEEP, "name=life", "-m"], folder, env)
        self.lines: list[str] = []
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line)

    @property
    def output(self) -> str:
        return "".join(self.lines)

    def wait_for(self, text: str, timeout: float = 120) -> None:
        deadline = time.monotonic() + timeout
        while text not in self.output:
            assert self.proc.poll() is None, f"exited {self.proc.returncode} before {text!r}:\n{self.output[-3000:]}"
            assert time.monotonic() < deadline, f"no {text!r} within {timeout:.0f} s:\n{self.output[-3000:]}"
            time.sleep(0.02)

    def wait_until(self, condition, timeout: float = 60) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            assert time.monotonic() < deadline, self.output[-3000:]
            time.sleep(0.02)

    def family(self) -> list[psutil.Process]:
        try:
            return [psutil.Process(self.proc.pid), *psutil.Process(self.proc.pid).children(recursive=True)]
        except psutil.NoSuchProcess:
            return []

    def stop(self, sig: int) -> float:
        """Send ``sig`` (SIGINT to the whole group, as a terminal's Ctrl-C does); seconds until it exited."""
        start = time.monotonic()
        if sig == signal.SIGINT:
            os.killpg(self.proc.pid, sig)
        else:
            os.kill(self.proc.pid, sig)
        try:
            self.proc.wait(timeout=60)
        finally:
            self.reader.join(timeout=5)
        return time.monotonic() - start


def left_behind(family: list[psutil.Process], within: float = 5.0) -> list[str]:
    """The processes of ``family`` still running after ``within`` s (killed, then named)."""
    deadline = time.monotonic() + within
    alive = family
    while alive and time.monotonic() < deadline:
        alive = [p for p in alive if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]
        time.sleep(0.1)
    named = []
    for p in alive:
        try:
            named.append(f"{p.pid} {' '.join(p.cmdline()[:3])}")
            p.kill()
        except (psutil.Error, FileNotFoundError):  # ended meanwhile
            continue
    return named


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The same sweep, uninterrupted, in this process."""
    from pipelines.engine.run import sweep

    folder = tmp_path_factory.mktemp("reference")
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        assert sweep([*SWEEP, "name=life"]) == 0
    finally:
        os.chdir(cwd)
    import pandas as pd

    return comparable(pd.read_parquet(folder / "data" / "sweeps" / "life" / "results.parquet"))


def resumed(folder: Path) -> tuple[int, object]:
    """The same sweep again, uninterrupted, in this process and on its launcher (which changes
    no point's key): the rows the interrupted run kept are kept as they were, not recomputed."""
    import pandas as pd

    from pipelines.engine.run import sweep

    merged = folder / "data" / "sweeps" / "life" / "results.parquet"
    kept = pd.read_parquet(merged).set_index("point").finished if merged.exists() else pd.Series(dtype=object)
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        code = sweep([*POINTS, "name=life", "hydra/launcher=basic"])
    finally:
        os.chdir(cwd)
    table = pd.read_parquet(merged)
    assert (table.set_index("point").finished.loc[kept.index] == kept).all()  # the kept rows, not new ones
    return code, comparable(table)


CASES = [(moment, signal.SIGINT) for moment in MOMENTS if moment != "cleanup"]
CASES += [("first_point", signal.SIGTERM), ("batch_write", signal.SIGTERM), ("batch_write", signal.SIGKILL)]


@pytest.mark.parametrize("moment, sig", CASES, ids=[f"{m}-{signal.Signals(s).name}" for m, s in CASES])
def test_a_signal_at_any_moment_stops_the_sweep_and_a_rerun_completes_it(tmp_path, reference, moment, sig):
    run = Running(tmp_path, moment)
    run.wait_for(f"atpid: paused at {moment}")
    if moment == "first_point":  # the workers are being started meanwhile: signal once they are
        run.wait_until(lambda: len(run.family()) >= 3)
    family = run.family()
    took = run.stop(sig)
    assert not left_behind(family), run.output[-3000:]
    if sig != signal.SIGKILL:
        assert took < STOP_S, f"{took:.1f} s:\n{run.output[-3000:]}"
        expected = INTERRUPTED if sig == signal.SIGINT else TERMINATED
        assert run.proc.returncode == expected, run.output[-3000:]
        assert "Traceback" not in run.output and "Exception in thread" not in run.output, run.output[-3000:]
        assert "interrupted (" in run.output and "re-run the same command" in run.output
    code, table = resumed(tmp_path)
    assert code == 0
    pdt.assert_frame_equal(reference, table, check_exact=True)


def test_a_second_ctrl_c_during_the_clean_up_stops_at_once_and_loses_nothing(tmp_path, reference):
    run = Running(tmp_path, "workers_compute,cleanup")
    run.wait_for("atpid: paused at workers_compute")
    family = run.family()
    os.killpg(run.proc.pid, signal.SIGINT)
    run.wait_for("atpid: paused at cleanup", timeout=STOP_S)
    took = run.stop(signal.SIGINT)
    assert took < 1.0 and run.proc.returncode == INTERRUPTED, run.output[-3000:]
    assert "stopped at once" in run.output and "Traceback" not in run.output
    assert not left_behind(family)
    code, table = resumed(tmp_path)
    assert code == 0
    pdt.assert_frame_equal(reference, table, check_exact=True)


def test_a_ctrl_c_inside_the_numba_kernel_stops_the_run_and_is_no_failed_row(monkeypatch):
    """A signal that lands inside the integrator reaches Python as a SystemError whose chain
    ends in the KeyboardInterrupt: run_point raises the interrupt, it does not make it a row.
    The signal is sent 50 ms after the jitted kernel starts (a run of about 1 s at rtol 1e-8;
    a timer from the test's start missed the kernel once the kernel got fast enough)."""
    from atpid.model import complex as complex_model
    from atpid.operating_point import OperatingPoint, RunSettings, run_point

    point = OperatingPoint(
        control_mode="fixed",
        height=0.39,
        run=RunSettings(duration=3000.0),
        sim=complex_model.SolverSettings(rtol=1e-8, atol=1e-11),
    )
    point.validate()
    complex_model.compile_kernels()  # its warm-up run is not the one interrupted
    kernel = complex_model.K.integrate
    timers = []

    def interrupted_kernel(*args):
        timers.append(threading.Timer(0.05, os.kill, (os.getpid(), signal.SIGINT)))
        timers[-1].start()
        return kernel(*args)

    monkeypatch.setattr(complex_model.K, "integrate", interrupted_kernel)
    try:
        with pytest.raises(KeyboardInterrupt):
            run_point(point)
    finally:
        for timer in timers:
            timer.cancel()
    assert len(timers) == 1  # the run's one kernel call: the signal landed in it
