"""One job = one operating point; with -m, a sweep of them.

    python -m pipelines.sweep grain_mass=0.1,0.2,0.3 -m
    python -m pipelines.sweep +experiment=amplitude_sensitivity -m
    python -m pipelines.sweep control_mode=fixed height=0.39        # a single run

Results: each job's row and traces as Parquet in its folder, merged at the end into
``data/sweeps/<name>/results.parquet``. A re-run into the same folder skips points done.
"""

from __future__ import annotations

import hashlib
import logging
import sys
from pathlib import Path

import hydra
import pandas as pd
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, ListConfig, OmegaConf
from tqdm import tqdm

from atpid.operating_point import OperatingPoint, PointResult, run_point

from .config import register, to_point
from .results import (
    RESULT,
    code_revision,
    dumps,
    package_version,
    read_metadata,
    source_hash,
    summary_line,
    write_table,
)
from .warmup import compile_kernels

log = logging.getLogger("atpid.sweep")

register()
if not OmegaConf.has_resolver("job_dir"):
    # A job's folder is named by its overrides ("default" when there are none).
    OmegaConf.register_new_resolver("job_dir", lambda overrides: overrides.replace("/", "_") or "default")


def config_hash(cfg: DictConfig) -> str:
    """Hash of the resolved job config, less what does not change the result."""
    data = OmegaConf.to_container(cfg, resolve=True)
    for key in ("name", "n_jobs_inner", "resume"):
        data.pop(key, None)
    data.get("record", {}).pop("mode", None)
    return hashlib.sha256(dumps(data).encode()).hexdigest()[:16]


def reusable_row(job_dir: Path, key: str, policy: str) -> dict | None:
    """The job's stored row if resume may keep it: same config, not failed, and computed by
    the same code (``resume=same_code``) or by any code (``resume=reuse_stale``; the merged
    table marks such rows ``stale``). ``resume=never`` recomputes every point."""
    path = job_dir / RESULT
    if policy == "never" or not path.exists():
        return None
    meta = read_metadata(path)
    if meta.get("config_hash") != key:
        return None
    row = pd.read_parquet(path).iloc[0].to_dict()
    if row["status"] == "failed":
        return None
    if meta.get("source_hash") == source_hash():
        log.info(f"{job_dir.name}: done already, skipped")
        return row
    if policy == "reuse_stale":
        log.info(f"{job_dir.name}: done by other code (source {meta.get('source_hash')}), kept: resume=reuse_stale")
        return row
    log.info(f"{job_dir.name}: computed by other code (source {meta.get('source_hash')}), recomputing")
    return None


def write_job(job_dir: Path, result: PointResult, key: str, cfg: DictConfig) -> None:
    """Traces first, the row last: a row on disk means the job's outputs are complete."""
    code = {"source_hash": source_hash(), "revision": code_revision(), "atpid_version": package_version()}
    for name, frame in result.traces.items():
        write_table(frame, job_dir / "traces" / f"{name}.parquet", {"trace": name, "config_hash": key, **code}, name)
    row = {**result.row, "config_hash": key, **code, "finished": pd.Timestamp.now(tz="UTC")}
    write_table(
        pd.DataFrame([row]),
        job_dir / RESULT,
        {"config_hash": key, **code, "config": OmegaConf.to_yaml(cfg, resolve=True)},
    )


def swept_columns(cfg: DictConfig, overrides: list[str]) -> dict[str, object]:
    """The job's overrides as columns, typed by the config (``sensor.noise_std`` -> 0.002)."""
    columns = {}
    for item in overrides:
        key = item.split("=", 1)[0].lstrip("+~")
        if key in ("name", "experiment", "n_jobs_inner", "resume") or key.startswith("hydra"):
            continue
        value = OmegaConf.select(cfg, key, default=item.split("=", 1)[1])
        if isinstance(value, (DictConfig, ListConfig)):  # a group choice (+case=case_1) or a list: as typed
            value = item.split("=", 1)[1]
        columns[key] = value.name if hasattr(value, "name") and not isinstance(value, str) else value
    return columns


class Recording:
    """The job's rerun recording: streamed per controller tick in live mode, else written at the end."""

    def __init__(self, point: OperatingPoint, job_dir: Path):
        from atpid.recording import LiveRecorder  # rerun is a heavy import: only for recorded jobs

        self.settings = point.extra["record"]
        self.path = job_dir / "recording.rrd"
        self.live = None
        if self.settings.mode == "live":
            self.live = LiveRecorder(point.build_plant(), self.path, self.settings)
            point.extra["on_tick"] = self.live.on_tick

    def finish(self, result: PointResult) -> None:
        from atpid.recording import record

        if result.trajectory is None:
            return
        if self.live is not None:
            self.live.close(result.trajectory, result.events)
        else:
            record(result.trajectory, self.path, settings=self.settings, commands=result.events)
        result.row["recording"] = str(self.path)


class ProgressBar:
    """A bar over simulated time for a closed-loop job, on a terminal only (tqdm's own test)."""

    def __init__(self, point: OperatingPoint, label: str):
        self.point, self.label = point, label
        self.bar = None

    def __enter__(self):
        inner = self.point.extra.get("on_tick")
        self.bar = tqdm(
            total=self.point.extra["control"].duration,
            desc=self.label,
            unit="s sim",
            disable=None,
            leave=False,
            bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s sim",
        )

        def on_tick(t, segment, commands):
            self.bar.update(t - self.bar.n)
            if inner is not None:
                inner(t, segment, commands)

        self.point.extra["on_tick"] = on_tick
        return self

    def __exit__(self, *exc):
        self.bar.close()


def run_job(cfg: DictConfig, job_dir: Path, overrides: list[str] = ()) -> dict:
    point = to_point(cfg)  # range checks before any work; raises ValueError naming the key
    key = config_hash(cfg)
    row = reusable_row(job_dir, key, cfg.resume)
    if row is not None:
        return row
    compile_kernels()  # a cache load in a sweep's workers: the sweeper compiled before fanning out
    recording = Recording(point, job_dir) if point.extra["record"].rerun else None
    with ProgressBar(point, job_dir.name):
        result = run_point(point)
    result.row = {**swept_columns(cfg, list(overrides)), **result.row}
    if recording is not None:
        recording.finish(result)
    write_job(job_dir, result, key, cfg)
    row = result.row
    log.info(f"{job_dir.name}: {row['status']} {summary_line(row)} ({row['wall_s']:.2f} s) {row.get('message') or ''}")
    return row


@hydra.main(config_path="pkg://pipelines.conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> dict:
    try:
        hydra_cfg = HydraConfig.get()
        job_dir = Path(hydra_cfg.runtime.output_dir)
        row = run_job(cfg, job_dir, list(hydra_cfg.overrides.task))
        if hydra_cfg.mode == RunMode.RUN:  # a sweep says where its table is when it merges
            log.info(f"output: {job_dir} (the row: {job_dir / RESULT}, traces: {job_dir / 'traces'})")
        return row
    except ValueError as exc:  # bad input: a clear message and a non-zero exit, no traceback
        log.error(str(exc))
        sys.exit(2)


if __name__ == "__main__":
    main()
