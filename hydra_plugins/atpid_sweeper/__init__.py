"""Hydra sweeper plugin of atpid (Hydra finds sweepers only in the ``hydra_plugins`` package).

It is built on Hydra's public interfaces: the ``Sweeper`` plugin base, the override parser and
the ``ConfigLoader`` that ``HydraContext`` hands a sweeper. Hydra's own sweep path composes
every point from scratch and launches each as its own job with its own ``.hydra/`` folder,
which costs more than most points' physics; this sweeper composes once per distinct
combination of config groups, checks every point before any work, and runs the points in
chunks itself (the engine's ``pipelines.engine.run.multirun``). What Hydra's public interface cannot do, and so
what this sweeper does not use: a ``Launcher`` plugin runs one composed job per override list,
so the chunks run on atpid's own executors (``pipelines.engine.executors``), configured by the same
``hydra/launcher`` group (``cores``, ``local``, ``slurm``; Hydra's ``basic`` runs them in the
sweep's own process). Hydra's task function is then only the single run's.
"""

from __future__ import annotations

import sys
from typing import Any

from hydra.plugins.sweeper import Sweeper
from hydra.types import HydraContext, TaskFunction
from omegaconf import DictConfig

from pipelines.engine.run import multirun


class AtpidSweeper(Sweeper):
    """Checks every point, computes those not done in chunks, merges, and exits with a code
    that says whether the table is complete (``pipelines.engine.run``)."""

    def __init__(self, params: dict[str, str] | None = None):
        self.params = dict(params or {})
        self.config: DictConfig | None = None
        self.hydra_context: HydraContext | None = None

    def setup(self, *, hydra_context: HydraContext, task_function: TaskFunction, config: DictConfig) -> None:
        self.hydra_context, self.config = hydra_context, config

    def sweep(self, arguments: list[str]) -> Any:
        params = [f"{key}={value}" for key, value in self.params.items()]
        code = multirun(self.config, self.hydra_context.config_loader, params, arguments)
        if code:
            sys.exit(code)
        return None
