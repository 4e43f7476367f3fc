import logging
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from pipelines.engine.schema import TIMING

ROOT = Path(__file__).resolve().parents[2]
# Small settings: every path, little simulated time.
SMALL = [
    "pca.cm_duration=2.0",
    "pca.max_iterations=2",
    "tuning.max_iterations=2",
    "sim.duration=2.0",
    "control.duration=3.0",
    "control.compute_delay=0.02",  # reproducible closed loops
]


@pytest.fixture(scope="module")
def hydra_loader():
    """Hydra's config loader on atpid's own configs, initialised for a module's tests: the one
    composed-config fixture (``compose("config", ...)`` works inside it too)."""
    from hydra import initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    from pipelines.engine.config import register

    register()
    with initialize_config_module("pipelines.conf", version_base="1.3"):
        yield GlobalHydra.instance().config_loader()


def small(*overrides: str) -> list[str]:
    """SMALL with some of its values replaced (a key is given once on a command line)."""
    keys = {o.split("=", 1)[0] for o in overrides}
    return [o for o in SMALL if o.split("=", 1)[0] not in keys] + list(overrides)


def run_sweep(
    *args: str, timeout: float = 300, cwd: Path = ROOT, env: dict | None = None
) -> subprocess.CompletedProcess:
    """The real command, in a process of its own (for what only a real command shows)."""
    env = {**os.environ, "HYDRA_FULL_ERROR": "0", **(env or {})}
    return subprocess.run(
        [sys.executable, "-m", "pipelines.sweep", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


def command(*argv: str) -> tuple[int, str]:
    """``python -m pipelines.sweep ARGV`` in this process (where the behaviour is the command
    line's: its checks, Hydra's composition, the single run's check before its folder): the
    exit code and what it printed on stderr. The logging Hydra configures is undone after."""
    import contextlib
    import io
    from unittest import mock

    from hydra.core.global_hydra import GlobalHydra

    from pipelines.sweep import cli

    root = logging.getLogger()
    handlers, level = root.handlers[:], root.level
    err = io.StringIO()
    GlobalHydra.instance().clear()
    try:
        with (
            mock.patch.object(sys, "argv", ["pipelines.sweep", *argv]),
            mock.patch.dict(os.environ),
            contextlib.redirect_stderr(err),
        ):
            cli()
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    finally:
        GlobalHydra.instance().clear()
        root.handlers[:], root.level = handlers, level
    return code, err.getvalue()


def comparable(frame: pd.DataFrame) -> pd.DataFrame:
    """A results table without its timing columns, in a fixed order."""
    keep = [c for c in frame.columns if c not in TIMING]
    return frame[keep].sort_values(["job", "point"]).reset_index(drop=True)


class Here:
    """Sweeps run in this process, into ``data/sweeps/<name>/`` under a folder of the test's."""

    def __init__(self, root: Path, caplog):
        self.root, self.caplog = root, caplog

    def __call__(self, *args: str) -> int:
        from pipelines.engine.run import sweep

        self.caplog.clear()
        with self.caplog.at_level(logging.INFO, logger="atpid"):
            return sweep(list(args))

    def dir(self, name: str) -> Path:
        return self.root / "data" / "sweeps" / name

    def table(self, name: str) -> pd.DataFrame:
        return pd.read_parquet(self.dir(name) / "results.parquet")

    @property
    def log(self) -> str:
        return self.caplog.text


@pytest.fixture
def here(tmp_path, monkeypatch, caplog):
    monkeypatch.chdir(tmp_path)
    return Here(tmp_path, caplog)
