"""Where a sweep's chunks run, from its ``hydra.launcher`` config: this process (``basic``, or
``joblib`` with one job), joblib's workers (``cores``) or submitit (``local``, ``slurm``)."""

from __future__ import annotations

import logging
import os
import shutil

from atpid.settings import is_number
from pipelines.engine.cluster import Cluster
from pipelines.engine.executors import Pool, Serial
from pipelines.engine.worker import FLUSH_S

log = logging.getLogger("atpid.sweep")

SUBMITIT_KEYS = {"timeout_min", "mem_gb", "cpus_per_task", "tasks_per_node", "nodes", "gpus_per_node", "name"}


# each kind's keys (beyond these, a key is refused: it would be ignored); SLURM's own are
# submitit's sbatch parameters, passed on as they are
OWN_KEYS = {
    "basic": {"_target_"},
    "joblib": {"_target_", "kind", "n_jobs", "points_per_chunk", "fan_out"},
    "submitit_local": {"_target_", "kind", "points_per_task", "submitit_folder", "flush_s"} | SUBMITIT_KEYS,
}
# submitit's keys that count something: a whole number >= 1
COUNTS = ("timeout_min", "cpus_per_task", "tasks_per_node", "nodes", "array_parallelism")


def _slurm_keys() -> set[str]:
    from submitit.slurm.slurm import SlurmExecutor

    return OWN_KEYS["submitit_local"] | set(SlurmExecutor._valid_parameters()) | {"mem_gb", "partition"}


def check_keys(launcher, kind: str) -> None:
    """Refuse a launcher key that this kind of launcher would not read, and a count below 1."""
    known = _slurm_keys() if kind == "submitit_slurm" else OWN_KEYS.get(kind, set())
    for key in launcher:
        if key not in known:
            raise ValueError(
                f"hydra.launcher.{key}: not a key of this launcher ({kind}), which would ignore it; "
                f"its keys: {', '.join(sorted(k for k in known if k != '_target_')) or 'none'}"
            )
    for key in COUNTS:
        value = launcher.get(key)
        if value is not None and (not isinstance(value, int) or isinstance(value, bool) or value < 1):
            raise ValueError(f"hydra.launcher.{key}={value!r}: must be a whole number >= 1")
    mem = launcher.get("mem_gb")
    if mem is not None and not (is_number(mem) and mem > 0):
        raise ValueError(f"hydra.launcher.mem_gb={mem!r}: must be a number of GB > 0")


def dispatcher(launcher, n_points: int) -> Serial | Pool | Cluster:
    """Where the chunks run, from the ``hydra.launcher`` config (ValueError names a bad key)."""
    target = str(launcher.get("_target_", ""))
    kind = launcher.get("kind", "basic" if "BasicLauncher" in target else None)
    if kind in OWN_KEYS or kind == "submitit_slurm":
        check_keys(launcher, kind)
    if kind == "basic":
        return Serial()
    if kind == "joblib":
        n_jobs = launcher.get("n_jobs")
        if not isinstance(n_jobs, int) or isinstance(n_jobs, bool) or n_jobs == 0 or n_jobs < -1:
            raise ValueError(f"hydra.launcher.n_jobs={n_jobs!r}: must be a positive integer (or -1: every core)")
        cores = os.cpu_count() or 1
        if n_jobs == -1:
            n_jobs = cores
        elif n_jobs > cores:
            log.warning(f"hydra.launcher.n_jobs={n_jobs}: this machine has {cores} cores; using {cores}")
            n_jobs = cores
        per_chunk = launcher.get("points_per_chunk")
        _check_count("hydra.launcher.points_per_chunk", per_chunk)
        if n_jobs == 1:
            return Serial(per_chunk)
        fan_out = launcher.get("fan_out", "auto")
        if fan_out not in ("auto", "always"):
            raise ValueError(f"hydra.launcher.fan_out={fan_out!r}: must be auto or always")
        return Pool(n_jobs, per_chunk, fan_out == "always")
    if kind in ("submitit_local", "submitit_slurm"):
        cluster = kind.removeprefix("submitit_")
        if cluster == "slurm" and shutil.which("sbatch") is None:
            raise ValueError(
                "hydra/launcher=slurm: no SLURM on this machine (sbatch not found); run from a cluster's "
                "login node, or use hydra/launcher=local (the same path on this machine)"
            )
        per_task = launcher.get("points_per_task")
        _check_count("hydra.launcher.points_per_task", per_task)
        flush_s = launcher.get("flush_s", FLUSH_S)
        if not is_number(flush_s) or not flush_s > 0:
            raise ValueError(f"hydra.launcher.flush_s={flush_s!r}: must be a positive number of seconds")
        params = {}
        for key, value in launcher.items():
            if key in ("_target_", "kind", "points_per_task", "submitit_folder", "flush_s") or value is None:
                continue
            params[key if key in SUBMITIT_KEYS or cluster == "local" else f"slurm_{key}"] = value
        if cluster == "local":
            params = {k: v for k, v in params.items() if k in SUBMITIT_KEYS}
        return Cluster(cluster, str(launcher.submitit_folder), per_task, params, float(flush_s))
    raise ValueError(
        f"hydra.launcher: {target or kind!r} is not a launcher atpid's sweeper runs (cores, local, slurm, basic)"
    )


def _check_count(key: str, value) -> None:
    if value is not None and (not isinstance(value, int) or isinstance(value, bool) or value < 1):
        raise ValueError(f"{key}={value!r}: must be a positive integer (or null: sized by the sweep)")
