"""Where a sweep's chunks run, from its ``hydra.launcher`` config: this process (``basic``, or
``cores`` with one job), joblib's workers (``cores``) or submitit (``local``, ``slurm``).
Each launcher is a typed config, registered in Hydra's ConfigStore."""

from __future__ import annotations

import logging
import os
import shutil
from dataclasses import dataclass, field, fields
from typing import Any, Optional

from omegaconf import DictConfig, OmegaConf

from atpid.settings import is_number
from pipelines.engine.cluster import LOCAL_LOST_AFTER_S, LOST_AFTER_S, Cluster
from pipelines.engine.executors import Pool, Serial

log = logging.getLogger("atpid.sweep")


# The launchers, typed (Hydra's ConfigStore, group hydra/launcher; registered by
# pipelines.engine.config.register): OmegaConf refuses a wrong type or an unknown key at
# composition, and ``dispatcher`` picks the executor by the config's class.


@dataclass
class CoresLauncher:
    """``hydra/launcher=cores``, the default: joblib's worker processes on this machine, each
    taking a chunk of points at a time (``hydra/launcher=basic`` runs in one process)."""

    n_jobs: int = 2  # worker processes; -1: every core
    points_per_chunk: Optional[int] = None  # noqa: UP045 (null: ~16 chunks per worker, at most 256)
    fan_out: str = "auto"  # auto: workers only where the work outweighs their start-up; always


@dataclass
class LocalLauncher:
    """``hydra/launcher=local``: submitit's local executor, the cluster path without a cluster."""

    points_per_task: Optional[int] = None  # noqa: UP045 (null: the points split over the cores)
    timeout_min: int = 30
    cpus_per_task: int = 1
    mem_gb: Optional[float] = None  # noqa: UP045
    tasks_per_node: Optional[int] = None  # noqa: UP045
    nodes: Optional[int] = None  # noqa: UP045
    gpus_per_node: Optional[int] = None  # noqa: UP045
    name: Optional[str] = None  # noqa: UP045
    flush_s: float = 60.0  # a task writes its rows at least this often (s): what a killed task can lose
    submitit_folder: str = "${hydra.sweep.dir}/.submitit/%j"


@dataclass
class SlurmLauncher(LocalLauncher):
    """``hydra/launcher=slurm``: the same sweep on a SLURM cluster, one array task per
    ``points_per_task`` points (a model-mode point takes ~0.15 s: 2000 are ~5 min of work).
    sbatch's other parameters go in ``additional_parameters`` (submitit's names)."""

    points_per_task: Optional[int] = 2000  # noqa: UP045
    timeout_min: int = 60
    mem_gb: Optional[float] = 2.0  # noqa: UP045
    tasks_per_node: Optional[int] = 1  # noqa: UP045
    array_parallelism: int = 64
    partition: Optional[str] = None  # noqa: UP045 (set to your cluster's partition)
    qos: Optional[str] = None  # noqa: UP045
    account: Optional[str] = None  # noqa: UP045
    constraint: Optional[str] = None  # noqa: UP045
    exclude: Optional[str] = None  # noqa: UP045
    # a task out of the queue, or in an end state, without its result for this long is lost (s):
    # SLURM may show a requeued task as FAILED for several seconds before it is PENDING again
    lost_after_s: float = LOST_AFTER_S
    additional_parameters: dict[str, Any] = field(default_factory=dict)


LAUNCHERS = {"cores": CoresLauncher, "local": LocalLauncher, "slurm": SlurmLauncher}
# submitit's keys that count something: a whole number >= 1
COUNTS = ("timeout_min", "cpus_per_task", "tasks_per_node", "nodes", "array_parallelism")
# the keys atpid reads itself; every other one goes to submitit as it is
OWN = ("points_per_task", "flush_s", "lost_after_s", "submitit_folder", "additional_parameters")


def check_keys(launcher, kind: str) -> None:
    """Refuse a launcher key that this kind of launcher would not read (an addition past its
    typed config: ``+hydra.launcher.KEY=``), and a count below 1."""
    known = {f.name for f in fields(LAUNCHERS[kind])}
    for key in launcher:
        if key not in known:
            raise ValueError(
                f"hydra.launcher.{key}: not a key of this launcher ({kind}), which would ignore it; "
                f"its keys: {', '.join(sorted(known))}"
            )
    for key in COUNTS:
        value = launcher.get(key)
        if value is not None and (not isinstance(value, int) or isinstance(value, bool) or value < 1):
            raise ValueError(f"hydra.launcher.{key}={value!r}: must be a whole number >= 1")
    mem = launcher.get("mem_gb")
    if mem is not None and not (is_number(mem) and mem > 0):
        raise ValueError(f"hydra.launcher.mem_gb={mem!r}: must be a number of GB > 0")


def warning_s(timeout_min: int) -> int:
    """How long before a task's time limit SLURM warns it (submitit's ``signal_delay_s``, its
    SIGUSR2): a quarter of the limit, 10 to 90 s. submitit's 90 s would come at once under a limit
    of 1.5 min or less, before the task can take the warning; SLURM may still send it up to a
    minute early (its event resolution), so a limit under 2 min is never warned reliably.
    ``additional_parameters.signal_delay_s`` sets it."""
    return int(min(90, max(10, 60 * timeout_min // 4)))


def kind_of(launcher) -> str | None:
    """Which launcher a ``hydra.launcher`` config is: its typed config's name, ``basic`` for
    Hydra's own, None for any other."""
    typed = OmegaConf.get_type(launcher) if isinstance(launcher, DictConfig) else None
    for kind, cls in LAUNCHERS.items():
        if typed is cls:
            return kind
    return "basic" if "BasicLauncher" in str(launcher.get("_target_", "")) else None


def dispatcher(launcher) -> Serial | Pool | Cluster:
    """Where the chunks run, from the ``hydra.launcher`` config (ValueError names a bad key)."""
    kind = kind_of(launcher)
    if kind is None:
        target = launcher.get("_target_", "")
        raise ValueError(
            f"hydra.launcher: {target!r} is not a launcher atpid's sweeper runs ({', '.join(LAUNCHERS)}, basic)"
        )
    if kind == "basic":
        return Serial()
    check_keys(launcher, kind)
    if kind == "cores":
        return _pool(launcher)
    if kind == "slurm" and shutil.which("sbatch") is None:
        raise ValueError(
            "hydra/launcher=slurm: no SLURM on this machine (sbatch not found); run from a cluster's "
            "login node, or use hydra/launcher=local (the same path on this machine)"
        )
    per_task = launcher.get("points_per_task")
    _check_count("hydra.launcher.points_per_task", per_task)
    seconds = {key: launcher.get(key) for key in ("flush_s", "lost_after_s") if key in launcher}
    for key, value in seconds.items():
        if not is_number(value) or not value > 0:
            raise ValueError(f"hydra.launcher.{key}={value!r}: must be a positive number of seconds")
    given = {k: v for k, v in launcher.items() if k not in OWN and v is not None}
    if kind == "slurm":  # submitit's own names stay; SLURM's take its slurm_ prefix
        local = {f.name for f in fields(LocalLauncher)}
        extra = OmegaConf.to_container(launcher.additional_parameters, resolve=True)
        params = {k if k in local else f"slurm_{k}": v for k, v in {**given, **extra}.items()}
        params.setdefault("slurm_signal_delay_s", warning_s(launcher.timeout_min))
    else:
        params = given
    if kind == "local":  # no requeue, and its result file is on this machine
        seconds.setdefault("lost_after_s", LOCAL_LOST_AFTER_S)
    return Cluster(kind, str(launcher.submitit_folder), per_task, params, **{k: float(v) for k, v in seconds.items()})


def _pool(launcher) -> Serial | Pool:
    n_jobs = launcher.n_jobs
    if n_jobs == 0 or n_jobs < -1:
        raise ValueError(f"hydra.launcher.n_jobs={n_jobs!r}: must be a positive integer (or -1: every core)")
    cores = os.cpu_count() or 1
    if n_jobs == -1:
        n_jobs = cores
    elif n_jobs > cores:
        log.warning(f"hydra.launcher.n_jobs={n_jobs}: this machine has {cores} cores; using {cores}")
        n_jobs = cores
    per_chunk = launcher.points_per_chunk
    _check_count("hydra.launcher.points_per_chunk", per_chunk)
    if n_jobs == 1:
        return Serial(per_chunk)
    if launcher.fan_out not in ("auto", "always"):
        raise ValueError(f"hydra.launcher.fan_out={launcher.fan_out!r}: must be auto or always")
    return Pool(n_jobs, per_chunk, launcher.fan_out == "always")


def _check_count(key: str, value) -> None:
    if value is not None and (not isinstance(value, int) or isinstance(value, bool) or value < 1):
        raise ValueError(f"{key}={value!r}: must be a positive integer (or null: sized by the sweep)")
